"""Fiedler Tree Studio: multiscale surface analysis with the Fiedler tree.

The package is split in four parts:

- :mod:`fiedler.core`: the GUI-free numerical core (loading, the tree, meshing, wavelets).
- :mod:`fiedler.widgets`: reusable Qt and pyvista widgets.
- :mod:`fiedler.app`: the main window, workers and the command line.
- :mod:`fiedler.resources`: the bundled sample mesh, icons and style sheets.
"""

__version__ = "0.1.0"
