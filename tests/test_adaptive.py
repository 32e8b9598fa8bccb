"""Feature-sensitive and quadric meshing: exact counts, valid antichains, balance, density at features."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.analysis import adaptive as A
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.shapes import rectangle, torus
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.tree import FiedlerTree, level_of


@pytest.fixture(scope="module")
def folded() -> FiedlerTree:
    """A rectangle folded along x = 2: flat everywhere but on one crease."""
    v, f = rectangle(4.0, 2.0, 40, 20)
    v[:, 2] = 0.5 * np.abs(v[:, 0] - 2.0)
    return build_tree(v, f, 9)


@pytest.fixture(scope="module")
def ring() -> FiedlerTree:
    v, f = torus(1.0, 0.35, 48, 18)
    return build_tree(v, f, 8)


def is_antichain(tree: FiedlerTree, result: A.AdaptiveResult) -> bool:
    leaves = np.asarray(tree.labels)
    patch = result.face_patch
    shift = level_of(leaves) - level_of(patch)
    if np.any(shift < 0) or np.any((leaves >> shift) != patch):
        return False
    chosen = set(result.patches.tolist())
    # No chosen patch has a chosen ancestor.
    return all((p >> s) not in chosen for p in chosen for s in range(1, int(level_of(np.array([p]))[0]) + 1))


@pytest.mark.parametrize("by", A.METHODS)
@pytest.mark.parametrize("target", [60, 150, 256])
def test_exact_count_and_antichain(ring, by, target):
    result = A.adaptive_patches(ring, target, by=by)
    assert result.n_patches == target
    assert np.array_equal(np.unique(result.face_patch), result.patches)
    assert is_antichain(ring, result)


@pytest.mark.parametrize("by", A.METHODS)
def test_balance_rule(ring, by):
    result = A.adaptive_patches(ring, 100, by=by)
    pairs = A.patch_adjacency(ring.faces, result.face_patch)
    gap = np.abs(level_of(pairs[:, 0]) - level_of(pairs[:, 1]))
    # 100 patches of this ring (256 leaves, eight levels) are reached without relaxing the rule,
    # so no two neighbours may differ by more than one level
    assert result.n_relaxed == 0
    assert gap.max() <= 1
    unbalanced = A.adaptive_patches(ring, 100, by=by, balance=False)
    assert unbalanced.n_patches == 100 and unbalanced.n_deferred == 0


def test_min_level_stops_merging(ring):
    result = A.adaptive_patches(ring, 4, min_level=5)
    assert result.levels().min() >= 5
    assert result.n_patches >= 32
    assert is_antichain(ring, result)


def test_forced_merges_reach_tiny_targets(ring):
    result = A.adaptive_patches(ring, 4)
    assert result.n_patches == 4
    assert is_antichain(ring, result)


def test_feature_measure_refines_the_crease(folded):
    result = A.adaptive_patches(folded, 120, by="feature")
    area = folded.face_areas()
    centroid_x = np.asarray(folded.vertices)[np.asarray(folded.faces)].mean(axis=1)[:, 0]
    patch_area = np.bincount(result.face_patch, weights=area)
    on_crease = np.zeros(folded.n_nodes, dtype=bool)
    on_crease[np.unique(result.face_patch[np.abs(centroid_x - 2.0) < 0.1])] = True
    crease = patch_area[result.patches[on_crease[result.patches]]]
    flat = patch_area[result.patches[~on_crease[result.patches]]]
    assert crease.size and flat.size
    assert crease.mean() < 0.5 * flat.mean()


def test_flat_regions_have_zero_keys(folded):
    feature = A.feature_keys(folded)
    quadric = A.quadric_keys(folded)
    centroid_x = np.asarray(folded.vertices)[np.asarray(folded.faces)].mean(axis=1)[:, 0]
    for level in (5, 7):
        labels = folded.labels_at(level)
        left = np.setdiff1d(np.unique(labels[centroid_x < 1.5]), np.unique(labels[centroid_x >= 1.9]))
        left = left[np.asarray(folded.node_split)[left]]
        assert left.size
        assert np.nanmax(feature[left]) < 1e-9
        assert np.nanmax(quadric[left]) < 1e-12
    crossing = np.intersect1d(np.unique(folded.labels_at(4)[centroid_x < 2.0]),
                              np.unique(folded.labels_at(4)[centroid_x > 2.0]))
    assert np.all(quadric[crossing] > 0)


def test_quadric_keys_sum_of_plane_distances(ring):
    keys = A.quadric_keys(ring)
    k = 5
    patch = ring.labels_at(level_of(np.array([k]))[0]) == k
    v, f = np.asarray(ring.vertices), np.asarray(ring.faces)[patch]
    area = ring.face_areas()[patch]
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    centre = (v[f].mean(axis=1) * area[:, None]).sum(axis=0) / area.sum()
    expected = np.sum(area * np.einsum("ij,ij->i", n, centre - v[f[:, 0]]) ** 2)
    assert keys[k] == pytest.approx(expected, rel=1e-9)


def test_errors(ring):
    with pytest.raises(FiedlerError, match="leaf patches"):
        A.adaptive_patches(ring, 10_000)
    with pytest.raises(FiedlerError, match="at least 4"):
        A.adaptive_patches(ring, 2)
    with pytest.raises(FiedlerError, match="unknown adaptive method"):
        A.adaptive_patches(ring, 50, by="curvature")


@pytest.mark.parametrize("by", A.METHODS)
def test_dual_mesh_has_target_vertices(ring, by):
    from fiedler.core.mesh.quality import mesh_quality

    dual = A.adaptive_mesh(ring, 150, by=by)
    assert dual.vertices.shape[0] == 150  # one vertex per patch, merged until 150 patches remain
    q = mesh_quality(dual.vertices, dual.faces)
    assert q["manifold"] and q["euler"] == 0
    assert q["rr_mean"] > 0.6


def test_deterministic(ring):
    a = A.adaptive_patches(ring, 90)
    b = A.adaptive_patches(ring, 90)
    assert np.array_equal(a.face_patch, b.face_patch)


def test_adaptive_on_a_shared_mesh(shared_mesh):
    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.mesh.quality import mesh_quality

    mesh = load_mesh(shared_mesh("real", "spot.obj"))
    tree = build_tree(mesh.vertices, mesh.faces, 10)
    for by in A.METHODS:
        dual = A.adaptive_mesh(tree, 500, by=by)
        q = mesh_quality(dual.vertices, dual.faces)
        assert dual.vertices.shape[0] == 500
        assert q["manifold"] and q["euler"] == mesh.euler_characteristic
        assert q["rr_mean"] > 0.75 and q["rr_good_pct"] > 90
