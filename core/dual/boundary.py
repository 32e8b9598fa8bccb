"""Patch boundaries as permutations: loops, runs between 0-cells, the patches around each 0-cell.

The vectorised walks behind :mod:`fiedler.core.dual.complex`. A labelling's patch-boundary
half-edges (:class:`Boundary`) form a permutation (the next half-edge along the same patch's
boundary); its cycles are the boundary loops, found by pointer doubling (:func:`cycle_min`),
and cut into runs at the 0-cells (:func:`nearest_mark_back`, :func:`loops_from_succ`). The
patches met turning around every 0-cell are read by one lock-step walk
(:func:`zero_cell_sequences`) and fanned into dual triangles (:func:`fan_anchors`,
:func:`fan_triangles`). Every index array is int64 unless stated; half-edge ``h = 3 f + i``
runs from corner ``i`` of face ``f`` to corner ``i + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.mesh.topology import edge_keys

__all__ = ["Boundary", "Loops", "first_per_group", "next_in_face", "cycle_min", "nearest_mark_back", "rotate_to",
           "loops_from_succ", "zero_cell_sequences", "fan_triangles", "fan_anchors", "canonical_rotation"]


def first_per_group(group: np.ndarray, n: int) -> np.ndarray:
    """Index of the first element of each group value 0..n-1 (-1 where absent)."""
    out = np.full(n, -1, dtype=np.int64)
    rev = np.arange(group.size - 1, -1, -1)
    out[group[rev]] = rev
    return out


def next_in_face(h: np.ndarray) -> np.ndarray:
    """The half-edge after ``h`` in its triangle."""
    return h - h % 3 + (h + 1) % 3


@dataclass(frozen=True)
class Loops:
    """The boundary loops of every patch.

    Attributes
    ----------
    loop_heads : (l,) int64
        One element per loop.
    head : (b,) int64
        The element starting each element's run between 0-cells (a loop without 0-cells is
        one run, started at its smallest element).
    """

    loop_heads: np.ndarray
    head: np.ndarray


def cycle_min(succ: np.ndarray) -> np.ndarray:
    """Smallest element of each cycle of a permutation, by pointer doubling (log rounds)."""
    small = np.int32 if succ.size < 2 ** 31 else np.int64
    label = np.arange(succ.size, dtype=small)
    ptr = succ.astype(small)
    while True:
        new = np.minimum(label, label[ptr])
        if np.array_equal(new, label):
            return label.astype(np.int64)
        label = new
        ptr = ptr[ptr]


def nearest_mark_back(succ: np.ndarray, mark: np.ndarray, walk: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """For every element the nearest marked element going backwards (itself if marked).

    Walks forward from every mark for up to ``walk`` steps (each element is visited once),
    then finishes the long runs by pointer doubling on the elements still open.

    Returns
    -------
    head : (n,) int64
        The nearest mark, where the element's cycle holds one.
    unmarked : (u,) int64
        The elements of cycles without a mark (their ``head`` is meaningless).
    """
    n = succ.size
    head = np.full(n, -1, dtype=np.int64)
    owner = np.flatnonzero(mark)
    head[owner] = owner
    cur = succ[owner]
    for _ in range(int(walk)):
        keep = ~mark[cur]
        cur, owner = cur[keep], owner[keep]
        if cur.size == 0:
            break
        head[cur] = owner
        cur = succ[cur]
    open_ = np.flatnonzero(head < 0)
    if open_.size == 0:
        return head, open_
    done = head >= 0
    pred = np.empty(n, dtype=np.int64)
    pred[succ] = np.arange(n)
    ptr = np.where(done, np.arange(n), pred)
    active = open_[~done[ptr[open_]]]
    rounds = 0
    while active.size and (1 << rounds) <= n:
        ptr[active] = ptr[ptr[active]]
        active = active[~done[ptr[active]]]
        rounds += 1
    resolved = open_[done[ptr[open_]]]
    head[resolved] = head[ptr[resolved]]
    return head, active


def rotate_to(start: np.ndarray, stop: np.ndarray, step) -> np.ndarray:
    """Follow ``step`` from every ``start`` until an element with ``stop`` set (lock-step, vectorised)."""
    cur = np.array(start, dtype=np.int64, copy=True)
    active = np.flatnonzero(~stop[cur])
    while active.size:
        c = step(cur[active])
        cur[active] = c
        active = active[~stop[c]]
    return cur


def loops_from_succ(succ: np.ndarray, mark: np.ndarray) -> Loops:
    """Loops and runs between marked elements of the boundary permutation ``succ`` (indices into itself).

    Runs come from the nearest mark back; the loops through marks are the cycles of the much
    shorter permutation of runs (run -> the run after its last element); a loop without a
    mark is one run, started at its smallest element.
    """
    nb = succ.size
    mark = np.asarray(mark, dtype=bool)
    head, unmarked = nearest_mark_back(succ, mark)
    loop_heads = []
    if unmarked.size:
        local = np.full(nb, -1, dtype=np.int64)
        local[unmarked] = np.arange(unmarked.size)
        smallest = unmarked[cycle_min(local[succ[unmarked]])]
        head[unmarked] = smallest
        loop_heads.append(unmarked[smallest == unmarked])
    runs = np.flatnonzero(mark)
    if runs.size:
        rank = np.full(nb, -1, dtype=np.int64)
        rank[runs] = np.arange(runs.size)
        ends = np.flatnonzero(mark[succ])
        next_run = np.empty(runs.size, dtype=np.int64)
        next_run[rank[head[ends]]] = rank[succ[ends]]
        loop_heads.append(runs[cycle_min(next_run) == np.arange(runs.size)])
    loop_heads = np.sort(np.concatenate(loop_heads)) if loop_heads else np.zeros(0, np.int64)
    return Loops(loop_heads=loop_heads, head=head)


@dataclass
class Boundary:
    """The patch-boundary half-edges of one labelling, in ascending half-edge order.

    ``src``/``dst`` index a vertex space of ``vertex_ids.size`` vertices (all mesh vertices,
    or only those that can lie on a patch boundary); ``twin`` and ``succ`` index the
    boundary itself (``twin`` is -1 on the surface boundary; ``succ`` is the next
    half-edge along the same patch's boundary).
    """

    src: np.ndarray
    dst: np.ndarray
    hp: np.ndarray
    tp: np.ndarray
    is_surface: np.ndarray
    twin: np.ndarray
    succ: np.ndarray
    zero: np.ndarray
    on_surface_boundary: np.ndarray
    vertex_ids: np.ndarray


def zero_cell_sequences(b: Boundary):
    """Patches around every 0-cell vertex, counter-clockwise, consecutive repeats removed.

    The boundary half-edges leaving a vertex, in clockwise order, follow each other as
    ``g -> succ(twin(g))``; each starts the wedge of its left patch. Interior 0-cells start
    at their smallest cut half-edge, boundary 0-cells at the surface-boundary half-edge
    leaving them (the first corner of their fan).

    Returns
    -------
    zverts : (z,) int64
        The 0-cell vertices (in the vertex space of ``b``, sorted).
    offsets, counts : (z,) int64
        Where each 0-cell's sequence starts in ``seq`` and its length.
    seq : (s,) int64
        Patch indices.
    """
    zverts = np.flatnonzero(b.zero)
    nz = zverts.size
    nb = b.src.size
    ccw = np.full(nb, -1, dtype=np.int64)
    g = np.flatnonzero(b.twin >= 0)
    ccw[b.succ[b.twin[g]]] = g
    zindex = np.full(b.zero.size, -1, dtype=np.int64)
    zindex[zverts] = np.arange(nz)
    cand = np.flatnonzero(np.where(b.on_surface_boundary[b.src], b.is_surface, True) & b.zero[b.src])
    start = np.full(nz, -1, dtype=np.int64)
    start[zindex[b.src[cand[::-1]]]] = cand[::-1]
    rec_z, rec_p, rec_r = [], [], []
    cur = start.copy()
    active = np.flatnonzero(start >= 0)
    counts = np.zeros(nz, dtype=np.int64)
    guard = 0
    while active.size and guard <= nb:
        c = cur[active]
        rec_z.append(active)
        rec_p.append(b.hp[c])
        rec_r.append(np.full(active.size, guard, dtype=np.int64))
        counts[active] += 1
        nxt = ccw[c]
        cur[active] = nxt
        keep = nxt >= 0
        keep[keep] = nxt[keep] != start[active[keep]]
        active = active[keep]
        guard += 1
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    s = np.zeros(int(counts.sum()), dtype=np.int64)
    if rec_z:
        s[offsets[np.concatenate(rec_z)] + np.concatenate(rec_r)] = np.concatenate(rec_p)
    return zverts, offsets, counts, s


def fan_triangles(offsets, counts, seq, anchor):
    """Fan ``(s_a, s_{a+i}, s_{a+i+1})``, ``i = 1 .. k-2``, of every sequence; returns triangles and owners."""
    nt = np.maximum(counts - 2, 0)
    owner = np.repeat(np.arange(counts.size), nt)
    first = np.concatenate([[0], np.cumsum(nt)[:-1]]) if nt.size else np.zeros(0, np.int64)
    i = np.arange(owner.size) - first[owner] + 1
    k = counts[owner]
    a = anchor[owner]
    base = offsets[owner]
    tri = np.stack([seq[base + a], seq[base + (a + i) % k], seq[base + (a + i + 1) % k]], axis=1)
    return tri.astype(np.int64).reshape(-1, 3), owner


def fan_anchors(offsets: np.ndarray, counts: np.ndarray, seq: np.ndarray, arc_pairs: np.ndarray,
                 n_patches: int) -> np.ndarray:
    """Fan anchor (position in its sequence) of every 0-cell.

    The anchor is the patch of smallest label among those whose fan diagonals
    ``(s_a, s_{a+j})``, ``j = 2 .. k-2``, join two different patches that share no arc (so
    the fan adds no edge the dual already has); when no patch qualifies, the smallest
    label. Sequences of three or fewer patches keep position 0 (one triangle at most).
    """
    nz = counts.size
    anchor = np.zeros(nz, dtype=np.int64)
    big = np.flatnonzero(counts >= 4)
    if big.size == 0:
        return anchor
    k = counts[big]
    # candidates (0-cell, position)
    c_owner = np.repeat(np.arange(big.size), k)
    c_first = np.concatenate([[0], np.cumsum(k)[:-1]])
    c_pos = np.arange(c_owner.size) - c_first[c_owner]
    c_base = offsets[big][c_owner]
    c_k = k[c_owner]
    c_label = seq[c_base + c_pos]
    # diagonals of each candidate
    nd = c_k - 3
    d_owner = np.repeat(np.arange(c_owner.size), nd)
    d_first = np.concatenate([[0], np.cumsum(nd)[:-1]])
    j = np.arange(d_owner.size) - d_first[d_owner] + 2
    other = seq[c_base[d_owner] + (c_pos[d_owner] + j) % c_k[d_owner]]
    mine = c_label[d_owner]
    key = edge_keys(mine, other, n_patches)
    at = np.minimum(np.searchsorted(arc_pairs, key), max(arc_pairs.size - 1, 0))
    bad = (mine == other) | ((arc_pairs.size > 0) & (arc_pairs[at] == key))
    invalid = np.bincount(d_owner[bad], minlength=c_owner.size) > 0
    # smallest label among valid candidates, else smallest label overall; ties: first position
    big_label = np.iinfo(np.int64).max // 4
    score = np.where(invalid, big_label + c_label, c_label)
    order = np.lexsort((c_pos, score, c_owner))
    first_of = order[np.concatenate([[0], np.cumsum(k)[:-1]])]
    anchor[big] = c_pos[first_of]
    return anchor


def canonical_rotation(tri: np.ndarray) -> np.ndarray:
    """Rotate each triangle (keeping its orientation) so its smallest index comes first."""
    r = np.argmin(tri, axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(tri, idx, axis=1)
