"""The viewer's dual mesh is exactly the mesh `fiedler remesh` writes, at every level and alpha,
with the same numbers in the statistics, and it says when and why patches were merged."""

from __future__ import annotations

import json

import numpy as np
import pytest
from qtpy import QtCore

pytestmark = pytest.mark.gui


def _remesh(capsys, tree_path, level, alpha, out):
    from fiedler.app.cli import main
    from fiedler.core.formats.loading import load_mesh

    capsys.readouterr()
    assert main(["remesh", str(tree_path), "--level", str(level), "--alpha", str(alpha), "-o", str(out),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    mesh = load_mesh(out)
    return report, np.asarray(mesh.vertices), np.asarray(mesh.faces)


def test_compute_dual_is_remesh_at_every_level_and_alpha(small_mesh, tmp_path, capsys):
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree
    from fiedler.widgets.model.scene import compute_dual

    tree = build_tree(*small_mesh, levels=5)
    path = tmp_path / "tree.npz"
    save_tree(path, tree)
    for level in range(2, 6):
        for alpha in (0.0, 0.5, 1.0):
            report, vertices, faces = _remesh(capsys, path, level, alpha, tmp_path / "out.off")
            dual = compute_dual(tree, level, alpha)
            np.testing.assert_array_equal(dual.faces, faces)
            np.testing.assert_allclose(dual.vertices, vertices, rtol=0, atol=1e-9)
            summary = dual.summary()
            assert summary["rr_mean"] == pytest.approx(report["rr_mean"], abs=1e-9)
            assert summary["rr_min"] == pytest.approx(report["rr_min"], abs=1e-9)
            assert dual.cleaned == (alpha == 0.0)


@pytest.fixture(scope="module")
def armadillo_tree(tmp_path_factory):
    """A 9-level tree of the shared armadillo, saved once for the module: (path, tree)."""
    from conftest import shared_mesh_path

    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree

    mesh = load_mesh(shared_mesh_path("real", "armadillo.obj"))
    tree = build_tree(mesh.vertices, mesh.faces, levels=9, source="armadillo.obj")
    path = tmp_path_factory.mktemp("armadillo") / "armadillo.npz"
    save_tree(path, tree)
    return path, tree


def _open_tree(qtbot, window, path):
    with qtbot.waitSignal(window.sceneChanged, timeout=60000):
        window.open_tree(str(path))
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)


def test_window_dual_numbers_and_merge_note_on_armadillo(qtbot, window, armadillo_tree, tmp_path, capsys):
    """Issue 11, point 5: armadillo level 6 has 64 patches but a repaired dual; the panel shows
    remesh's cleaned numbers and says the patches were merged."""
    tree_path, _tree = armadillo_tree
    _open_tree(qtbot, window, tree_path)
    window.slider.set_value(6)
    combo = window.dual_combo
    combo.setFocus()
    with qtbot.waitSignal(window.dualReady, timeout=120000):
        qtbot.keyClick(combo, QtCore.Qt.Key.Key_Down)  # Hidden -> Wireframe over surface
    dual = window.current_dual()
    report, vertices, faces = _remesh(capsys, tree_path, 6, 0.0, tmp_path / "a6.off")
    np.testing.assert_array_equal(dual.faces, faces)
    assert window.stats.text("rr_mean") == f"{report['rr_mean']:.3f}"
    assert window.stats.text("dual") == f"{vertices.shape[0]:,} / {faces.shape[0]:,}"
    repair = report["closed_ball_repair"]
    assert repair["repaired"] and repair["replaced_patches"] > 0
    assert window.dual_note.isVisible()
    assert "closed-ball" in window.dual_note.text() and "merged into their parents" in window.dual_note.text()


def test_adaptive_export_is_a_manifold(qtbot, window, armadillo_tree, tmp_path, monkeypatch):
    """Issue 11, point 6: armadillo at 200 vertices had 8 non-manifold edges, written silently."""
    from qtpy import QtWidgets

    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.mesh.quality import mesh_quality

    tree_path, _tree = armadillo_tree
    _open_tree(qtbot, window, tree_path)
    window.adaptive_target.setFocus()
    window.adaptive_target.selectAll()
    qtbot.keyClicks(window.adaptive_target, "200")
    with qtbot.waitSignal(window.jobFinished, timeout=60000, check_params_cb=lambda w: w == "Adaptive meshing"):
        qtbot.mouseClick(window.adaptive_preview, QtCore.Qt.MouseButton.LeftButton)
    assert window.sides["original"].adaptive is not None, window.dialogs
    assert "repaired" in window.dual_note.text()
    out = tmp_path / "adaptive.ply"
    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", lambda *a: (str(out), "PLY (*.ply)"))
    with qtbot.waitSignal(window.jobFinished, timeout=60000, check_params_cb=lambda w: w == "Export"):
        qtbot.mouseClick(window.adaptive_export, QtCore.Qt.MouseButton.LeftButton)
    mesh = load_mesh(out)
    quality = mesh_quality(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    assert quality["nonmanifold_edges"] == 0 and quality["manifold"]


def test_cli_adaptive_is_a_manifold(armadillo_tree, tmp_path, capsys):
    from fiedler.app.cli import main
    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.mesh.quality import mesh_quality

    tree_path, _tree = armadillo_tree
    out = tmp_path / "adaptive.off"
    capsys.readouterr()
    assert main(["adaptive", str(tree_path), "--vertices", "200", "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["closed_ball_repair"].startswith("repaired")
    mesh = load_mesh(out)
    assert mesh_quality(np.asarray(mesh.vertices), np.asarray(mesh.faces))["manifold"]


def test_unrepairable_adaptive_mesh_is_refused_with_the_count(armadillo_tree, monkeypatch):
    from fiedler.app import export
    from fiedler.core.dual import repair
    from fiedler.core.errors import FiedlerError

    _path, tree = armadillo_tree
    real = repair.repair_antichain
    monkeypatch.setattr(repair, "repair_antichain",
                        lambda tree, fp, topo, max_rounds=8: real(tree, fp, topo, max_rounds=0)._replace(topology=topo))
    with pytest.raises(FiedlerError) as caught:
        export.manifold_adaptive_mesh(tree, 200)
    message = str(caught.value)
    assert "\n" not in message and "non-manifold edges" in message and "not written" in message
    assert any(word.isdigit() and int(word) > 0 for word in message.replace("(", " ").split())
