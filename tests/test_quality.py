"""Triangle quality measures and topology counts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fiedler.core.mesh import shapes
from fiedler.core.mesh.arrays import row_keys, unique_ints
from fiedler.core.mesh.geometry import radius_ratio
from fiedler.core.mesh.quality import mesh_quality, min_angle, topology


def test_radius_ratio_analytic_values():
    s3 = np.sqrt(3.0)
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, s3 / 2, 0], [0, 1, 0], [2, 0, 0], [0, 0, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 5, 1]])
    rr = radius_ratio(v, f)
    assert rr[0] == pytest.approx(1.0, abs=1e-12)
    assert rr[1] == pytest.approx(2 * np.sqrt(2) - 2, abs=1e-12)  # right isosceles
    assert rr[2] == 0.0  # collinear
    assert rr[3] == 0.0  # zero-length side
    ma = min_angle(v, f[:2])
    assert ma[0] == pytest.approx(60.0)
    assert ma[1] == pytest.approx(45.0)


def test_radius_ratio_is_scale_and_rotation_invariant(rng):
    v = rng.normal(size=(30, 3))
    f = rng.integers(0, 30, size=(40, 3))
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert np.allclose(radius_ratio(v, f), radius_ratio(3.7 * v @ q.T + 1.0, f), atol=1e-10)


@pytest.mark.parametrize("make, euler, boundary", [
    (lambda: shapes.icosphere(2), 2, 0),
    (lambda: shapes.torus(1.0, 0.3, 24, 12), 0, 0),
    (lambda: shapes.rectangle(2.0, 1.0, 6, 4), 1, 2 * (6 + 4)),
    (lambda: shapes.cylinder(1.0, 3.0, 12, 6), 0, 24),
])
def test_topology_of_known_surfaces(make, euler, boundary):
    v, f = make()
    t = topology(v, f)
    assert t["euler"] == euler
    assert t["boundary_edges"] == boundary
    assert t["nonmanifold_edges"] == 0
    assert t["same_direction_edges"] == 0
    assert t["duplicate_faces"] == 0 and t["degenerate_faces"] == 0
    assert t["components"] == 1 and t["manifold"]
    assert t["V"] == len(v) and t["F"] == len(f)


def test_topology_counts_defects():
    v, f = shapes.icosphere(1)
    vx = np.vstack([v, [[2.0, 0, 0]]])
    a, b = f[0, 0], f[0, 1]
    fin = topology(vx, np.vstack([f, [[a, b, len(v)]]]))  # a fin on one edge
    assert fin["nonmanifold_edges"] == 1 and fin["same_direction_edges"] == 1 and not fin["manifold"]
    dup = topology(v, np.vstack([f, f[3][::-1]]))  # the same triangle twice, reversed
    assert dup["duplicate_faces"] == 1 and dup["nonmanifold_edges"] == 3
    deg = topology(vx, np.vstack([f, [[1, 1, 2]]]))
    assert deg["degenerate_faces"] == 1 and deg["isolated_vertices"] == 1 and not deg["manifold"]
    flipped = f.copy()
    flipped[0] = flipped[0][::-1]
    assert topology(v, flipped)["same_direction_edges"] == 3


def test_mesh_quality_is_json_ready():
    v, f = shapes.icosphere(2)
    q = mesh_quality(v, f)
    json.dumps(q)
    assert sum(q["rr_histogram"]) == len(f)
    assert len(q["rr_histogram"]) == 20
    # radius ratio 2 r / R computed here from the side lengths: r = area / s, R = abc / (4 area)
    a, b, c = (np.linalg.norm(v[f[:, i]] - v[f[:, (i + 1) % 3]], axis=1) for i in range(3))
    s = (a + b + c) / 2
    area2 = s * (s - a) * (s - b) * (s - c)  # Heron: area squared
    rr = 8 * area2 / (s * a * b * c)
    assert q["rr_mean"] == pytest.approx(rr.mean(), rel=1e-12) and q["rr_min"] == pytest.approx(rr.min(), rel=1e-12)
    assert q["rr_good_pct"] == 100.0
    empty = mesh_quality(np.zeros((0, 3)), np.zeros((0, 3), np.int64))
    json.dumps(empty)
    assert empty["F"] == 0 and empty["rr_mean"] is None


def test_unique_helpers_match_numpy(rng):
    x = rng.integers(0, 50, size=500)
    u, inv, cnt = unique_ints(x, return_inverse=True, return_counts=True)
    nu, ninv, ncnt = np.unique(x, return_inverse=True, return_counts=True)
    assert np.array_equal(u, nu) and np.array_equal(inv, ninv) and np.array_equal(cnt, ncnt)
    rows = rng.integers(0, 5, size=(200, 3))
    keys = row_keys(rows)
    assert unique_ints(keys).size == np.unique(rows, axis=0).shape[0]


def _pairs_by_definition(faces: np.ndarray) -> set[tuple[int, int]]:
    """Every shared edge's first two triangles (in triangle order), from a plain dictionary."""
    seen: dict[tuple[int, int], list[int]] = {}
    for t, (a, b, c) in enumerate(faces.tolist()):
        for u, v in ((a, b), (b, c), (c, a)):
            seen.setdefault((min(u, v), max(u, v)), []).append(t)
    return {(ts[i], ts[i + 1]) for ts in seen.values() for i in range(len(ts) - 1)}


@pytest.mark.parametrize("non_manifold", [False, True])
def test_face_pairs_match_their_definition(rng, non_manifold):
    from fiedler.core.mesh.topology import face_pairs

    v, f = shapes.icosphere(2)
    f = f[rng.permutation(len(f))]
    if non_manifold:  # a fin: two more triangles on one edge
        f = np.concatenate([f, [[f[0, 0], f[0, 1], len(v)], [f[0, 1], f[0, 0], len(v) + 1]]])
    first, second = face_pairs(f, len(v) + 2)
    got = list(zip(first.tolist(), second.tolist(), strict=True))
    assert len(got) == len(set(got)) and set(got) == _pairs_by_definition(f)
    assert all(a < b for a, b in got)
