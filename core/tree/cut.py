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
``(p, b, c)``, keeping the orientation). A triangle splits at the two points of its own
cut first, so a crossed triangle ends up as the 1 + 2 split with the zero set on an
edge, however many points of neighbouring patches its edges also carry; an edge
crossed by the zero sets of both patches on its sides gets both points, in order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fiedler.core.mesh.topology import edge_keys, face_edge_keys

__all__ = ["CutResult", "cut_mesh"]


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
    new_lo, new_hi : (k,) int64
        The ends (lower index first) of the old edge every new vertex lies on.
    new_t : (k,) float64
        Where: new vertex ``nv + i`` is ``lo + t * (hi - lo)``, and a linear function's value there
        ``(1 - t)`` times its value at ``lo`` plus ``t`` times that at ``hi``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    parent: np.ndarray
    side: np.ndarray
    chord_length: np.ndarray
    n_kept: int
    new_lo: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    new_hi: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    new_t: np.ndarray = field(default_factory=lambda: np.zeros(0))


def cut_mesh(vertices: np.ndarray, faces: np.ndarray, patch: np.ndarray, corner_values: np.ndarray,
             active: np.ndarray, overwrite_values: bool = False) -> CutResult:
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
    overwrite_values : bool
        Let the cut use ``corner_values`` as its scratch array (it is then changed)
        instead of a copy: one (nf, 3) array less at the peak of a build's last level.

    Returns
    -------
    CutResult
    """
    nv = len(vertices)
    nf = len(faces)
    if overwrite_values:
        vals = corner_values
        vals[~active] = 1.0
    else:
        vals = np.where(active[:, None], corner_values, 1.0)
    pos = vals > 0
    nxt = [1, 2, 0]
    crossed = pos != pos[:, nxt]  # (nf, 3): edge i runs from corner i to corner i+1
    chord = np.zeros(nf)

    fi, ci = np.nonzero(crossed)
    del crossed
    if fi.size == 0:
        return CutResult(vertices.copy(), faces.copy(), np.arange(nf), _side_of(active, pos), chord, nf)
    # Each step in its own function, so that its temporaries (several per crossed edge) are
    # freed before the next: the last level of a build peaks here.
    point_of, p_lo, p_hi, p_t, p_key = _cut_points(vertices, faces, vals, patch, fi, ci, chord)
    all_vertices = np.concatenate([vertices, vertices[p_lo] + p_t[:, None] * (vertices[p_hi] - vertices[p_lo])])
    edge_first = np.flatnonzero(np.r_[True, p_key[1:] != p_key[:-1]])
    work = _split_slots(faces, nv, p_lo, p_hi, p_key, edge_first, fi, ci, point_of)
    del fi, ci, point_of, p_key
    F, parent = _refine(work, nv + edge_first)
    touched = np.zeros(nf, dtype=bool)
    touched[parent] = True  # every triangle on a split edge is split
    untouched = np.flatnonzero(~touched)
    del touched
    new_faces = np.concatenate([faces[untouched], F])
    new_parent = np.concatenate([untouched, parent])
    side_cut = _refined_side(faces, vals, F, parent, nv, p_lo, p_hi, p_t)
    del F, parent
    side = np.concatenate([np.where(pos[untouched, 0], 1, -1), side_cut])
    side = np.where(active[new_parent], side, 0).astype(np.int8)
    return CutResult(all_vertices, new_faces, new_parent, side, chord, len(untouched), p_lo, p_hi, p_t)


def _cut_points(vertices: np.ndarray, faces: np.ndarray, vals: np.ndarray, patch: np.ndarray, fi: np.ndarray,
                ci: np.ndarray, chord: np.ndarray) -> tuple[np.ndarray, ...]:
    """The new points on the crossed edges (triangle ``fi``, slot ``ci``), one per (edge, patch)
    and parameter, numbered by edge, then by parameter along the edge (from its lower vertex).

    Writes each crossed triangle's chord length into ``chord``. Returns the point of every
    crossing ((k,) int64) and each point's edge ends ``lo < hi``, parameter from ``lo`` and edge key.
    """
    nv = len(vertices)
    nxt = np.array([1, 2, 0])
    a = faces[fi, ci]
    b = faces[fi, nxt[ci]]
    va = vals[fi, ci]
    vb = vals[fi, nxt[ci]]
    t = va / (va - vb)  # from a to b
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    tc = np.where(a < b, t, 1.0 - t)
    point = vertices[a] + t[:, None] * (vertices[b] - vertices[a])

    # Chord of each crossed triangle: it has exactly two crossed edges.
    order = np.argsort(fi, kind="stable")
    pairs = point[order].reshape(-1, 2, 3)
    chord[fi[order][::2]] = np.linalg.norm(pairs[:, 0] - pairs[:, 1], axis=1)
    del point, pairs, order

    # One new vertex per (edge, patch); equal parameters from two patches are merged too.
    key = edge_keys(a, b, nv)
    pk = patch[fi]
    uniq = np.lexsort((tc, pk, key))
    key_s, pk_s, tc_s = key[uniq], pk[uniq], tc[uniq]
    first = np.ones(len(uniq), dtype=bool)
    first[1:] = (key_s[1:] != key_s[:-1]) | ((pk_s[1:] != pk_s[:-1]) & (tc_s[1:] != tc_s[:-1]))
    sel = uniq[first]
    point_of = np.empty(len(fi), dtype=np.int64)
    point_of[uniq] = np.cumsum(first) - 1
    by_edge = np.lexsort((tc[sel], key[sel]))
    sel = sel[by_edge]
    rank = np.empty(len(sel), dtype=np.int64)
    rank[by_edge] = np.arange(len(sel))
    return rank[point_of], lo[sel], hi[sel], tc[sel], key[sel]


@dataclass
class _Slots:
    """The triangles that touch a split edge, for :func:`_refine`, which takes them (and so frees them).

    ``F`` (m, 3) int64, the triangles to refine; ``parent`` (m,) int64, the old triangle of each;
    per edge slot (all (m, 3); slot i runs from corner i to corner i + 1): ``E``, ``R0``, ``R1``
    int64, the split edge (-1: none) and the range ``[R0, R1)`` of its points still on it; ``FW``
    bool, whether the slot runs in the direction of increasing edge parameter; ``own`` int64, the
    position of the triangle's own cut point on the slot's edge, or -1.
    """

    F: np.ndarray | None
    parent: np.ndarray | None
    E: np.ndarray | None
    R0: np.ndarray | None
    R1: np.ndarray | None
    FW: np.ndarray | None
    own: np.ndarray | None

    def take(self) -> tuple[np.ndarray, ...]:
        """The seven arrays, in field order; the slots keep none of them."""
        out = (self.F, self.parent, self.E, self.R0, self.R1, self.FW, self.own)
        self.F = self.parent = self.E = self.R0 = self.R1 = self.FW = self.own = None
        return out


def _split_slots(faces: np.ndarray, nv: int, p_lo: np.ndarray, p_hi: np.ndarray, p_key: np.ndarray,
                 edge_first: np.ndarray, fi: np.ndarray, ci: np.ndarray, point_of: np.ndarray) -> _Slots:
    """The triangles that touch a split edge, with their old indices and per-slot arrays (:class:`_Slots`)."""
    split_keys = p_key[edge_first]
    edge_count = np.diff(np.r_[edge_first, len(p_key)])
    # Both ends flagged first, then exact keys.
    flagged = np.zeros(nv, dtype=bool)
    flagged[p_lo] = True
    flagged[p_hi] = True
    maybe = np.flatnonzero(flagged[faces].sum(axis=1) >= 2)
    del flagged
    ek = face_edge_keys(faces[maybe], nv)
    slot_edge = np.minimum(np.searchsorted(split_keys, ek), len(split_keys) - 1)
    on_split = split_keys[slot_edge] == ek
    del ek
    hit = on_split.any(axis=1)
    sub = maybe[hit]
    E = np.where(on_split[hit], slot_edge[hit], -1)
    del on_split, slot_edge, maybe, hit
    F = faces[sub]
    R0 = np.zeros_like(E)
    R1 = np.where(E >= 0, edge_count[np.maximum(E, 0)], 0)
    FW = F < F[:, [1, 2, 0]]
    own = np.full(E.shape, -1, dtype=np.int64)
    row_of = np.full(len(faces), -1, dtype=np.int64)
    row_of[sub] = np.arange(len(sub))
    r_own = row_of[fi]
    own[r_own, ci] = point_of - edge_first[E[r_own, ci]]
    return _Slots(F, sub, E, R0, R1, FW, own)


def _refined_side(faces: np.ndarray, vals: np.ndarray, F: np.ndarray, parent: np.ndarray, nv: int,
                  p_lo: np.ndarray, p_hi: np.ndarray, p_t: np.ndarray) -> np.ndarray:
    """Side (+1 / -1) of every refined triangle ``F`` (in old triangle ``parent``): the sign of its
    parent's linear function at its centroid; new vertex ``nv + i`` is on edge ``p_lo[i], p_hi[i]``
    at ``p_t[i]``."""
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
    return np.where(total > 0, 1, -1)


def _side_of(active: np.ndarray, pos: np.ndarray) -> np.ndarray:
    side = np.where(pos.all(axis=1), 1, -1)
    return np.where(active, side, 0).astype(np.int8)


def _corner_value(pf: np.ndarray, pvals: np.ndarray, vertex: np.ndarray) -> np.ndarray:
    """Value of the parent triangle's function at one of its corners (given by vertex id)."""
    corner = np.where(pf[:, 0] == vertex, 0, np.where(pf[:, 1] == vertex, 1, 2))
    return pvals[np.arange(len(pf)), corner]


def _columns(*cols: np.ndarray) -> np.ndarray:
    """The 1-d arrays ``cols`` side by side, shape (m, len(cols))."""
    return np.stack(cols, axis=1)


def _refine(work: _Slots, edge_base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle at all the points on its edges, one edge split per round.

    A triangle splits first at the points of its own cut (so that the segment of its
    zero set between them becomes an edge), then at the others, middle first. Each
    point is one vertex shared by the triangles on both sides of its edge, so the
    result is conforming whatever order each triangle takes.

    Parameters
    ----------
    work : _Slots
        Taken (emptied), so that the rounds free what they no longer need.
    edge_base : (k,) int64
        Vertex id of the first point of every split edge (points are consecutive).

    Returns
    -------
    faces : (m', 3) int64
    parent : (m',) int64
    """
    F, parent, E, R0, R1, FW, own = work.take()
    done_faces, done_parent = [], []
    nxt, prv = np.array([1, 2, 0]), np.array([2, 0, 1])
    while len(F):
        pending = R1 > R0
        busy = pending.any(axis=1)
        done_faces.append(F[~busy])
        done_parent.append(parent[~busy])
        F, parent, E, R0, R1, FW, own = (x[busy] for x in (F, parent, E, R0, R1, FW, own))
        pending = pending[busy]
        if not len(F):
            break
        m = np.arange(len(F))
        has_own = own >= 0
        k = np.where(has_own.any(axis=1), np.argmax(has_own, axis=1), np.argmax(pending, axis=1))
        k1, k2 = nxt[k], prv[k]
        e, r0, r1, fw, j_own = E[m, k], R0[m, k], R1[m, k], FW[m, k], own[m, k]
        j = np.where(j_own >= 0, j_own, (r0 + r1) // 2)
        p = edge_base[e] + j
        x, y, z = F[m, k], F[m, k1], F[m, k2]
        # (x, y, z) split at p on x -> y gives (x, p, z) and (p, y, z), same orientation.
        xp0, xp1 = np.where(fw, r0, j + 1), np.where(fw, j, r1)
        py0, py1 = np.where(fw, j + 1, r0), np.where(fw, r1, j)
        none = np.full(len(F), -1, dtype=np.int64)
        zero = np.zeros(len(F), dtype=np.int64)
        false = np.zeros(len(F), dtype=bool)
        F = np.concatenate([_columns(x, p, z), _columns(p, y, z)])
        parent = np.concatenate([parent, parent])
        E = np.concatenate([_columns(e, none, E[m, k2]), _columns(e, E[m, k1], none)])
        R0 = np.concatenate([_columns(xp0, zero, R0[m, k2]), _columns(py0, R0[m, k1], zero)])
        R1 = np.concatenate([_columns(xp1, zero, R1[m, k2]), _columns(py1, R1[m, k1], zero)])
        FW = np.concatenate([_columns(fw, false, FW[m, k2]), _columns(fw, FW[m, k1], false)])
        own = np.concatenate([_columns(none, none, own[m, k2]), _columns(none, own[m, k1], none)])
    return np.concatenate(done_faces), np.concatenate(done_parent)
