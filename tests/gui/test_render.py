"""``fiedler render`` and the off-screen picture of a known level against a stored signature.

The signature (share of the picture covered by the surface, mean colour of the surface
pixels, mean colour of each image quadrant) is robust across Mesa versions, unlike
a pixel-exact comparison. Regenerate it with ``FIEDLER_UPDATE_RENDER_REFERENCE=1``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from fiedler.app.cli import main as cli_main
from fiedler.app.cmd_render import render_scene
from fiedler.widgets.model.scene import LevelScene

pytestmark = pytest.mark.gui

REFERENCE = Path(__file__).with_name("render_reference.json")
SIZE = (240, 180)


def read_png(path: Path) -> np.ndarray:
    """(h, w, 3) uint8 pixels of a PNG (VTK's reader: no Qt needed)."""
    import vtk
    from vtkmodules.util.numpy_support import vtk_to_numpy

    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    pixels = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, -1)[::-1]
    return pixels[..., :3].astype(np.uint8)


def signature(pixels: np.ndarray) -> dict:
    background = pixels[0, 0].astype(int)
    fg = np.abs(pixels.astype(int) - background).sum(axis=2) > 30
    h, w = fg.shape
    quads = []
    for rows in (slice(0, h // 2), slice(h // 2, h)):
        for cols in (slice(0, w // 2), slice(w // 2, w)):
            quads.append(pixels[rows, cols].reshape(-1, 3).mean(axis=0).tolist())
    return {"coverage": float(fg.mean()), "mean": pixels[fg].mean(axis=0).tolist(), "quadrants": quads}


@pytest.fixture(scope="module")
def tree():
    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.core.tree.builder import build_tree

    return build_tree(*ellipsoid(1.0, 0.7, 0.5, 3), levels=3, source="ellipsoid")


def test_render_matches_reference(tree, tmp_path):
    out = render_scene(LevelScene(tree), tmp_path / "level3.png", level=3, color="patches", size=SIZE)
    pixels = read_png(out)
    assert pixels.shape == (SIZE[1], SIZE[0], 3)
    got = signature(pixels)
    assert 0.1 < got["coverage"] < 0.95, "the picture is blank or all surface"
    assert np.ptp(pixels[..., 0]) > 50, "no contrast"
    if os.environ.get("FIEDLER_UPDATE_RENDER_REFERENCE") or not REFERENCE.exists():
        REFERENCE.write_text(json.dumps(got, indent=1))
        if not os.environ.get("FIEDLER_UPDATE_RENDER_REFERENCE"):
            pytest.fail(f"no reference signature yet: wrote {REFERENCE}, run again")
    want = json.loads(REFERENCE.read_text())
    assert got["coverage"] == pytest.approx(want["coverage"], abs=0.03)
    np.testing.assert_allclose(got["mean"], want["mean"], atol=12)
    np.testing.assert_allclose(got["quadrants"], want["quadrants"], atol=12)


def test_render_modes_differ(tree, tmp_path):
    scene = LevelScene(tree)
    means = {}
    for color in ("patches", "details", "fiedler", "quality", "plain"):
        path = render_scene(scene, tmp_path / f"{color}.png", level=2, color=color, size=SIZE,
                            dual=(color == "plain"))
        means[color] = tuple(np.round(signature(read_png(path))["mean"], 1))
    assert len(set(means.values())) == len(means)


def test_render_command(tree, tmp_path, capsys):
    from fiedler.core.tree.treefile import save_tree

    tree_path = tmp_path / "t.npz"
    save_tree(tree_path, tree)
    out = tmp_path / "fig.png"
    code = cli_main(["render", str(tree_path), "--level", "2", "--color", "fiedler", "--dual",
                     "--size", "200", "150", "-o", str(out)])
    assert code == 0 and "wrote" in capsys.readouterr().out
    assert read_png(out).shape == (150, 200, 3)
    assert cli_main(["render", str(tree_path), "--level", "9", "-o", str(tmp_path / "x.png")]) == 1
    assert "level 9" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_render_command_builds_from_mesh(tmp_path, capsys):
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import icosphere

    mesh = tmp_path / "ball.off"
    save_mesh(mesh, *icosphere(2))
    out = tmp_path / "ball.png"
    assert cli_main(["render", str(mesh), "--level", "2", "--color", "quality", "-o", str(out),
                     "--size", "160", "120"]) == 0
    assert read_png(out).shape == (120, 160, 3)
    assert cli_main(["render", str(tmp_path / "missing.obj"), "-o", str(out)]) == 1
