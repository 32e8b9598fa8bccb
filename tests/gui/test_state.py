"""Issue 11, point 7: nothing on screen keeps saying something that is no longer true; and the
layout of a small window. Driven by clicks and keys on the real widgets."""

from __future__ import annotations

import os
import stat

import pytest
from qtpy import QtCore, QtWidgets

from .conftest import wait_build

pytestmark = pytest.mark.gui
Qt = QtCore.Qt


def test_closing_the_comparison_gives_the_tree_box_back(qtbot, built):
    built.noise_seed.setValue(3)
    with qtbot.waitSignal(built.buildFinished, timeout=60000, check_params_cb=lambda k, r: k == "noisy"):
        qtbot.mouseClick(built.compare_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not built.busy(), timeout=20000)
    assert "Noisy tree" in built.progress.text.text()
    qtbot.mouseClick(built.close_compare_button, Qt.MouseButton.LeftButton)
    assert not built.view_b.isVisible()
    assert "Noisy" not in built.progress.text.text()
    assert built.progress.text.text().startswith("Tree: 5 levels")


def test_one_build_time_in_the_tree_box_status_bar_and_statistics(qtbot, built):
    shown = built.stats.text("build")  # "0.12 s"
    assert shown.endswith(" s")
    assert built.progress.text.text().endswith(f"built in {shown}")
    assert built.progress.bar.value() == built.progress.bar.maximum()


def test_tree_from_the_command_line_names_its_file(qtbot, need_display, small_mesh, tmp_path, monkeypatch):
    from fiedler.app import viewer
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree

    monkeypatch.setenv("FIEDLER_SETTINGS", str(tmp_path / "viewer.ini"))
    path = tmp_path / "ellipsoid-tree.npz"
    save_tree(path, build_tree(*small_mesh, levels=3))
    window = viewer.make_window([str(path)])
    qtbot.addWidget(window)
    try:
        qtbot.waitUntil(lambda: window.sides["original"].scene is not None, timeout=20000)
        qtbot.waitUntil(lambda: not window.busy(), timeout=20000)
        assert window.windowTitle().startswith("ellipsoid-tree.npz")
        assert "ellipsoid-tree.npz" in window.view_a.title.text()
        assert "Open a mesh" not in window.statusBar().currentMessage()
        assert "ellipsoid-tree.npz" in window.statusBar().currentMessage()
        assert window.progress.text.text().startswith("Loaded tree: 3 levels")
    finally:
        window.close()


def test_tree_box_does_not_jump_when_its_text_wraps(qtbot, built):
    below = built.slider.mapTo(built, QtCore.QPoint(0, 0)).y()
    height = built.progress.text.height()
    built.progress.finish("A long message " * 12)
    qtbot.wait(50)
    assert built.progress.text.height() == height
    assert built.slider.mapTo(built, QtCore.QPoint(0, 0)).y() == below


def test_view_menu_hides_and_shows_the_panels(qtbot, built):
    for dock, key in ((built.controls_dock, Qt.Key.Key_1), (built.stats_dock, Qt.Key.Key_2)):
        action = dock.toggleViewAction()
        assert action.isEnabled()
        assert dock.isVisible() and action.isChecked()
        qtbot.keyClick(built, key, Qt.KeyboardModifier.ControlModifier)
        qtbot.waitUntil(lambda dock=dock: not dock.isVisible(), timeout=2000)
        assert not action.isChecked()
        qtbot.keyClick(built, key, Qt.KeyboardModifier.ControlModifier)
        qtbot.waitUntil(lambda dock=dock: dock.isVisible(), timeout=2000)


def test_detail_magnitude_at_the_deepest_level_says_why_it_is_grey(qtbot, built):
    built.slider.slider.setFocus()
    qtbot.keyClick(built.slider.slider, Qt.Key.Key_End)
    built.color_combo.setFocus()
    index = built.color_combo.findData("details")
    while built.color_combo.currentIndex() != index:
        qtbot.keyClick(built.color_combo, Qt.Key.Key_Down)
    renderer = built.view_a.renderer
    assert renderer.mode == "details" and renderer.level == 5
    assert not renderer._bar.GetVisibility()  # no 0-1 bar over a grey surface
    assert "deepest" in renderer.note and renderer._note.GetVisibility()
    qtbot.keyClick(built.slider.slider, Qt.Key.Key_Left)
    assert renderer._bar.GetVisibility() and not renderer._note.GetVisibility()


def test_screenshot_shortcut_is_world_readable_and_named_after_what_it_shows(qtbot, built, tmp_path,
                                                                            monkeypatch):
    asked = []

    def save_dialog(_parent, _title, default, _filters):
        asked.append(os.path.basename(default))
        return str(tmp_path / asked[-1]), "PNG image (*.png)"

    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", save_dialog)
    built.slider.set_value(3)
    with qtbot.waitSignal(built.jobFinished, timeout=10000):
        qtbot.keyClick(built, Qt.Key.Key_F12)
    assert asked == ["ellipsoid-L3-patches.png"]
    path = tmp_path / asked[0]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask  # like every other export (0644)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # After an adaptive preview the name says so.
    built.adaptive_target.setFocus()
    built.adaptive_target.selectAll()
    qtbot.keyClicks(built.adaptive_target, "20")
    with qtbot.waitSignal(built.jobFinished, timeout=30000, check_params_cb=lambda w: w == "Adaptive meshing"):
        qtbot.mouseClick(built.adaptive_preview, Qt.MouseButton.LeftButton)
    with qtbot.waitSignal(built.jobFinished, timeout=10000):
        qtbot.keyClick(built, Qt.Key.Key_F12)
    assert built.sides["original"].adaptive is not None, built.dialogs
    assert asked[-1].startswith("ellipsoid-adaptive-feature-")


def test_more_than_16_levels_is_refused_with_a_message(qtbot, built):
    spin = built.levels_spin
    spin.setFocus()
    spin.selectAll()
    qtbot.keyClicks(spin, "18")
    assert spin.value() == 18
    assert built.levels_note.isVisible() and "16" in built.levels_note.text()
    assert not built.build_button.isEnabled()
    qtbot.keyClick(spin, Qt.Key.Key_Down)
    qtbot.keyClick(spin, Qt.Key.Key_Down)
    assert spin.value() == 16 and not built.levels_note.isVisible() and built.build_button.isEnabled()


@pytest.mark.parametrize("size", [(700, 450), (1024, 640)])
def test_small_window_keeps_the_view_large(qtbot, built, size):
    built.resize(*size)
    qtbot.waitUntil(lambda: built.width() <= size[0] + 1, timeout=3000)
    qtbot.wait(100)
    view = built.view_a.plotter.interactor
    assert built.width() <= size[0] + 1 and built.height() <= size[1] + 1
    assert view.width() >= 0.6 * built.width(), (view.width(), built.width())
    assert view.height() >= 0.7 * built.height(), (view.height(), built.height())
    # The statistics scroll instead of being cut off.
    assert isinstance(built.stats_dock.widget(), QtWidgets.QScrollArea)


def test_input_mesh_is_on_screen_before_its_tree(qtbot, window, small_mesh, standin, monkeypatch):
    """Issue 11, point 4: the view was blank and Input V/F "–" until level 1 was built."""
    from fiedler.app import workers

    def slow_build(vertices, faces, levels, seed=0, source=""):
        gen = standin.iter_build(vertices, faces, levels, seed=seed, source=source)
        import time

        time.sleep(1.0)
        return (yield from gen)

    monkeypatch.setattr(workers, "ITER_BUILD", slow_build)
    window.levels_spin.setValue(3)
    window.set_mesh(*small_mesh, "ellipsoid")
    renderer = window.view_a.renderer
    assert window.sides["original"].scene is None
    assert renderer.surface_actor is not None and renderer.surface_actor.GetVisibility()
    assert renderer.surface.n_cells == small_mesh[1].shape[0]
    assert window.stats.text("input") == f"{small_mesh[0].shape[0]:,} / {small_mesh[1].shape[0]:,}"
    camera = window.view_a.plotter.renderer.GetActiveCamera().GetPosition()
    assert wait_build(qtbot, window) == "done"
    assert renderer.scene is not None
    assert window.view_a.plotter.renderer.GetActiveCamera().GetPosition() == camera  # no jump


def test_levels_built_past_the_view_wait_until_a_level_needs_them(qtbot, window, small_mesh, standin, monkeypatch):
    """Issue 11: installing every new level's scene redrew the whole refined mesh on the GUI
    thread while the user looked at a coarser level. Now a newer scene waits (the slider still
    offers its levels) until the user steps to one of them, or the build ends."""
    from fiedler.app import workers

    def slow_build(vertices, faces, levels, seed=0, source=""):
        return (yield from standin.iter_build(vertices, faces, levels, seed=seed, source=source, delay=0.01))

    monkeypatch.setattr(workers, "ITER_BUILD", slow_build)
    window.levels_spin.setValue(9)
    window.set_mesh(*small_mesh, "ellipsoid")
    side = window.sides["original"]
    qtbot.waitUntil(lambda: side.scene is not None and side.scene.max_level >= 2, timeout=30000)
    window.slider.slider.setFocus()
    qtbot.keyClick(window.slider.slider, QtCore.Qt.Key.Key_Home)  # the user picks level 0: stop following
    assert window.level == 0
    drawn = side.scene
    qtbot.waitUntil(lambda: side.pending is not None and side.pending.max_level > drawn.max_level + 1,
                    timeout=30000)
    assert side.scene is drawn and window.view_a.renderer.scene is drawn  # not redrawn meanwhile
    assert window.slider.available() == side.pending.max_level  # but its levels are offered
    newest = side.pending.max_level
    qtbot.keyClick(window.slider.slider, QtCore.Qt.Key.Key_End)  # to the newest level: now drawn
    assert window.level >= newest and side.scene.max_level >= newest
    assert window.view_a.renderer.scene is side.scene
    assert wait_build(qtbot, window) == "done"
    assert side.pending is None and side.scene.final and side.scene.max_level == 9
