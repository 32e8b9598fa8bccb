"""The viewer driven through real input events: mouse clicks on the VTK render widget,
key presses on the window, menus through their shortcuts. No handler is called directly."""

from __future__ import annotations

import numpy as np
import pytest
from processes import BUILD_PROCESS, HELPER, alive, process_pids

from .conftest import click_front_face

pytestmark = pytest.mark.gui


def test_click_picks_the_patch_under_the_mouse(qtbot, built):
    built.slider.set_value(3)
    view = built.view_a
    scene = built.sides["original"].scene
    with qtbot.waitSignal(view.facePicked, timeout=5000) as blocker:
        face = click_front_face(qtbot, view, scene)
    assert blocker.args == [face]
    expected = int(scene.labels(3)[face])
    info = built.patch_info.info
    assert info["id"] == expected and info["level"] == 3
    assert info["area"] == pytest.approx(float(scene.tree.node_area[expected]))
    assert f"{expected}" in built.patch_info.text()
    # The picked patch is outlined, and the outline follows the level.
    renderer = view.renderer
    outline = renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert renderer.picked_actor.GetVisibility() and len(outline) > 0
    inside = set(np.unique(scene.faces[scene.labels(3) == expected]))
    assert set(np.unique(outline)) <= inside
    built.slider.set_value(1)
    coarse = renderer.picked_lines.lines.reshape(-1, 3)[:, 1:]
    assert set(np.unique(coarse)) <= set(np.unique(scene.faces[scene.labels(1) == scene.labels(1)[face]]))


def test_drag_does_not_pick(qtbot, built):
    from qtpy import QtCore

    view = built.view_a
    widget = view.plotter.interactor
    qtbot.waitExposed(widget)
    centre = QtCore.QPoint(widget.width() // 2, widget.height() // 2)
    picked = []
    view.facePicked.connect(picked.append)
    qtbot.mousePress(widget, QtCore.Qt.MouseButton.LeftButton, pos=centre)
    qtbot.mouseMove(widget, centre + QtCore.QPoint(40, 25))
    qtbot.mouseRelease(widget, QtCore.Qt.MouseButton.LeftButton, pos=centre + QtCore.QPoint(40, 25))
    assert picked == [] and built.patch_info.info is None


def build_pids() -> list[int]:
    """Pids of the processes doing this process's builds: its descendants running the viewer's
    build process or the core's helpers."""
    return process_pids(BUILD_PROCESS, HELPER, descendants=True)


def test_cancel_kills_the_helper_and_clears_the_progress(qtbot, window):
    from qtpy import QtCore

    from fiedler.core.mesh.shapes import ellipsoid

    # 20K triangles: built in a process of its own, which starts the core's helper
    vertices, faces = ellipsoid(1.0, 0.7, 0.5, 5)
    window.levels_spin.setValue(12)
    with qtbot.waitSignal(window.sceneChanged, timeout=60000):
        window.set_mesh(vertices, faces, "ellipsoid")
    qtbot.waitUntil(lambda: len(build_pids()) >= 2, timeout=30000)  # the build process and its helper
    pids = build_pids()
    assert window.sides["original"].building and window.progress.cancel.isEnabled()
    assert "(building 12)" in window.slider.label.text()
    with qtbot.waitSignal(window.buildFinished, timeout=60000) as blocker:
        qtbot.mouseClick(window.progress.cancel, QtCore.Qt.MouseButton.LeftButton)
    assert blocker.args == ["original", "cancelled"]
    qtbot.waitUntil(lambda: not window.busy(), timeout=30000)
    qtbot.waitUntil(lambda: not any(alive(pid) for pid in pids), timeout=3000)
    # Nothing still says a build is running.
    assert "building" not in window.slider.label.text()
    assert window.progress.bar.value() in (window.progress.bar.minimum() - 1, 0)
    assert "cancelled" in window.progress.text.text()
    assert not window.progress.cancel.isEnabled()


def test_widgets_and_views_follow_the_model(qtbot, built):
    """Widgets edit the model and show it; the renderer draws it (no state read from a widget)."""
    from qtpy import QtCore

    model, renderer = built.model, built.view_a.renderer
    model.update(level=2, color_mode="details", dual_mode="wireframe", show_lines=False, alpha=0.4)
    assert built.slider.value() == 2 and renderer.level == 2
    assert built.color_combo.currentData() == "details" and renderer.mode == "details"
    assert built.dual_combo.currentData() == "wireframe" and renderer.dual_mode == "wireframe"
    assert not built.lines_check.isChecked() and not renderer.lines_actor.GetVisibility()
    assert built.alpha_slider.value() == 4 and built.alpha_label.text() == "α = 0.4"
    # ... and input events on the widgets change the model.
    built.color_combo.setFocus()
    qtbot.keyClick(built.color_combo, QtCore.Qt.Key.Key_Up)
    assert model.color_mode == "patches" and renderer.mode == "patches"
    check = built.lines_check
    qtbot.mouseClick(check, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(8, check.height() // 2))
    assert model.show_lines and renderer.lines_actor.GetVisibility()
    built.alpha_slider.setFocus()
    qtbot.keyClick(built.alpha_slider, QtCore.Qt.Key.Key_Right)
    assert model.alpha == 0.5
    built.slider.slider.setFocus()
    qtbot.keyClick(built.slider.slider, QtCore.Qt.Key.Key_Right)
    assert model.level == 3 and renderer.level == 3
