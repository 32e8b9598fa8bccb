"""fiedler.core must never load Qt, pyvista or VTK."""

import subprocess
import sys

CHECK = r"""
import importlib, pkgutil, sys
import fiedler.core as core
names = sorted(m.name for m in pkgutil.iter_modules(core.__path__, "fiedler.core."))
for name in names:
    importlib.import_module(name)
bad = sorted(m for m in sys.modules
             if m.split(".")[0] in {"PySide6", "PyQt5", "PyQt6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt"})
print(len(names), ",".join(bad))
"""


def test_importing_every_core_module_loads_no_gui_library():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) >= 8
    assert len(out) == 1, f"GUI modules loaded by fiedler.core: {out[1]}"
