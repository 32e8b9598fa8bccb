"""Exact cuts of a triangle mesh along the zero sets of piecewise-linear functions.

One call cuts every patch of a level at once. Each patch carries its own function
(values at the corners of its triangles, so a vertex on the border of two patches
may have two values). Every triangle the zero set crosses is split into three, two
on one side and one on the other; the point on a crossed edge is a new vertex shared
by every triangle of that edge, and a triangle of a *neighbouring* patch that shares
that edge is split in two there as well, so the refined mesh stays a crack-free
triangulation of the same surface.

The refinement is done as rounds of edge splits: in a round every triangle splits at
most one of its edges (``(a, b, c)`` split on ``ab`` at ``p`` gives ``(a, p, c)`` and
``(p, b, c)``, keeping the orientation), so a triangle crossed on two edges ends up as
the 1 + 2 split, and an edge crossed by the zero sets of both patches on its sides
gets both points, in order along the edge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.arrays import unique_ints


@dataclass(frozen=True)
class CutResult:
    """The refined mesh of one level's cuts.

    Attributes
    ----------
    vertices : (nv', 3) float64
        Old vertices first, unchanged, then the new points on crossed edges.
    faces : (nf', 3) int64
        Refined triangles; triangles not touched keep their index order first.
    parent : (nf',) int64
        The old triangle every new triangle lies in.
    side : (nf',) int8
        +1 or -1: the sign of the cut function of the triangle's patch on it
        (0 for triangles of patches that were not cut).
    chord_length : (nf,) float64
        Length of the zero-set segment inside every old triangle (0 where none).
    n_kept : int
        The first ``n_kept`` triangles are old triangles left as they were.
    """

    vertices: np.ndarray
    faces: np.ndarray
    parent: np.ndarray
    side: np.ndarray
    chord_length: np.ndarray
    n_kept: int


def cut_mesh(vertices: np.ndarray, faces: np.ndarray, patch: np.ndarray, corner_values: np.ndarray,
             active: np.ndarray) -> CutResult:
    """Cut every active patch along the zero set of its function.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    patch : (nf,) int64
        Patch of every triangle (points from different patches on one edge are
        kept apart, those of one patch are shared).
    corner_values : (nf, 3) float64
        Value of the triangle's patch function at each corner; no value may be
        exactly zero on active triangles.
    active : (nf,) bool
        Triangles of the patches being cut.

    Returns
    -------
    CutResult
    """
    nv = len(vertices)
    nf = len(faces)
    vals = np.where(active[:, None], corner_values, 1.0)
    pos = vals > 0
    nxt = [1, 2, 0]
    crossed = pos != pos[:, nxt]  # (nf, 3): edge i runs from corner i to corner i+1
    chord = np.zeros(nf)

    fi, ci = np.nonzero(crossed)
    if fi.size == 0:
        return CutResult(vertices.copy(), faces.copy(), np.arange(nf), _side_of(active, pos), chord, nf)

    a = faces[fi, ci]
    b = faces[fi, np.take(nxt, ci)]
    va = vals[fi, ci]
    vb = vals[fi, np.take(nxt, ci)]
    t = va / (va - vb)  # from a to b
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    tc = np.where(a < b, t, 1.0 - t)
    point = vertices[a] + t[:, None] * (vertices[b] - vertices[a])

    # Chord of each crossed triangle: it has exactly two crossed edges.
    order = np.argsort(fi, kind="stable")
    pairs = point[order].reshape(-1, 2, 3)
    chord[fi[order][::2]] = np.linalg.norm(pairs[:, 0] - pairs[:, 1], axis=1)

    # One new vertex per (edge, patch); equal parameters from two patches are merged too.
    key = lo * nv + hi
    pk = patch[fi]
    uniq = np.lexsort((tc, pk, key))
    key_s, pk_s, tc_s = key[uniq], pk[uniq], tc[uniq]
    first = np.ones(len(uniq), dtype=bool)
    first[1:] = (key_s[1:] != key_s[:-1]) | ((pk_s[1:] != pk_s[:-1]) & (tc_s[1:] != tc_s[:-1]))
    sel = uniq[first]
    p_lo, p_hi, p_t = lo[sel], hi[sel], tc[sel]
    new_ids = nv + np.arange(len(sel), dtype=np.int64)
    new_vertices = vertices[p_lo] + p_t[:, None] * (vertices[p_hi] - vertices[p_lo])
    all_vertices = np.concatenate([vertices, new_vertices])
    nv_total = len(all_vertices)

    # Work only on the triangles that touch a split edge (both ends flagged, then exact keys).
    flagged = np.zeros(nv, dtype=bool)
    flagged[p_lo] = True
    flagged[p_hi] = True
    maybe = np.flatnonzero(flagged[faces].sum(axis=1) >= 2)
    split_keys = unique_ints(p_lo * nv + p_hi)
    hit = _contains(split_keys, _edge_keys(faces[maybe], nv)).any(axis=1)
    sub = maybe[hit]
    touched = np.zeros(nf, dtype=bool)
    touched[sub] = True
    F = faces[sub].copy()
    parent = sub.copy()

    # Pending points: current sub-edge (u < w), parameter along u -> w, vertex id.
    pu, pw, ps, pv = p_lo.copy(), p_hi.copy(), p_t.copy(), new_ids
    done_faces, done_parent = [], []
    while pu.size:
        F, parent, pu, pw, ps, pv, final = _split_round(F, parent, pu, pw, ps, pv, nv_total)
        # A triangle with no pending edge can never get one: set it aside.
        done_faces.append(F[final])
        done_parent.append(parent[final])
        F, parent = F[~final], parent[~final]
    F = np.concatenate(done_faces + [F])
    parent = np.concatenate(done_parent + [parent])

    untouched = np.flatnonzero(~touched)
    new_faces = np.concatenate([faces[untouched], F])
    new_parent = np.concatenate([untouched, parent])

    # Side of a refined triangle: the sign of its parent's linear function at its centroid
    # (untouched triangles have one sign on all corners).
    origin_lo = np.concatenate([np.arange(nv), p_lo])
    origin_hi = np.concatenate([np.arange(nv), p_hi])
    origin_t = np.concatenate([np.zeros(nv), p_t])
    pf = faces[parent]
    pvals = vals[parent]
    total = np.zeros(len(F))
    for c in range(3):
        v = F[:, c]
        val_lo = _corner_value(pf, pvals, origin_lo[v])
        val_hi = _corner_value(pf, pvals, origin_hi[v])
        total += (1.0 - origin_t[v]) * val_lo + origin_t[v] * val_hi
    side_untouched = np.where(pos[untouched, 0], 1, -1)
    side = np.concatenate([side_untouched, np.where(total > 0, 1, -1)])
    side = np.where(active[new_parent], side, 0).astype(np.int8)
    return CutResult(all_vertices, new_faces, new_parent, side, chord, len(untouched))


def _side_of(active: np.ndarray, pos: np.ndarray) -> np.ndarray:
    side = np.where(pos.all(axis=1), 1, -1)
    return np.where(active, side, 0).astype(np.int8)


def _edge_keys(faces: np.ndarray, n: int) -> np.ndarray:
    """(m, 3) int64 key ``min * n + max`` of edge i (corner i to i+1) of every triangle."""
    a = faces
    b = faces[:, [1, 2, 0]]
    return np.minimum(a, b) * n + np.maximum(a, b)


def _contains(sorted_keys: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """Whether each of ``keys`` is in the sorted, non-empty array ``sorted_keys`` (same shape as ``keys``)."""
    idx = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[idx] == keys


def _corner_value(pf: np.ndarray, pvals: np.ndarray, vertex: np.ndarray) -> np.ndarray:
    """Value of the parent triangle's function at one of its corners (given by vertex id)."""
    match = pf == vertex[:, None]
    return np.where(match, pvals, 0.0).sum(axis=1)


def _split_round(F: np.ndarray, parent: np.ndarray, pu: np.ndarray, pw: np.ndarray, ps: np.ndarray,
                 pv: np.ndarray, n: int):
    """Split, in every triangle, at most one edge that still has pending points."""
    pkey = pu * n + pw
    order = np.lexsort((ps, pkey))
    pu, pw, ps, pv, pkey = pu[order], pw[order], ps[order], pv[order], pkey[order]
    start = np.ones(len(pkey), dtype=bool)
    start[1:] = pkey[1:] != pkey[:-1]
    first = np.flatnonzero(start)
    ukeys = pkey[first]
    # A fixed pseudo-random priority per edge decides which edge a triangle splits first.
    prio = (ukeys * np.int64(2654435761)) % np.int64(2147483647)

    ek = _edge_keys(F, n)
    idx = np.searchsorted(ukeys, ek)
    idx_c = np.minimum(idx, len(ukeys) - 1)
    pending = ukeys[idx_c] == ek
    score = np.where(pending, prio[idx_c], -1)
    pick = np.argmax(score, axis=1)
    has = score[np.arange(len(F)), pick] >= 0
    picked_edge = idx_c[np.arange(len(F)), pick]
    # An edge is split this round only if every triangle containing it picked it.
    containing = np.bincount(idx_c[pending], minlength=len(ukeys))
    picking = np.bincount(picked_edge[has], minlength=len(ukeys))
    chosen = (containing == picking) & (containing > 0)
    go = has & chosen[picked_edge]

    rows = np.flatnonzero(go)
    c = pick[rows]
    e = picked_edge[rows]
    a = F[rows, c]
    b = F[rows, (c + 1) % 3]
    cc = F[rows, (c + 2) % 3]
    p = pv[first[e]]
    keep = ~go
    F_new = np.concatenate([F[keep], np.stack([a, p, cc], 1), np.stack([p, b, cc], 1)])
    parent_new = np.concatenate([parent[keep], parent[rows], parent[rows]])
    final = np.concatenate([~has[keep], np.zeros(2 * len(rows), dtype=bool)])

    # Drop the used points; the others on a split edge move to the sub-edge beyond the point.
    used = np.zeros(len(pkey), dtype=bool)
    used_first = first[np.flatnonzero(chosen)]
    used[used_first] = True
    edge_of_point = np.searchsorted(ukeys, pkey)
    moved = chosen[edge_of_point] & ~used
    if moved.any():
        s0 = ps[first[edge_of_point[moved]]]
        p_id = pv[first[edge_of_point[moved]]]
        w = pw[moved]
        s_rel = (ps[moved] - s0) / (1.0 - s0)
        lo_new = np.minimum(p_id, w)
        hi_new = np.maximum(p_id, w)
        ps = ps.copy()
        pu = pu.copy()
        pw = pw.copy()
        ps[moved] = np.where(p_id < w, s_rel, 1.0 - s_rel)
        pu[moved] = lo_new
        pw[moved] = hi_new
    keep_p = ~used
    return F_new, parent_new, pu[keep_p], pw[keep_p], ps[keep_p], pv[keep_p], final
