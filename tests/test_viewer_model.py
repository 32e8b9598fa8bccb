"""The viewer's model is GUI-free, the GUI packages select PySide6, and VTK comes from vtkmodules."""

import ast
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
GUI = {"PySide6", "PyQt5", "PyQt6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt"}


def test_viewer_model_loads_no_gui_library():
    code = ("import sys, fiedler.widgets.model.scene, fiedler.widgets.model.colors\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(GUI)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_qtpy_uses_pyside6_whatever_qt_api_says():
    env = dict(os.environ, QT_API="pyqt5")
    code = "import fiedler.app, qtpy; print(qtpy.API)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() == "pyside6"


def test_gui_packages_import_vtk_classes_from_vtkmodules():
    wrong = []
    for folder in ("app", "widgets"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                if isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                wrong += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "vtk"]
    assert not wrong, "\n".join(wrong)
