"""Python source that makes the optional extras unimportable, as on a core-only install."""

#: Top-level modules of the optional extras (viewer, render, open3d) and of trimesh: none may be
#: needed by the core.
OPTIONAL = ("PySide6", "shiboken6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt", "open3d",
            "trimesh")

#: Prepended to a ``python -c`` program: every OPTIONAL module then fails to import as a missing one.
BLOCKED = f"""
import sys
class Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {OPTIONAL!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}} (blocked by the test)", name=name)
        return None
sys.meta_path.insert(0, Blocker())
"""
