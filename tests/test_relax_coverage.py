"""The relaxation's Lloyd rounds on the input: the mesh covers the input, the polish keeps the coverage (issue 13)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from fiedler.core.dual.cleanup import clean_dual
from fiedler.core.dual.surface import RelaxOptions, SurfaceProjector, relax_dual, surface_samples
from fiedler.core.dual.uniform import GAP_STEPS, QUALITY_TARGET, SMOOTHING_ONLY, uniform_mesh
from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh.geometry import closest_points_on_triangles, face_areas, radius_ratio
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.tree.builder import build_tree


@cache
def _camelhead(path: str):
    m = load_mesh(path)
    return m.vertices, m.faces, build_tree(m.vertices, m.faces, 9)


def _uncovered(v: np.ndarray, mesh) -> float:
    """Largest distance of the input's vertices to the mesh, in bounding-box diagonals (a one-sided Hausdorff)."""
    close = SurfaceProjector(mesh.vertices, mesh.faces, k=48).closest(v).point
    return float(np.linalg.norm(close - v, axis=1).max() / np.linalg.norm(np.ptp(v, axis=0)))


def test_projector_names_the_triangle_of_each_closest_point():
    rng = np.random.default_rng(3)
    from fiedler.core.mesh import shapes

    v, f = shapes.torus(1.0, 0.35, 32, 12)
    proj = SurfaceProjector(v, f)
    q = v[rng.integers(0, len(v), 200)] + 0.02 * rng.standard_normal((200, 3))
    close = proj.closest(q)
    assert close.triangle.shape == (200,) and close.triangle.dtype == np.int64
    t = close.triangle
    again = closest_points_on_triangles(q, v[f[t, 0]], v[f[t, 1]], v[f[t, 2]])
    assert np.allclose(again, close.point) and np.allclose(proj(q), close.point)


def test_large_queries_on_every_core_give_the_same_bits_as_one_core(monkeypatch):
    from scipy.spatial import cKDTree

    from fiedler.core.mesh import geometry, shapes

    v, f = shapes.torus(1.0, 0.35, 64, 24)
    q = np.random.default_rng(5).normal(size=(3 * geometry.THREADED_QUERY, 3))
    kd = cKDTree(v)
    for k in (1, 4):
        dist, idx = geometry.kd_query(kd, q, k=k)
        one_d, one_i = kd.query(q, k=k, workers=1)
        assert np.array_equal(dist, one_d) and np.array_equal(idx, one_i)
    every = SurfaceProjector(v, f, k=6).closest(q)
    monkeypatch.setattr(geometry, "THREADED_QUERY", 10 ** 12)
    one = SurfaceProjector(v, f, k=6).closest(q)
    assert np.array_equal(every.triangle, one.triangle) and np.array_equal(every.point, one.point)


def test_surface_samples_partition_the_surface_by_area(shared_mesh):
    v, f, tree = _camelhead(str(shared_mesh("real", "camelhead.off")))
    total = face_areas(v, f).sum()
    assert tree.depth == 9  # every level full (2^9 patches at the last): 200 and 512 within it, 10^6 past it
    for n, within in ((200, True), (2 ** 9, True), (10 ** 6, False)):
        s = surface_samples(tree, n)
        # tree patches of the first level with n nodes, or (past the deepest) every k-th refined triangle
        assert s.points.shape == s.normals.shape == (s.areas.size, 3)
        assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0) and (s.areas > 0).all()
        if within:
            assert n <= s.areas.size <= 2 * n and s.areas.sum() == pytest.approx(total, rel=1e-9)
        else:
            assert s.areas.size <= n


def test_lloyd_rounds_cover_the_input_better_than_smoothing_at_the_quality_target(shared_mesh):
    """Camelhead level 9: smoothing alone pulls vertices off the ears and the snout."""
    v, f, tree = _camelhead(str(shared_mesh("real", "camelhead.off")))
    cleaned = clean_dual(tree, uniform_mesh(tree, 9, clean=False))[0]
    lloyd, stats = relax_dual(tree, cleaned)
    smooth, _ = relax_dual(tree, cleaned, SMOOTHING_ONLY)
    only, _ = relax_dual(tree, cleaned, RelaxOptions(iterations=0))
    q, q0 = mesh_quality(lloyd.vertices, lloyd.faces), mesh_quality(cleaned.vertices, cleaned.faces)
    assert (q["V"], q["F"], q["euler"]) == (q0["V"], q0["F"], q0["euler"]) and q["manifold"]
    assert q["rr_mean"] >= QUALITY_TARGET[0] and q["rr_min"] >= QUALITY_TARGET[1] and q["rr_good_pct"] == 100.0
    assert stats["distance_max"] < 1e-5  # every vertex on the input
    assert _uncovered(v, lloyd) <= 0.8 * _uncovered(v, smooth)
    # the guarded polish raises the quality and gives back at most a tenth of the Lloyd rounds' coverage
    assert radius_ratio(only.vertices, only.faces).mean() < q["rr_mean"] - 0.02
    assert _uncovered(v, lloyd) <= 1.1 * _uncovered(v, only) and stats["guarded"] > 0


def test_relaxation_is_deterministic_with_lloyd_rounds(shared_mesh):
    v, f, tree = _camelhead(str(shared_mesh("real", "camelhead.off")))
    cleaned = clean_dual(tree, uniform_mesh(tree, 8, clean=False))[0]
    a, b = relax_dual(tree, cleaned)[0], relax_dual(tree, cleaned)[0]
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


def test_uniform_mesh_meets_the_target_where_the_lloyd_rounds_miss_it(shared_mesh):
    """Coarse levels (a few vertices per ear): the direct quality step brings them to 0.95 / 0.5.

    The input stays as covered as the relaxation left it, or at most :data:`GAP_STEPS`' last
    factor less where the target needs it; the coverage step then covers it better or is not kept.
    """
    v, f, tree = _camelhead(str(shared_mesh("real", "camelhead.off")))
    # The path each level takes is stated, not read from the result: at level 5 (32 vertices) the
    # Lloyd rounds miss the target (mean 0.909) and the direct step is needed; at level 9 they meet
    # it (mean 0.951, min 0.53) and the coverage step covers the input better (45 corners kept moved).
    for j, lloyd_meets in ((5, False), (9, True)):
        u = uniform_mesh(tree, j)
        stats = u.details.clean_stats
        cleaned = clean_dual(tree, uniform_mesh(tree, j, clean=False))[0]
        rr = radius_ratio(u.vertices, u.faces)
        lloyd = relax_dual(tree, cleaned)[0]
        with_lloyd = radius_ratio(lloyd.vertices, lloyd.faces)
        meets = with_lloyd.mean() >= QUALITY_TARGET[0] and with_lloyd.min() >= QUALITY_TARGET[1]
        assert meets == lloyd_meets, (j, with_lloyd.mean(), with_lloyd.min())
        assert stats["relax_kept"]
        assert rr.mean() >= QUALITY_TARGET[0] and rr.min() >= QUALITY_TARGET[1], (j, rr.mean(), rr.min())
        if lloyd_meets:  # no boundary rebalancing, no direct step; the coverage step, kept as it covers better
            assert stats["relax_lloyd"] and stats["relax_rebalanced"] == 0 and stats["relax_optimized"] == 0
            assert stats["relax_covered"] > 0 and _uncovered(v, u) < _uncovered(v, lloyd)
        else:
            assert stats["relax_optimized"] > 0 or stats["relax_rebalanced"] > 0
            smooth = relax_dual(tree, cleaned, SMOOTHING_ONLY)[0]
            assert _uncovered(v, u) <= GAP_STEPS[-1] * max(_uncovered(v, lloyd), _uncovered(v, smooth)) + 1e-9
