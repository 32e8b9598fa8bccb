"""Uniform meshes of a tree at every level: size, topology and quality on open, holed and high-genus surfaces."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from fiedler.core.dual.uniform import uniform_mesh, within_tolerance
from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh import shapes
from fiedler.core.mesh.quality import topology
from fiedler.core.tree.builder import build_tree


def boundary_loops(vertices, faces) -> int:
    """Number of boundary loops of a manifold mesh (each boundary vertex has two boundary edges)."""
    from fiedler.core.mesh.topology import components

    t = topology(vertices, faces)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    keys, counts = np.unique(e[:, 0] * len(vertices) + e[:, 1], return_counts=True)
    b = np.stack([keys // len(vertices), keys % len(vertices)], axis=1)[counts == 1]
    if b.size == 0:
        return 0
    used = np.unique(b)
    comp = components(len(vertices), b[:, 0], b[:, 1])
    assert t["boundary_edges"] == len(b)
    return int(np.unique(comp[used]).size)


def holed_camelhead(path):
    """Camelhead (one boundary loop) with five more holes cut around evenly spaced vertices."""
    m = load_mesh(path)
    idx = np.linspace(0, len(m.vertices) - 1, 9).astype(int)[1:-1]
    diag = float(np.ptp(m.vertices, axis=0).max())
    return shapes.cut_holes(m.vertices, m.faces, m.vertices[idx], 0.04 * diag)


def holed_torus():
    v, f = shapes.torus(1.0, 0.35, 96, 36)
    ang = np.arange(6) * 2 * np.pi / 6
    return shapes.cut_holes(v, f, np.stack([1.35 * np.cos(ang), 1.35 * np.sin(ang), 0 * ang], 1), 0.2)


@cache
def _case(name: str, levels: int, path: str = ""):
    if name == "sphere-5-holes":
        v, f = shapes.sphere_with_holes(5, 0.3, 4)
    elif name == "torus-6-holes":
        v, f = holed_torus()
    else:
        v, f = holed_camelhead(path)
    return v, f, build_tree(v, f, levels)


def test_cut_holes_keeps_a_manifold_with_one_loop_per_hole():
    v, f = shapes.sphere_with_holes(5, 0.3, 3)
    t = topology(v, f)
    assert t["manifold"] and t["nonmanifold_edges"] == 0 and t["components"] == 1
    assert boundary_loops(v, f) == 5 and t["euler"] == 2 - 5
    v, f = holed_torus()
    assert boundary_loops(v, f) == 6 and topology(v, f)["euler"] == -6


def _check_levels(v, f, tree, first_good_at_most=None):
    """Every level with 2^j >= 16 (g + b + 1): manifold, the input's Euler characteristic, about 2^j vertices."""
    inp = topology(v, f)
    b = boundary_loops(v, f)
    genus = (2 - b - inp["euler"]) // 2
    first = int(np.ceil(np.log2(16 * (genus + b + 1))))
    out = []
    for j in range(first, tree.depth + 1):
        u = uniform_mesh(tree, j, clean=False)
        t = topology(u.vertices, u.faces)
        assert u.report.ok and t["manifold"] and t["nonmanifold_edges"] == 0, (j, t)
        assert t["euler"] == inp["euler"], (j, t["euler"])
        assert boundary_loops(u.vertices, u.faces) == b, j
        assert within_tolerance(t["V"], 2 ** j) and t["V"] == u.details.vertices_given, (j, t["V"])
        out.append(u)
    return out


@pytest.mark.parametrize("name, levels", [("sphere-5-holes", 8), ("torus-6-holes", 8)])
def test_holed_surfaces_keep_size_and_topology_at_every_level(name, levels):
    v, f, tree = _case(name, levels)
    meshes = _check_levels(v, f, tree)
    assert meshes, "no level in the promised range"


@pytest.mark.parametrize("name", ["sphere-5-holes", "torus-6-holes"])
def test_holed_surfaces_reach_the_quality_target_at_the_promised_levels(name):
    """With the clean-up (relaxation, boundary rebalancing, direct quality step): rr mean >= 0.95, min >= 0.5."""
    from fiedler.core.mesh.quality import mesh_quality

    v, f, tree = _case(name, 8)
    for j in (7, 8):  # 2^j >= 16 (g + b + 1) from level 7 on both
        u = uniform_mesh(tree, j)
        q = mesh_quality(u.vertices, u.faces)
        assert q["V"] == 2 ** j and q["manifold"] and q["euler"] == topology(v, f)["euler"], (j, q)
        assert boundary_loops(u.vertices, u.faces) == boundary_loops(v, f), j
        assert q["rr_mean"] >= 0.95 and q["rr_min"] >= 0.5, (j, q["rr_mean"], q["rr_min"])


def test_holed_real_mesh_repairs_boundary_pinches(shared_mesh):
    """Camelhead with 6 boundary loops: its coarse levels pinch patches against the boundary; repaired at size."""
    path = str(shared_mesh("real", "camelhead.off"))
    v, f, tree = _case("camelhead-holes", 9, path)
    meshes = _check_levels(v, f, tree)
    kinds = set()
    for u in meshes:
        r = u.details.level_report
        kinds |= {k for k in r.VIOLATIONS if getattr(r, k)}
    assert "boundary_pinches" in kinds  # the plain levels did have boundary violations


def test_relaxation_keeps_size_topology_and_the_surface_and_is_deterministic(shared_mesh):
    """The clean-up of uniform_mesh (in-patch clean-up, then relaxation on the input surface)."""
    from fiedler.core.dual.surface import distance_to_surface, surface_projector
    from fiedler.core.mesh.quality import mesh_quality

    path = str(shared_mesh("real", "camelhead.off"))
    v, f, tree = _case("camelhead-holes", 9, path)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    raw = uniform_mesh(tree, 9, clean=False)
    a, b = uniform_mesh(tree, 9), uniform_mesh(tree, 9)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    q, q_raw = mesh_quality(a.vertices, a.faces), mesh_quality(raw.vertices, raw.faces)
    # the boundary rebalancing changes the boundary edges, so the triangles: F = 2 V - 2 chi - boundary edges
    assert q["V"] == q_raw["V"] and q["euler"] == q_raw["euler"] and q["manifold"] and q["nonmanifold_edges"] == 0
    assert q["F"] == 2 * q["V"] - 2 * q["euler"] - topology(a.vertices, a.faces)["boundary_edges"]
    assert boundary_loops(a.vertices, a.faces) == boundary_loops(v, f)
    assert q["rr_mean"] > q_raw["rr_mean"] + 0.05 and q["rr_min"] >= q_raw["rr_min"]
    # every triangle at least 0.5, along the boundary too (the README's promise; measured min 0.51)
    assert q["rr_min"] >= 0.5 and q["rr_good_pct"] == 100.0
    d = distance_to_surface(a.vertices, surface_projector(tree)) / diag
    stats = a.details.clean_stats
    assert stats["distance_max"] == pytest.approx(d.max(), abs=1e-7) and stats["relax_moved"] > 0
    # the relaxed mesh is kept here (stated, not read from the result: its worst triangle is no
    # worse than the in-patch clean-up's), so every vertex is on the input (README: within 1e-7 diagonals)
    assert stats["relax_kept"]
    assert d.max() <= 1e-7


def test_relaxation_reaches_the_remesher_level_on_a_closed_surface():
    from fiedler.core.mesh.quality import mesh_quality

    v, f = shapes.bumpy_torus(96, 36)
    tree = build_tree(v, f, 9)
    for j in (8, 9):
        u = uniform_mesh(tree, j)
        q = mesh_quality(u.vertices, u.faces)
        assert q["euler"] == 0 and q["manifold"] and within_tolerance(q["V"], 2 ** j)
        assert q["rr_mean"] >= 0.95 and q["rr_min"] >= 0.5, (j, q["rr_mean"], q["rr_min"])
