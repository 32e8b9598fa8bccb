"""The direct quality step of uniform meshes (vertex moves on the input surface) and coarsening by collapses."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.dual.optimize import optimize_quality
from fiedler.core.dual.rebalance import boundary_loops, collapse_to_size
from fiedler.core.dual.surface import BoundaryProjector, SurfaceProjector
from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import closest_triangles, radius_ratio
from fiedler.core.mesh.quality import topology


def _gap(points, v, f):
    """Largest distance of points to a mesh (Open3D's closest points, single precision)."""
    return float(np.linalg.norm(closest_triangles(points, v, f)[1] - points, axis=1).max())


def _noisy_torus():
    """A coarse torus with its vertices moved along the surface of a fine one (seeded), and the fine one."""
    fine_v, fine_f = shapes.torus(1.0, 0.35, 160, 60)
    v, f = shapes.torus(1.0, 0.35, 16, 8)
    surface = SurfaceProjector(fine_v, fine_f)
    rng = np.random.default_rng(7)
    v = surface(v + rng.normal(scale=0.06, size=v.shape))
    return v, f, fine_v, fine_f, surface


def test_optimize_raises_quality_on_the_surface_without_uncovering_it():
    v, f, fine_v, fine_f, surface = _noisy_torus()
    rr0 = radius_ratio(v, f)
    bound = _gap(fine_v, v, f)
    none = np.zeros(len(v), dtype=bool)
    out = optimize_quality(v, f, surface, BoundaryProjector(fine_v, fine_f), none, guard_points=fine_v)
    rr = radius_ratio(out.vertices, out.faces)
    assert out.moves > 0 and rr.mean() > rr0.mean() + 0.03, (rr0.mean(), rr.mean())
    assert rr.min() >= min(rr0.min(), 0.5) - 1e-12
    t0, t = topology(v, f), topology(out.vertices, out.faces)
    assert (t["V"], t["F"], t["euler"]) == (t0["V"], t0["F"], t0["euler"]) and t["manifold"]
    # every vertex on the input surface, and no input vertex farther from the mesh than before
    assert np.linalg.norm(surface(out.vertices) - out.vertices, axis=1).max() < 1e-12
    assert _gap(fine_v, out.vertices, out.faces) <= bound + 1e-6
    again = optimize_quality(v, f, surface, BoundaryProjector(fine_v, fine_f), none, guard_points=fine_v)
    assert np.array_equal(again.vertices, out.vertices) and np.array_equal(again.faces, out.faces)


def test_optimize_guard_binds():
    """A tighter bound than the mesh's own gap leaves only moves that do not go past it."""
    v, f, fine_v, fine_f, surface = _noisy_torus()
    none = np.zeros(len(v), dtype=bool)
    free = optimize_quality(v, f, surface, BoundaryProjector(fine_v, fine_f), none)
    guarded = optimize_quality(v, f, surface, BoundaryProjector(fine_v, fine_f), none, guard_points=fine_v)
    assert guarded.moves <= free.moves
    assert radius_ratio(free.vertices, free.faces).mean() >= radius_ratio(guarded.vertices, guarded.faces).mean() - 1e-3


def test_boundary_vertices_stay_on_the_boundary():
    v, f = shapes.rectangle(2.0, 1.0, 12, 6)
    v = np.asarray(v, dtype=np.float64)
    on = np.zeros(len(v), dtype=bool)
    on[boundary_loops(f, len(v)).src] = True
    rng = np.random.default_rng(3)
    v[~on, :2] += rng.normal(scale=0.03, size=(int((~on).sum()), 2))
    fine_v, fine_f = shapes.rectangle(2.0, 1.0, 80, 40)
    edge = BoundaryProjector(fine_v, fine_f)
    out = optimize_quality(v, f, SurfaceProjector(fine_v, fine_f), edge, on)
    assert out.moves > 0
    assert np.linalg.norm(edge(out.vertices[on]) - out.vertices[on], axis=1).max() < 1e-12
    assert radius_ratio(out.vertices, out.faces).mean() >= radius_ratio(v, f).mean()


def test_collapse_to_size_keeps_a_closed_surface():
    v, f = shapes.icosphere(3)

    def on_sphere(p):
        return p / np.linalg.norm(p, axis=1, keepdims=True)

    out = collapse_to_size(v, f, 100, on_sphere)
    t = topology(out.vertices, out.faces)
    assert t["V"] == 100 and out.collapsed == len(v) - 100 and t["euler"] == 2
    assert t["manifold"] and t["nonmanifold_edges"] == 0 and t["degenerate_faces"] == 0
    assert np.allclose(np.linalg.norm(out.vertices, axis=1), 1.0)
    assert not np.array_equal(out.vertices, np.asarray(v)[out.source])  # moved to midpoints
    assert np.all(np.diff(out.source) > 0)


def test_collapse_to_size_keeps_the_boundary():
    v, f = shapes.rectangle(2.0, 1.0, 12, 6)
    t0 = topology(v, f)
    out = collapse_to_size(v, f, 60, lambda p: np.c_[p[:, :2], np.zeros(len(p))])
    t = topology(out.vertices, out.faces)
    assert t["V"] == 60 and t["euler"] == t0["euler"] and t["boundary_edges"] == t0["boundary_edges"]


def test_improve_cover_brings_the_mesh_closer_to_the_input_keeping_the_quality():
    """The corners nearest the farthest input points move towards them: the gap drops, the faces
    and the quality target stay, every vertex stays on the surface."""
    from fiedler.core.dual.optimize import improve_cover

    v, f, fine_v, fine_f, surface = _noisy_torus()
    none = np.zeros(len(v), dtype=bool)
    edge = BoundaryProjector(fine_v, fine_f)
    good = optimize_quality(v, f, surface, edge, none, guard_points=fine_v)
    rr0 = radius_ratio(good.vertices, good.faces)
    target = (float(rr0.mean()) - 0.02, 0.5)
    out = improve_cover(good.vertices, good.faces, surface, edge, none, fine_v, target=target)
    rr = radius_ratio(out.vertices, out.faces)
    assert out.moves > 0 and np.array_equal(out.faces, good.faces)
    assert _gap(fine_v, out.vertices, out.faces) < _gap(fine_v, good.vertices, good.faces) - 1e-6
    assert rr.mean() >= target[0] - 1e-12 and rr.min() >= min(rr0.min(), 0.5) - 1e-12
    assert np.linalg.norm(surface(out.vertices) - out.vertices, axis=1).max() < 1e-12
    again = improve_cover(good.vertices, good.faces, surface, edge, none, fine_v, target=target)
    assert np.array_equal(again.vertices, out.vertices)


def _brute_force(points, v, f):
    """Distance of every point to every triangle, the smallest (for checking on small meshes)."""
    from fiedler.core.mesh.geometry import closest_points_on_triangles

    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    out = np.empty(len(points))
    for i, q in enumerate(points):
        close = closest_points_on_triangles(np.ascontiguousarray(np.broadcast_to(q, a.shape)), a, b, c)
        out[i] = np.linalg.norm(close - q, axis=1).min()
    return out


def test_exact_distances_to_a_mesh_equal_a_brute_force_search():
    """Near, far and inside points, on a coarse mesh whose big triangles defeat the nearest centroids."""
    from fiedler.core.mesh.geometry import distances_to_mesh, largest_distance_to_mesh

    v, f, fine_v, fine_f, _surface = _noisy_torus()
    rng = np.random.default_rng(11)
    q = np.concatenate([fine_v[::7], rng.normal(scale=1.5, size=(300, 3)), 0.3 * rng.normal(size=(100, 3))])
    exact = _brute_force(q, v, f)
    d = distances_to_mesh(q, v, f, k=4)
    assert np.abs(d - exact).max() <= 1e-12
    assert largest_distance_to_mesh(q, v, f) == pytest.approx(exact.max(), abs=1e-12)
    assert largest_distance_to_mesh(fine_v, v, f) == pytest.approx(_brute_force(fine_v, v, f).max(), abs=1e-12)
