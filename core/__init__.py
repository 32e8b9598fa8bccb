"""The GUI-free numerical core of Fiedler Tree Studio.

Only numpy, scipy and open3d are used here, never Qt, pyvista or VTK
(``tests/test_core_is_gui_free.py`` checks it).
"""
