"""The library's results carry their data and its arguments are checked as the command line checks them (issue 22).

Oracles: analytic Fiedler vectors of a sphere (linear functions), areas summed independently, a linear
signal interpolated exactly, the viewer's own colour table, an independent PLY reader."""

from __future__ import annotations

import inspect
import subprocess
import sys

import numpy as np
import pytest
from meshcheck import binary_ply_elements, triangle_areas

import fiedler
from fiedler.core.mesh.shapes import icosphere, torus

LEVELS = 4


@pytest.fixture(scope="module")
def ball():
    """A sphere of 642 vertices and its 4-level tree."""
    return fiedler.build_tree(icosphere(3), levels=LEVELS, seed=1)


@pytest.fixture(scope="module")
def ring():
    return fiedler.build_tree(torus(1.0, 0.4, 40, 14), levels=6, seed=0)


# ------------------------------------------------------------------ names and errors
def test_every_error_class_is_exported_and_argument_errors_are_value_errors():
    from fiedler.core import errors

    classes = {name for name, value in vars(errors).items() if inspect.isclass(value)
               and issubclass(value, Exception) and value.__module__ == errors.__name__}
    assert classes == {"FiedlerError", "ArgumentError", "MeshError", "TreeFileError", "ExportError", "BuildCancelled"}
    for name in classes:
        assert getattr(fiedler, name) is getattr(errors, name) and name in fiedler.__all__
    assert issubclass(fiedler.ArgumentError, ValueError) and issubclass(fiedler.ArgumentError, fiedler.FiedlerError)


def test_all_names_what_the_package_gives():
    assert set(fiedler.__all__) == set(fiedler._LAZY) | {"DEFAULT_LEVELS", "__version__"}
    for name in fiedler.__all__:
        assert getattr(fiedler, name) is not None


def test_one_default_depth_for_the_library_and_the_command_line():
    from fiedler.app import cmd_common

    assert inspect.signature(fiedler.build_tree).parameters["levels"].default == fiedler.DEFAULT_LEVELS
    assert cmd_common.DEFAULT_LEVELS == fiedler.DEFAULT_LEVELS
    run = subprocess.run([sys.executable, "-m", "fiedler", "build", "--help"], capture_output=True, text=True)
    assert f"default {fiedler.DEFAULT_LEVELS}" in run.stdout


def test_the_package_is_typed():
    from pathlib import Path

    assert (Path(fiedler.__file__).parent / "py.typed").is_file()
    assert not hasattr(fiedler.Tree, "__getattr__") and not hasattr(fiedler.Mesh, "__getattr__")
    hints = inspect.get_annotations(fiedler.Tree.fiedler_vector, eval_str=True)
    assert hints["return"] is np.ndarray and hints["level"] is int


# ------------------------------------------------------------------ arguments
@pytest.mark.parametrize("levels", [2.7, "8", True, None, 3.0, np.float64(2)])
def test_levels_must_be_integers(levels):
    with pytest.raises(fiedler.ArgumentError, match="levels must be an integer"):
        fiedler.build_tree(icosphere(1), levels=levels)


@pytest.mark.parametrize("levels", [-1, 21, 10**6])
def test_levels_in_range(levels):
    with pytest.raises(fiedler.ArgumentError, match="levels must be between 0 and 20"):
        fiedler.build_tree(icosphere(1), levels=levels)


@pytest.mark.parametrize("seed", [1.7, "3", False, -1, 2**63])
def test_seeds_are_integers_in_range(seed):
    with pytest.raises(fiedler.ArgumentError, match="seed must be"):
        fiedler.build_tree(icosphere(1), levels=1, seed=seed)


def test_numpy_integers_are_integers():
    tree = fiedler.build_tree(icosphere(1), levels=np.int32(2), seed=np.uint8(3))
    assert (tree.levels, tree.seed) == (2, 3)


def test_levels_within_the_tree(ball):
    for call in (lambda: ball.uniform_mesh(99), lambda: ball.uniform_mesh(-1), lambda: ball.uniform_mesh(1),
                 lambda: ball.labels_at(LEVELS + 1), lambda: ball.input_labels(-1), lambda: ball.to_pyvista(7),
                 lambda: ball.fiedler_vector(LEVELS + 1), lambda: ball.uniform_mesh(2.0)):
        with pytest.raises(fiedler.ArgumentError):
            call()
    with pytest.raises(fiedler.ArgumentError, match="level must be between 2 and 4, not 99"):
        ball.uniform_mesh(99)


def test_vertex_counts_within_the_leaves(ball):
    leaves = np.unique(ball.labels).size
    assert leaves == 2**LEVELS
    with pytest.raises(fiedler.ArgumentError, match=f"vertices must be between 4 and {leaves}, not 1000000"):
        fiedler.decimate(ball, vertices=10**6)
    for bad in (3, 2.5, "10"):
        with pytest.raises(fiedler.ArgumentError):
            fiedler.adaptive_mesh(ball, vertices=bad)
    with pytest.raises(fiedler.ArgumentError, match="by must be one of"):
        fiedler.adaptive_mesh(ball, vertices=8, by="size")
    with pytest.raises(fiedler.ArgumentError, match="alpha must be between 0 and 1"):
        ball.uniform_mesh(3, alpha=1.5)
    assert fiedler.decimate(ball, vertices=leaves).n_vertices <= leaves


def test_nodes_exist(ball):
    for k in (0, ball.n_nodes, -3, 1.0):
        with pytest.raises(fiedler.ArgumentError):
            ball.area(k)


# ------------------------------------------------------------------ meshes
def test_mesh_from_arrays_and_its_refusals():
    V, F = icosphere(1)
    mesh = fiedler.Mesh(V, F)
    assert (mesh.n_vertices, mesh.n_faces, mesh.patch, mesh.kind, mesh.repairs) == (42, 80, None, "mesh", [])
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    tree = fiedler.build_tree(mesh, levels=2)
    assert tree.source == "fiedler.Mesh"
    with pytest.raises(fiedler.MeshError, match="outside 0 .. 41"):
        fiedler.Mesh(V, F + 1)
    with pytest.raises(fiedler.MeshError, match="patch must be"):
        fiedler.Mesh(V, F, patch=np.zeros(3, np.int64))
    with pytest.raises(fiedler.MeshError, match="vertices must be"):
        fiedler.Mesh(V[:, :2], F)


def test_build_tree_from_a_path(tmp_path, ball):
    from fiedler.core.formats.loading import save_mesh

    path = tmp_path / "ball.ply"
    save_mesh(path, *icosphere(3))
    for given in (path, str(path)):
        tree = fiedler.build_tree(given, levels=LEVELS, seed=1)
        np.testing.assert_array_equal(tree.labels, ball.labels)
        assert tree.source == str(path)
    with pytest.raises(fiedler.MeshError, match="missing.off"):
        fiedler.build_tree(tmp_path / "missing.off", levels=1)


def test_dual_mesh_patch_through_every_door(ring, tmp_path):
    mesh = ring.uniform_mesh(5)
    assert mesh.kind == "uniform" and mesh.patch_on == "vertex" and mesh.patch.shape == (mesh.n_vertices,)
    assert mesh.target == 32 and mesh.report.ok
    np.testing.assert_array_equal(mesh.patch, mesh.patch_ids)
    colours = fiedler_colours(mesh.patch)
    # PLY (read by an independent reader)
    vertex = binary_ply_elements(mesh.save(tmp_path / "u.ply").read_bytes())["vertex"]
    np.testing.assert_array_equal(vertex["patch"], mesh.patch)
    np.testing.assert_array_equal(np.stack([vertex["red"], vertex["green"], vertex["blue"]], 1), colours)
    mesh.save(tmp_path / "u.obj")  # the other formats hold the geometry only, without an error
    # pyvista
    poly = mesh.to_pyvista()
    np.testing.assert_array_equal(poly.point_data["patch"], mesh.patch)
    np.testing.assert_array_equal(poly.point_data["rgb"], colours)
    # trimesh
    trimesh = pytest.importorskip("trimesh")
    tm = mesh.to_trimesh()
    assert isinstance(tm, trimesh.Trimesh)
    np.testing.assert_array_equal(tm.vertex_attributes["patch"], mesh.patch)
    np.testing.assert_array_equal(np.asarray(tm.visual.vertex_colors)[:, :3], colours)
    # Open3D
    pytest.importorskip("open3d")
    o3d_mesh = mesh.to_open3d()
    np.testing.assert_allclose(np.asarray(o3d_mesh.vertex_colors) * 255, colours, atol=1e-6)


def fiedler_colours(labels: np.ndarray) -> np.ndarray:
    """The viewer's colour of every label (its colour table, which the window and ``fiedler render`` use)."""
    from fiedler.widgets.model.colors import node_colors

    return node_colors(int(labels.max()) + 1)[labels]


def test_tree_to_pyvista_is_the_viewers_patch_colouring(ring):
    from fiedler.widgets.model.scene import LevelScene

    scene = LevelScene(ring.core)
    for level in (0, 3, 6):
        poly = ring.to_pyvista(level)
        assert (poly.n_points, poly.n_cells) == (len(ring.vertices), len(ring.faces))
        np.testing.assert_array_equal(poly.cell_data["patch"], scene.labels(level))
        np.testing.assert_array_equal(poly.cell_data["rgb"], scene.patch_rgb(level))
        assert poly.cell_data["rgb"].dtype == np.uint8


def test_labelled_mesh_through_every_door(ring, tmp_path):
    mesh = ring.labelled_mesh(4)
    assert mesh.kind == "labelled" and mesh.patch_on == "face" and mesh.patch_ids is None
    face = binary_ply_elements(mesh.save(tmp_path / "l.ply").read_bytes())["face"]
    np.testing.assert_array_equal(face["patch"], ring.labels_at(4))
    trimesh = pytest.importorskip("trimesh")
    assert isinstance(mesh.to_trimesh(), trimesh.Trimesh)
    np.testing.assert_array_equal(mesh.to_trimesh().face_attributes["patch"], ring.labels_at(4))
    pytest.importorskip("open3d")
    np.testing.assert_array_equal(np.asarray(mesh.to_open3d().triangle_material_ids), ring.labels_at(4))


# ------------------------------------------------------------------ walking the tree
def test_children_parent_and_area(ring):
    areas = triangle_areas(ring.vertices, ring.faces)
    assert ring.children(1) == (2, 3) and ring.parent(1) is None and ring.level_of(1) == 0
    for level in range(ring.levels + 1):
        labels = ring.labels_at(level)
        for k in ring.nodes_at(level).tolist():
            assert ring.area(k) == pytest.approx(areas[labels == k].sum(), rel=1e-9)
            assert ring.level_of(k) == level
            kids = ring.children(k)
            if kids:
                assert [ring.parent(c) for c in kids] == [k, k]
                assert sum(ring.area(c) for c in kids) == pytest.approx(ring.area(k), rel=1e-9)
            else:
                assert level == ring.levels or not ring.node_split[k]


def test_input_labels_hold_most_of_each_input_triangle(ring):
    areas = triangle_areas(ring.vertices, ring.faces)
    origin = ring.face_origin
    for level in (1, 4):
        labels = ring.labels_at(level)
        got = ring.input_labels(level)
        assert got.shape == (len(ring.input_faces),)
        for t in range(0, len(ring.input_faces), 37):
            pieces = origin == t
            share = {k: areas[pieces & (labels == k)].sum() for k in np.unique(labels[pieces])}
            assert got[t] == min(share, key=lambda k: (-share[k], k))


# ------------------------------------------------------------------ the Fiedler vector
def test_fiedler_vector_of_a_sphere_is_linear_and_signed_by_the_children():
    """On a sphere the Fiedler eigenspace is the linear functions (spherical harmonics of degree 1);
    on a hemisphere with a free boundary the first non-constant Neumann eigenfunctions are too."""
    tree = fiedler.build_tree(icosphere(4), levels=2, seed=0)
    for level in (0, 1):
        f = tree.fiedler_vector(level)
        assert f.shape == (len(tree.vertices),) and np.all(np.isfinite(f))
        assert np.nanmax(np.abs(f)) == pytest.approx(1.0)
        below = tree.labels_at(level + 1)
        for k in tree.nodes_at(level).tolist():
            corners = np.unique(tree.faces[tree.labels_at(level) == k])
            own = corners[np.isin(corners, tree.faces[tree.labels_at(level) != k], invert=True)]
            P = np.c_[tree.vertices[own], np.ones(own.size)]
            fit, *_ = np.linalg.lstsq(P, f[own], rcond=None)
            residual = f[own] - P @ fit
            assert np.sqrt(np.mean(residual**2)) < 0.02 * np.std(f[own]), (level, k)
            # the child 2k lies on the negative side
            mean_of = {c: f[np.unique(tree.faces[below == c])].mean() for c in (2 * k, 2 * k + 1)}
            assert mean_of[2 * k] < 0 < mean_of[2 * k + 1]
    assert np.all(np.isnan(tree.fiedler_vector(2)))  # nothing is split below the last level


# ------------------------------------------------------------------ Haar signals on the input
def test_haar_of_a_linear_input_vertex_signal_is_exact_on_the_refined_mesh(ring):
    """A linear function of position, given at the input vertices, is interpolated linearly within each
    input triangle, so it equals the same function at every refined vertex: the same coefficients."""
    a = np.array([0.3, -1.2, 2.0])
    at_input = ring.input_vertices @ a
    at_refined = ring.vertices @ a
    ours = fiedler.haar(ring, at_input, where="input_vertices")
    exact = fiedler.haar(ring, at_refined, where="vertices")
    np.testing.assert_allclose(ours.scaling, exact.scaling, atol=1e-9)
    np.testing.assert_allclose(ours.detail, exact.detail, atol=1e-9)
    auto = fiedler.haar(ring, at_input)  # told apart by its length
    np.testing.assert_array_equal(auto.scaling, ours.scaling)


def test_haar_of_an_input_face_signal_holds_on_its_pieces(ring):
    values = np.arange(len(ring.input_faces), dtype=np.float64) % 7
    ours = fiedler.haar(ring, values)
    input_areas = triangle_areas(ring.input_vertices, ring.input_faces)
    # the root's scaling coefficient is the area-weighted mean over the input triangles
    assert ours.scaling[1] == pytest.approx(np.sum(values * input_areas) / input_areas.sum(), rel=1e-9)
    constant = fiedler.haar(ring, np.ones(len(ring.input_faces)), where="input_faces")
    assert np.nanmax(np.abs(constant.detail)) < 1e-12


def test_haar_refuses_signals_that_fit_nothing(ring):
    with pytest.raises(fiedler.ArgumentError, match="fits none"):
        fiedler.haar(ring, np.zeros(5))
    with pytest.raises(fiedler.ArgumentError, match="needs"):
        fiedler.haar(ring, np.zeros(len(ring.input_faces)), where="vertices")
    with pytest.raises(fiedler.ArgumentError, match="NaN"):
        fiedler.haar(ring, np.full(len(ring.faces), np.nan))
