"""Every script in examples/ runs as a user runs it (a subprocess, an output folder), and writes what it says;
the GUI-free ones also run with the GUI stack, Open3D and trimesh made unimportable (the core install)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from meshcheck import binary_ply_elements, euler_characteristic
from optional_imports import BLOCKED as BLOCKER

from fiedler.core.formats.loading import load_mesh

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: Scripts that need only the core (numpy, scipy, threadpoolctl, pymetis).
CORE_ONLY = ("remesh_levels.py", "haar_features.py")
#: Runs a script with every optional module refusing to import, as on a core-only install.
BLOCKED = BLOCKER + """
import runpy
script = sys.argv[1]
sys.argv = sys.argv[1:]
runpy.run_path(script, run_name="__main__")
"""


def _run(args: list[str], tmp_path: Path) -> str:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("DISPLAY", None)  # the pictures are drawn off-screen, without a display
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr and "WARN" not in done.stderr, done.stderr
    return done.stdout


def _ply_property(path: Path, element: str, name: str) -> np.ndarray:
    """One property of a PLY file, read by the format's own element reader (not by fiedler.Mesh)."""
    return np.asarray(binary_ply_elements(path.read_bytes())[element][name])


def test_every_example_is_listed_in_its_readme():
    listed = (EXAMPLES / "README.md").read_text()
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts and all(f"`{name}`" in listed for name in scripts)


@pytest.fixture(scope="module")
def core_only_runs(tmp_path_factory) -> dict[str, tuple[Path, str]]:
    """Each GUI-free example run once with the optional packages blocked: its folder and output."""
    runs = {}
    for script in CORE_ONLY:
        folder = tmp_path_factory.mktemp(script.removesuffix(".py"))
        runs[script] = folder, _run(["-c", BLOCKED, str(EXAMPLES / script), str(folder)], folder)
    return runs


def test_remesh_levels_writes_each_level_with_its_patches(core_only_runs):
    folder, out = core_only_runs["remesh_levels.py"]
    for level in (4, 5, 6):
        path = folder / f"sample-level{level}.ply"
        assert f"wrote {path}" in out
        mesh = load_mesh(path)
        patch = _ply_property(path, "vertex", "patch")
        # one vertex per patch of the level: about 2**level distinct heap labels (a repair may move a few)
        assert patch.shape == (mesh.vertices.shape[0],) and np.unique(patch).size == patch.size
        assert abs(patch.size - 2**level) <= 2**level // 8
        assert patch.max() < 2 ** (level + 2)
        assert euler_characteristic(mesh.faces) == 0  # the sample is a torus


def test_haar_features_marks_triangles_per_input_face(core_only_runs):
    folder, out = core_only_runs["haar_features.py"]
    path = folder / "sample-features.ply"
    mesh = load_mesh(path)
    featured = _ply_property(path, "face", "featured")
    patch = _ply_property(path, "face", "patch")
    assert featured.shape == patch.shape == (mesh.faces.shape[0],)
    assert f"{int(featured.sum())} of {mesh.faces.shape[0]} input triangles" in out
    # the five featured patches of level 6, and only they, are marked
    assert np.unique(patch[featured == 1]).size == 5
    assert np.all((64 <= patch) & (patch < 128))


def test_trimesh_round_trip(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    out = _run([str(EXAMPLES / "trimesh_round_trip.py"), str(tmp_path)], tmp_path)
    assert "watertight True, Euler 0" in out
    back = trimesh.load(tmp_path / "sample-trimesh.ply", process=False)
    assert len(back.vertices) == 64 and len(back.faces) == 128


def test_plot_patches_draws_a_picture_off_screen(tmp_path):
    pytest.importorskip("pyvista")
    _run([str(EXAMPLES / "plot_patches.py"), str(tmp_path)], tmp_path)
    png = (tmp_path / "sample-patches.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image  # pyvista's own dependency (pillow)

    image = np.asarray(Image.open(tmp_path / "sample-patches.png").convert("RGB"))
    background = image[0, 0]
    colours = {tuple(c) for c in image.reshape(-1, 3)[np.any(image.reshape(-1, 3) != background, axis=1)][::50]}
    assert len(colours) > 50  # many patch colours, not a blank or one-colour picture
