"""Mesh independence and noise robustness measurements."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.analysis.noise import mean_edge_length
from fiedler.core.dual import relax
from fiedler.core.errors import FiedlerError
from fiedler.core.evaluation import child_order, independence, robustness
from fiedler.core.mesh import geometry
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.mesh.shapes import ellipsoid, icosphere, rectangle, torus
from fiedler.core.tree.builder import build_tree


@pytest.fixture(scope="module")
def ring():
    return torus(1.0, 0.4, 40, 16)


@pytest.fixture(scope="module")
def ring_tree(ring):
    return build_tree(*ring, 6)


def delaunay_violations(v: np.ndarray, f: np.ndarray) -> int:
    a, b, c = f.ravel(), f[:, [1, 2, 0]].ravel(), f[:, [2, 0, 1]].ravel()
    nv = v.shape[0]
    key = a * nv + b
    order = np.argsort(key)
    pos = np.searchsorted(key[order], b * nv + a)
    pos = np.minimum(pos, key.size - 1)
    twin = np.where(key[order][pos] == b * nv + a, order[pos], -1)
    inner = np.flatnonzero((twin >= 0) & (a < b))
    angle = (relax._angle(v[c[inner]], v[a[inner]], v[b[inner]])
             + relax._angle(v[c[twin[inner]]], v[b[inner]], v[a[inner]]))
    return int(np.count_nonzero(angle > np.pi + 1e-9))


def test_agreements_forgive_swapped_siblings(rng):
    area = rng.random(400) + 0.1
    leaf_a = 8 + rng.integers(0, 8, size=400)          # level 3
    swapped = leaf_a ^ 1                                 # every sibling pair swapped
    assert independence.direct_agreement(leaf_a, leaf_a, area) == pytest.approx(1.0)
    assert independence.direct_agreement(leaf_a, swapped, area) == 0.0
    assert independence.matched_agreement(leaf_a, swapped, area) == pytest.approx(1.0)
    hier = independence.hierarchical_agreement(leaf_a, swapped, area, 3)
    np.testing.assert_allclose(hier, 1.0)
    # Swapping whole subtrees at level 1 only is also forgiven top-down.
    swap_top = leaf_a ^ 4
    np.testing.assert_allclose(independence.hierarchical_agreement(leaf_a, swap_top, area, 3), 1.0)
    assert independence.direct_agreement(leaf_a >> 2, swap_top >> 2, area) == 0.0


def test_matched_is_one_to_one():
    area = np.ones(4)
    a = np.array([2, 2, 3, 3])
    b = np.array([2, 2, 2, 2])  # B has one patch covering both of A's
    assert independence.matched_agreement(a, b, area) == pytest.approx(0.5)


def test_closest_triangles_of_centroids(ring):
    v, f = ring
    tri, closest = geometry.closest_triangles(v[f].mean(axis=1), v, f)
    assert np.array_equal(tri, np.arange(f.shape[0]))
    np.testing.assert_allclose(closest, v[f].mean(axis=1), atol=1e-6)


def test_tree_agrees_with_itself(ring_tree):
    rows = independence.mesh_independence(ring_tree, ring_tree, [1, 3, 6])
    for row in rows:
        for name in ("direct", "matched", "hierarchical"):
            assert row[name] == pytest.approx(1.0)


def test_second_meshing_refine(ring):
    v, f = ring
    v2, f2 = relax.second_meshing(v, f, mode="refine", seed=5)
    assert v2.shape[0] == pytest.approx(v.shape[0] + f.shape[0] / 2, rel=0.1)
    q = mesh_quality(v2, f2)
    assert q["manifold"] and q["euler"] == 0 and q["components"] == 1
    assert np.array_equal(v2[: v.shape[0]], v)
    d = robustness.surface_distance(v2, f2, v, f, n_samples=20_000)
    assert d["hausdorff"] < 0.05 * mean_edge_length(v, f)


def test_independence_of_two_meshings():
    # Distinct semi-axes: no symmetric eigenvalue multiplicity (a torus of revolution has one).
    v, f = ellipsoid(3.0, 1.7, 1.0, subdivisions=3)
    v2, f2 = relax.second_meshing(v, f, mode="refine", seed=5)
    tree, tree2 = build_tree(v, f, 5), build_tree(v2, f2, 5)
    rows = {r["level"]: r for r in independence.mesh_independence(tree, tree2)}
    assert set(rows) == {1, 2, 3, 4, 5}
    for level, row in rows.items():
        assert row["matched"] > 0.95
        assert row["hierarchical"] > 0.95
        assert row["matched"] >= row["direct"] - 1e-12
        assert row["patches_a"] == row["patches_b"] == 2 ** level


def test_second_meshing_coarsen(ring):
    v, f = ring
    v2, f2 = relax.second_meshing(v, f, mode="coarsen", seed=1)
    # a closed torus has F = 2 V (Euler 0) and every collapse takes one vertex and two triangles,
    # so the triangle target 2 (V / 2) is exactly V / 2 vertices
    assert v2.shape[0] == v.shape[0] // 2
    assert mesh_quality(v2, f2)["manifold"]


def test_second_meshing_relax(ring):
    v, f = ring
    v2, f2 = relax.second_meshing(v, f, mode="relax", seed=1)
    assert v2.shape[0] == v.shape[0] // 2  # "coarsen" (exact on a torus, above), then vertices moved only
    q = mesh_quality(v2, f2)
    assert q["manifold"] and q["euler"] == 0
    assert q["rr_mean"] > mesh_quality(*relax.second_meshing(v, f, mode="coarsen", seed=1))["rr_mean"]
    closest = geometry.closest_triangles(v2, v, f)[1]
    np.testing.assert_allclose(v2, closest, atol=1e-6)  # every vertex on the input surface
    with pytest.raises(FiedlerError, match="remeshing mode"):
        relax.second_meshing(v, f, mode="loop")


def test_flips_make_a_flat_mesh_delaunay(rng):
    v, f = rectangle(1.0, 1.0, 14, 14)
    interior = (v[:, 0] > 0) & (v[:, 0] < 1) & (v[:, 1] > 0) & (v[:, 1] < 1)
    v[interior, :2] += rng.uniform(-0.03, 0.03, size=(int(interior.sum()), 2))
    before = delaunay_violations(v, f)
    f2, flips = relax.delaunay_flips(v, f, seed=0, max_rounds=200)
    assert before > 0 and flips >= before
    assert delaunay_violations(v, f2) == 0
    q = mesh_quality(v, f2)
    assert q["manifold"] and q["euler"] == 1
    normals = np.cross(v[f2[:, 1]] - v[f2[:, 0]], v[f2[:, 2]] - v[f2[:, 0]])
    assert np.all(normals[:, 2] > 0)


def test_surface_distance_of_a_scaled_sphere():
    v, f = icosphere(3)
    # Exact bounds: the mesh is a convex polyhedron P (vertices on the unit sphere) and the other
    # is 1.01 P. A point 1.01 q (q on a face t of P) is at most |1.01 q - q| <= 0.01 from P, and at
    # least its distance to t's plane, 0.01 d_t (d_t = that plane's distance to the centre); a
    # point q of P is inside 1.01 P, at least min_s (1.01 d_s - q . n_s) >= 0.01 min d from its
    # boundary and at most 0.01 from 1.01 q. Open3D's closest points are single precision:
    # query and answer rounded to float32 (half an ulp of coordinates below 1.01 each), four ulps in all.
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    d_min = np.min(np.einsum("ij,ij->i", n / np.linalg.norm(n, axis=1, keepdims=True), a))
    ulps = 4 * np.finfo(np.float32).eps
    d = robustness.surface_distance(v * 1.01, f, v, f, n_samples=20_000)
    assert 0.01 * d_min - ulps <= d["mean"] and max(d["max"], d["max_back"], d["hausdorff"]) <= 0.01 + ulps
    same = robustness.surface_distance(v, f, v, f, n_samples=5_000)
    assert same["hausdorff"] <= ulps


def test_qem_simplify_hits_the_count():
    v, f = icosphere(4)
    qv, qf = relax.qem_simplify(v, f, 500)
    assert abs(qv.shape[0] - 500) <= 0.005 * 500  # where its correction steps stop: within 0.5 %
    assert qf.shape[0] == 2 * qv.shape[0] - 4


def test_roughness_grows_with_noise():
    from fiedler.core.analysis.noise import add_noise

    v, f = icosphere(4)
    smooth = robustness.normal_roughness(v, f)
    # independent reference: the normal of a triangle inscribed in the unit sphere points at its
    # circumcentre, so the mean angle between neighbours' normals is the mean angle between
    # the circumcentres of triangles sharing an edge
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    centre = np.cross(b - a, c - a)
    centre /= np.linalg.norm(centre, axis=1, keepdims=True)
    edge_faces: dict = {}
    for k, face in enumerate(f.tolist()):
        for i in range(3):
            edge_faces.setdefault(frozenset((face[i], face[(i + 1) % 3])), []).append(k)
    pairs = np.array(list(edge_faces.values()))
    cos = np.clip(np.einsum("ij,ij->i", centre[pairs[:, 0]], centre[pairs[:, 1]]), -1, 1)
    assert smooth == pytest.approx(np.degrees(np.arccos(cos)).mean(), rel=1e-9)
    assert robustness.normal_roughness(add_noise(v, f, 0.5, seed=0), f) > 2 * smooth
    flat_v, flat_f = rectangle(1.0, 1.0, 5, 5)
    assert robustness.normal_roughness(flat_v, flat_f) == pytest.approx(0.0, abs=1e-6)


def test_noise_robustness_report():
    from fiedler.core.analysis.noise import add_noise

    v, f = icosphere(4)
    noisy = add_noise(v, f, 0.5, seed=0)
    tree = build_tree(noisy, f, 7)
    report = robustness.noise_robustness(v, f, tree, 7, n_samples=20_000)
    assert report["fiedler"]["vertices"] == 128
    assert report["noisy"]["vertices"] == v.shape[0]
    for name in ("fiedler", "qem"):
        assert report[name]["vertices"] == pytest.approx(128, abs=2)
        # 128 vertices on the unit sphere: edges about 0.35, so the sag of a flat triangle is
        # about 0.35**2 / 8 = 0.015 (patch centroids sit up to about that again inside); measured
        # 0.025 (fiedler) and 0.010 (qem)
        assert 0 < report[name]["distance"]["mean"] < 0.05
        quality = report[name]["quality"]
        assert quality["manifold"] and quality["euler"] == 2 and quality["components"] == 1
        # measured rr_mean 0.86 (fiedler) and 0.83 (qem) on this seed; 0.75 leaves room for
        # another seed, and is far above what a broken mesh of slivers gives (below 0.5)
        assert quality["rr_mean"] > 0.75
    # The Fiedler mesh smooths the noise out: no rougher than a 128-vertex mesh of the clean sphere.
    clean = robustness.fiedler_level_mesh(build_tree(v, f, 7), 7)
    assert report["fiedler"]["roughness"] < 1.2 * robustness.normal_roughness(*clean)


def test_reorder_labels():
    labels = np.array([8, 9, 10, 11, 12, 13, 7, 3 * 2 + 1])  # leaves at levels 3 and 2
    swap = np.zeros(16, dtype=bool)
    assert np.array_equal(child_order.reorder_labels(labels, swap), labels)
    swap[1] = True  # trade the two halves of the surface
    expected = np.array([12, 13, 14, 15, 8, 9, 5, 5])
    assert np.array_equal(child_order.reorder_labels(labels, swap), expected)
    swap[:] = False
    swap[4] = True  # trade 8 and 9 only
    assert np.array_equal(child_order.reorder_labels(labels, swap), [9, 8, 10, 11, 12, 13, 7, 7])


def test_outward_order_is_a_relabelling(ring_tree):
    swap = child_order.outward_child_swaps(ring_tree)
    new = child_order.reorder_labels(ring_tree.labels, swap)
    area = ring_tree.face_areas()
    for level in (1, 3, 6):
        old_l, new_l = ring_tree.labels_at(level), new >> np.maximum(0, 6 - level)
        # Same partition, new names: a bijection between old and new patches.
        pairs = np.unique(np.stack([old_l, new_l], 1), axis=0)
        assert pairs.shape[0] == np.unique(old_l).size == np.unique(new_l).size
        assert np.isclose(np.bincount(old_l, weights=area).max(), np.bincount(new_l, weights=area).max())
    row = independence.mesh_independence(ring_tree, ring_tree, [5])[0]
    assert row["direct_outward"] == pytest.approx(1.0)


def test_matching_is_skipped_for_too_many_patches(ring_tree, monkeypatch):
    monkeypatch.setattr(independence, "MAX_MATCH_PATCHES", 10)
    rows = {r["level"]: r for r in independence.mesh_independence(ring_tree, ring_tree, [3, 4])}
    assert rows[3]["matched"] == pytest.approx(1.0)
    assert rows[4]["matched"] is None and rows[4]["direct"] == pytest.approx(1.0)
