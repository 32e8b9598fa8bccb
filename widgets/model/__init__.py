"""The viewer's model: what a tree looks like at every level (scene, dual mesh, colour maps).

GUI-free (numpy and :mod:`fiedler.core` only), so workers build it off the GUI thread and
the renderer here and the application (window, ``fiedler render``) use it.
"""
