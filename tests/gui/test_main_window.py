"""The main window: sample, build through the worker, slider, colour modes, dual toggle, cancel, errors."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtCore, QtGui

from fiedler.app import workers
from fiedler.widgets.model.colors import PLAIN
from fiedler.widgets.model.scene import COLOR_MODES

from .conftest import face_rgb, wait_build

pytestmark = pytest.mark.gui


def assert_patch_colours(rgb: np.ndarray, labels: np.ndarray) -> None:
    """The colours on screen follow the patches: one colour per patch, different for siblings,
    and each in its node's hue interval (the root owns the circle, starting at 0.08; child
    ``2k`` takes the first half of its parent's, ``2k + 1`` the second). Checked from the
    labels and the rendered colours only, not with the colour function the renderer uses.
    """
    import colorsys

    ids, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    per_patch = rgb[first]
    assert (rgb == per_patch[inverse]).all(), "a patch drawn in more than one colour"
    level = np.frexp(ids.astype(np.float64))[1] - 1
    deep = level > 0
    hue = np.array([colorsys.rgb_to_hsv(*(c / 255.0))[0] for c in per_patch])
    lo = ((ids - (np.int64(1) << level)) / np.exp2(level) + 0.08) % 1.0
    inside = ((hue - lo) % 1.0) <= 1.0 / np.exp2(level) + 0.01
    assert inside[deep].all(), ids[deep & ~inside]
    sibling = np.searchsorted(ids, ids ^ 1)
    has = (sibling < ids.size) & (ids[np.minimum(sibling, ids.size - 1)] == (ids ^ 1)) & deep
    assert (per_patch[has] != per_patch[sibling[has]]).any(axis=1).all(), "siblings drawn alike"


def test_sample_opens_and_builds(qtbot, window):
    window.levels_spin.setValue(4)
    assert wait_build(qtbot, window, start=window.open_sample) == "done"
    side = window.sides["original"]
    assert side.scene is not None and side.scene.final
    assert side.scene.max_level == 4
    assert window.slider.available() == 4
    assert window.stats.text("input") != "–"


def test_slider_updates_in_place(qtbot, built):
    view = built.view_a
    actor = view.renderer.surface_actor
    scene = built.sides["original"].scene
    for level in range(scene.max_level + 1):
        built.slider.set_value(level)
        assert built.level == level
        assert view.renderer.surface_actor is actor  # no re-added mesh
        assert_patch_colours(face_rgb(view), built.sides["original"].scene.tree.labels_at(level))
        assert view.renderer.lines.n_lines == scene.nodal_edges(level).shape[0]
        assert built.stats.text("patches") == f"{np.unique(scene.labels(level)).size:,}"
    # Level 0 has no nodal line, each deeper level at least one more.
    counts = [scene.nodal_edges(j).shape[0] for j in range(scene.max_level + 1)]
    assert counts[0] == 0 and all(b > a for a, b in zip(counts, counts[1:], strict=False))
    # Keyboard steps.
    built.slider.slider.setFocus()
    qtbot.keyClick(built.slider.slider, QtCore.Qt.Key.Key_Left)
    assert built.level == scene.max_level - 1
    qtbot.keyClick(built.slider.slider, QtCore.Qt.Key.Key_Home)
    assert built.level == 0


def test_every_colour_mode(qtbot, built):
    view = built.view_a
    built.slider.set_value(3)
    scene = built.sides["original"].scene
    seen = {}
    for mode in COLOR_MODES:
        built.set_color_mode(mode)
        assert view.renderer.mode == mode
        seen[mode] = face_rgb(view)
    assert_patch_colours(seen["patches"], scene.tree.labels_at(3))
    assert (seen["plain"] == PLAIN).all()
    sides = scene.split_sides(3)
    assert set(np.unique(sides)) <= {-1, 0, 1} and (sides >= 0).any()
    assert len({tuple(map(tuple, np.unique(seen[m], axis=0))) for m in ("patches", "details", "fiedler")}) == 3
    # Details and quality show a scalar bar.
    built.set_color_mode("details")
    assert view.renderer._bar.GetVisibility()
    built.set_color_mode("patches")
    assert not view.renderer._bar.GetVisibility()
    assert built.settings.color_mode() == "patches"


def test_dual_toggle_and_quality(qtbot, built):
    view = built.view_a
    built.slider.set_value(4)
    with qtbot.waitSignal(built.dualReady, timeout=20000):
        built.set_dual_mode("wireframe")
    dual = built.current_dual()
    assert dual is not None and dual.level == 4
    scene = built.sides["original"].scene
    assert dual.vertices.shape[0] == np.unique(scene.labels(4)).size
    assert view.renderer.dual_actor.GetVisibility()
    assert view.renderer.dual_actor.GetProperty().GetRepresentation() == 1  # wireframe
    assert view.renderer.surface_actor.GetVisibility()
    built.set_dual_mode("alone")
    assert view.renderer.dual_actor.GetVisibility() and not view.renderer.surface_actor.GetVisibility()
    built.set_dual_mode("hidden")
    assert not view.renderer.dual_actor.GetVisibility() and view.renderer.surface_actor.GetVisibility()
    built.set_color_mode("quality")
    assert view.renderer.dual_actor.GetVisibility()
    assert float(built.stats.text("rr_mean")) == pytest.approx(dual.quality.mean(), abs=1e-3)
    assert sum(c.sum() for c in built.histogram.counts) == dual.faces.shape[0]
    # The embedding slider moves the dual vertices off the centroids.
    with qtbot.waitSignal(built.dualReady, timeout=20000):
        built.alpha_slider.setValue(10)
    moved = built.current_dual()
    assert moved.alpha == 1.0 and moved.vertices.shape == dual.vertices.shape
    assert not np.allclose(moved.vertices, dual.vertices)


def test_levels_explorable_while_building_and_cancel(qtbot, window, small_mesh, standin, monkeypatch):
    def slow(vertices, faces, levels, seed=0, source=""):
        return standin.iter_build(vertices, faces, levels, seed=seed, source=source, delay=0.03)

    monkeypatch.setattr(workers, "ITER_BUILD", slow)
    window.levels_spin.setValue(6)
    with qtbot.waitSignal(window.sceneChanged, timeout=20000):
        window.set_mesh(*small_mesh, "ellipsoid")
    side = window.sides["original"]
    assert side.building and side.scene is not None and not side.scene.final
    # A level already built can be shown while deeper ones are computed.
    qtbot.waitUntil(lambda: window.slider.available() >= 2, timeout=20000)
    window.slider.set_value(2)
    assert window.level == 2
    assert window.progress.cancel.isEnabled()
    with qtbot.waitSignal(window.buildFinished, timeout=20000) as blocker:
        window.progress.cancel.click()
    assert blocker.args == ["original", "cancelled"]
    assert side.scene.max_level < 6 and not side.scene.final
    qtbot.waitUntil(lambda: not window.busy(), timeout=20000)
    # Build again, to the end, with the real builder.
    monkeypatch.setattr(workers, "ITER_BUILD", None)
    assert wait_build(qtbot, window, start=window.build_button.click) == "done"
    assert side.scene.final and side.scene.max_level == 6


def test_faulty_file_keeps_mesh(qtbot, built, shared_mesh):
    scene = built.sides["original"].scene
    path = shared_mesh("faulty", "empty.obj")
    with qtbot.waitSignal(built.jobFinished, timeout=20000,
                          check_params_cb=lambda what: what == "Opening the mesh"):
        built.open_mesh(str(path))
    assert len(built.dialogs) == 1
    title, text = built.dialogs[0]
    assert "empty.obj" in text and "\n" not in text
    assert built.sides["original"].scene is scene
    assert built.sides["original"].vertices.shape[0] == 642


@pytest.mark.worker_error
def test_worker_exception_is_shown(qtbot, built, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("solver exploded")
        yield  # pragma: no cover

    scene = built.sides["original"].scene
    monkeypatch.setattr(workers, "ITER_BUILD", broken)
    assert wait_build(qtbot, built, start=built.build_button.click) == "failed"
    assert any("solver exploded" in text for _, text in built.dialogs)
    assert built.sides["original"].scene is scene
    monkeypatch.setattr(workers, "ITER_BUILD", None)
    built.slider.set_value(1)  # still usable
    assert wait_build(qtbot, built, start=built.build_button.click) == "done"


def test_play_steps_through_levels(qtbot, built):
    built.slider.set_value(0)
    built._play_timer.setInterval(30)
    seen = []
    built.slider.levelChanged.connect(seen.append)
    built.play_button.click()
    assert built.view_a.renderer.highlight_newest
    qtbot.waitUntil(lambda: not built.play_button.isChecked(), timeout=10000)
    assert seen == list(range(1, built.slider.available() + 1))
    assert not built.view_a.renderer.highlight_newest


def test_noisy_comparison(qtbot, built):
    built.noise_amount.setValue(0.5)
    built.noise_region.setCurrentText("half")
    built.noise_seed.setValue(3)
    left = QtCore.Qt.MouseButton.LeftButton
    with qtbot.waitSignal(built.buildFinished, timeout=60000, check_params_cb=lambda k, r: k == "noisy"):
        qtbot.mouseClick(built.compare_button, left)
    qtbot.waitUntil(lambda: not built.busy(), timeout=20000)
    noisy = built.sides["noisy"]
    original = built.sides["original"]
    assert built.view_b.isVisible()
    assert noisy.scene is not None and noisy.scene.final
    assert not np.allclose(noisy.vertices, original.vertices)
    assert built.view_b.plotter.renderer.GetActiveCamera() is built.view_a.plotter.renderer.GetActiveCamera()
    built.slider.set_value(3)
    assert built.view_b.renderer.level == 3 == built.view_a.renderer.level
    built.set_color_mode("fiedler")
    assert built.view_b.renderer.mode == "fiedler"
    assert built.stats.cells[("patches", 1)].isVisibleTo(built.stats)
    assert built.stats.text("patches", 1) == f"{np.unique(noisy.scene.labels(3)).size:,}"
    qtbot.mouseClick(built.close_compare_button, left)
    assert not built.view_b.isVisible()
    assert built.view_b.plotter.renderer.GetActiveCamera() is not built.view_a.plotter.renderer.GetActiveCamera()


def test_settings_persist(qtbot, built, settings, tmp_path):
    from fiedler.app.main_window import MainWindow
    from fiedler.core.formats.loading import save_mesh

    path = tmp_path / "small.off"
    original = built.sides["original"]
    save_mesh(path, original.vertices, original.faces)
    built.levels_spin.setValue(3)
    built.set_color_mode("details")
    assert wait_build(qtbot, built, start=lambda: built.open_mesh(str(path))) == "done"
    assert built.sides["original"].source == str(path)
    built.close()
    assert settings.qsettings.value("window/geometry") is not None  # the layout is kept
    again = MainWindow(settings)
    qtbot.addWidget(again)
    try:
        assert again.levels_spin.value() == 3
        assert again.mode == "details"
        assert settings.recent()[0] == str(path.resolve())
        assert settings.last_folder() == str(tmp_path)
        assert [a.toolTip() for a in again.recent_menu.actions()][0] == str(path.resolve())
    finally:
        again.close()


def test_drop_opens_file(qtbot, built, tmp_path):
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import icosphere

    path = tmp_path / "ball.ply"
    save_mesh(path, *icosphere(2))
    built.levels_spin.setValue(3)
    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(path))])
    event = QtGui.QDropEvent(QtCore.QPointF(10, 10), QtCore.Qt.DropAction.CopyAction, mime,
                             QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.KeyboardModifier.NoModifier)
    assert wait_build(qtbot, built, start=lambda: built.dropEvent(event)) == "done"
    assert built.sides["original"].vertices.shape[0] == 162


def test_fiedler_vectors_recomputed(qtbot, built):
    built.slider.set_value(2)
    scene = built.sides["original"].scene
    assert scene.fiedler_values(2) is None
    with qtbot.waitSignal(built.fiedlerReady, timeout=20000):
        built.set_color_mode("fiedler")
    values = scene.fiedler_values(2)
    labels, below = scene.labels(2), scene.labels(3)
    split = below != labels
    assert np.isfinite(values[split]).all() and np.isnan(values[~split]).all()
    assert np.nanmax(np.abs(values)) <= 1.0 + 1e-12
    # The recomputed vector's sign sides agree with the tree's next split on most of the area.
    area = scene.tree.face_areas()[split]
    agree = (values[split] < 0) == ((below[split] & 1) == 0)
    assert np.sum(area[agree]) / np.sum(area) > 0.9
    assert built.view_a.renderer._bar.GetVisibility()
    qtbot.waitUntil(lambda: not built.busy(), timeout=20000)


def test_new_mesh_replaces_running_build(qtbot, window, small_mesh, standin, monkeypatch):
    from fiedler.core.mesh.shapes import icosphere

    def slow(vertices, faces, levels, seed=0, source=""):
        return standin.iter_build(vertices, faces, levels, seed=seed, source=source, delay=0.03)

    monkeypatch.setattr(workers, "ITER_BUILD", slow)
    window.levels_spin.setValue(6)
    with qtbot.waitSignal(window.sceneChanged, timeout=20000):
        window.set_mesh(*small_mesh, "ellipsoid")
    monkeypatch.setattr(workers, "ITER_BUILD", None)
    window.levels_spin.setValue(3)
    ball = icosphere(2)
    assert wait_build(qtbot, window, start=lambda: window.set_mesh(*ball, "ball")) == "done"
    qtbot.wait(300)
    scene = window.sides["original"].scene
    assert scene.final and scene.tree.n_input_vertices == 162 and scene.max_level == 3


def test_faulty_file_at_start_falls_back_to_the_sample(qtbot, window, shared_mesh):
    path = shared_mesh("faulty", "random-bytes.ply")
    window.levels_spin.setValue(3)
    start = lambda: window.open_path(str(path), on_error=lambda _e: window.open_sample())  # noqa: E731
    assert wait_build(qtbot, window, start=start) == "done"
    assert any("random-bytes.ply" in text for _, text in window.dialogs)
    assert window.sides["original"].source.endswith("sample.ply")
