"""The patch complex, its dual triangulation and the closed-ball checks."""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fiedler.core.dual.complex import HalfEdges, dual_mesh
from fiedler.core.dual.extraction import closed_ball_levels, level_mesh
from fiedler.core.dual.uniform import uniform_mesh
from fiedler.core.errors import FiedlerError
from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh import shapes
from fiedler.core.mesh.quality import topology
from fiedler.core.tree.builder import build_tree


def _centroids(v, f):
    return v[f].mean(axis=1)


def _dual_normals(mesh):
    v, f = mesh.vertices, mesh.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _vertex_normals(v, f):
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = np.zeros_like(v)
    for i in range(3):
        np.add.at(out, f[:, i], n)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)


def _grid_blocks(n_blocks, per_block):
    """Unit square in ``n_blocks**2`` square patches whose borders run along mesh edges."""
    n = n_blocks * per_block
    v, f = shapes.rectangle(1.0, 1.0, n, n)
    c = _centroids(v, f)
    bx = np.floor(c[:, 0] * n_blocks).astype(np.int64)
    by = np.floor(c[:, 1] * n_blocks).astype(np.int64)
    return v, f, bx, by


# ------------------------------------------------------------------ constructed cases
def test_grid_of_blocks_gives_a_fanned_quad_grid():
    v, f, bx, by = _grid_blocks(3, 4)
    labels = 10 + bx + 3 * by
    mesh = dual_mesh(v, f, labels)
    r = mesh.report
    assert r.ok and not mesh.bad_patches.any()
    assert (r.n_patches, r.n_zero_cells, r.n_boundary_zero_cells, r.high_valence_zero_cells) == (9, 12, 8, 4)
    assert r.n_arcs == 12
    assert np.array_equal(mesh.patch_ids, np.arange(10, 19))
    t = topology(mesh.vertices, mesh.faces)
    assert (t["V"], t["F"], t["euler"], t["boundary_edges"]) == (9, 8, 1, 8)
    assert t["manifold"]
    # patch centroids of the plane z = 0 have z = 0: every dual triangle faces +z, to round-off
    assert np.allclose(_dual_normals(mesh), [0.0, 0.0, 1.0], rtol=0, atol=1e-12)
    # each 2x2 quad is split along the diagonal from its smallest label (lower left)
    edges = {tuple(sorted(e)) for tri in mesh.faces for e in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))}
    for i in range(2):
        for j in range(2):
            assert (i + 3 * j, i + 1 + 3 * (j + 1)) in edges
    assert np.allclose(mesh.vertices[0], [1 / 6, 1 / 6, 0.0])


def test_three_patches_meeting_on_the_boundary():
    # a half disk fanned around the middle of its straight side, in three sectors
    angle = np.radians(np.arange(0, 181, 15))
    v = np.vstack([[0.0, 0.0, 0.0], np.column_stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)])])
    f = np.array([[0, i + 1, i + 2] for i in range(12)])
    labels = np.repeat([1, 2, 3], 4)  # 1 right, 2 top, 3 left
    mesh = dual_mesh(v, f, labels)
    assert mesh.report.ok, mesh.report
    assert mesh.report.n_boundary_zero_cells == 3 and mesh.report.n_arcs == 2
    assert mesh.faces.tolist() == [[0, 1, 2]]  # counter-clockwise seen from +z, like the input
    assert topology(mesh.vertices, mesh.faces)["euler"] == 1


def test_closed_zero_set_is_a_closed_loop():
    v, f = shapes.icosphere(3)
    labels = np.where(_centroids(v, f)[:, 2] > 0.3, 2, 1)
    mesh = dual_mesh(v, f, labels)
    r = mesh.report
    assert r.closed_loops == 1
    assert r.violations == 1  # both caps are disks, they share one (closed) arc
    assert not r.ok
    assert mesh.bad_patches.tolist() == [True, True]


def test_patches_sharing_two_arcs():
    v, f = shapes.icosphere(3)
    c = _centroids(v, f)
    labels = np.where(c[:, 2] > 0.5, 1, np.where(c[:, 2] < -0.5, 2, np.where(c[:, 1] > 0, 3, 4)))
    mesh = dual_mesh(v, f, labels)
    r = mesh.report
    assert r.multi_arc_pairs == 1  # the two halves of the band
    assert mesh.bad_patches[2] and mesh.bad_patches[3]
    assert r.duplicate_triangles >= 1
    assert r.n_zero_cells == 4 and mesh.faces.shape == (4, 3)


def test_arc_from_a_zero_cell_back_to_itself():
    v, f, bx, by = _grid_blocks(4, 2)
    labels = np.full(len(f), 2)
    labels[(bx == 1) & (by == 1)] = 1
    labels[(bx == 0) & (by == 0)] = 3  # touches block (1, 1) at one vertex
    r = dual_mesh(v, f, labels).report
    assert r.self_arcs >= 1
    assert r.duplicate_triangles >= 1 or r.degenerate_triangles >= 1
    assert r.non_disk_patches >= 1
    assert not r.ok


def test_annulus_patch_is_not_a_disk():
    v, f, bx, by = _grid_blocks(3, 3)
    labels = np.where((bx == 1) & (by == 1), 1, 2)
    r = dual_mesh(v, f, labels).report
    assert r.closed_loops == 1
    assert r.non_disk_patches == 1


def test_long_cylinder_first_cut_is_a_closed_loop():
    v, f = shapes.cylinder(1.0, 10.0, 16, 60)
    tree = build_tree(v, f, 4)
    levels = closed_ball_levels(tree)
    assert levels.reports[1].closed_loops >= 1
    assert levels.reports[1].non_disk_patches >= 1
    assert not levels.reports[1].ok
    # The two halves of a cylinder are annuli, so the complex becomes a valid one only once
    # the rings are cut lengthwise, at level 2 at the earliest; by level 4 it is.
    assert levels.first_good_level is not None and 2 <= levels.first_good_level <= 4


def test_labels_need_not_be_contiguous_and_result_is_deterministic():
    v, f, bx, by = _grid_blocks(3, 2)
    a = dual_mesh(v, f, bx + 3 * by)
    b = dual_mesh(v, f, 1_000_003 * (bx + 3 * by) + 7)
    assert np.array_equal(a.faces, b.faces)
    assert np.array_equal(b.patch_ids, 1_000_003 * np.arange(9) + 7)
    c = dual_mesh(v, f, bx + 3 * by)
    assert np.array_equal(a.faces, c.faces) and np.array_equal(a.vertices, c.vertices)


def test_positions_are_checked_and_used():
    v, f, bx, by = _grid_blocks(2, 2)
    pos = np.arange(12, dtype=np.float64).reshape(4, 3)
    assert np.array_equal(dual_mesh(v, f, bx + 2 * by, positions=pos).vertices, pos)
    with pytest.raises(ValueError):
        dual_mesh(v, f, bx + 2 * by, positions=pos[:3])


def test_non_manifold_input_is_refused():
    v, f = shapes.icosphere(1)
    f = np.vstack([f, f[:1]])
    with pytest.raises(FiedlerError):
        HalfEdges(f, len(v))


# ------------------------------------------------------------------ real trees
@cache
def _tree(path, levels):
    if path == "sphere":
        v, f = shapes.icosphere(3)
    elif path == "torus":
        v, f = shapes.torus(1.0, 0.35, 48, 18)
    else:
        m = load_mesh(path)
        v, f = m.vertices, m.faces
    return build_tree(v, f, levels)


def _patch_normals(tree, labels, patch_ids):
    v, f = tree.vertices, tree.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    out = np.zeros((patch_ids.size, 3))
    np.add.at(out, np.searchsorted(patch_ids, labels), n)
    return out


def _check_good_levels(tree, must_reach=None, full_to=None):
    """Every level from the first closed-ball level on: manifold, input's Euler characteristic, 2^j vertices.

    Orientation: the dual triangle's normal against the input surface near it, taken as the
    area-weighted normal of its three patches. (The input normal at the closest input
    vertex is also checked, on 93 % of the triangles: near thin parts, e.g. ears, the
    closest input vertex of a coarse triangle can lie on the other side; camelhead's
    level 8, with its thin neck, has 97.0 %.) Centroids may fold a rare triangle: at most
    0.5 % of a level's triangles (two at least) may disagree (measured: none, except one at
    fertility's level 13 and six of 2,013 at camelhead's level 10).

    ``full_to``: the deepest level with all its 2^j patches (below it, patches finer than the
    input stay leaves); stated per case, default the tree's depth.
    """
    full_to = tree.depth if full_to is None else full_to
    levels = closed_ball_levels(tree)
    assert levels.first_good_level is not None
    if must_reach is not None:
        assert levels.first_good_level <= must_reach
    inp = topology(tree.input_vertices, tree.input_faces)
    kd = cKDTree(tree.input_vertices)
    normals = _vertex_normals(tree.input_vertices, tree.input_faces)
    for j in range(levels.first_good_level, tree.depth + 1):
        labels = tree.labels_at(j)
        mesh = level_mesh(tree, j)
        assert mesh.report.ok
        t = topology(mesh.vertices, mesh.faces)
        assert t["manifold"], (j, t)
        assert t["euler"] == inp["euler"], (j, t)
        assert (t["boundary_edges"] > 0) == (inp["boundary_edges"] > 0)
        assert t["V"] == np.unique(labels).size == mesh.report.n_patches
        assert (tree.nodes_at(j).size == 2 ** j) == (j <= full_to), (j, tree.nodes_at(j).size)
        assert (t["V"] == 2 ** j) == (j <= full_to), (j, t["V"])
        dual_n = _dual_normals(mesh)
        near = _patch_normals(tree, labels, mesh.patch_ids)[mesh.faces].sum(axis=1)
        agree = np.einsum("ij,ij->i", dual_n, near) > 0
        closest = kd.query(mesh.vertices[mesh.faces].mean(axis=1))[1]
        agree_closest = np.einsum("ij,ij->i", dual_n, normals[closest]) > 0
        # A proxy (see the docstring): thin parts put the closest input vertex on the far side
        # for a few coarse triangles (camelhead's level 8: 97.0 %); the margin is for those.
        assert agree_closest.mean() >= 0.93, j
        # Centroids of a few patches can fold a rare triangle (one or two per level here).
        assert np.count_nonzero(~agree) <= max(2, agree.size // 200), (j, np.count_nonzero(~agree))
    return levels


def test_sphere_tree_levels():
    levels = _check_good_levels(_tree("sphere", 7), must_reach=3)
    assert levels.reports[0].non_disk_patches == 1  # a whole sphere is not a disk


def test_torus_tree_levels():
    _check_good_levels(_tree("torus", 8), must_reach=7)


# ``reach``: the level by which the plain levels have the closed-ball property, one more than
# measured (spot 5, bunny 8, camelhead 8, fertility 11) so that a small change of round-off in
# the solver does not fail it; every tree goes two levels deeper than its reach, so at least
# three levels are checked. ``full_to``: fertility's level 13 (8,192 patches for its 9,000 input
# triangles) has patches finer than the input that stay leaves; the others are full.
@pytest.mark.parametrize("name, levels, reach, full_to", [
    ("bunny.off", 10, 9, 10), ("spot.obj", 8, 6, 8), ("fertility.off", 13, 12, 12), ("camelhead.off", 10, 9, 10),
])
def test_shared_mesh_tree_levels(shared_mesh, name, levels, reach, full_to):
    _check_good_levels(_tree(str(shared_mesh("real", name)), levels), must_reach=reach, full_to=full_to)


def test_open_disk_dual_is_a_disk(shared_mesh):
    tree = _tree(str(shared_mesh("real", "camelhead.off")), 8)
    mesh = level_mesh(tree, 8)
    t = topology(mesh.vertices, mesh.faces)
    assert t["euler"] == 1 and t["components"] == 1 and t["boundary_edges"] > 0
    assert mesh.report.n_boundary_zero_cells > 0


def _reference_arcs(faces, labels, n_vertices):
    """Arcs as connected components of the cut edges linked at non-0-cell vertices (scipy)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    he = HalfEdges(faces, n_vertices)
    _, fp = np.unique(labels, return_inverse=True)
    hp = np.repeat(fp, 3)
    tp = np.where(he.twin >= 0, hp[np.maximum(he.twin, 0)], -1)
    ce = np.flatnonzero((he.twin >= 0) & (tp != hp) & (he.src < he.dst))
    u, w = he.src[ce], he.dst[ce]
    degree = np.bincount(np.concatenate([u, w]), minlength=n_vertices)
    zero = np.where(he.on_boundary, degree >= 1, degree >= 3)
    inc_e = np.concatenate([np.arange(ce.size)] * 2)
    inc_v = np.concatenate([u, w])
    link = ~zero[inc_v]
    order = np.argsort(inc_v[link], kind="stable")
    le = inc_e[link][order]
    graph = coo_matrix((np.ones(le.size // 2), (le[0::2], le[1::2])), shape=(ce.size, ce.size))
    n_arcs, arc = connected_components(graph, directed=False)
    ends = np.bincount(arc[inc_e[zero[inc_v]]], minlength=n_arcs)
    pair = np.minimum(hp[ce], tp[ce]) * 100000 + np.maximum(hp[ce], tp[ce])
    arc_pair = np.zeros(n_arcs, np.int64)
    arc_pair[arc] = pair
    multi = int(np.count_nonzero(np.unique(arc_pair, return_counts=True)[1] > 1))
    return n_arcs, int(np.count_nonzero(ends == 0)), multi, int(np.count_nonzero(zero))


@pytest.mark.parametrize("n_seeds, open_surface", [(6, False), (40, False), (25, True), (200, True)])
def test_arcs_agree_with_a_graph_reference_on_random_labellings(rng, n_seeds, open_surface):
    if open_surface:
        v, f = shapes.rectangle(2.0, 1.0, 40, 20)
    else:
        v, f = shapes.icosphere(3)
    c = _centroids(v, f)
    seeds = c[rng.choice(len(c), n_seeds, replace=False)] + rng.normal(scale=0.05, size=(n_seeds, 3))
    labels = cKDTree(seeds).query(c + rng.normal(scale=0.03, size=c.shape))[1]  # ragged, often not disks
    r = dual_mesh(v, f, labels).report
    n_arcs, closed, multi, n_zero = _reference_arcs(f, labels, len(v))
    assert (r.n_arcs, r.closed_loops, r.multi_arc_pairs, r.n_zero_cells) == (n_arcs, closed, multi, n_zero)


def test_flips_fix_a_bad_diagonal_and_keep_topology():
    from fiedler.core.dual.cleanup import improve_by_flips
    from fiedler.core.mesh.geometry import radius_ratio

    # a flat rhombus split along its long diagonal, inside a ring so both ends keep valence > 3
    v = np.array([[-2.0, 0, 0], [2.0, 0, 0], [0, 0.6, 0], [0, -0.6, 0],
                  [-1.5, 1.5, 0], [1.5, 1.5, 0], [1.5, -1.5, 0], [-1.5, -1.5, 0]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 2, 4], [2, 1, 5], [1, 3, 6], [3, 0, 7], [4, 2, 5], [6, 3, 7]])
    before = radius_ratio(v, f).min()
    new, n = improve_by_flips(v, f)
    assert n >= 1
    assert radius_ratio(v, new).min() > before
    t = topology(v, new)
    assert t["manifold"] and t["euler"] == topology(v, f)["euler"]
    n_new = np.cross(v[new[:, 1]] - v[new[:, 0]], v[new[:, 2]] - v[new[:, 0]])
    assert np.all(n_new[:, 2] > 0)


def test_flips_on_a_tree_dual_never_lower_the_worst_triangle(shared_mesh):
    from fiedler.core.dual.cleanup import improve_by_flips
    from fiedler.core.mesh.quality import mesh_quality

    tree = _tree(str(shared_mesh("real", "bunny.off")), 9)
    mesh = level_mesh(tree, 9)
    new, n = improve_by_flips(mesh.vertices, mesh.faces)
    before, after = mesh_quality(mesh.vertices, mesh.faces), mesh_quality(mesh.vertices, new)
    assert n > 0
    assert after["rr_min"] >= before["rr_min"] and after["rr_good_pct"] >= before["rr_good_pct"]
    assert after["manifold"] and after["euler"] == before["euler"] == 2
    assert np.array_equal(np.unique(new), np.arange(len(mesh.vertices)))
    cleaned = level_mesh(tree, 9, clean=True)
    q = mesh_quality(cleaned.vertices, cleaned.faces)
    assert q["rr_min"] >= before["rr_min"] and q["rr_good_pct"] >= before["rr_good_pct"]
    assert q["manifold"] and q["euler"] == 2 and q["F"] == before["F"]
    assert np.all(cleaned.face_zero_cell[(cleaned.faces == mesh.faces).all(axis=1)] >= 0)


# ------------------------------------------------------------------ the per-tree fast path
def _same_topology(a, b):
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    assert a[3] == b[3]
    assert np.array_equal(a[4], b[4])


@pytest.mark.parametrize("name, levels", [("sphere", 7), ("torus", 8), ("camelhead.off", 8)])
def test_fast_level_extraction_matches_the_generic_one(shared_mesh, name, levels):
    from fiedler.core.dual.complex import dual_topology
    from fiedler.core.dual.extraction import antichain_topology, level_topology, tree_boundaries

    path = name if name in ("sphere", "torus") else str(shared_mesh("real", name))
    tree = _tree(path, levels)
    assert tree_boundaries(tree).simple and tree_boundaries(tree) is tree_boundaries(tree)
    for j in range(tree.depth + 1):
        labels = tree.labels_at(j)
        ref = dual_topology(tree.vertices, tree.faces, labels)
        _same_topology(level_topology(tree, j), ref)
        _same_topology(antichain_topology(tree, labels), ref)
    # an antichain of mixed levels: coarse under node 2, fine under node 3
    from fiedler.core.tree.tree import ancestor_at

    leaf = np.asarray(tree.labels)
    mixed = np.where(ancestor_at(leaf, 1) == 2, ancestor_at(leaf, 3), ancestor_at(leaf, levels - 1))
    _same_topology(antichain_topology(tree, mixed), dual_topology(tree.vertices, tree.faces, mixed))
    _same_topology(antichain_topology(tree, mixed, check_patches=False),
                   dual_topology(tree.vertices, tree.faces, mixed, check_patches=False))


def test_fast_path_falls_back_on_several_components():
    from fiedler.core.dual.complex import dual_topology
    from fiedler.core.dual.extraction import level_topology, tree_boundaries

    v, f = shapes.icosphere(2)
    v2 = np.vstack([v, v + [3.0, 0, 0]])
    f2 = np.vstack([f, f + len(v)])
    tree = build_tree(v2, f2, 5)
    assert not tree_boundaries(tree).simple
    for j in range(tree.depth + 1):
        _same_topology(level_topology(tree, j), dual_topology(tree.vertices, tree.faces, tree.labels_at(j)))


# ------------------------------------------------------------------ moving vertices within their patches
def test_closest_points_on_triangles_beat_dense_samples(rng):
    from fiedler.core.mesh.geometry import closest_points_on_triangles

    a, b, c = (rng.normal(size=(200, 3)) for _ in range(3))
    q = rng.normal(scale=2.0, size=(200, 3))
    close = closest_points_on_triangles(q, a, b, c)
    # on the triangle: barycentric coordinates in [0, 1]
    m = np.stack([b - a, c - a], axis=2)
    uv = np.linalg.lstsq(m[0], close[0] - a[0], rcond=None)[0]
    assert uv.min() >= -1e-9 and uv.sum() <= 1 + 1e-9
    s = rng.random((400, 2))
    s = np.where(s.sum(axis=1, keepdims=True) > 1, 1 - s, s)
    pts = a[:, None] + s[None, :, :1] * (b - a)[:, None] + s[None, :, 1:] * (c - a)[:, None]
    dense = np.linalg.norm(pts - q[:, None], axis=2).min(axis=1)
    assert np.all(np.linalg.norm(close - q, axis=1) <= dense + 1e-12)
    # corner, edge and inside cases of a fixed triangle
    t = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0]])
    pts = np.array([[-1.0, -1, 2], [0.5, -3, 0], [0.2, 0.2, 5], [2.0, 2.0, 0], [3.0, -0.5, 0]])
    got = closest_points_on_triangles(pts, *(np.repeat(t[i:i + 1], 5, axis=0) for i in range(3)))
    assert np.allclose(got, [[0, 0, 0], [0.5, 0, 0], [0.2, 0.2, 0], [0.5, 0.5, 0], [1, 0, 0]])


def _on_own_patch(tree, mesh, raw=None, tol=1e-9):
    """Every vertex (every moved one, given the raw mesh) lies on its own patch's refined triangles."""
    from fiedler.core.dual.cleanup import project_to_patches

    back = project_to_patches(tree, mesh.patch_ids, mesh.vertices)
    scale = np.ptp(tree.vertices, axis=0).max()
    off = np.linalg.norm(back - mesh.vertices, axis=1) > tol * scale
    if raw is not None:
        off &= np.any(mesh.vertices != raw.vertices, axis=1)
    return not off.any()


@pytest.mark.parametrize("name, levels, level", [("sphere", 7, 6), ("torus", 8, 8), ("bunny.off", 9, 9),
                                                 ("camelhead.off", 8, 8)])
def test_clean_up_keeps_vertices_in_their_patches_and_the_topology(shared_mesh, name, levels, level):
    from fiedler.core.dual.cleanup import clean_dual, smooth_in_patches
    from fiedler.core.mesh.quality import mesh_quality

    path = name if name in ("sphere", "torus") else str(shared_mesh("real", name))
    tree = _tree(path, levels)
    raw = level_mesh(tree, level)
    assert raw.report.ok
    x, moved = smooth_in_patches(tree, raw)
    assert moved > 0
    smoothed = type(raw)(vertices=x, faces=raw.faces, patch_ids=raw.patch_ids, report=raw.report)
    assert _on_own_patch(tree, smoothed, raw)
    cleaned, stats = clean_dual(tree, raw)
    assert _on_own_patch(tree, cleaned, raw)
    assert np.array_equal(cleaned.patch_ids, raw.patch_ids)
    q0, q1 = mesh_quality(raw.vertices, raw.faces), mesh_quality(cleaned.vertices, cleaned.faces)
    for key in ("V", "F", "euler", "boundary_edges", "components"):
        assert q1[key] == q0[key], key
    assert q1["manifold"]
    assert q1["rr_min"] >= q0["rr_min"] and q1["rr_good_pct"] >= q0["rr_good_pct"]
    assert q1["rr_mean"] > q0["rr_mean"]
    assert stats["flips"] > 0 and stats["moved"] > 0
    # orientation kept: each cleaned triangle faces the way the input surface does near its patches
    labels = tree.labels_at(level)
    near = _patch_normals(tree, labels, cleaned.patch_ids)[cleaned.faces].sum(axis=1)
    assert np.all(np.einsum("ij,ij->i", _dual_normals(cleaned), near) > 0)


def test_repair_moves_a_bad_vertex_within_its_patch_and_never_lowers_the_minimum():
    from fiedler.core.dual.cleanup import repair_worst
    from fiedler.core.mesh.geometry import radius_ratio

    tree = _tree("sphere", 7)
    mesh = level_mesh(tree, 6)
    x = mesh.vertices.copy()
    # push one vertex towards a neighbour, inside its own patch (its patch's closest point to there)
    from fiedler.core.dual.cleanup import project_to_patches

    # the icosphere's Fiedler eigenvalue is threefold, so its tree (and its patches' room) differs
    # between CPUs' last bits: the first corner that, pushed 0.9 of the way to a neighbour within
    # its own patch, leaves a triangle below 0.5, so a repair is due
    start = x.copy()
    for v0, v1 in mesh.faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2):
        target = start.copy()
        target[v0] = start[v0] + 0.9 * (start[v1] - start[v0])
        x = start.copy()
        x[v0] = project_to_patches(tree, mesh.patch_ids, target)[v0]
        before = radius_ratio(x, mesh.faces).min()
        if before < 0.5:
            break
    fixed, n = repair_worst(tree, mesh.patch_ids, x, mesh.faces)
    after = radius_ratio(fixed, mesh.faces).min()
    assert after >= before
    moved = type(mesh)(vertices=fixed, faces=mesh.faces, patch_ids=mesh.patch_ids, report=mesh.report)
    assert _on_own_patch(tree, moved, type(mesh)(vertices=x, faces=mesh.faces, patch_ids=mesh.patch_ids,
                                                  report=mesh.report))
    assert before < 0.5
    assert n >= 1 and after > before


# ------------------------------------------------------------------ uniform meshes with repair
@cache
def _fine_sphere_tree():
    v, f = shapes.icosphere(4)
    return build_tree(v, f, 5)


def with_island(tree, a: int, b: int):
    """The tree with one triangle deep inside leaf ``b`` relabelled ``a``: ``a`` gets a second piece, ``b`` a hole."""
    lab = np.array(tree.labels)
    in_b = lab == b
    touches_other = np.zeros(len(tree.vertices), dtype=bool)
    touches_other[tree.faces[~in_b].ravel()] = True
    inside = np.flatnonzero(in_b & ~touches_other[tree.faces].any(axis=1))
    lab[inside[0]] = a
    return dataclasses.replace(tree, labels=lab)


def _manifold_with_euler(mesh, euler):
    t = topology(mesh.vertices, mesh.faces)
    assert mesh.report.ok and t["manifold"] and t["nonmanifold_edges"] == 0, t
    assert t["euler"] == euler
    return t


@pytest.mark.parametrize("a, b, merges, rounds, top", [(32, 33, 1, 1, 16), (32, 34, 3, 2, 8)])
def test_uniform_mesh_repairs_a_violation_at_the_last_level(a, b, merges, rounds, top):
    tree = with_island(_fine_sphere_tree(), a, b)
    plain = level_mesh(tree, 5)
    assert plain.report.non_disk_patches == 2 and set(plain.patch_ids[plain.bad_patches]) == {a, b}
    for clean in (False, True):
        u = uniform_mesh(tree, 5, clean=clean)
        assert u.details.repaired and not u.details.failed
        assert u.details.level_report == plain.report and u.details.bad_patches == 2
        t = _manifold_with_euler(u, 2)
        # siblings: one merge into the parent; cousins: their parents still hold the island, so one more round
        assert (u.details.merges, u.details.rounds, list(u.details.merged_nodes)) == (merges, rounds, [top])
        assert t["V"] == 2 ** 5 - u.details.merges == len(u.patch_ids)
        assert u.details.replaced == merges + 1  # the level patches below ``top``
        shift = 5 - (top.bit_length() - 1)
        assert set(np.setdiff1d(plain.patch_ids, u.patch_ids)) == set(range(top << shift, (top + 1) << shift))
        assert f"repaired: {u.details.replaced} patches merged into their parents" in u.details.summary()
        assert (u.details.clean_stats is not None) == clean
    strict = uniform_mesh(tree, 5, repair=False)
    assert not strict.details.repaired and strict.details.merges == 0 and strict.report == plain.report
    assert np.array_equal(strict.faces, plain.faces)
    assert strict.details.clean_stats is None and strict.details.summary() == ""


def test_uniform_mesh_without_violation_is_the_level_mesh():
    tree = _fine_sphere_tree()
    plain = level_mesh(tree, 5)
    u = uniform_mesh(tree, 5, clean=False)
    assert plain.report.ok and not u.details.repaired and not u.details.failed
    assert (u.details.merges, u.details.replaced, u.details.rounds) == (0, 0, 0)
    assert np.array_equal(u.faces, plain.faces) and np.array_equal(u.vertices, plain.vertices)
    assert np.array_equal(u.patch_ids, plain.patch_ids) and u.details.summary() == ""
    cleaned = uniform_mesh(tree, 5)
    assert cleaned.details.clean_stats is not None and np.array_equal(cleaned.patch_ids, plain.patch_ids)
    _manifold_with_euler(cleaned, 2)


def test_uniform_mesh_keeps_the_level_where_no_repair_helps():
    """A torus tree of 3 levels has no closed-ball antichain at all: the plain level is kept, counted."""
    v, f = shapes.torus(1.0, 0.35, 48, 16)
    tree = build_tree(v, f, 3)
    plain = level_mesh(tree, 2)
    assert not plain.report.ok
    u = uniform_mesh(tree, 2, max_rounds=3)
    assert u.details.failed and not u.details.repaired and u.details.merges == 0 and u.details.clean_stats is None
    assert np.array_equal(u.faces, plain.faces) and u.report == plain.report
    assert "not repaired" in u.details.summary()


def test_uniform_mesh_of_a_coarse_torus_level_comes_from_a_finer_level():
    """Level 2 of a torus (4 patches, too few for genus 1) is made from the first finer level that repairs."""
    tree = _tree("torus", 8)
    u = uniform_mesh(tree, 2, clean=False)
    assert u.details.repaired and not u.details.failed and u.details.source_level > 2
    t = _manifold_with_euler(u, 0)
    assert t["V"] == u.details.vertices_given > u.details.vertices_asked == 4


def test_uniform_mesh_repairs_real_trees_deep_down(shared_mesh):
    """The bunny tree needs no repair from its first closed-ball level; an island at its deepest level is repaired."""
    tree = _tree(str(shared_mesh("real", "bunny.off")), 9)
    euler = topology(tree.input_vertices, tree.input_faces)["euler"]
    levels = closed_ball_levels(tree)
    for j in range(levels.first_good_level, tree.depth + 1):
        assert not uniform_mesh(tree, j, clean=False).details.repaired
    leaves = tree.nodes_at(9)
    bad_tree = with_island(tree, int(leaves[0]), int(leaves[0]) ^ 1)
    u = uniform_mesh(bad_tree, 9)
    assert u.details.repaired and u.details.merges == 1
    t = _manifold_with_euler(u, euler)
    assert t["V"] == levels.reports[9].n_patches - 1


def test_coarsest_merged_ancestor():
    from fiedler.core.dual.uniform import coarsest_merged_ancestor

    merged = np.zeros(32, dtype=bool)
    merged[[2, 5, 13]] = True  # 13 lies below 6, which is not merged; 5 lies below 2
    labels = np.array([8, 9, 10, 11, 12, 13, 26, 27, 7, 3, 1])
    expected = np.array([2, 2, 2, 2, 12, 13, 13, 13, 7, 3, 1])
    assert np.array_equal(coarsest_merged_ancestor(labels, merged), expected)


def test_uniform_mesh_keeps_the_size_on_a_high_genus_surface(shared_mesh):
    """Fertility (genus 4): every level with 2^j >= 16 (g + b + 1) is a manifold of genus 4 with about 2^j vertices."""
    from fiedler.core.dual.uniform import within_tolerance

    tree = _tree(str(shared_mesh("real", "fertility.off")), 11)
    euler = topology(tree.input_vertices, tree.input_faces)["euler"]
    genus = (2 - euler) // 2
    first = int(np.ceil(np.log2(16 * (genus + 1))))
    for j in range(first, tree.depth + 1):
        u = uniform_mesh(tree, j, clean=False)
        t = _manifold_with_euler(u, euler)
        assert t["V"] == u.details.vertices_given and within_tolerance(t["V"], 2 ** j), (j, t["V"])
        assert u.details.as_dict()["vertices_asked"] == 2 ** j
