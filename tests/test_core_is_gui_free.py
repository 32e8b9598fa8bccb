"""fiedler.core must never load Qt, pyvista or VTK, and its packages depend on each other one way only."""

import ast
import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[1] / "core"

#: The core's packages from the bottom up: a module may import from its own package and
#: from packages before it, never from one after it. ``errors`` is below them all.
LAYERS = ["errors", "mesh", "formats", "tree", "dual", "analysis", "evaluation"]

CHECK = r"""
import importlib, pkgutil, sys
import fiedler.core as core
names = sorted(m.name for m in pkgutil.walk_packages(core.__path__, "fiedler.core."))
for name in names:
    importlib.import_module(name)
gui = {"PySide6", "PyQt5", "PyQt6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt"}
bad = sorted(m for m in sys.modules if m.split(".")[0] in gui)
print(len(names), ",".join(bad))
"""


def test_importing_every_core_module_loads_no_gui_library():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True).stdout.split()
    assert int(out[0]) >= 30
    assert len(out) == 1, f"GUI modules loaded by fiedler.core: {out[1]}"


def _core_imports(path: pathlib.Path) -> set[str]:
    """The core packages (first name under ``fiedler.core``) that one file imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        for name in names:
            parts = name.split(".")
            if parts[:2] == ["fiedler", "core"] and len(parts) > 2:
                found.add(parts[2])
    return found


def test_core_packages_import_downwards_only():
    wrong = []
    for path in sorted(CORE.rglob("*.py")):
        rel = path.relative_to(CORE)
        if len(rel.parts) == 1:
            continue  # core/__init__.py and core/errors.py
        own = LAYERS.index(rel.parts[0])
        for used in _core_imports(path) - {rel.parts[0]}:
            if used not in LAYERS or LAYERS.index(used) > own:
                wrong.append(f"{rel} imports fiedler.core.{used}")
    assert not wrong, "\n".join(wrong)


def test_widgets_import_nothing_from_app():
    root = CORE.parent / "widgets"
    wrong = [str(p.name) for p in root.rglob("*.py") if "fiedler.app" in p.read_text()]
    assert not wrong, f"widgets importing fiedler.app: {wrong}"
