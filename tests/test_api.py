"""The public API (``import fiedler``): the README's example runs, every kind of input mesh gives
the same tree as its file, bad input gives load_mesh's error, and nothing heavy is imported early."""

from __future__ import annotations

import re
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import fiedler
from fiedler.core.formats.loading import load_mesh as core_load_mesh
from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh.shapes import icosphere, torus

README = Path(__file__).resolve().parents[1] / "README.md"
LEVELS = 4


def readme_library_example() -> str:
    """The python block of the README's "As a library" section."""
    text = README.read_text()
    section = text[text.index("## As a library"):]
    section = section[:section.index("\n## ", 1)]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "the 'As a library' section should hold one python example"
    return blocks[0]


def test_readme_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(readme_library_example(), str(README), "exec"), {"__name__": "readme_example"})
    assert (tmp_path / "sample-tree.npz").is_file()
    saved = core_load_mesh(tmp_path / "sample-64.ply")
    assert saved.vertices.shape == (64, 3)
    assert "(64, 3)" in capsys.readouterr().out


def test_import_is_light_and_libraries_load_only_when_passed():
    code = """
import sys
import fiedler
heavy = ("numpy", "scipy", "qtpy", "PySide6", "pyvista", "vtkmodules", "open3d", "trimesh")
print(",".join(m for m in heavy if m in sys.modules))
from fiedler.core.mesh.shapes import icosphere
tree = fiedler.build_tree(icosphere(1), levels=2)
mesh = tree.uniform_mesh(2)
mesh.vertices, mesh.faces
print(",".join(m for m in heavy[2:] if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split("\n")[:2] == ["", ""], out


@pytest.fixture(scope="module")
def ball(tmp_path_factory):
    """A small sphere as a file and its tree built through load_mesh."""
    path = tmp_path_factory.mktemp("api") / "ball.off"
    save_mesh(path, *icosphere(2))
    mesh = fiedler.load_mesh(path)
    return path, mesh, fiedler.build_tree(mesh, levels=LEVELS, seed=3)


def _same_tree(a, b) -> None:
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(a.labels, b.labels)


def test_pair_gives_the_same_tree(ball):
    _, mesh, tree = ball
    _same_tree(fiedler.build_tree((mesh.vertices, mesh.faces), levels=LEVELS, seed=3), tree)
    _same_tree(fiedler.build_tree([mesh.vertices.tolist(), mesh.faces.tolist()], levels=LEVELS, seed=3), tree)


def test_pyvista_polydata_gives_the_same_tree(ball):
    pv = pytest.importorskip("pyvista")
    _, mesh, tree = ball
    poly = pv.PolyData.from_regular_faces(mesh.vertices, mesh.faces)
    built = fiedler.build_tree(poly, levels=LEVELS, seed=3)
    _same_tree(built, tree)
    assert built.source == "pyvista.PolyData"
    _same_tree(fiedler.build_tree(mesh.to_pyvista(), levels=LEVELS, seed=3), tree)


def test_pyvista_polydata_of_quads_is_refused():
    pv = pytest.importorskip("pyvista")
    with pytest.raises(fiedler.MeshError, match="not triangles"):
        fiedler.build_tree(pv.Plane(i_resolution=3, j_resolution=3), levels=2)


def test_open3d_mesh_gives_the_same_tree(ball):
    pytest.importorskip("open3d")
    _, mesh, tree = ball
    built = fiedler.build_tree(mesh.to_open3d(), levels=LEVELS, seed=3)
    _same_tree(built, tree)
    assert built.source == "open3d TriangleMesh"


def test_trimesh_gives_the_same_tree(ball):
    trimesh = pytest.importorskip("trimesh")
    _, mesh, tree = ball
    _same_tree(fiedler.build_tree(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False),
                                  levels=LEVELS, seed=3), tree)
    _same_tree(fiedler.build_tree(mesh.to_trimesh(), levels=LEVELS, seed=3), tree)


def test_trimesh_recognised_by_its_module_without_importing_it(ball):
    """trimesh may not be installed: a class whose module is trimesh's stands in for it."""
    _, mesh, tree = ball
    stand_in = type("Trimesh", (), {"__module__": "trimesh.base"})()
    stand_in.vertices, stand_in.faces = mesh.vertices, mesh.faces
    built = fiedler.build_tree(stand_in, levels=LEVELS, seed=3)
    _same_tree(built, tree)
    assert built.source == "trimesh.Trimesh"


def test_non_manifold_pair_gives_the_error_of_load_mesh(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=np.float64)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]], dtype=np.int64)  # edge 0-1 in three triangles
    path = tmp_path / "fin.off"
    save_mesh(path, V, F)
    with pytest.raises(fiedler.MeshError) as from_file:
        fiedler.load_mesh(path)
    with pytest.raises(fiedler.MeshError) as from_pair:
        fiedler.build_tree((V, F), levels=2)
    assert "non-manifold" in from_pair.value.problem
    assert from_pair.value.problem == from_file.value.problem
    assert str(from_pair.value) == f"(vertices, faces): {from_file.value.problem}"
    assert "\n" not in str(from_pair.value)


def test_repairs_are_those_of_load_mesh(tmp_path):
    V, F = icosphere(1)
    F = np.concatenate([F, F[:2]])  # two duplicated faces
    path = tmp_path / "dup.off"
    save_mesh(path, V, F)
    checked = fiedler.api.checked_mesh((V, F))
    loaded = fiedler.load_mesh(path)
    assert checked.repairs == loaded.repairs and checked.repairs
    np.testing.assert_array_equal(checked.faces, loaded.faces)


@pytest.mark.parametrize("bad, match", [
    (((np.zeros((3, 2)), np.zeros((1, 3), np.int64))), "vertices must be an"),
    (((np.zeros((3, 3)), np.zeros((1, 3)))), "faces must be an"),
    (((np.zeros((3, 3)), np.zeros((0, 3), np.int64))), "no faces"),
])
def test_bad_arrays_are_one_line_mesh_errors(bad, match):
    with pytest.raises(fiedler.MeshError, match=match):
        fiedler.build_tree(bad, levels=1)


def test_unknown_input_is_a_type_error():
    with pytest.raises(TypeError, match="build_tree takes"):
        fiedler.build_tree(types.SimpleNamespace(points=[]), levels=1)


def test_tree_round_trip_and_meshes(ball, tmp_path):
    _, _, tree = ball
    path = tree.save(tmp_path / "ball.npz")
    again = fiedler.load_tree(path)
    _same_tree(again, tree)
    assert isinstance(again, fiedler.Tree) and again.levels == LEVELS
    uniform = again.uniform_mesh(3)
    assert uniform.kind == "uniform" and uniform.vertices.shape == (8, 3) and uniform.faces.shape[1] == 3
    for mesh in (uniform, fiedler.decimate(tree, vertices=10), fiedler.adaptive_mesh(tree, vertices=10)):
        assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
        assert mesh.patch_ids.shape == (mesh.n_vertices,)
        out = mesh.save(tmp_path / f"{mesh.kind}.ply")
        back = core_load_mesh(out)
        assert back.vertices.shape == mesh.vertices.shape and back.faces.shape == mesh.faces.shape
        poly = mesh.to_pyvista()
        assert (poly.n_points, poly.n_cells) == (mesh.n_vertices, mesh.n_faces)
        o3d_mesh = mesh.to_open3d()
        np.testing.assert_array_equal(np.asarray(o3d_mesh.triangles), mesh.faces)


def test_save_is_atomic(ball, tmp_path):
    """A failed write leaves no partial file (and names the target)."""
    _, _, tree = ball
    mesh = tree.uniform_mesh(2)
    with pytest.raises(fiedler.FiedlerError, match="no-such-folder"):
        mesh.save(tmp_path / "no-such-folder" / "out.ply")
    with pytest.raises(fiedler.FiedlerError, match="unknown mesh format"):
        mesh.save(tmp_path / "out.xyz")
    assert list(tmp_path.iterdir()) == []


def test_haar_of_named_and_array_signals(ball):
    _, _, tree = ball
    normals = fiedler.haar(tree, "normals")
    assert normals.detail.shape == (tree.n_nodes, 3)
    assert fiedler.haar(tree, "positions").detail.shape == (tree.n_nodes, 3)
    area = fiedler.haar(tree.core, np.ones(tree.faces.shape[0]))
    assert np.nanmax(np.abs(area.detail)) < 1e-12  # a constant has no detail
    with pytest.raises(ValueError, match="signal must be"):
        fiedler.haar(tree, "curvature")


def test_genus_of_a_torus_kept(tmp_path):
    tree = fiedler.build_tree(torus(n_major=32, n_minor=12), levels=6)
    mesh = tree.uniform_mesh(6)
    assert mesh.n_vertices - mesh.to_pyvista().extract_all_edges().n_cells + mesh.n_faces == 0


def test_huge_coordinates_in_arrays_get_the_same_refusal_as_in_a_file(tmp_path):
    v, f = icosphere(1)
    v = v.copy()
    v[0, 0] = 1e200
    path = tmp_path / "huge.off"
    save_mesh(path, v, f)
    with pytest.raises(fiedler.MeshError) as from_file:
        fiedler.load_mesh(path)
    with pytest.raises(fiedler.MeshError) as from_arrays:
        fiedler.build_tree((v, f), levels=2)
    assert from_arrays.value.problem == from_file.value.problem
    assert "coordinates range from" in from_arrays.value.problem
