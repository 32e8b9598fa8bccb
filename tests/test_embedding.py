"""Patch centroids, quadric points and their all-levels versions on a tree."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.dual.embedding import (
    interpolate,
    node_centroids,
    node_moments,
    node_positions,
    node_quadrics,
    patch_centroids,
    patch_positions,
    patch_quadrics,
    quadric_error,
    quadric_points,
)
from fiedler.core.mesh import shapes
from fiedler.core.tree.builder import build_tree


@pytest.fixture(scope="module")
def tree():
    v, f = shapes.ellipsoid(1.0, 0.7, 0.5, 3)
    return build_tree(v, f, 6)


def _direct_centroids(v, f, labels):
    out = []
    for k in np.unique(labels):
        sel = f[labels == k]
        p0, p1, p2 = v[sel[:, 0]], v[sel[:, 1]], v[sel[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
        out.append((area[:, None] * (p0 + p1 + p2) / 3).sum(0) / area.sum())
    return np.array(out)


def test_alpha_zero_is_the_area_weighted_centroid(tree):
    for level in (0, 2, 5, 6):
        labels = tree.labels_at(level)
        direct = _direct_centroids(tree.vertices, tree.faces, labels)
        assert np.allclose(patch_centroids(tree.vertices, tree.faces, labels), direct, atol=1e-12, rtol=0)
        assert np.allclose(patch_positions(tree.vertices, tree.faces, labels, alpha=0.0), direct, atol=1e-12, rtol=0)


def test_all_levels_at_once_equal_the_per_level_values(tree):
    nodes = node_centroids(tree)
    quads = node_quadrics(tree)
    moments = node_moments(tree)
    assert np.allclose(moments[1, 0], tree.face_areas().sum())
    assert np.allclose(moments[:, 0], tree.node_area, atol=1e-12)
    for level in range(tree.depth + 1):
        labels = tree.labels_at(level)
        ids = np.unique(labels)
        assert np.allclose(nodes[ids], patch_centroids(tree.vertices, tree.faces, labels), atol=1e-12, rtol=0)
        assert np.allclose(quads[ids], patch_quadrics(tree.vertices, tree.faces, labels), atol=1e-12)
        for alpha in (0.5, 1.0):
            assert np.allclose(node_positions(tree, alpha)[ids],
                               patch_positions(tree.vertices, tree.faces, labels, alpha), atol=1e-10)
    missing = ~tree.node_exists
    missing[0] = True
    assert np.isnan(nodes[missing]).all()


def test_quadric_point_of_a_cube_corner_is_the_corner():
    # three unit squares meeting at (1, 1, 1), normals outwards
    v = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [1, 0, 1],
                  [0, 1, 0], [0, 1, 1], [0, 0, 1]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2], [3, 2, 5], [3, 5, 6]])
    labels = np.zeros(len(f), dtype=np.int64)
    c = patch_centroids(v, f, labels)
    q = quadric_points(patch_quadrics(v, f, labels), c)
    assert np.allclose(q, [[1.0, 1.0, 1.0]], atol=1e-12)
    assert quadric_error(patch_quadrics(v, f, labels), q) == pytest.approx(0.0, abs=1e-12)
    mid = patch_positions(v, f, labels, alpha=0.5)
    assert np.allclose(mid, 0.5 * (c + q))


def test_flat_patch_keeps_its_centroid():
    v, f = shapes.rectangle(2.0, 1.0, 5, 3)
    labels = np.zeros(len(f), dtype=np.int64)
    c = patch_centroids(v, f, labels)
    assert np.allclose(c, [[1.0, 0.5, 0.0]])
    assert np.allclose(patch_positions(v, f, labels, alpha=1.0), c, atol=1e-12)


def test_quadric_point_never_worse_than_centroid(tree):
    labels = tree.labels_at(4)
    quads = patch_quadrics(tree.vertices, tree.faces, labels)
    c = patch_centroids(tree.vertices, tree.faces, labels)
    q = quadric_points(quads, c)
    assert np.all(quadric_error(quads, q) <= quadric_error(quads, c) + 1e-12)
    assert np.all(quadric_error(quads, q) >= -1e-12)
    assert np.allclose(interpolate(c, q, 0.0), c) and np.allclose(interpolate(c, q, 1.0), q)


def test_lift_puts_cap_centroids_back_on_the_sphere():
    from fiedler.core.dual.embedding import lift_to_surface, patch_centroids
    from fiedler.core.mesh import shapes

    v, f = shapes.icosphere(5)
    c = v[f].mean(axis=1)
    patch = (np.floor(np.arctan2(c[:, 1], c[:, 0]) * 4) + 16 * np.floor(c[:, 2] * 3)).astype(np.int64)
    centroids = patch_centroids(v, f, patch)
    lifted = lift_to_surface(v, f, patch, centroids)
    before = np.abs(np.linalg.norm(centroids, axis=1) - 1.0)
    after = np.abs(np.linalg.norm(lifted, axis=1) - 1.0)
    # Disk-like patches land on the sphere; the ring-shaped ones round the poles have no
    # surface point above their centroid and keep most of their offset.
    assert np.median(after) < 0.05 * np.median(before)
    assert (after <= before + 1e-12).mean() > 0.9
