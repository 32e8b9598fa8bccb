"""Every export of the window, written to a temporary folder and read back."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtGui

from fiedler.core.formats.loading import load_mesh, read_ply_face_property
from fiedler.core.tree.treefile import load_tree

from .conftest import face_rgb

pytestmark = pytest.mark.gui


def hue_of(rgb: np.ndarray) -> np.ndarray:
    """Hue angle in radians of (..., 3) RGB colours."""
    return np.arctan2(np.sqrt(3) * (rgb[..., 1] - rgb[..., 2]), 2 * rgb[..., 0] - rgb[..., 1] - rgb[..., 2])


def export(qtbot, window, kind, path):
    with qtbot.waitSignal(window.jobFinished, timeout=20000, check_params_cb=lambda what: what == "Export"):
        window.export(kind, str(path))
    assert not window.dialogs, window.dialogs
    assert path.exists()
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")], "temporary file left behind"


def test_export_everything(qtbot, built, tmp_path):
    built.slider.set_value(4)
    with qtbot.waitSignal(built.dualReady, timeout=20000):
        built.set_dual_mode("alone")
    scene = built.sides["original"].scene
    dual = built.current_dual()

    for suffix in (".ply", ".obj", ".off", ".stl"):
        path = tmp_path / f"dual{suffix}"
        export(qtbot, built, "dual", path)
        back = load_mesh(path)
        assert back.faces.shape == dual.faces.shape
        assert back.vertices.shape[0] == dual.vertices.shape[0]
        np.testing.assert_allclose(np.sort(back.vertices, axis=0), np.sort(dual.vertices, axis=0),
                                   atol=1e-5 if suffix == ".stl" else 1e-12)

    labels = scene.labels(4)
    path = tmp_path / "labels.ply"
    export(qtbot, built, "labels", path)
    np.testing.assert_array_equal(read_ply_face_property(path, "patch"), labels)
    path = tmp_path / "labels.csv"
    export(qtbot, built, "labels", path)
    table = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.int64)
    # one row per input triangle (not per refined one), labelled with the patch that holds most of
    # its area: the test's own vote over the refined triangles cut from it
    tree = scene.tree
    n_input = np.asarray(tree.input_faces).shape[0]
    np.testing.assert_array_equal(table[:, 0], np.arange(n_input))
    v, f = np.asarray(tree.vertices), np.asarray(tree.faces)
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    expected = np.empty(n_input, np.int64)
    for face in range(n_input):
        mine = np.flatnonzero(np.asarray(tree.face_origin) == face)
        votes: dict[int, float] = {}
        for k in mine:
            votes[int(labels[k])] = votes.get(int(labels[k]), 0.0) + area[k]
        best = max(votes.values())
        expected[face] = min(label for label, a in votes.items() if a >= best * (1 - 1e-12))
    np.testing.assert_array_equal(table[:, 1], expected)

    path = tmp_path / "wavelets.npz"
    export(qtbot, built, "wavelets", path)
    with np.load(path) as data:
        feature = scene.feature()
        np.testing.assert_array_equal(data["feature"], feature[data["label"]])
        assert data["detail"].shape == (data["label"].size, 3)
        assert set(np.unique(data["level"])) == set(range(scene.max_level + 1))
    path = tmp_path / "wavelets.csv"
    export(qtbot, built, "wavelets", path)
    rows = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_allclose(rows["feature"], feature[rows["label"].astype(np.int64)], equal_nan=True)

    path = tmp_path / "shot.png"
    export(qtbot, built, "screenshot", path)
    image = QtGui.QImage(str(path))
    view = built.sides["original"].view
    # The picture is the 3D view at its size, and shows the mesh in its patch colours: every
    # colour of the level appears (shaded), not only the background.
    assert (image.width(), image.height()) == tuple(view.plotter.window_size)
    pixels = np.array([[image.pixel(x, y) & 0xFFFFFF for x in range(0, image.width(), 3)]
                       for y in range(0, image.height(), 3)]).reshape(-1)
    rgb = np.stack([(pixels >> 16) & 255, (pixels >> 8) & 255, pixels & 255], axis=1).astype(float)
    colours = np.unique(face_rgb(view), axis=0).astype(float)
    saturated = np.ptp(rgb, axis=1) > 40
    seen = hue_of(rgb[saturated])
    for c in colours[np.ptp(colours, axis=1) > 60]:
        assert np.min(np.abs(np.angle(np.exp(1j * (seen - hue_of(c)))))) < 0.1, c

    path = tmp_path / "tree.npz"
    export(qtbot, built, "tree", path)
    tree = load_tree(path)
    np.testing.assert_array_equal(tree.labels, scene.tree.labels)
    assert tree.levels == scene.tree.levels

    with qtbot.waitSignal(built.jobFinished, timeout=20000, check_params_cb=lambda w: w == "Adaptive meshing"):
        built.preview_adaptive(20, "feature")
    adaptive = built.sides["original"].adaptive
    assert adaptive is not None and adaptive.mesh.vertices.shape[0] == 20
    assert built.view_a.renderer.dual_actor.GetVisibility()
    path = tmp_path / "adaptive.off"
    export(qtbot, built, "adaptive", path)
    assert load_mesh(path).vertices.shape[0] == 20

    # Moving the slider ends the preview and restores the chosen dual mode.
    built.set_dual_mode("hidden")
    assert built.sides["original"].adaptive is None
    built.slider.set_value(3)
    qtbot.wait(300)  # past the dual timer
    qtbot.waitUntil(lambda: not built.busy(), timeout=20000)
    assert built.view_a.renderer.dual_mode == "hidden"
    assert built.current_dual() is None  # a hidden dual is not computed (it would load the GUI)
    assert built.view_a.renderer.dual_actor is None or not built.view_a.renderer.dual_actor.GetVisibility()
    assert built.view_a.renderer.surface_actor.GetVisibility()

    # The tree file opens again in the window.
    with qtbot.waitSignal(built.sceneChanged, timeout=20000):
        built.open_path(str(tmp_path / "tree.npz"))
    np.testing.assert_array_equal(built.sides["original"].scene.tree.labels, scene.tree.labels)


def test_export_refuses_bad_suffix(qtbot, built, tmp_path):
    with qtbot.waitSignal(built.jobFinished, timeout=20000, check_params_cb=lambda what: what == "Export"):
        built.export("labels", str(tmp_path / "labels.txt"))
    assert built.dialogs and "labels.txt" in built.dialogs[0][1]
    assert not (tmp_path / "labels.txt").exists()
