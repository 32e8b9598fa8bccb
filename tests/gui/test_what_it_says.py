"""What the window says matches what it shows (issue 21, items 5-10): names of the compared
sides, figures during a build, the deepest level in Fiedler colours, state after a change, the
orientation axes and the level keys in spin boxes. Real key and mouse events on the real widgets."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtCore

from fiedler.app import workers

from .conftest import click_front_face, wait_build
from .test_views_follow import choose_colour, drawn_frame

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton


def key(qtbot, widget, k) -> None:
    qtbot.keyClick(widget, k)


# ------------------------------------------------------------------ item 7
def test_fiedler_colours_at_the_deepest_level_say_why_they_are_grey(qtbot, built):
    from fiedler.widgets.scene_renderer import PLAIN

    window = built
    choose_colour(qtbot, window, "fiedler")
    window.slider.slider.setFocus()
    key(qtbot, window.slider.slider, QtCore.Qt.Key.Key_End)
    renderer = window.view_a.renderer
    assert renderer.level == window.sides["original"].scene.max_level
    assert renderer._note.GetVisibility() and "deepest" in renderer._note.GetInput()
    assert not renderer._bar.GetVisibility()  # no -1..1 legend over a grey surface
    np.testing.assert_array_equal(np.asarray(renderer.surface.cell_data["rgb"]),
                                  np.broadcast_to(PLAIN, renderer.surface.cell_data["rgb"].shape))


# ------------------------------------------------------------------ item 8
def test_picked_numbers_follow_the_level_and_the_levels_box_follows_an_opened_tree(qtbot, built, tmp_path):
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree

    window = built
    window.slider.set_value(2)
    face = click_front_face(qtbot, window.view_a, window.sides["original"].scene)
    qtbot.waitUntil(lambda: window.patch_info.info is not None, timeout=3000)
    labels = window.sides["original"].scene.labels
    key(qtbot, window.slider.slider, QtCore.Qt.Key.Key_BracketRight)
    assert window.level == 3
    assert window.patch_info.info is not None and window.patch_info.info["id"] == int(labels(3)[face])
    # a tree of 3 levels opened while the Levels box says 5: the box says 3
    tree = build_tree(*[np.asarray(a) for a in (window.sides["original"].vertices,
                                                 window.sides["original"].faces)], 3)
    path = tmp_path / "three.npz"
    save_tree(str(path), tree)
    assert window.levels_spin.value() == 5
    with qtbot.waitSignal(window.sceneChanged, timeout=30000):
        window.open_tree(str(path))
    assert window.levels_spin.value() == 3 and window.model.levels == 3


def test_closing_the_comparison_gives_the_view_its_title_back(qtbot, built):
    window = built
    title = window.view_a.title.text()
    with qtbot.waitSignal(window.buildFinished, timeout=120000, check_params_cb=lambda k, _o: k == "noisy"):
        qtbot.mouseClick(window.compare_button, LEFT)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert window.view_a.title.text().startswith("Original")
    qtbot.mouseClick(window.close_compare_button, LEFT)
    assert window.view_a.title.text() == title


def test_leaving_the_adaptive_preview_takes_its_figures_away(qtbot, built):
    window = built
    window.slider.set_value(3)
    window.adaptive_target.setFocus()
    window.adaptive_target.selectAll()
    qtbot.keyClicks(window.adaptive_target, "20")
    assert window.model.adaptive_target == 20  # the model, not the box, is what the job reads
    with qtbot.waitSignal(window.jobFinished, timeout=60000, check_params_cb=lambda w: w == "Adaptive meshing"):
        qtbot.mouseClick(window.adaptive_preview, LEFT)
    side = window.sides["original"]
    assert side.adaptive is not None
    n = side.adaptive.mesh.vertices.shape[0]
    assert window.stats.text("dual").startswith(f"{n:,} /")
    window.slider.slider.setFocus()
    key(qtbot, window.slider.slider, QtCore.Qt.Key.Key_Left)
    assert side.adaptive is None and window.stats.text("dual") == "–"  # the dual is hidden


# ------------------------------------------------------------------ item 9
def test_orientation_axes_can_be_hidden(qtbot, built):
    window = built
    view = window.view_a
    view.render()
    corner = drawn_frame(view)[:80, :80, :3].astype(int)  # the lower-left corner (VTK rows start at the bottom)
    assert view.axes_visible() and window.axes_action.isChecked()
    window.activateWindow()
    key(qtbot, window, QtCore.Qt.Key.Key_A)
    assert not window.model.show_axes and not view.axes_visible()
    hidden = drawn_frame(view)[:80, :80, :3].astype(int)
    assert np.abs(hidden - corner).sum() > 0
    # red, green and blue axis pixels are gone from the corner
    def coloured(img):
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        return int(((r > 150) & (g < 90) & (b < 90)).sum() + ((b > 150) & (r < 90) & (g < 120)).sum())
    assert coloured(corner) > 10 and coloured(hidden) == 0
    key(qtbot, window, QtCore.Qt.Key.Key_A)
    assert window.model.show_axes and view.axes_visible()
    np.testing.assert_array_equal(drawn_frame(view)[:80, :80, :3].astype(int), corner)


# ------------------------------------------------------------------ item 10
@pytest.mark.parametrize("box", ["levels_spin", "noise_seed", "noise_amount", "adaptive_target"])
def test_level_keys_work_while_a_spin_box_has_focus(qtbot, built, box):
    window = built
    window.slider.set_value(2)
    spin = getattr(window, box)
    value = spin.value()
    spin.setFocus()
    qtbot.waitUntil(spin.hasFocus, timeout=2000)
    key(qtbot, spin, QtCore.Qt.Key.Key_BracketRight)
    assert window.level == 3
    key(qtbot, spin, QtCore.Qt.Key.Key_BracketLeft)
    key(qtbot, spin, QtCore.Qt.Key.Key_BracketLeft)
    assert window.level == 1
    assert spin.value() == value


# ------------------------------------------------------------------ items 5 and 6
def test_compared_sides_are_named_a_and_b_from_the_start(qtbot, window, tmp_path, monkeypatch):
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import ellipsoid

    from .test_comparison import choose_file

    v, f = ellipsoid(1.0, 0.7, 0.5, 3)
    save_mesh(str(tmp_path / "a.ply"), v, f)
    save_mesh(str(tmp_path / "b.ply"), v * [1.0, 1.02, 0.98], f)
    window.levels_spin.setValue(3)
    assert wait_build(qtbot, window, start=lambda: window.open_mesh(str(tmp_path / "a.ply"))) == "done"
    choose_file(monkeypatch, tmp_path / "b.ply")
    with qtbot.waitSignal(window.compare.comparisonReady, timeout=120000):
        qtbot.keyClick(window, QtCore.Qt.Key.Key_O,
                       QtCore.Qt.KeyboardModifier.ControlModifier | QtCore.Qt.KeyboardModifier.ShiftModifier)
        assert [h.text() for h in window.stats.headers] == ["A", "B"]  # while B builds, too
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    window.model.dual_mode = "wireframe"
    qtbot.waitUntil(lambda: window.current_dual("noisy") is not None and window.current_dual() is not None,
                    timeout=60000)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert window.histogram.names == ["A", "B"]
    assert "Noisy" not in window.dual_note.text() and "noisy" not in window.dual_note.text()
    # the comparison's quality row says it is the raw dual (the statistics above show the improved one)
    texts = [label.text() for label in window.compare.panel.findChildren(type(window.dual_note))]
    assert "Raw dual radius ratio A / B" in texts and "Dual radius ratio A / B" not in texts


def test_build_figures_agree_while_and_after_building(qtbot, window, small_mesh, standin, monkeypatch):
    import time

    def slow(vertices, faces, levels, seed=0, source=""):
        return standin.iter_build(vertices, faces, levels, seed=seed, source=source, delay=0.05)

    monkeypatch.setattr(workers, "ITER_BUILD", slow)
    window.levels_spin.setValue(5)
    started = time.monotonic()
    with qtbot.waitSignal(window.buildFinished, timeout=60000) as blocker:
        window.set_mesh(*small_mesh, "ellipsoid")
        qtbot.waitUntil(lambda: window.sides["original"].scene is not None, timeout=20000)
        # while building: the statistics give the depth asked, as the slider does
        text = window.stats.text("level")
        assert text.split(" of ")[1].startswith("5") and "built" in text, text
    wall = time.monotonic() - started
    assert blocker.args[1] == "done"
    shown = window.stats.text("build")
    assert window.progress.text.text().endswith(f"built in {shown}")
    seconds = float(shown.split()[0])
    assert 0 < seconds <= wall + 0.05 and seconds >= 0.5 * wall


# ------------------------------------------------------------------ item 4
@pytest.mark.parametrize("size", [(1400, 860), (1024, 640), (800, 500)])
def test_no_control_or_figure_is_cut_off_at_any_window_size(qtbot, built, size):
    """Every control and every figure of both statistics columns can be seen whole: on screen
    or reachable with the panel's scroll bars (never cut with no way to see the rest)."""
    from qtpy import QtWidgets

    window = built
    with qtbot.waitSignal(window.buildFinished, timeout=120000, check_params_cb=lambda k, _o: k == "noisy"):
        qtbot.mouseClick(window.compare_button, LEFT)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    window.resize(*size)
    qtbot.wait(200)
    controls = [window.build_button, window.levels_spin, window.color_combo, window.dual_combo,
                window.close_compare_button, window.compare_button, window.alpha_label, window.adaptive_export]
    figures = [window.stats.cells[(k, c)] for k in ("input", "dual", "rr_mean") for c in (0, 1)]
    figures += [window.stats.names["rr_mean"], window.histogram]
    for dock, widgets in ((window.controls_dock, controls), (window.stats_dock, figures)):
        dock.raise_()
        qtbot.wait(50)
        scroll = dock.widget()
        assert isinstance(scroll, QtWidgets.QScrollArea)
        for widget in widgets:
            assert widget.isVisible(), widget
            scroll.ensureWidgetVisible(widget, 0, 0)
            QtWidgets.QApplication.processEvents()
            seen = widget.visibleRegion().boundingRect()
            what = (size, type(widget).__name__, getattr(widget, "text", lambda: "")(), seen, widget.rect())
            # inside the panel (not cut by its own layout) ...
            panel = scroll.widget()
            placed = QtCore.QRect(widget.mapTo(panel, QtCore.QPoint(0, 0)), widget.size())
            assert panel.rect().contains(placed), what
            # ... and what the viewport cuts off can be scrolled to
            if seen.width() < widget.width() - 1:
                assert scroll.horizontalScrollBar().isVisible(), what
            if seen.height() < widget.height() - 1:
                assert scroll.verticalScrollBar().isVisible(), what
            assert seen.width() > 0 and seen.height() > 0, what


# ------------------------------------------------------------------ items 12-14
def test_reopening_the_open_file_keeps_its_finished_tree(qtbot, window, tmp_path):
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import ellipsoid

    path = tmp_path / "e.ply"
    save_mesh(str(path), *ellipsoid(1.0, 0.7, 0.5, 2))
    window.levels_spin.setValue(3)
    assert wait_build(qtbot, window, start=lambda: window.open_mesh(str(path))) == "done"
    tree = window.sides["original"].scene.tree
    recent = window.recent_menu.actions()[0]
    assert recent.toolTip() == str(path)
    recent.trigger()
    qtbot.wait(300)
    qtbot.waitUntil(lambda: not window.busy(), timeout=30000)
    assert window.sides["original"].scene.tree is tree and "kept" in window.statusBar().currentMessage()


def test_save_dialogs_never_start_in_the_package(qtbot, built, monkeypatch, tmp_path):
    from qtpy import QtWidgets

    import fiedler
    from fiedler.resources import sample_mesh_path

    window = built
    window.settings.set_last_folder(str(sample_mesh_path().parent))
    asked = []
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName",
                        lambda _p, _c, start, _f: asked.append(start) or ("", ""))
    window._ask_export("labels")
    package = str(__import__("pathlib").Path(fiedler.__file__).resolve().parent)
    assert asked and not asked[0].startswith(package), asked


def test_load_message_does_not_call_a_finding_a_repair():
    from fiedler.app.main_window import load_message

    assert load_message("m.ply", ["open surface: 1 boundary loop"]) == "Loaded m.ply (open surface: 1 boundary loop)"
    assert load_message("m.ply", ["merged 2 duplicated vertices", "open surface: 1 boundary loop"]) == \
        "Loaded m.ply (open surface: 1 boundary loop); repaired: merged 2 duplicated vertices"


def test_adaptive_mesh_rows_are_named_so(qtbot, built):
    window = built
    window.adaptive_target.setFocus()
    window.adaptive_target.selectAll()
    qtbot.keyClicks(window.adaptive_target, "20")
    with qtbot.waitSignal(window.jobFinished, timeout=60000, check_params_cb=lambda w: w == "Adaptive meshing"):
        qtbot.mouseClick(window.adaptive_preview, LEFT)
    assert window.stats.names["dual"].text() == "Adaptive V / F"
    window.slider.slider.setFocus()
    key(qtbot, window.slider.slider, QtCore.Qt.Key.Key_Left)
    assert window.stats.names["dual"].text() == "Dual V / F"


def test_side_by_side_picture_names_both_sides_and_the_level(qtbot, need_display, tmp_path):
    import pyvista as pv
    from qtpy import QtGui

    from fiedler.widgets.side_by_side import save_side_by_side

    plotters = [pv.Plotter(off_screen=True, window_size=(240, 180)) for _ in range(2)]
    try:
        for p in plotters:
            p.add_mesh(pv.Sphere())
        plain, named = tmp_path / "plain.png", tmp_path / "named.png"
        save_side_by_side(plotters, plain)
        save_side_by_side(plotters, named, ["A · a.ply · level 3", "B · b.ply · level 3"])
    finally:
        for p in plotters:
            p.close()
    a, b = QtGui.QImage(str(plain)), QtGui.QImage(str(named))
    assert (a.width(), a.height()) == (b.width(), b.height())
    differ = [(x, y) for x in range(0, a.width(), 2) for y in range(0, 40, 2) if a.pixel(x, y) != b.pixel(x, y)]
    xs = [x for x, _y in differ]
    assert differ and min(xs) < 240 and max(xs) > 246  # a caption on each picture, at its top


@pytest.mark.parametrize("width", [420, 700])
def test_the_colour_bar_title_is_not_cut_off_in_a_narrow_view(need_display, width):
    """Item 14: the screenshot of a narrow view (a comparison's half) cut the bar's title at the
    right edge; no text pixel may touch the right edge at the bar's height."""
    import pyvista as pv

    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.core.tree.builder import build_tree
    from fiedler.widgets.model.scene import LevelScene
    from fiedler.widgets.scene_renderer import SceneRenderer

    plotter = pv.Plotter(off_screen=True, window_size=(width, 560))
    try:
        renderer = SceneRenderer(plotter)
        renderer.set_scene(LevelScene(build_tree(*ellipsoid(1.0, 0.7, 0.5, 2), 3)), level=2)
        renderer.set_mode("details")
        plotter.camera.zoom(0.3)  # the surface away from the edges: only the bar's text can touch them
        image = np.asarray(plotter.screenshot(None, return_img=True))[..., :3].astype(int)
    finally:
        plotter.close()
    assert renderer._bar.GetVisibility()
    edge = image[:, -3:]
    assert not (edge.max(axis=2) < 90).any(), "dark (text) pixels at the right edge"
