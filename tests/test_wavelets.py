"""Haar analysis on the tree: perfect reconstruction, constants, patch means, features."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.analysis import wavelets as W
from fiedler.core.mesh.shapes import ellipsoid, icosphere
from fiedler.core.tree.tree import FiedlerTree, level_of


def bisection_tree(vertices: np.ndarray, faces: np.ndarray, levels: int, min_faces: int = 1,
                   fraction: float = 0.5) -> FiedlerTree:
    """Stand-in tree: recursive median bisection of triangle centroids along the widest axis.

    The first child gets ``fraction`` of the triangles; nodes with fewer than
    ``2 * min_faces`` triangles stay leaves (branches that end early).
    """
    centroids = vertices[faces].mean(axis=1)
    labels = np.ones(faces.shape[0], dtype=np.int64)
    n_nodes = 2 ** (levels + 1)
    split = np.zeros(n_nodes, dtype=bool)
    for _ in range(levels):
        new = labels.copy()
        for k in np.unique(labels):
            if level_of(np.array([k]))[0] >= levels:
                continue
            idx = np.flatnonzero(labels == k)
            if idx.size < 2 * min_faces:
                continue
            pts = centroids[idx]
            axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
            order = idx[np.argsort(pts[:, axis], kind="stable")]
            half = int(order.size * fraction)
            new[order[:half]] = 2 * k
            new[order[half:]] = 2 * k + 1
            split[k] = True
        labels = new
    v, f = vertices, faces
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    node_area = np.bincount(labels, weights=areas, minlength=n_nodes)
    for level in range(levels - 1, -1, -1):
        for k in range(1 << level, 1 << (level + 1)):
            if split[k]:
                node_area[k] = node_area[2 * k] + node_area[2 * k + 1]
    return FiedlerTree(
        vertices=v, faces=f, labels=labels, input_faces=f, levels=levels, node_area=node_area,
        node_eigenvalue=np.full(n_nodes, np.nan), node_nodal_length=np.zeros(n_nodes), node_split=split,
        node_split_kind=split.astype(np.int8), node_reason=np.zeros(n_nodes, dtype=np.int8),
        level_seconds=np.zeros(levels), n_input_vertices=v.shape[0], source="bisection",
    )


@pytest.fixture
def tree() -> FiedlerTree:
    v, f = ellipsoid(2.0, 1.0, 0.6, subdivisions=3)
    return bisection_tree(v, f, levels=6)


@pytest.fixture
def ragged_tree() -> FiedlerTree:
    """Leaves at several depths: branches end when a patch has fewer than 10 triangles."""
    v, f = icosphere(2)
    return bisection_tree(v, f, levels=7, min_faces=4, fraction=0.4)


def direct_mean(tree: FiedlerTree, face_values: np.ndarray, level: int) -> dict[int, np.ndarray]:
    areas = tree.face_areas()
    labels = tree.labels_at(level)
    return {int(k): np.average(face_values[labels == k], axis=0, weights=areas[labels == k])
            for k in np.unique(labels)}


def test_ragged_tree_has_early_leaves(ragged_tree):
    depths = level_of(np.unique(ragged_tree.labels))
    assert depths.min() < depths.max()


@pytest.mark.parametrize("fixture", ["tree", "ragged_tree"])
def test_synthesis_returns_leaf_coefficients(fixture, request, rng):
    tree = request.getfixturevalue(fixture)
    for shape in [(tree.faces.shape[0],), (tree.faces.shape[0], 3), (tree.vertices.shape[0], 2)]:
        signal = rng.normal(size=shape)
        c = W.haar_analysis(tree, signal)
        back = W.haar_synthesis(c)
        leaves = np.unique(tree.labels)
        np.testing.assert_allclose(back[leaves], c.scaling[leaves], rtol=0, atol=1e-12)
        assert np.all(np.isnan(back[~c.exists]))


@pytest.mark.parametrize("fixture", ["tree", "ragged_tree"])
def test_scaling_is_patch_mean_at_every_level(fixture, request, rng):
    tree = request.getfixturevalue(fixture)
    signal = rng.normal(size=(tree.faces.shape[0], 3))
    c = W.haar_analysis(tree, signal)
    for level in range(0, tree.levels + 1):
        for k, mean in direct_mean(tree, signal, level).items():
            np.testing.assert_allclose(c.scaling[k], mean, rtol=0, atol=1e-12)


def test_vertex_signal_integrates_linearly(tree, rng):
    values = rng.normal(size=tree.vertices.shape[0])
    c = W.haar_analysis(tree, values, where="vertices")
    face_means = values[tree.faces].mean(axis=1)
    for k, mean in direct_mean(tree, face_means, 2).items():
        assert c.scaling[k] == pytest.approx(mean, abs=1e-12)


def test_root_of_positions_is_centre_of_mass(tree):
    c = W.position_analysis(tree)
    areas = tree.face_areas()
    centroid = (tree.vertices[tree.faces].mean(axis=1) * areas[:, None]).sum(axis=0) / areas.sum()
    np.testing.assert_allclose(c.scaling[1], centroid, atol=1e-12)


def test_constant_has_zero_details(ragged_tree):
    c = W.haar_analysis(ragged_tree, np.full((ragged_tree.faces.shape[0], 3), 2.5))
    assert np.nanmax(np.abs(c.detail)) < 1e-12
    np.testing.assert_allclose(c.scaling[c.exists], 2.5, atol=1e-12)


def test_detail_layout(ragged_tree, rng):
    c = W.haar_analysis(ragged_tree, rng.normal(size=ragged_tree.faces.shape[0]))
    leaves = np.unique(ragged_tree.labels)
    assert np.all(np.isnan(c.detail[leaves]))
    assert np.all(np.isfinite(c.detail[c.split]))
    assert not np.any(c.split[leaves])
    k = np.flatnonzero(c.split)
    np.testing.assert_allclose(c.detail[k], c.scaling[2 * k] - c.scaling[2 * k + 1], atol=1e-15)
    np.testing.assert_allclose(c.area[k], c.area[2 * k] + c.area[2 * k + 1], rtol=1e-14)
    np.testing.assert_allclose(c.area[1], ragged_tree.face_areas().sum(), rtol=1e-12)


def test_partial_reconstruction_is_level_mean(tree, rng):
    signal = rng.normal(size=(tree.faces.shape[0], 3))
    c = W.haar_analysis(tree, signal)
    for level in (0, 2, 4, tree.levels):
        per_face = W.smoothed(tree, c, level)
        labels = tree.labels_at(level)
        for k, mean in direct_mean(tree, signal, level).items():
            np.testing.assert_allclose(per_face[labels == k], np.broadcast_to(mean, (np.sum(labels == k), 3)),
                                       atol=1e-12)


def test_feature_measure_of_sphere_normals():
    v, f = icosphere(4)
    tree = bisection_tree(v, f, levels=3)
    c = W.normal_analysis(tree)
    feature = W.feature_measure(c)
    assert feature.shape == (tree.n_nodes,)
    assert np.all(np.isnan(feature[~c.split]))
    assert np.all(feature[c.split] >= 0)
    # Two hemispheres of the unit sphere: the mean normals are +-(1/2) e, the detail is e.
    assert feature[1] == pytest.approx(1.0, abs=0.02)


def test_flat_surface_has_no_normal_features():
    from fiedler.core.mesh.shapes import rectangle
    v, f = rectangle(2.0, 1.0, 12, 8)
    tree = bisection_tree(v, f, levels=4)
    feature = W.feature_measure(W.normal_analysis(tree))
    assert np.nanmax(feature) < 1e-12


def test_smoothed_normals_and_positions(tree):
    n = W.smoothed_normals(tree, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.unique(n.round(12), axis=0).shape[0] == np.unique(tree.labels_at(3)).size
    p_full = W.smoothed_positions(tree, tree.levels)
    p0 = W.smoothed_positions(tree, 0)
    assert np.allclose(p0, p0[0])
    # At the finest level, positions are the leaf centres of mass: inside the bounding box.
    assert np.all(p_full <= tree.vertices.max(axis=0) + 1e-12)
    vertex = W.faces_to_vertices(tree, n)
    assert vertex.shape == (tree.vertices.shape[0], 3)


def test_bad_signal_length(tree):
    from fiedler.core.errors import FiedlerError
    with pytest.raises(FiedlerError, match="matches neither"):
        W.haar_analysis(tree, np.zeros(7))


def test_real_tree_reconstruction_and_areas(rng):
    from fiedler.core.mesh.shapes import torus
    from fiedler.core.tree.builder import build_tree

    tree = build_tree(*torus(1.0, 0.35, 40, 16), 7)
    structure = W.patch_structure(tree)
    exists = np.asarray(tree.node_exists)
    assert np.array_equal(structure.exists, exists)
    np.testing.assert_allclose(structure.area, tree.node_area, rtol=1e-10, atol=1e-15)
    signal = rng.normal(size=(tree.vertices.shape[0], 3))
    c = W.haar_analysis(tree, signal, structure=structure)
    leaves = np.unique(tree.labels)
    np.testing.assert_allclose(W.haar_synthesis(c)[leaves], c.scaling[leaves], atol=1e-12)
    for k, mean in direct_mean(tree, signal[tree.faces].mean(axis=1), 4).items():
        np.testing.assert_allclose(c.scaling[k], mean, atol=1e-12)
