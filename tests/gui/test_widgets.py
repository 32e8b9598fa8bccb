"""The reusable widgets and helpers: patch colours, scene data, histogram, slider, settings, entry points."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from fiedler.core.tree.tree import level_of
from fiedler.widgets.model.colors import colormap_table, map_values, node_colors
from fiedler.widgets.model.scene import LevelScene, divergence_level

pytestmark = pytest.mark.gui


def _hue(rgb: np.ndarray) -> np.ndarray:
    import colorsys

    return np.array([colorsys.rgb_to_hsv(*(c / 255.0))[0] for c in rgb])


def test_node_colors_follow_the_tree():
    colors = node_colors(2 ** 8)
    assert colors.shape == (256, 3) and colors.dtype == np.uint8
    labels = np.arange(2, 256)
    # Siblings differ; the hue of every node lies in its parent's hue interval (halved per level).
    assert (np.abs(colors[labels].astype(int) - colors[labels ^ 1].astype(int)).sum(axis=1) > 0).all()
    level = level_of(labels)
    lo = ((labels - (1 << level)) / 2.0 ** level + 0.08) % 1.0
    hue = _hue(colors[labels])
    inside = ((hue - lo) % 1.0) <= 1.0 / 2.0 ** level + 0.01
    assert inside.all(), labels[~inside]  # every node, not most of them


def test_divergence_level():
    a = np.array([4, 8, 5, 16, 2])
    b = np.array([5, 9, 6, 17, 7])
    # 4|5 split at level 2; 8|9 at 3; 5|6 at 1; 16|17 at 4; 2|7 (7 = child of 3) at 1.
    np.testing.assert_array_equal(divergence_level(a, b), [2, 3, 1, 4, 1])


def test_colormap_and_nan():
    table = colormap_table("quality")
    assert table.shape == (256, 3)
    rgb = map_values(np.array([0.0, 1.0, np.nan]), 0.0, 1.0, "quality")
    np.testing.assert_array_equal(rgb[0], table[0])
    np.testing.assert_array_equal(rgb[1], table[-1])
    assert len(set(map(tuple, rgb))) == 3


def test_scene_nodal_edges_bound_patches(small_mesh):
    from fiedler.core.tree.builder import build_tree

    tree = build_tree(*small_mesh, levels=4)
    scene = LevelScene(tree)
    for level in range(5):
        labels = scene.labels(level)
        edges = scene.nodal_edges(level)
        # Every nodal edge separates two triangles with different patches at this level.
        f = tree.faces
        key = {tuple(sorted(e)) for e in edges.tolist()}
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        face = np.tile(np.arange(f.shape[0]), 3)
        order = np.lexsort((e[:, 1], e[:, 0]))
        e, face = e[order], face[order]
        same = (e[1:] == e[:-1]).all(axis=1)
        a, b = face[:-1][same], face[1:][same]
        differ = labels[a] != labels[b]
        cut = {tuple(x) for x in e[:-1][same][differ].tolist()}
        assert key == cut
        assert scene.newest_edges(level).shape[0] == (edges.shape[0] - scene.nodal_edges(level - 1).shape[0]
                                                      if level else 0)


def test_histogram_and_slider(need_display, qtbot):
    from fiedler.widgets.histogram import Histogram
    from fiedler.widgets.level_slider import LevelSlider

    hist = Histogram(bins=10)
    qtbot.addWidget(hist)
    hist.set_series([("a", np.array([0.05, 0.95, 0.96, 1.0])), ("b", np.array([0.5]))])
    np.testing.assert_allclose(hist.fractions()[0], [0.25] + [0] * 8 + [0.75])
    hist.resize(320, 150)
    hist.show()
    image = hist.grab().toImage()
    # Bars are drawn from the fractions, side by side per bin, scaled to the largest (series b's
    # 1.0 in bin 5 fills the plot's 120 px): series a's bin 9 (0.75) is 90 px, its bin 0 (0.25)
    # 30 px, its other bins empty. Read back from the pixels.
    from qtpy import QtGui

    from fiedler.widgets.histogram import SERIES_COLORS

    left, width = 34, (320 - 34 - 8) / 10

    def bar_height(series, b):
        colour = QtGui.QColor(SERIES_COLORS[series]).rgb()
        x = int(left + (b + 0.25 + 0.5 * series) * width)
        return sum(image.pixel(x, y) == colour for y in range(image.height()))

    assert abs(bar_height(1, 5) - 120) <= 2
    assert abs(bar_height(0, 9) - 90) <= 2 and abs(bar_height(0, 0) - 30) <= 2
    assert all(bar_height(0, b) == 0 for b in range(1, 9))
    slider = LevelSlider()
    qtbot.addWidget(slider)
    slider.set_range(3, 8)
    assert "building 8" in slider.label.text()
    with qtbot.waitSignal(slider.levelChanged) as blocker:
        slider.set_value(5)
    assert blocker.args == [3]  # clamped to the levels built


def test_module_entry_point_help():
    out = subprocess.run([sys.executable, "-m", "fiedler.app", "--help"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0 and "fiedler-viewer" in out.stdout


def test_viewer_main_opens_sample(need_display, qtbot, tmp_path, monkeypatch):
    from qtpy import QtWidgets

    from fiedler.app import viewer
    from fiedler.app.main_window import MainWindow

    monkeypatch.setenv("FIEDLER_SETTINGS", str(tmp_path / "viewer.ini"))
    seen = {}

    def run_until_built(self=None):
        window = [w for w in QtWidgets.QApplication.topLevelWidgets()
                  if isinstance(w, MainWindow) and w.isVisible()][-1]
        qtbot.waitUntil(lambda: window.sides["original"].scene is not None
                        and window.sides["original"].scene.final and not window.busy(), timeout=60000)
        seen["source"] = window.sides["original"].source
        seen["level"] = window.level
        window.close()
        return 0

    monkeypatch.setattr(QtWidgets.QApplication, "exec", run_until_built)
    assert viewer.main(["--levels", "3"]) == 0
    assert seen["source"].endswith("sample.ply")
    assert seen["level"] == 3  # the view followed the build to its last level


def test_a_renderer_follows_the_model_fields_it_draws(need_display):
    """SceneRenderer.follow: colour mode, lines, dual mode, shading, wireframe and the teaching
    highlight come from the viewer model, at once and on every change (no window copies them)."""
    import numpy as np
    import pyvista as pv

    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.core.tree.builder import build_tree
    from fiedler.widgets.model.scene import LevelScene
    from fiedler.widgets.model.viewer import ViewerModel
    from fiedler.widgets.scene_renderer import SceneRenderer

    model = ViewerModel(color_mode="details", shading="flat")
    plotter = pv.Plotter(off_screen=True, window_size=(200, 160))
    try:
        renderer = SceneRenderer(plotter)
        renderer.follow(model)
        scene = LevelScene(build_tree(*ellipsoid(1.0, 0.7, 0.5, 2), 3))
        renderer.set_scene(scene, level=2)
        prop = renderer.surface_actor.GetProperty()
        assert renderer.mode == "details" and prop.GetInterpolationAsString() == "Flat"
        details = np.asarray(renderer.surface.cell_data["rgb"]).copy()
        model.update(color_mode="patches", shading="smooth", show_lines=False, show_wireframe=True,
                     dual_mode="wireframe", playing=True)
        assert (renderer.mode, renderer.show_lines, renderer.show_wireframe, renderer.dual_mode,
                renderer.highlight_newest) == ("patches", False, True, "wireframe", True)
        assert prop.GetInterpolationAsString() == "Gouraud"
        assert not renderer.lines_actor.GetVisibility() and renderer.wireframe_actor.GetVisibility()
        patches = np.asarray(renderer.surface.cell_data["rgb"])
        assert not np.array_equal(patches, details)
        labels = np.asarray(scene.labels(2))  # one colour per patch of level 2
        assert len(np.unique(patches, axis=0)) == len(np.unique(labels))
        for label in np.unique(labels):
            assert len(np.unique(patches[labels == label], axis=0)) == 1
    finally:
        plotter.close()
