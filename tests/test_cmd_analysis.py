"""The ``adaptive``, ``wavelets``, ``noise`` and ``compare`` sub-commands."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fiedler.app.cli import main
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh.shapes import ellipsoid, torus


@pytest.fixture
def ring_path(tmp_path):
    path = tmp_path / "ring.off"
    save_mesh(path, *torus(1.0, 0.35, 40, 16))
    return path


@pytest.fixture
def egg_path(tmp_path):
    path = tmp_path / "egg.ply"
    save_mesh(path, *ellipsoid(3.0, 1.7, 1.0, subdivisions=3))
    return path


def test_noise_command(ring_path, tmp_path, capsys):
    out = tmp_path / "noisy.obj"
    assert main(["noise", str(ring_path), "--amount", "0.4", "--seed", "7", "-o", str(out)]) == 0
    clean, noisy = load_mesh(ring_path), load_mesh(out)
    assert np.array_equal(clean.faces, noisy.faces)
    assert not np.allclose(clean.vertices, noisy.vertices)
    again = tmp_path / "again.obj"
    assert main(["noise", str(ring_path), "--amount", "0.4", "--seed", "7", "--region", "all", "-o", str(again)]) == 0
    assert np.array_equal(load_mesh(again).vertices, noisy.vertices)
    assert "vertices moved" in capsys.readouterr().out


def test_adaptive_from_mesh(ring_path, tmp_path, capsys):
    out = tmp_path / "adaptive.ply"
    code = main(["adaptive", str(ring_path), "--vertices", "120", "--levels", "8", "-o", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["V"] == 120 and summary["target"] == 120
    assert summary["manifold"]
    mesh = load_mesh(out)
    assert mesh.vertices.shape[0] == 120


def test_adaptive_from_tree_file(ring_path, tmp_path, capsys):
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree

    tree_path = tmp_path / "ring.npz"
    save_tree(tree_path, build_tree(*torus(1.0, 0.35, 40, 16), 7))
    out = tmp_path / "q.off"
    assert main(["adaptive", str(tree_path), "--vertices", "64", "--by", "quadric", "-o", str(out)]) == 0
    assert "64 vertices" in capsys.readouterr().out
    assert load_mesh(out).vertices.shape[0] == 64


def test_wavelets_command(ring_path, tmp_path):
    out = tmp_path / "w.npz"
    args = ["wavelets", str(ring_path), "--levels", "5", "--signal", "normals", "--level", "3", "-o", str(out)]
    assert main(args) == 0
    with np.load(out) as data:
        assert str(data["signal"]) == "normals"
        assert data["scaling"].shape == (64, 3) and data["detail"].shape == (64, 3)
        assert data["feature"].shape == (64,)
        split = data["split"]
        np.testing.assert_allclose(data["feature"][split], np.linalg.norm(data["detail"][split], axis=1))
        assert int(data["level"]) == 3
        np.testing.assert_allclose(np.linalg.norm(data["smoothed_faces"], axis=1), 1.0, atol=1e-12)
    out2 = tmp_path / "p.npz"
    assert main(["wavelets", str(ring_path), "--levels", "4", "--signal", "positions", "-o", str(out2)]) == 0
    with np.load(out2) as data:
        np.testing.assert_allclose(data["scaling"][1], 0.0, atol=1e-9)  # the torus is centred
        assert "smoothed_faces" not in data


def test_compare_command(egg_path, tmp_path, capsys):
    from fiedler.core.dual.relax import second_meshing

    clean = load_mesh(egg_path)
    other = tmp_path / "egg2.ply"
    save_mesh(other, *second_meshing(clean.vertices, clean.faces, "refine", seed=2))
    assert main(["compare", str(egg_path), str(other), "--levels", "4", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [r["level"] for r in report["per_level"]] == [1, 2, 3, 4]
    assert all(r["matched"] > 0.9 for r in report["per_level"])
    assert report["quality"]["a"]["fiedler_vertices"] == 16
    assert main(["compare", str(egg_path), str(other), "--levels", "2"]) == 0
    assert "| level |" in capsys.readouterr().out


def test_compare_with_a_remesh(egg_path, capsys):
    assert main(["compare", str(egg_path), "--remesh", "relax", "--levels", "3", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert "relax remesh" in report["mesh_b"]
    assert all(r["matched"] > 0.9 for r in report["per_level"])
    assert main(["compare", str(egg_path), "--levels", "3"]) == 2
    assert "MESH_B or --remesh" in capsys.readouterr().err


def test_errors_are_one_line(ring_path, tmp_path, capsys):
    assert main(["noise", str(tmp_path / "missing.obj"), "--amount", "0.1", "-o", str(tmp_path / "x.obj")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("fiedler noise: error:") and err.count("\n") == 1
    assert main(["noise", str(ring_path), "--amount", "-1", "-o", str(tmp_path / "x.obj")]) == 2
    assert "amount" in capsys.readouterr().err
    code = main(["adaptive", str(ring_path), "--vertices", "5000", "--levels", "4", "-o", str(tmp_path / "a.ply")])
    assert code == 2 and "leaf patches" in capsys.readouterr().err  # impossible before any work: usage (issue 23)
    code = main(["wavelets", str(ring_path), "--levels", "3", "-o", str(tmp_path / "nofolder" / "w.npz")])
    assert code == 1 and "does not exist" in capsys.readouterr().err
    code = main(["wavelets", str(ring_path), "--levels", "3", "-o", str(tmp_path / "w.txt")])
    assert code == 2 and ".npz" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.tmp"))
