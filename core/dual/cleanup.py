"""Clean-up of a tree's dual mesh: quality-improving flips, smoothing within the patches, repair.

Every step keeps the connectivity's topology (the same vertices, triangle count, orientation
and Euler characteristic), keeps every vertex on its own patch and never lowers the smallest
radius ratio; none makes a triangle face against the normals of its patches
(:func:`tree_normals`). :func:`clean_dual` runs them in order, with its knobs in one
:class:`CleanOptions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.dual.complex import DualMesh, HalfEdges
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import any_of_three, rows_differ, unique_ints
from fiedler.core.mesh.geometry import (
    angles,
    closest_points_on_triangles,
    face_areas_normals,
    face_cross,
    face_normals,
    radius_ratio,
    row_norms,
)
from fiedler.core.mesh.topology import directed_keys
from fiedler.core.tree.tree import FiedlerTree, level_of, sum_up_tree

__all__ = ["CleanOptions", "improve_by_flips", "tree_normals", "project_to_patches", "smooth_in_patches",
           "repair_worst", "clean_dual"]


@dataclass(frozen=True)
class CleanOptions:
    """Knobs of :func:`clean_dual` (the defaults are what ``fiedler remesh`` uses).

    Attributes
    ----------
    iterations : int
        Smoothing iterations (:func:`smooth_in_patches`).
    step : float
        Fraction of the way to the neighbours' mean moved per smoothing iteration.
    keep_above : float
        A smoothing move may lower a triangle's radius ratio only while it stays above this.
    repair_below : float
        Triangles below this radius ratio are repaired (:func:`repair_worst`).
    repair_rounds : int
    max_passes : int
        Passes of each round of flips (:func:`improve_by_flips`).
    min_gain : float
        Smallest gain of radius ratio for a flip.
    """

    iterations: int = 3
    step: float = 1.0
    keep_above: float = 0.5
    repair_below: float = 0.5
    repair_rounds: int = 8
    max_passes: int = 50
    min_gain: float = 1e-6


def improve_by_flips(vertices: np.ndarray, faces: np.ndarray, max_passes: int = 50,
                     min_gain: float = 1e-6, vertex_normals: np.ndarray | None = None,
                     valence: bool = False, valence_floor: float = 0.3,
                     halfedges: HalfEdges | None = None) -> tuple[np.ndarray, int]:
    """Quality-improving edge flips that keep the vertices and the topology.

    An interior edge ``ab`` with triangles ``abc`` and ``bad`` is flipped to ``cd`` when the
    smaller radius ratio of the two triangles grows by more than ``min_gain``, ``cd`` is
    not already an edge, ``a`` and ``b`` keep at least three edges each, and the flip
    neither folds nor flattens the surface (both new normals within 60 degrees of the old
    pair's mean normal; the new dihedral no sharper than the old one, or than 37
    degrees). Each pass flips a vertex-disjoint set of the best candidates at once
    (vectorised), so the flips of one pass cannot interact; passes repeat until none is
    left. The smallest radius ratio of the mesh never decreases.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        An oriented manifold mesh (e.g. a dual mesh without violations).
    max_passes : int
    min_gain : float
    vertex_normals : (n, 3) float64, optional
        Reference normals (e.g. each patch's area-weighted normal): a new triangle must
        face the way the sum of its corners' normals does.
    valence : bool
        Flip to bring the valences of the four vertices closer to 6 (on the boundary, one
        more than the 60-degree wedges of the vertex's angle: 4 where the boundary is straight)
        instead: an edge is flipped when the sum of squared deviations drops and both new
        triangles keep a radius ratio above ``min(valence_floor, the old smaller one)``
        (the same geometric guards apply). The smallest radius ratio may then drop, down to
        that floor.
    valence_floor : float
    halfedges : HalfEdges, optional
        The half-edges of ``faces``, kept from an earlier call (the vertices may have moved
        since): flipped in place, its ``faces`` array returned, no copy made.

    Returns
    -------
    faces : (m, 3) int64
        The new triangles (same count and orientation).
    n_flips : int
    """
    v = np.asarray(vertices, dtype=np.float64)
    nv = v.shape[0]
    if halfedges is not None:
        f, he = halfedges.faces, halfedges
    else:
        f = np.array(faces, dtype=np.int64, copy=True).reshape(-1, 3)
        he = HalfEdges(f, nv) if f.shape[0] >= 2 else None  # updated locally by every pass's flips
    total = 0
    focus = None  # after a pass only edges near its candidates can change
    # the vertices do not move: each triangle's radius ratio, normal and angles are computed once
    # and again only for the rows a pass flipped
    face_rr = face_n = face_angles = None
    for _ in range(int(max_passes)):
        if he is None:
            break
        f = he.faces
        if face_rr is None:
            face_rr, face_n = radius_ratio(v, f), face_normals(v, f)
            face_angles = angles(v, f) if valence else None
        h = np.flatnonzero(he.twin > np.arange(he.twin.size))
        t = he.twin[h]
        fa, fb = h // 3, t // 3
        a, b = he.src[h], he.dst[h]
        c = f[fa, (h % 3 + 2) % 3]
        d = f[fb, (t % 3 + 2) % 3]
        if focus is not None:
            # an edge none of whose four vertices belonged to a candidate of the last pass
            # has the same triangles, degrees and opposite edge as then: still no candidate
            near = focus[a] | focus[b] | focus[c] | focus[d]
            h, t, fa, fb, a, b, c, d = h[near], t[near], fa[near], fb[near], a[near], b[near], c[near], d[near]
        degree = he.degree
        # the cheap tests first; the geometry of a flip only for the edges that pass them
        ok = (c != d) & (degree[a] > 3) & (degree[b] > 3)
        if valence:
            # boundary vertices: one more edge than the 60-degree wedges of their angle (4 where it is flat)
            corner_angle = np.bincount(f.ravel(), weights=face_angles.ravel(), minlength=nv)
            opt = np.where(he.on_boundary, np.maximum(np.rint(corner_angle / (np.pi / 3)), 1) + 1, 6)
            dev = (degree - opt).astype(np.float64)
            before = dev[a] ** 2 + dev[b] ** 2 + dev[c] ** 2 + dev[d] ** 2
            after = (dev[a] - 1) ** 2 + (dev[b] - 1) ** 2 + (dev[c] + 1) ** 2 + (dev[d] + 1) ** 2
            ok &= after < before  # (integer test: the flip's geometry only where the valences gain)
        ok[ok] = ~he.has_edges(c[ok], d[ok])
        old_rr = np.minimum(face_rr[fa], face_rr[fb])
        t1 = np.stack([c, a, d], axis=1)
        t2 = np.stack([d, b, c], axis=1)
        new_rr = np.zeros(h.size)
        new_rr[ok] = np.minimum(radius_ratio(v, t1[ok]), radius_ratio(v, t2[ok]))
        if valence:
            improves = new_rr > np.minimum(old_rr, valence_floor)
            score = (before - after) + 1e-3 * (new_rr - old_rr)
        else:
            improves = new_rr > old_rr + min_gain
            score = new_rr - old_rr
        ok &= improves
        sel = np.flatnonzero(ok)
        na, nb, n1, n2 = face_n[fa[sel]], face_n[fb[sel]], face_normals(v, t1[sel]), face_normals(v, t2[sel])
        mean = na + nb
        mean /= np.maximum(row_norms(mean)[:, None], 1e-300)
        old_dihedral = np.einsum("ij,ij->i", na, nb)
        new_dihedral = np.einsum("ij,ij->i", n1, n2)
        good = ((np.einsum("ij,ij->i", n1, mean) > 0.5) & (np.einsum("ij,ij->i", n2, mean) > 0.5)
                & (new_dihedral >= np.minimum(old_dihedral, 0.8)))
        if vertex_normals is not None:
            good &= _faces_agree(n1, t1[sel], vertex_normals) & _faces_agree(n2, t2[sel], vertex_normals)
        ok[sel] = good
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            break
        gain = score[cand]
        # the best candidate of each of its four vertices (ties: lowest edge) is flipped
        quad = np.stack([a[cand], b[cand], c[cand], d[cand]], axis=1)
        focus = np.zeros(nv, dtype=bool)
        focus[quad.ravel()] = True
        best = np.full(nv, -np.inf)
        np.maximum.at(best, quad.ravel(), np.repeat(gain, 4))
        top = (gain[:, None] == best[quad]).all(axis=1)
        first = np.full(nv, np.iinfo(np.int64).max)
        idx = np.flatnonzero(top)
        np.minimum.at(first, quad[idx].ravel(), np.repeat(idx, 4))
        chosen = idx[(first[quad[idx]] == idx[:, None]).all(axis=1)]
        if chosen.size == 0:
            break
        e = cand[chosen]
        he.flip(h[e])
        total += int(e.size)
        rows = np.concatenate([fa[e], fb[e]])
        face_rr[rows], face_n[rows] = radius_ratio(v, f[rows]), face_normals(v, f[rows])
        if valence:
            face_angles[rows] = angles(v, f[rows])
    return f, total


def _faces_agree(normals: np.ndarray, tri: np.ndarray, vertex_normals: np.ndarray) -> np.ndarray:
    """Whether each triangle's normal, (m, 3), faces the way the sum of its corners' reference normals does."""
    ref = vertex_normals[tri[:, 0]] + vertex_normals[tri[:, 1]] + vertex_normals[tri[:, 2]]
    return np.einsum("ij,ij->i", normals, ref) > 0


def tree_normals(tree: FiedlerTree) -> np.ndarray:
    """Area-weighted normal sum of every node's patch, (n_nodes, 3) float64, computed once per tree."""
    out = tree._cache.get("dual.normals")
    if out is None:
        area, n = face_areas_normals(tree.vertices, tree.faces)
        leaf = np.asarray(tree.labels)
        per_leaf = np.stack([np.bincount(leaf, weights=area * n[:, k], minlength=tree.n_nodes) for k in range(3)],
                            axis=1)
        out = sum_up_tree(per_leaf)
        out.setflags(write=False)
        tree._cache["dual.normals"] = out
    return out


def _subtree_face_order(tree: FiedlerTree) -> tuple[np.ndarray, np.ndarray, int]:
    """Refined triangles ordered so that every node's triangles are contiguous (once per tree).

    Returns the order, (nf,) int64, each triangle's leaf in that order as its in-order position
    at the deepest level, (nf,) int64 (ascending), and that level.
    """
    out = tree._cache.get("dual.face_order")
    if out is None:
        leaf = np.asarray(tree.labels, dtype=np.int64)
        lv = level_of(leaf)
        depth = int(lv.max()) if lv.size else 0
        key = leaf << (depth - lv)  # in-order position of the leaf at the deepest level
        order = np.argsort(key, kind="stable")
        key = key[order]
        order.setflags(write=False)
        key.setflags(write=False)
        out = tree._cache["dual.face_order"] = (order, key, depth)
    return out


def _subtree_face_geometry(tree: FiedlerTree) -> tuple[np.ndarray, ...]:
    """The refined triangles in subtree order: corners ``a, b, c``, centroids and radii (once per tree).

    Corners and centroids (nf, 3) float64, radii (nf,) float64: the largest distance of a
    corner to the centroid.
    """
    out = tree._cache.get("dual.face_geometry")
    if out is None:
        f = np.asarray(tree.faces)[_subtree_face_order(tree)[0]]
        v = tree.vertices
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        centroid = (a + b + c) / 3.0
        radius = np.sqrt(np.max([np.einsum("ij,ij->i", e - centroid, e - centroid) for e in (a, b, c)], axis=0))
        for arr in (a, b, c, centroid, radius):
            arr.setflags(write=False)
        out = tree._cache["dual.face_geometry"] = (a, b, c, centroid, radius)
    return out


def project_to_patches(tree: FiedlerTree, patch_ids: np.ndarray, points: np.ndarray, _prepared=None) -> np.ndarray:
    """Closest point to each point on the refined triangles of its own patch.

    Parameters
    ----------
    tree : FiedlerTree
    patch_ids : (p,) int64
        Nodes of an antichain covering the surface (sorted), e.g. a :class:`DualMesh`'s.
    points : (p, 3) float64
        One point per patch.

    Returns
    -------
    (p, 3) float64
        On the surface of each patch.
    """
    owner, new_run, a, b, c, centroid, radius = (_prepared if _prepared is not None
                                                 else _patch_surfaces(tree, patch_ids))
    q = np.asarray(points, dtype=np.float64)[owner]
    # a triangle nearer than its patch's nearest centroid has its centroid within that distance
    # plus its radius: only those are measured exactly (the same closest point, far fewer triangles)
    to_centroid = np.linalg.norm(q - centroid, axis=1)
    starts = np.flatnonzero(new_run)
    run = np.cumsum(new_run) - 1
    near = np.minimum.reduceat(to_centroid, starts)[run]
    keep = np.flatnonzero(to_centroid - radius <= near * (1.0 + 1e-9))
    close = closest_points_on_triangles(q[keep], a[keep], b[keep], c[keep])
    diff = close - q[keep]
    d = np.full(owner.size, np.inf)
    d[keep] = np.einsum("ij,ij->i", diff, diff)
    best = np.minimum.reduceat(d, starts)
    is_best = d == best[run]
    first = np.full(len(patch_ids), -1, dtype=np.int64)
    idx = np.flatnonzero(is_best)[::-1]
    first[owner[idx]] = idx
    where = np.full(owner.size, -1, dtype=np.int64)
    where[keep] = np.arange(keep.size)
    return close[where[first]]


def _patch_surfaces(tree: FiedlerTree, patch_ids: np.ndarray):
    """Refined triangles in subtree order with their patch index, run starts, corners, centroids and radii."""
    _order, start, count = _patch_face_runs(tree, patch_ids)
    by_start = np.argsort(start, kind="stable")
    owner = np.repeat(by_start, count[by_start])
    new_run = np.ones(owner.size, dtype=bool)
    new_run[1:] = owner[1:] != owner[:-1]
    return (owner, new_run) + _subtree_face_geometry(tree)


def smooth_in_patches(tree: FiedlerTree, mesh: DualMesh, iterations: int = 3, step: float = 1.0,
                      keep_above: float = 0.5) -> tuple[np.ndarray, int]:
    """Move every dual vertex within its own patch towards the centre of its neighbours.

    Each iteration moves every vertex tangentially (along the dual's vertex normal) by
    ``step`` times the way to the mean of its neighbours, then back onto its own patch
    (the closest point of the patch's refined triangles), and keeps a move only if no
    triangle around the vertex ends below ``min(its old radius ratio, keep_above)`` or
    turns by more than 60 degrees or against its patches' normals (moves are reverted until
    that holds for every triangle). So no triangle gets worse than it was unless it stays good, the smallest
    radius ratio and the share of good triangles never decrease, each vertex stays on its
    patch and the connectivity is unchanged.

    Parameters
    ----------
    tree : FiedlerTree
    mesh : DualMesh
        A dual mesh of an antichain of ``tree`` (e.g. from :func:`level_mesh`).
    iterations : int
    step : float
    keep_above : float

    Returns
    -------
    vertices : (p, 3) float64
    n_moved : int
        Vertices that moved at least once.
    """
    x = np.array(mesh.vertices, dtype=np.float64, copy=True)
    f = np.asarray(mesh.faces, dtype=np.int64)
    p = x.shape[0]
    if f.shape[0] == 0:
        return x, 0
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    keys = unique_ints(directed_keys(edges[:, 0], edges[:, 1], p))
    ea, eb = keys // p, keys % p
    n_nb = np.bincount(ea, minlength=p)
    moved = np.zeros(p, dtype=bool)
    prepared = _patch_surfaces(tree, mesh.patch_ids)
    ref = tree_normals(tree)[mesh.patch_ids]

    for _ in range(int(iterations)):
        rr_old = radius_ratio(x, f)
        fn_old = face_cross(x, f)
        vn = np.zeros_like(x)
        for i in range(3):
            vn += np.stack([np.bincount(f[:, i], weights=fn_old[:, k], minlength=p) for k in range(3)], axis=1)
        vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
        mean = np.stack([np.bincount(ea, weights=x[eb, k], minlength=p) for k in range(3)], axis=1)
        mean /= np.maximum(n_nb, 1)[:, None]
        delta = step * (mean - x)
        delta -= np.einsum("ij,ij->i", delta, vn)[:, None] * vn
        proposal = project_to_patches(tree, mesh.patch_ids, x + delta, prepared)
        accept = np.ones(p, dtype=bool)
        floor = np.minimum(rr_old, keep_above)
        un_old = face_normals(x, f)
        agree_old = _faces_agree(un_old, f, ref)
        for _round in range(64):
            y = np.where(accept[:, None], proposal, x)
            un = face_normals(y, f)
            bad = ((radius_ratio(y, f) < floor) | (np.einsum("ij,ij->i", un, un_old) < 0.5)
                   | (agree_old & ~_faces_agree(un, f, ref)))
            bad &= any_of_three(accept[f])
            if not bad.any():
                break
            accept[f[bad].ravel()] = False
        else:
            accept[:] = False
        y = np.where(accept[:, None], proposal, x)
        moved |= accept & rows_differ(y, x)
        x = y
    return x, int(np.count_nonzero(moved))


def _patch_face_runs(tree: FiedlerTree, patch_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The refined triangles of every patch as runs of the subtree order.

    Returns
    -------
    faces : (nf,) int64
        Refined triangles in the subtree order (each patch's contiguous).
    start, count : (p,) int64
        Each patch's run in ``faces``.
    """
    order, depth_key, depth = _subtree_face_order(tree)
    ids = np.asarray(patch_ids, dtype=np.int64)
    p_lo = ids << (depth - level_of(ids))
    p_hi = (ids + 1) << (depth - level_of(ids))
    start = np.searchsorted(depth_key, p_lo, side="left")
    return np.asarray(order), start, np.searchsorted(depth_key, p_hi, side="left") - start


def repair_worst(tree: FiedlerTree, patch_ids: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                 below: float = 0.5, rounds: int = 8, neighbours: bool = False,
                 max_points: int = 0) -> tuple[np.ndarray, int]:
    """Move the vertices of bad triangles to the best point of their own patch.

    For every vertex of a triangle with radius ratio below ``below``, the centroids of its
    patch's refined triangles (points of the patch) are tried as its position; the one that
    most raises the smallest radius ratio of the vertex's triangles is taken if it raises
    it, lowers no triangle below ``min(its old radius ratio, below)`` and turns none by more
    than 60 degrees. Each round moves vertices that share no triangle (the best gain of
    their neighbourhood), so the smallest radius ratio never decreases. With
    ``neighbours`` the points of the patches of the vertex's neighbours are tried too
    (for meshes whose vertices left their own patches, e.g. :func:`~fiedler.core.dual.surface.relax_dual`'s);
    ``max_points`` > 0 tries at most that many points of each patch, spread over its triangles.

    Returns
    -------
    vertices : (p, 3) float64
    n_moves : int
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.asarray(faces, dtype=np.int64)
    p = x.shape[0]
    if f.shape[0] == 0:
        return x, 0
    order, run_start, run_count = _patch_face_runs(tree, patch_ids)
    ref = tree_normals(tree)[np.asarray(patch_ids)]
    tv, tf = tree.vertices, np.asarray(tree.faces)
    # vertex -> incident triangles (CSR)
    inc_v = f.ravel()
    inc_f = np.repeat(np.arange(f.shape[0]), 3)
    by_v = np.argsort(inc_v, kind="stable")
    inc_v, inc_f = inc_v[by_v], inc_f[by_v]
    inc_ptr = np.concatenate([[0], np.cumsum(np.bincount(inc_v, minlength=p))])
    total = 0

    for _ in range(int(rounds)):
        rr = radius_ratio(x, f)
        worst = np.flatnonzero(rr < below)
        if worst.size == 0:
            break
        cand_v = unique_ints(f[worst].ravel())
        # (vertex, patch) pairs, then (vertex, candidate point) pairs
        src_v, src_p = cand_v, cand_v
        if neighbours:
            e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            e = np.concatenate([e, e[:, ::-1], np.stack([cand_v, cand_v], axis=1)])
            e = e[np.isin(e[:, 0], cand_v)]
            keys = unique_ints(directed_keys(e[:, 0], e[:, 1], p))
            src_v, src_p = keys // p, keys % p
        full = run_count[src_p]
        n_c = np.minimum(full, max_points) if max_points else full
        pair_v = np.repeat(src_v, n_c)
        pair_first = np.concatenate([[0], np.cumsum(n_c)[:-1]])
        rank = np.arange(pair_v.size) - np.repeat(pair_first, n_c)  # 0 .. n_c - 1 within each pair
        spread = (rank * np.repeat(full, n_c)) // np.maximum(np.repeat(n_c, n_c), 1)  # evenly over the run
        pair_face = order[np.repeat(run_start[src_p], n_c) + spread]
        pair_pos = tv[tf[pair_face]].mean(axis=1)
        # (pair, incident triangle) rows
        deg = inc_ptr[pair_v + 1] - inc_ptr[pair_v]
        row_pair = np.repeat(np.arange(pair_v.size), deg)
        row_first = np.concatenate([[0], np.cumsum(deg)[:-1]])
        row_tri = inc_f[np.repeat(inc_ptr[pair_v] - row_first, deg) + np.arange(row_pair.size)]
        corners = x[f[row_tri]]
        is_me = f[row_tri] == pair_v[row_pair][:, None]
        corners = np.where(is_me[:, :, None], pair_pos[row_pair][:, None, :], corners)
        corner_v = corners.reshape(-1, 3)
        corner_f = np.arange(corner_v.shape[0], dtype=np.int64).reshape(-1, 3)
        new_rr = radius_ratio(corner_v, corner_f)
        old_n = face_normals(x, f[row_tri])
        new_n = face_normals(corner_v, corner_f)
        ok_row = ((new_rr >= np.minimum(rr[row_tri], below)) & (np.einsum("ij,ij->i", old_n, new_n) > 0.5)
                  & (_faces_agree(new_n, f[row_tri], ref) | ~_faces_agree(old_n, f[row_tri], ref)))
        ok_pair = np.bincount(row_pair, weights=~ok_row, minlength=pair_v.size) == 0
        score = np.full(pair_v.size, np.inf)
        np.minimum.at(score, row_pair, new_rr)
        score = np.where(ok_pair, score, -np.inf)
        current = np.full(p, np.inf)
        np.minimum.at(current, inc_v, rr[inc_f])
        # best candidate per vertex
        best = np.full(p, -np.inf)
        np.maximum.at(best, pair_v, score)
        gain = best[cand_v] - current[cand_v]
        improving = cand_v[gain > 1e-9]
        if improving.size == 0:
            break
        g = np.full(p, -np.inf)
        g[improving] = (best - current)[improving]
        # independent set: the best gain among the vertices of all its triangles (ties: lowest index)
        tri_best = g[f].max(axis=1)
        nb_best = np.full(p, -np.inf)
        np.maximum.at(nb_best, inc_v, tri_best[inc_f])
        chosen = improving[g[improving] >= nb_best[improving]]
        tri_first = np.where(g[f] == tri_best[:, None], f, p).min(axis=1)
        lowest = np.full(p, p)
        np.minimum.at(lowest, inc_v, tri_first[inc_f])
        chosen = chosen[lowest[chosen] == chosen]
        pick = np.flatnonzero(np.isin(pair_v, chosen) & (score == best[pair_v]))
        first_pick = np.full(p, -1)
        first_pick[pair_v[pick[::-1]]] = pick[::-1]
        x[chosen] = pair_pos[first_pick[chosen]]
        total += int(chosen.size)
    return x, total


def clean_dual(tree: FiedlerTree, mesh: DualMesh, options: CleanOptions | None = None) -> tuple[DualMesh, dict]:
    """The light clean-up of a tree's dual mesh: flips, smoothing within the patches, repair, flips.

    :func:`improve_by_flips`, then :func:`smooth_in_patches`, flips again,
    :func:`repair_worst` on the triangles still below ``options.repair_below`` and a last
    round of flips. Every vertex stays on its own patch (a moved one lies on the patch's
    refined triangles), the connectivity keeps its topology (the same vertices, triangle
    count, orientation and Euler characteristic), no triangle is made to face against the
    normals of its patches (:func:`tree_normals`) and the smallest radius ratio never
    decreases. A mesh that violates the closed-ball property is returned unchanged.

    Parameters
    ----------
    tree : FiedlerTree
    mesh : DualMesh
        A dual mesh of an antichain of ``tree`` (or a
        :class:`~fiedler.core.dual.result.MeshResult`, which has the same fields).
    options : CleanOptions, optional
        Default :class:`CleanOptions()`.

    Returns
    -------
    DualMesh
        Triangles changed by a flip get ``face_zero_cell == -1``.
    stats : dict
        ``flips``, ``moved`` (vertices moved by the smoothing) and ``repaired`` (moves of the repair).
    """
    o = options if options is not None else CleanOptions()
    if not mesh.report.ok or mesh.faces.shape[0] == 0:
        return mesh, {"flips": 0, "moved": 0, "repaired": 0}
    ref = tree_normals(tree)[mesh.patch_ids]

    def flips(x, tri):
        return improve_by_flips(x, tri, max_passes=o.max_passes, min_gain=o.min_gain, vertex_normals=ref)

    try:
        tri, n1 = flips(mesh.vertices, mesh.faces)
    except FiedlerError:  # not a manifold after all (e.g. built with check_patches=False)
        return mesh, {"flips": 0, "moved": 0, "repaired": 0}
    staged = DualMesh(vertices=mesh.vertices, faces=tri, patch_ids=mesh.patch_ids, report=mesh.report)
    x, moved = smooth_in_patches(tree, staged, iterations=o.iterations, step=o.step, keep_above=o.keep_above)
    tri, n2 = flips(x, tri)
    x, repaired = repair_worst(tree, mesh.patch_ids, x, tri, below=o.repair_below, rounds=o.repair_rounds)
    tri, n3 = flips(x, tri)
    zc = np.where((tri == mesh.faces).all(axis=1), mesh.face_zero_cell, -1) if mesh.face_zero_cell.size else \
        mesh.face_zero_cell
    out = DualMesh(vertices=x, faces=tri, patch_ids=mesh.patch_ids, report=mesh.report, face_zero_cell=zc,
                   bad_patches=mesh.bad_patches)
    return out, {"flips": int(n1 + n2 + n3), "moved": int(moved), "repaired": int(repaired)}
