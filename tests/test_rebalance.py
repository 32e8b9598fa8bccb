"""Boundary rebalancing of open uniform meshes: boundary vertices moved inside, V and topology kept."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from fiedler.core.dual.rebalance import boundary_loops, rebalance_boundary
from fiedler.core.dual.surface import boundary_projector, distance_to_surface, surface_projector
from fiedler.core.dual.uniform import UniformOptions, uniform_mesh
from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import radius_ratio
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.mesh.topology import half_edges
from fiedler.core.tree.builder import build_tree


@cache
def _holed_sphere():
    v, f = shapes.sphere_with_holes(5, 0.3, 4)
    return v, f, build_tree(v, f, 8)


def _boundary_edge_ratio(x: np.ndarray, f: np.ndarray) -> float:
    """Mean boundary edge length over the mean edge length."""
    b = boundary_loops(f, x.shape[0])
    src, dst = half_edges(f)
    return float(np.linalg.norm(x[b.src] - x[b.dst], axis=1).mean() / np.linalg.norm(x[src] - x[dst], axis=1).mean())


def test_boundary_loops_of_a_holed_sphere_and_of_a_closed_one():
    v, f = shapes.sphere_with_holes(5, 0.3, 3)
    b = boundary_loops(f, len(v))
    assert b.n_loops == 5 and np.bincount(b.loop).min() >= 3
    assert np.array_equal(np.sort(b.src), np.sort(b.dst))  # every boundary vertex starts and ends one edge
    v, f = shapes.icosphere(2)
    assert boundary_loops(f, len(v)).n_loops == 0


def test_rebalancing_keeps_size_topology_and_the_surface():
    v, f, tree = _holed_sphere()
    u = uniform_mesh(tree, 7, clean=False)
    q0 = mesh_quality(u.vertices, u.faces)
    r = rebalance_boundary(u.vertices, u.faces, surface_projector(tree), boundary_projector(tree))
    q = mesh_quality(r.vertices, r.faces)
    assert r.collapsed > 0 and r.source.shape == (q0["V"],)
    # a boundary edge fewer per collapse, one more per boundary split: F = 2 V - 2 chi - boundary edges
    assert (q["V"], q["F"], q["euler"]) == (q0["V"], q0["F"] + r.collapsed - r.grown, q0["euler"]) and q["manifold"]
    assert q["nonmanifold_edges"] == 0 and boundary_loops(r.faces, len(r.vertices)).n_loops == 5
    assert np.bincount(r.faces.ravel(), minlength=len(r.vertices)).min() >= 2  # every slot is used
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    moved = np.any(r.vertices != u.vertices, axis=1)
    assert distance_to_surface(r.vertices[moved], surface_projector(tree)).max() / diag < 1e-6
    # a closed mesh comes back as it is
    w, g = shapes.icosphere(2)
    same = rebalance_boundary(w, g, lambda p: p, lambda p: p)
    assert same.collapsed == 0 and np.array_equal(same.faces, g) and np.array_equal(same.vertices, w)


@pytest.mark.parametrize("level, mean_at_least", [(7, 0.91), (8, 0.935)])
def test_open_uniform_meshes_gain_from_the_rebalancing(level, mean_at_least):
    """Sphere with 5 holes: before the rebalancing (radius-ratio mean 0.901 at level 7, 0.928 at 8),
    the boundary edges were 0.78-0.80 of the mean edge length (too many boundary vertices)."""
    v, f, tree = _holed_sphere()
    # the rebalancing is a rescue: it runs only where the direct quality step misses the target,
    # so the direct step is switched off here (no sweeps) to see what the rebalancing gives alone
    u = uniform_mesh(tree, level, options=UniformOptions(optimize_sweeps=0))
    q = mesh_quality(u.vertices, u.faces)
    assert u.details.clean_stats["relax_rebalanced"] > 0
    assert [r.ran for r in u.details.steps if r.step == "rebalance"] == [True]
    assert q["V"] == 2 ** level and q["euler"] == -3 and q["manifold"] and q["nonmanifold_edges"] == 0
    assert boundary_loops(u.faces, len(u.vertices)).n_loops == 5
    assert q["rr_mean"] >= mean_at_least and q["rr_min"] >= 0.5 and q["rr_good_pct"] == 100.0
    assert _boundary_edge_ratio(u.vertices, u.faces) >= 0.84
    assert np.all(np.diff(u.patch_ids) >= 0)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    assert distance_to_surface(u.vertices, surface_projector(tree)).max() / diag < 1e-5
    assert radius_ratio(u.vertices, u.faces).min() == pytest.approx(q["rr_min"])
