"""Comparing two inputs (issue 15), driven through real input events: the agreement plot and
panel clicked with the mouse, picking in two linked views through VTK's interactor, and the
side-by-side picture. No handler is called in place of an event."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import click, front_face, qt_point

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
    widget = view.plotter.interactor
    qtbot.waitExposed(widget)
    view.render()
    face = front_face(view, scene)
    centroid = np.asarray(scene.vertices)[np.asarray(scene.faces)[face]].mean(axis=0)
    with qtbot.waitSignal(link.partnerPicked, timeout=5000) as blocker:
        click(qtbot, widget, qt_point(view, centroid))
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
