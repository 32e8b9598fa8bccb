"""File > Export and File > Save tree through mouse clicks on the menus: the dual mesh, patch
labels, wavelet coefficients and the tree file each land where the save dialog says, with the
content the command line would write. Only the save dialog itself is stood in for (Qt's own
dialog under Xvfb does not take a typed path reliably)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from qtpy import QtWidgets

from fiedler.core.formats.loading import load_mesh, read_ply_face_property
from fiedler.core.tree.treefile import load_tree

from .test_promises import _click_menu_item

pytestmark = pytest.mark.gui


@pytest.fixture
def save_dialog(monkeypatch):
    class Dialog:
        answer = ""

    def ask(parent, caption="", folder="", filter="", *args, **kwargs):
        return Dialog.answer, filter

    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", staticmethod(ask))
    return Dialog


def _export(qtbot, window, dialog, path, menu_path):
    dialog.answer = str(path)
    with qtbot.waitSignal(window.jobFinished, timeout=30000, check_params_cb=lambda what: what == "Export"):
        _click_menu_item(qtbot, window, menu_path)
    assert not window.dialogs, window.dialogs
    assert path.exists()
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")], "temporary file left behind"


def test_every_export_from_the_menus(qtbot, built, tmp_path, save_dialog):
    built.slider.set_value(4)
    tree = built.sides["original"].scene.tree

    path = tmp_path / "tree.npz"
    _export(qtbot, built, save_dialog, path, ["File", "Save tree"])
    again = load_tree(path)
    np.testing.assert_array_equal(again.labels, tree.labels)
    np.testing.assert_array_equal(again.vertices, tree.vertices)

    path = tmp_path / "dual.ply"
    _export(qtbot, built, save_dialog, path, ["File", "Export", "Dual mesh of this level"])
    dual = load_mesh(path)
    cli = tmp_path / "remesh.ply"  # what the command line writes from the saved tree
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(tmp_path / "tree.npz"), "--level", "4",
                          "-o", str(cli), "-q"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    expected = load_mesh(cli)
    np.testing.assert_array_equal(dual.faces, expected.faces)
    np.testing.assert_array_equal(dual.vertices, expected.vertices)

    path = tmp_path / "labels.ply"
    _export(qtbot, built, save_dialog, path, ["File", "Export", "Patch labels"])
    labels = read_ply_face_property(path, "patch")
    np.testing.assert_array_equal(np.sort(np.unique(labels)), np.unique(tree.labels_at(4)))

    path = tmp_path / "wavelets.npz"
    _export(qtbot, built, save_dialog, path, ["File", "Export", "Wavelet coefficients"])
    with np.load(path) as data:
        assert set(data["label"]) <= set(np.flatnonzero(tree.node_exists))
        assert data["detail"].shape == (data["label"].size, 3)
