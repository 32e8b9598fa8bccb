"""Packaging (issue 22): a light core install, extras for the rest, the wheel's contents, and the core and
its command line running with the GUI stack, Open3D and trimesh made unimportable."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from optional_imports import BLOCKED

tomllib = pytest.importorskip("tomllib")  # Python 3.11+
ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _names(requirements: list[str]) -> set[str]:
    return {r.split(";")[0].split(">")[0].split("=")[0].split("[")[0].strip().lower() for r in requirements}


def test_the_core_needs_four_packages_and_the_rest_is_in_extras():
    project = PYPROJECT["project"]
    assert _names(project["dependencies"]) == {"numpy", "scipy", "threadpoolctl", "pymetis"}
    extras = project["optional-dependencies"]
    assert _names(extras["viewer"]) == {"pyside6-essentials", "pyvista", "pyvistaqt", "qtpy", "superqt"}
    assert _names(extras["render"]) == {"pyvista"}
    assert _names(extras["open3d"]) == {"open3d-cpu", "open3d"}
    assert extras["all"] == ["fiedler-tree-studio[viewer,render,open3d]"]
    assert {"pytest", "mypy", "sphinx", "ruff"} <= _names(extras["test"])
    assert 'pip install -q -e ".[all,test]"' in (ROOT / "scripts" / "bootstrap.sh").read_text()


def test_the_wheel_holds_the_licence_and_the_types_but_no_screenshot(tmp_path):
    # built as pip builds it for a user (isolated, with the setuptools pyproject asks for)
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(tmp_path)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    (wheel,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "fiedler/py.typed" in names and "fiedler/resources/sample.ply" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert not [n for n in names if n.endswith(".png")]
    assert wheel.stat().st_size < 1_000_000
    assert (ROOT / "docs" / "screenshot.png").is_file() and not (ROOT / "resources" / "screenshot.png").exists()


def test_citation_names_the_paper():
    text = (ROOT / "CITATION.cff").read_text()
    for needle in ("Fiedler Trees for Multiscale Surface Analysis", "Berger", "Nonato", "Pascucci", "Silva",
                   "Computers & Graphics", "volume: 34", "issue: 3", "year: 2010"):
        assert needle in text, needle


@pytest.mark.parametrize("argv", [
    ["remesh", "SAMPLE", "--level", "4", "--levels", "4", "-o", "OUT/r.ply", "--json", "-q"],
    ["decimate", "SAMPLE", "--vertices", "40", "--levels", "6", "-o", "OUT/d.ply", "--json", "-q"],
    ["labels", "TREE", "--level", "3", "-o", "OUT/l.ply", "--csv", "OUT/l.csv", "--json"],
])
def test_the_command_line_runs_without_the_optional_packages(argv, tmp_path):
    from fiedler.core.mesh.shapes import torus
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree
    from fiedler.resources import sample_mesh_path

    tree = tmp_path / "t.npz"
    save_tree(tree, build_tree(*torus(1.0, 0.4, 30, 12), 4))
    names = {"SAMPLE": str(sample_mesh_path()), "TREE": str(tree)}
    argv = [names.get(a, a.replace("OUT", str(tmp_path))) for a in argv]
    code = BLOCKED + f"from fiedler.app.cli import main\nsys.exit(main({argv!r}))\n"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert run.returncode == 0, run.stderr
    assert '"schema": 1' in run.stdout


@pytest.mark.parametrize("command, extra", [("render", "render"), ("compare", "open3d")])
def test_a_command_needing_an_extra_names_it(command, extra, tmp_path):
    from fiedler.resources import sample_mesh_path

    sample = str(sample_mesh_path())
    argv = {"render": ["render", sample, "--level", "2", "--levels", "2", "-o", str(tmp_path / "x.png")],
            "compare": ["compare", sample, "--remesh", "coarsen", "--levels", "2"]}[command]
    code = BLOCKED + f"from fiedler.app.cli import main\nsys.exit(main({argv!r}))\n"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert run.returncode == 1 and run.stderr.count("\n") == 1, run.stderr
    assert run.stderr.startswith(f"fiedler {command}: error: needs ") and f"[{extra}]" in run.stderr
    assert not list(tmp_path.iterdir())


def test_the_library_refuses_a_missing_extra_with_its_name():
    code = BLOCKED + """
import fiedler
from fiedler.core.mesh.shapes import icosphere
tree = fiedler.build_tree(icosphere(2), levels=3)
for call in (lambda: tree.to_pyvista(2), lambda: tree.uniform_mesh(3).to_trimesh(),
             lambda: tree.uniform_mesh(3).to_open3d()):
    try:
        call()
    except ImportError as error:
        print(error)
"""
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == 3
    assert "pyvista" in lines[0] and "[render]" in lines[0]
    assert "trimesh" in lines[1] and "open3d" in lines[2].lower() and "[open3d]" in lines[2]
