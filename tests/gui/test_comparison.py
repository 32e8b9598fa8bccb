"""Comparing two inputs (issue 15), driven through real input events: the agreement plot and
panel clicked with the mouse, picking in two linked views through VTK's interactor, and the
side-by-side picture. No handler is called in place of an event."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import click, click_front_face

pytestmark = pytest.mark.gui

LEVELS = 4


@pytest.fixture(scope="module")
def pair():
    """Trees of a small ellipsoid and of a noisy copy of it, and their comparison (no Qt)."""
    from fiedler.core.analysis.noise import add_noise
    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.core.tree.builder import build_tree
    from fiedler.widgets.model.comparison import build_comparison
    from fiedler.widgets.model.scene import LevelScene

    v, f = ellipsoid(1.0, 0.7, 0.5, 3)
    noisy = add_noise(v, f, 0.2, seed=3)
    tree_a, tree_b = build_tree(v, f, LEVELS), build_tree(noisy, f, LEVELS)
    comparison = build_comparison(tree_a, tree_b, LEVELS, name_a="ellipsoid.ply", name_b="noisy.ply")
    return LevelScene(tree_a), LevelScene(tree_b), comparison


def level_point(plot, level):
    from qtpy import QtCore

    return QtCore.QPoint(round(plot.level_x(level)), round(plot.plot_rect().center().y()))


# ------------------------------------------------------------------ the plot and the panel
def test_clicking_the_plot_chooses_a_level(qtbot, need_display, pair):
    from fiedler.widgets.agreement_plot import AgreementPlot

    plot = AgreementPlot()
    qtbot.addWidget(plot)
    plot.resize(360, 180)
    plot.show()
    qtbot.waitExposed(plot)
    plot.set_rows(pair[2].table())
    assert plot.levels() == list(range(1, LEVELS + 1))
    for level in (3, 1, LEVELS):
        with qtbot.waitSignal(plot.levelClicked, timeout=2000) as blocker:
            click(qtbot, plot, level_point(plot, level))
        assert blocker.args == [level]


def test_the_plot_draws_every_series(qtbot, need_display, pair):
    from qtpy import QtGui

    from fiedler.widgets.agreement_plot import SERIES, AgreementPlot

    plot = AgreementPlot()
    qtbot.addWidget(plot)
    plot.resize(360, 180)
    plot.set_rows(pair[2].table())
    plot.set_level(2)
    image = plot.grab().toImage().convertToFormat(QtGui.QImage.Format.Format_RGB888)
    width, height = image.width(), image.height()
    pixels = np.frombuffer(image.constBits(), dtype=np.uint8, count=image.bytesPerLine() * height)
    pixels = pixels.reshape(height, image.bytesPerLine())[:, : 3 * width].reshape(height, width, 3).astype(int)
    for _key, _name, color, _dashed in SERIES:
        rgb = np.array(QtGui.QColor(color).getRgb()[:3])
        assert (np.abs(pixels - rgb).sum(axis=2) < 40).sum() > 20, color
    assert plot.values("matched") == [r["matched"] for r in pair[2].rows]
    plot.set_rows([])
    plot.grab()  # "no comparison yet", no exception


def test_panel_shows_the_numbers_of_the_level_and_follows_plot_clicks(qtbot, need_display, pair):
    from fiedler.widgets.comparison_panel import ComparisonPanel

    comparison = pair[2]
    panel = ComparisonPanel()
    qtbot.addWidget(panel)
    panel.resize(360, 360)
    panel.show()
    qtbot.waitExposed(panel)
    assert "No comparison" in panel.title.text() and panel.text("matched") == "–"
    panel.set_comparison(comparison, note="no alignment")
    assert "ellipsoid.ply" in panel.title.text() and "noisy.ply" in panel.title.text()
    panel.levelClicked.connect(panel.set_level)
    with qtbot.waitSignal(panel.levelClicked, timeout=2000):
        click(qtbot, panel.plot, level_point(panel.plot, 3))
    row = comparison.row(3)
    assert panel.level == 3 and panel.plot.level == 3
    assert panel.text("matched") == f"{100 * row['matched']:.1f} %"
    assert panel.text("direct") == f"{100 * row['direct']:.1f} %"
    assert panel.text("patches") == f"{row['patches_a']} / {row['patches_b']}"
    assert panel.text("paired") == f"{comparison.match(3).n_good} of {row['patches_b']}"
    quality = comparison.quality
    assert panel.text("quality") == f"{quality['a'][3]['rr_mean']:.3f} / {quality['b'][3]['rr_mean']:.3f}"
    panel.set_level(0)
    assert panel.text("patches") == "1 / 1" and panel.text("matched") == "–"


# ------------------------------------------------------------------ two linked views
@pytest.fixture
def views(qtbot, need_display, pair):
    """Two MeshViews side by side with linked cameras, showing the matched scenes at level 3."""
    from qtpy import QtWidgets

    from fiedler.widgets.comparison_link import ComparisonLink
    from fiedler.widgets.mesh_view import MeshView
    from fiedler.widgets.model.comparison import MatchedScene

    scene_a, scene_b, comparison = pair
    holder = QtWidgets.QWidget()
    layout = QtWidgets.QHBoxLayout(holder)
    view_a, view_b = MeshView("A"), MeshView("B")
    layout.addWidget(view_a)
    layout.addWidget(view_b)
    qtbot.addWidget(holder)
    holder.resize(900, 450)
    holder.show()
    qtbot.waitExposed(holder)
    shown_a = MatchedScene(scene_a, comparison, "a")
    shown_b = MatchedScene(scene_b, comparison, "b")
    view_a.set_scene(shown_a, level=3)
    view_b.set_scene(shown_b, level=3)
    view_a.link_camera(view_b)
    link = ComparisonLink(view_a, view_b, shown_a, shown_b, level=3)
    yield view_a, view_b, link, shown_a, shown_b
    link.close()
    view_a.unlink_cameras()
    view_a.close_view()
    view_b.close_view()


def test_views_show_the_matched_colours(views, pair):
    view_a, view_b, _link, _a, _b = views
    comparison = pair[2]
    np.testing.assert_array_equal(np.asarray(view_b.renderer.surface.cell_data["rgb"]), comparison.face_rgb_b(3))
    np.testing.assert_array_equal(np.asarray(view_a.renderer.surface.cell_data["rgb"]), comparison.face_rgb_a(3))
    assert view_a.plotter.renderer.camera is view_b.plotter.renderer.camera  # linked


@pytest.mark.parametrize("picked", ["b", "a"])
def test_a_click_in_either_view_outlines_the_partner_in_the_other(qtbot, views, pair, picked):
    view_a, view_b, link, shown_a, shown_b = views
    comparison = pair[2]
    view, scene = (view_b, shown_b) if picked == "b" else (view_a, shown_a)
    other_view, other_scene = (view_a, shown_a) if picked == "b" else (view_b, shown_b)
    with qtbot.waitSignal(link.partnerPicked, timeout=5000) as blocker:
        face = click_front_face(qtbot, view, scene)
    side, level, label, partner = blocker.args
    assert (side, level) == (picked, 3) and label == int(scene.labels(3)[face])
    assert partner == comparison.partner(picked, label, 3) and partner > 0
    outline = other_view.renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert other_view.renderer.picked_actor.GetVisibility() and len(outline) > 0
    inside = set(np.unique(other_scene.faces[other_scene.labels(3) == partner]))
    assert set(np.unique(outline)) <= inside
    own = view.renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert set(np.unique(own)) <= set(np.unique(scene.faces[scene.labels(3) == label]))
    # A level change outlines the partners of the new level
    view_a.renderer.set_level(2)
    view_b.renderer.set_level(2)
    link.set_level(2)
    coarse_partner = link.partner_label()
    assert coarse_partner == comparison.partner(picked, int(scene.labels(2)[face]), 2)
    outline = other_view.renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert set(np.unique(outline)) <= set(np.unique(other_scene.faces[other_scene.labels(2) == coarse_partner]))


def test_side_by_side_picture(tmp_path, views):
    from qtpy import QtGui

    from fiedler.widgets.side_by_side import GAP, save_side_by_side

    view_a, view_b, *_ = views
    path = tmp_path / "both.png"
    assert save_side_by_side([view_a.plotter, view_b.plotter], path) == path
    image = QtGui.QImage(str(path))
    wa, ha = view_a.plotter.render_window.GetSize()
    wb, hb = view_b.plotter.render_window.GetSize()
    assert (image.width(), image.height()) == (wa + wb + GAP, max(ha, hb))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both.png"]
    from fiedler.core.errors import ExportError

    with pytest.raises(ExportError):
        save_side_by_side([view_a.plotter, view_b.plotter], tmp_path / "both.jpg")


# ------------------------------------------------------------------ in the window
WINDOW_LEVELS = 4


@pytest.fixture
def files(tmp_path):
    """An ellipsoid (A), a noisy copy in place (B) and a noisy copy turned, moved and scaled (C), as PLY."""
    from fiedler.core.analysis.noise import add_noise
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import ellipsoid

    v, f = ellipsoid(1.0, 0.7, 0.5, 3)
    noisy = add_noise(v, f, 0.2, seed=3)
    turn = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    paths = {}
    for name, vertices in (("a", v), ("b", noisy), ("c", 40.0 * noisy @ turn.T + [100.0, -20.0, 5.0])):
        paths[name] = tmp_path / f"{name}.ply"
        save_mesh(str(paths[name]), vertices, f)
    return paths


@pytest.fixture
def opened(qtbot, window, files):
    """The window with A opened from its file and its tree built; the comparison controller."""
    from fiedler.app.compare_controller import CompareController

    from .conftest import wait_build

    window.levels_spin.setValue(WINDOW_LEVELS)
    assert wait_build(qtbot, window, start=lambda: window.open_mesh(str(files["a"]))) == "done"
    controller = getattr(window, "compare", None) or CompareController.install(window)
    assert controller.compare_action.isEnabled()
    return window, controller


def choose_file(monkeypatch, path):
    from qtpy import QtWidgets

    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", lambda *a, **k: (str(path), ""))


def choose_save(monkeypatch, path):
    from qtpy import QtWidgets

    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", lambda *a, **k: (str(path), ""))


def click_action(qtbot, menu, action):
    """Open ``menu`` and click ``action`` in it with the mouse."""
    from qtpy import QtCore

    menu.popup(QtCore.QPoint(80, 80))
    qtbot.waitExposed(menu)
    click(qtbot, menu, menu.actionGeometry(action).center())


def export_menu(window):
    file_menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "&File")
    return file_menu, next(a.menu() for a in file_menu.actions() if a.menu() is not None and a.text() == "&Export")


def compare_by_shortcut(qtbot, window, controller, monkeypatch, path):
    from qtpy import QtCore

    choose_file(monkeypatch, path)
    with qtbot.waitSignal(controller.comparisonReady, timeout=120000):
        qtbot.keyClick(window, QtCore.Qt.Key.Key_O,
                       QtCore.Qt.KeyboardModifier.ControlModifier | QtCore.Qt.KeyboardModifier.ShiftModifier)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)


def test_compare_with_mesh_shows_matched_colours_and_the_numbers_of_fiedler_compare(qtbot, opened, files,
                                                                                      monkeypatch):
    import json
    import os
    import subprocess
    import sys

    window, controller = opened
    compare_by_shortcut(qtbot, window, controller, monkeypatch, files["b"])
    assert not window.dialogs, window.dialogs
    comparison = controller.comparison
    side_b = window.sides["noisy"]
    assert window.view_b.isVisible() and window.view_a.plotter.renderer.camera is window.view_b.plotter.renderer.camera
    assert side_b.scene.tree.levels == WINDOW_LEVELS and side_b.source == str(files["b"])
    assert "no alignment" in window.statusBar().currentMessage()
    # the level on screen: B in its partners' colours, and its numbers in the statistics
    window.slider.set_value(3)
    np.testing.assert_array_equal(np.asarray(window.view_b.renderer.surface.cell_data["rgb"]),
                                  comparison.face_rgb_b(3))
    row = comparison.row(3)
    assert controller.panel.text("matched") == f"{100 * row['matched']:.1f} %"
    assert controller.panel.plot.levels() == list(range(1, WINDOW_LEVELS + 1))
    # ... equal to `fiedler compare --json` on the same two files
    out = subprocess.run([sys.executable, "-m", "fiedler", "compare", str(files["a"]), str(files["b"]),
                          "--levels", str(WINDOW_LEVELS), "--json", "-q"], capture_output=True, text=True,
                         check=True, env=dict(os.environ, FIEDLER_WORKERS="0"), timeout=600)
    cli = json.loads(out.stdout)
    assert len(cli["per_level"]) == len(comparison.rows)
    for theirs, ours in zip(cli["per_level"], comparison.rows, strict=True):
        for key, value in theirs.items():
            assert ours[key] == (value if value is None or isinstance(value, int) else pytest.approx(value, rel=1e-12))
    for side in ("a", "b"):
        q = cli["quality"][side]
        assert comparison.quality[side][q["level"]]["rr_mean"] == pytest.approx(q["fiedler"]["rr_mean"], rel=1e-12)


def test_a_moved_copy_is_aligned_for_viewing_and_picked_partners_are_outlined(qtbot, opened, files):
    window, controller = opened
    file_menu, _ = export_menu(window)
    choose = pytest.MonkeyPatch()
    choose_file(choose, files["c"])
    try:
        with qtbot.waitSignal(controller.comparisonReady, timeout=120000):
            click_action(qtbot, file_menu, controller.compare_action)
        qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    finally:
        choose.undo()
    assert "aligned for viewing" in window.statusBar().currentMessage()
    assert "aligned" in window.view_b.title.text()
    alignment = controller.alignment
    assert alignment.needed and alignment.scale == pytest.approx(1 / 40, rel=0.02)
    scene_b = window.sides["noisy"].scene
    np.testing.assert_allclose(np.asarray(window.view_b.renderer.surface.points), scene_b.vertices)
    # shown where A is: the centroids nearly agree
    a_points = np.asarray(window.view_a.renderer.surface.points)
    assert np.linalg.norm(np.asarray(scene_b.vertices).mean(0) - a_points.mean(0)) < 0.05
    assert controller.comparison.row(2)["matched"] > 0.9  # compared where the alignment puts it
    # a click on B's view outlines the patch and its partner in A's view
    window.slider.set_value(2)
    view = window.view_b
    with qtbot.waitSignal(controller.link.partnerPicked, timeout=5000) as blocker:
        face = click_front_face(qtbot, view, scene_b)
    side, level, label, partner = blocker.args
    assert side == "b" and level == 2 and partner > 0
    assert f"Patch {label} of B at level 2 ↔ patch {partner} of A" in window.statusBar().currentMessage()
    assert window.patch_info.info["id"] == label and "B: patch" in window.patch_info.text()
    scene_a = window.sides["original"].scene
    outline = window.view_a.renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert set(np.unique(outline)) <= set(np.unique(scene_a.faces[scene_a.labels(2) == partner]))
    # the next level (key ]) moves the outline and the numbers along
    from qtpy import QtCore

    qtbot.keyClick(window, QtCore.Qt.Key.Key_BracketRight)
    assert window.level == 3 and controller.panel.level == 3
    assert controller.link.partner_label() == controller.comparison.partner("b", int(scene_b.labels(3)[face]), 3)
    # a click on the plot chooses the level
    plot = controller.panel.plot
    click(qtbot, plot, level_point(plot, 1))
    assert window.level == 1 and window.slider.value() == 1


def test_exports_from_the_menu(qtbot, opened, files, monkeypatch, tmp_path):
    import csv
    import json

    from qtpy import QtGui

    window, controller = opened
    compare_by_shortcut(qtbot, window, controller, monkeypatch, files["b"])
    _, menu = export_menu(window)
    out = tmp_path / "out"
    out.mkdir()
    for name in ("table.csv", "table.json"):
        choose_save(monkeypatch, out / name)
        with qtbot.waitSignal(window.jobFinished, timeout=20000, check_params_cb=lambda what: what == "Export"):
            click_action(qtbot, menu, controller.export_table_action)
    rows = list(csv.DictReader((out / "table.csv").read_text().splitlines()))
    assert [int(r["level"]) for r in rows] == list(range(1, WINDOW_LEVELS + 1))
    assert float(rows[1]["matched"]) == controller.comparison.row(2)["matched"]
    data = json.loads((out / "table.json").read_text())
    assert data["levels"][1]["rr_mean_b"] == controller.comparison.quality["b"][2]["rr_mean"]
    choose_save(monkeypatch, out / "both.png")
    with qtbot.waitSignal(window.jobFinished, timeout=20000, check_params_cb=lambda what: what == "Export"):
        click_action(qtbot, menu, controller.export_picture_action)
    image = QtGui.QImage(str(out / "both.png"))
    assert image.width() > window.view_a.plotter.interactor.width() and not window.dialogs
    assert sorted(p.name for p in out.iterdir()) == ["both.png", "table.csv", "table.json"]


def drop(window, path, x_fraction):
    from qtpy import QtCore, QtWidgets

    central = window.centralWidget()
    point = central.mapTo(window, QtCore.QPoint(int(central.width() * x_fraction), central.height() // 2))
    mime = QtCore.QMimeData()
    mime.setUrls([QtCore.QUrl.fromLocalFile(str(path))])
    for kind in (QtCore.QEvent.Type.DragEnter, QtCore.QEvent.Type.Drop):
        cls = QtGui_event(kind)
        event = cls(QtCore.QPointF(point), QtCore.Qt.DropAction.CopyAction, mime, QtCore.Qt.MouseButton.LeftButton,
                    QtCore.Qt.KeyboardModifier.NoModifier)
        QtWidgets.QApplication.sendEvent(window, event)


def QtGui_event(kind):  # noqa: N802
    from qtpy import QtCore, QtGui

    return QtGui.QDragEnterEvent if kind == QtCore.QEvent.Type.DragEnter else QtGui.QDropEvent


def test_a_drop_on_the_right_half_compares_and_on_the_left_half_opens(qtbot, opened, files, monkeypatch):
    window, controller = opened
    opened_paths = []
    monkeypatch.setattr(window, "open_path", lambda path, **k: opened_paths.append(path))
    drop(window, files["b"], 0.25)
    assert opened_paths == [str(files["b"])] and controller.worker is None
    with qtbot.waitSignal(controller.comparisonReady, timeout=120000):
        drop(window, files["b"], 0.75)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert opened_paths == [str(files["b"])] and window.sides["noisy"].source == str(files["b"])


def test_cancel_stops_the_second_build(qtbot, opened, files, monkeypatch, standin):
    import functools

    from fiedler.app import workers

    from .conftest import wait_build

    window, controller = opened
    monkeypatch.setattr(workers, "ITER_BUILD", functools.partial(standin.iter_build, delay=0.05))
    choose_file(monkeypatch, files["b"])

    def start():
        from qtpy import QtCore

        qtbot.keyClick(window, QtCore.Qt.Key.Key_O,
                       QtCore.Qt.KeyboardModifier.ControlModifier | QtCore.Qt.KeyboardModifier.ShiftModifier)
        qtbot.waitUntil(lambda: window.progress.cancel.isEnabled(), timeout=20000)
        click(qtbot, window.progress.cancel, window.progress.cancel.rect().center())

    assert wait_build(qtbot, window, key="noisy", start=start) == "cancelled"
    assert controller.comparison is None and "cancelled" in window.progress.text.text()
    assert not window.progress.running


def test_the_noisy_copy_is_compared_too_and_closing_restores_the_colours(qtbot, opened):
    window, controller = opened
    with qtbot.waitSignal(controller.comparisonReady, timeout=120000):
        click(qtbot, window.compare_button, window.compare_button.rect().center())
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert "noisy" in controller.panel.title.text().lower()
    level = window.level
    np.testing.assert_array_equal(np.asarray(window.view_b.renderer.surface.cell_data["rgb"]),
                                  controller.comparison.face_rgb_b(level))
    with qtbot.waitSignal(controller.comparisonCleared, timeout=5000):
        click(qtbot, window.close_compare_button, window.close_compare_button.rect().center())
    scene = window.sides["original"].scene
    np.testing.assert_array_equal(np.asarray(window.view_a.renderer.surface.cell_data["rgb"]),
                                  scene.patch_rgb(level))
    assert controller.panel.text("matched") == "–" and not controller.export_table_action.isEnabled()


def test_a_file_that_cannot_be_read_says_why_and_leaves_one_view(qtbot, opened, tmp_path, monkeypatch):
    from .conftest import wait_build

    window, controller = opened
    bad = tmp_path / "bad.ply"
    bad.write_text("not a mesh\n")
    choose_file(monkeypatch, bad)

    def start():
        from qtpy import QtCore

        qtbot.keyClick(window, QtCore.Qt.Key.Key_O,
                       QtCore.Qt.KeyboardModifier.ControlModifier | QtCore.Qt.KeyboardModifier.ShiftModifier)

    assert wait_build(qtbot, window, key="noisy", start=start) == "failed"
    assert window.dialogs and "bad.ply" in window.dialogs[-1][1]
    assert not window.view_b.isVisible() and controller.comparison is None


def test_statistics_columns_are_named_after_the_inputs(qtbot, opened, files, monkeypatch):
    window, controller = opened
    compare_by_shortcut(qtbot, window, controller, monkeypatch, files["b"])
    assert [h.text() for h in window.stats.headers] == ["A", "B"]
    click(qtbot, window.close_compare_button, window.close_compare_button.rect().center())
    assert [h.text() for h in window.stats.headers] == ["Original", "Noisy"]


def test_closing_the_comparison_gives_its_trees_back(qtbot, opened, files, monkeypatch):
    import gc
    import weakref

    window, controller = opened
    compare_by_shortcut(qtbot, window, controller, monkeypatch, files["b"])
    tree_b = weakref.ref(controller.comparison.tree_b)
    scene_b = weakref.ref(window.sides["noisy"].scene.base)
    with qtbot.waitSignal(controller.comparisonCleared, timeout=5000):
        click(qtbot, window.close_compare_button, window.close_compare_button.rect().center())
    qtbot.wait(50)
    gc.collect()
    assert tree_b() is None and scene_b() is None
    assert controller.comparison is None and not window.view_b.isVisible()
