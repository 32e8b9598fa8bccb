"""What viewer users expect (issue 11): smooth/flat shading, input wireframe, orientation axes,
view presets, screenshot and help shortcuts, About, coloured patch-label PLY. Real key events."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtCore, QtWidgets

pytestmark = pytest.mark.gui
Qt = QtCore.Qt


def test_smooth_by_default_and_flat_toggle(qtbot, built):
    prop = built.view_a.renderer.surface_actor.GetProperty()
    assert prop.GetInterpolationAsString() == "Gouraud"
    assert "Normals" in built.view_a.renderer.surface.point_data
    qtbot.keyClick(built, Qt.Key.Key_F)
    assert built.model.shading == "flat" and prop.GetInterpolationAsString() == "Flat"
    assert built.flat_action.isChecked()
    qtbot.keyClick(built, Qt.Key.Key_F)
    assert built.model.shading == "smooth" and prop.GetInterpolationAsString() == "Gouraud"


def test_input_wireframe_toggle(qtbot, built):
    renderer = built.view_a.renderer
    assert renderer.wireframe_actor is None
    qtbot.keyClick(built, Qt.Key.Key_W)
    assert built.model.show_wireframe and renderer.wireframe_actor.GetVisibility()
    tree = built.sides["original"].scene.tree
    faces = np.asarray(tree.input_faces)
    n_edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
                        axis=0).shape[0]
    assert renderer.wireframe_actor.GetMapper().GetInput().GetNumberOfLines() == n_edges
    qtbot.keyClick(built, Qt.Key.Key_W)
    assert not built.model.show_wireframe and not renderer.wireframe_actor.GetVisibility()


def test_orientation_axes_and_view_presets(qtbot, built):
    view = built.view_a
    assert view.axes is not None and view.axes.GetVisibility()
    assert view.plotter.renderer.axes_widget.GetEnabled()
    camera = view.plotter.renderer.GetActiveCamera()
    for key, axis, up in ((Qt.Key.Key_1, 2, (0, 1, 0)), (Qt.Key.Key_2, 0, (0, 1, 0)), (Qt.Key.Key_3, 1, (0, 0, -1))):
        qtbot.keyClick(built, key)
        direction = np.asarray(camera.GetPosition()) - np.asarray(camera.GetFocalPoint())
        direction /= np.linalg.norm(direction)
        assert abs(direction[axis]) == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_allclose(camera.GetViewUp(), up, atol=1e-6)
    qtbot.keyClick(built, Qt.Key.Key_R)  # back to the default view
    direction = np.asarray(camera.GetPosition()) - np.asarray(camera.GetFocalPoint())
    assert np.count_nonzero(np.abs(direction) > 1e-6) == 3


def test_help_shortcuts_and_about(qtbot, built, monkeypatch):
    qtbot.keyClick(built, Qt.Key.Key_F1)
    title, text = built.dialogs[-1]
    assert title == "Keyboard shortcuts"
    for keys in ("F12", "Ctrl+1", "[", "]", "R", "F", "W", "1"):
        assert f"<b>{keys}</b>" in text, keys
    shown = []
    monkeypatch.setattr(QtWidgets.QMessageBox, "about", lambda _parent, title, text: shown.append((title, text)))
    help_menu = next(a.menu() for a in built.menuBar().actions() if a.text() == "&Help")
    built.menuBar().setActiveAction(help_menu.menuAction())
    qtbot.waitUntil(help_menu.isVisible, timeout=3000)
    qtbot.keyClick(help_menu, Qt.Key.Key_A)  # the &About mnemonic
    qtbot.waitUntil(lambda: bool(shown), timeout=3000)
    title, text = shown[0]
    assert "About" in title and "Fiedler Trees for Multiscale Surface Analysis" in text and "Berger" in text
    from fiedler.app.cli import version

    assert version() in text


def test_patch_labels_ply_carries_the_patch_colours(qtbot, built, tmp_path, monkeypatch):
    from fiedler.core.formats.loading import load_mesh

    built.slider.set_value(3)
    path = tmp_path / "labels.ply"
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", lambda *a: (str(path), "PLY (*.ply)"))
    with qtbot.waitSignal(built.jobFinished, timeout=20000, check_params_cb=lambda w: w == "Export"):
        built.export_actions["labels"].trigger()
    scene = built.sides["original"].scene
    mesh = load_mesh(path)
    rgb = np.stack([mesh.face_data[c] for c in ("red", "green", "blue")], axis=1)
    assert rgb.dtype == np.uint8
    np.testing.assert_array_equal(rgb, scene.patch_rgb(3))
    np.testing.assert_array_equal(mesh.face_data["patch"], scene.labels(3))
    import pyvista as pv

    assert "RGB" in pv.read(path).cell_data  # pyvista shows the colours
