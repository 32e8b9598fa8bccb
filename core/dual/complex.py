"""The cell complex of a patch labelling and its dual triangulation (paper section 4.1).

For a per-triangle patch labelling of an oriented manifold triangle mesh:

- **2-cells** are the patches.
- **1-cells (arcs)** are the maximal chains of mesh edges that have the same two patches on
  their two sides, cut at 0-cells. An arc with no 0-cell on it is a closed loop.
- **0-cells** are the mesh vertices where three or more patch boundaries meet (an interior
  vertex with three or more "cut" edges around it: normally three patches), and the
  vertices where a patch boundary meets the open boundary of the surface (a boundary
  vertex with at least one cut edge).

Dual triangulation: one vertex per patch, and for every 0-cell the patches met when
turning around its vertex counter-clockwise (the surface's orientation), with consecutive
repeats removed: ``s_0, ..., s_{k-1}``.

- Interior 0-cell (a cycle), ``k = 3``: the triangle ``(s_0, s_1, s_2)``, oriented like the
  input. ``k > 3``: a fan of ``k - 2`` triangles ``(s_a, s_{a+i}, s_{a+i+1})`` for
  ``i = 1 .. k-2`` (indices mod ``k``), anchored at the patch ``s_a`` of smallest label
  among those whose fan diagonals join patches that share no arc (a diagonal along an
  existing dual edge would double it); if none qualifies, the smallest label.
- Boundary 0-cell (a path from the boundary edge leaving the vertex to the one entering
  it), ``k`` patches: the same fan of the polygon ``s_0 .. s_{k-1}``, whose closing edge
  ``(s_{k-1}, s_0)`` is a boundary edge of the dual. Where one arc meets
  the boundary (``k = 2``) no triangle is made: the dual edge between the two patches is a
  boundary edge of the dual. So the dual's boundary runs through the dual vertices of the
  patches along the input's boundary, in the input's order, and the dual of a disk cut into
  closed-ball patches is a disk (the dual mesh stops half a patch short of the input's
  boundary; no vertex is placed on the boundary itself).

Violations of the closed-ball property are counted in a :class:`ClosedBallReport`; the
mesh is always produced. With no violation the dual is a manifold oriented like the input,
with its Euler characteristic and no duplicate or degenerate triangle.

From a tree (:func:`level_mesh`, :func:`antichain_mesh`) the level-independent part is built
once per tree (:class:`TreeBoundaries`: the candidate half-edges where leaf labels differ, their
order around each vertex, the level at which each is first cut, per-node face and inner-vertex
counts), so a level costs operations on its own patch boundaries only. The optional clean-up
(:func:`clean_dual`) flips edges and moves every dual vertex within its own patch.

:func:`uniform_mesh` is the level mesh as ``fiedler remesh`` makes it: where a level has a few
sporadic violations deep in the tree (e.g. two patches sharing two arcs, a patch that is
not a disk), each patch taking part in one is merged with its sibling into their parent
(again further up while the merged patch still takes part in one), so the dual of that
nearly uniform antichain is a manifold with the input's Euler characteristic; the number of
patches replaced and of vertices lost is reported. Where merging cannot help (coarse levels
of a surface of higher genus) the plain level is kept, its violations counted.

All steps are vectorised: half-edge twins from sorted edge keys; the boundary of every
patch walked in lock-step (the next patch-boundary half-edge around each end vertex), its
loops found by pointer doubling on that permutation and cut into arcs at the 0-cells;
the patches around every 0-cell by a lock-step walk around its vertex. Patch disk checks
count the Euler characteristic and boundary loops of every patch (plus, on a surface of
several components, a sparse connected-components pass).
"""

from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from fiedler.core.dual.embedding import node_positions, patch_centroids
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import row_keys, unique_ints, unique_labels
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, level_of


@dataclass(frozen=True)
class ClosedBallReport:
    """Cells of the complex and violations of the closed-ball property.

    Attributes
    ----------
    n_patches, n_arcs, n_zero_cells, n_boundary_zero_cells : int
        Cell counts (boundary 0-cells are on the surface boundary; they are included in
        ``n_zero_cells``).
    high_valence_zero_cells : int
        Interior 0-cells where more than three patches meet (fanned; not a violation).
    closed_loops : int
        Arcs without any 0-cell: a closed zero set / patch boundary component (a dangling
        edge in the dual).
    dangling_arcs : int
        Other arcs whose dual edge belongs to no dual triangle (e.g. an arc running from
        the surface boundary to the surface boundary).
    multi_arc_pairs : int
        Patch pairs that share more than one arc (degenerate / doubled dual edges).
    self_arcs : int
        Arcs that start and end at the same 0-cell.
    duplicate_triangles : int
        Dual triangles on the same three patches as another one.
    degenerate_triangles : int
        Dual triangles with a repeated patch.
    non_disk_patches : int
        Patches that are not topological disks (not connected, Euler characteristic != 1,
        or not exactly one boundary loop).
    boundary_pinches : int
        Patches that meet the surface boundary in more than one piece.
    """

    n_patches: int = 0
    n_arcs: int = 0
    n_zero_cells: int = 0
    n_boundary_zero_cells: int = 0
    high_valence_zero_cells: int = 0
    closed_loops: int = 0
    dangling_arcs: int = 0
    multi_arc_pairs: int = 0
    self_arcs: int = 0
    duplicate_triangles: int = 0
    degenerate_triangles: int = 0
    non_disk_patches: int = 0
    boundary_pinches: int = 0

    VIOLATIONS = ("closed_loops", "dangling_arcs", "multi_arc_pairs", "self_arcs", "duplicate_triangles",
                  "degenerate_triangles", "non_disk_patches", "boundary_pinches")

    @property
    def violations(self) -> int:
        """Total number of violations of every kind."""
        return int(sum(getattr(self, name) for name in self.VIOLATIONS))

    @property
    def ok(self) -> bool:
        """Whether the closed-ball property holds (no violation at all)."""
        return self.violations == 0

    def as_dict(self) -> dict:
        """Plain dict of the counts plus ``ok``."""
        out = asdict(self)
        out["ok"] = self.ok
        return out


@dataclass(frozen=True, eq=False)
class DualMesh:
    """The dual triangulation of a patch labelling.

    Attributes
    ----------
    vertices : (p, 3) float64
        One vertex per patch.
    faces : (t, 3) int64
        Dual triangles, oriented like the input surface.
    patch_ids : (p,) int64
        Patch label of every dual vertex (sorted).
    report : ClosedBallReport
    face_zero_cell : (t,) int64
        The refined-mesh vertex (0-cell) each dual triangle comes from (-1 for triangles
        changed by the optional clean-up).
    bad_patches : (p,) bool
        The patches that take part in a closed-ball violation (non-disk patches, both
        patches of a bad arc or pair, the patches of duplicate or degenerate triangles).
    """

    vertices: np.ndarray
    faces: np.ndarray
    patch_ids: np.ndarray
    report: ClosedBallReport
    face_zero_cell: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bad_patches: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


@dataclass(frozen=True)
class LevelsReport:
    """Closed-ball reports of every level of a tree.

    Attributes
    ----------
    reports : list[ClosedBallReport]
        ``reports[j]`` is level ``j``'s.
    first_good_level : int | None
        Smallest level from which the property holds at every finer level (None if it
        fails at the deepest level).
    bad_nodes : (n_nodes,) bool
        Nodes that take part in a violation at their own level (see
        :attr:`DualMesh.bad_patches`).
    """

    reports: list
    first_good_level: int | None
    bad_nodes: np.ndarray | None = None

    def as_dict(self) -> dict:
        return {"first_good_level": self.first_good_level,
                "levels": [dict(level=j, **r.as_dict()) for j, r in enumerate(self.reports)]}


class HalfEdges:
    """Half-edge connectivity of an oriented manifold triangle mesh.

    Half-edge ``h = 3 * f + i`` runs from ``faces[f, i]`` to ``faces[f, (i + 1) % 3]``; it is
    also corner ``i`` of face ``f``.

    Attributes
    ----------
    faces : (nf, 3) int64
    n_vertices : int
    src, dst : (3 nf,) int64
    twin : (3 nf,) int64
        The opposite half-edge, -1 on the surface boundary.
    next_corner : (3 nf,) int64
        The next corner counter-clockwise around the same vertex, -1 at the end of a
        boundary fan.
    on_boundary : (nv,) bool
        Vertices on a boundary edge.
    is_boundary_half : (3 nf,) bool
        Half-edges on the surface boundary (no twin).
    twin_face : (3 nf,) int64
        The face across each half-edge (its own face on the boundary).
    vertex_corner : (nv,) int64
        One corner of every vertex (-1 for unused vertices).

    Raises
    ------
    FiedlerError
        When an edge is used twice in the same direction (non-manifold or inconsistently
        oriented input).
    """

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        f = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
        nv = int(n_vertices)
        self.faces = f
        self.n_vertices = nv
        self.src = f.reshape(-1)
        self.dst = f[:, [1, 2, 0]].reshape(-1)
        lo = np.minimum(self.src, self.dst)
        key = lo * nv + np.maximum(self.src, self.dst)
        order = np.argsort(key, kind="stable")
        skey = key[order]
        same_next = np.zeros(skey.size, dtype=bool)
        same_next[:-1] = skey[1:] == skey[:-1]
        if skey.size > 2 and np.any(same_next[:-1] & same_next[1:]):
            raise FiedlerError("the mesh is not a manifold: an edge has three or more triangles")
        first = np.flatnonzero(same_next)
        a, b = order[first], order[first + 1]
        if np.any(self.src[a] == self.src[b]):
            raise FiedlerError("the mesh is not consistently oriented: an edge is used twice in the same direction")
        self.twin = np.full(self.src.size, -1, dtype=np.int64)
        self.twin[a] = b
        self.twin[b] = a
        h = np.arange(self.src.size, dtype=np.int64)
        self.next_corner = self.twin.reshape(-1, 3)[:, [2, 0, 1]].reshape(-1)  # twin of the previous half-edge
        self.on_boundary = np.zeros(nv, dtype=bool)
        self.on_boundary[self.src[self.twin < 0]] = True
        self._n_components: int | None = None
        self.is_boundary_half = self.twin < 0
        self.twin_face = self.twin // 3
        self.twin_face[self.is_boundary_half] = np.flatnonzero(self.is_boundary_half) // 3
        self.vertex_corner = np.full(nv, -1, dtype=np.int64)
        self.vertex_corner[self.src] = h

    @property
    def n_components(self) -> int:
        """Number of edge-connected components of the mesh (computed once)."""
        if self._n_components is None:
            inner = np.flatnonzero(self.twin > np.arange(self.twin.size))
            comp = _components(self.faces.shape[0], inner // 3, self.twin[inner] // 3)
            self._n_components = int(comp.max(initial=-1)) + 1
        return self._n_components


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected component label of ``n`` nodes joined by the edges ``(a, b)``."""
    graph = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _first_per_group(group: np.ndarray, n: int) -> np.ndarray:
    """Index of the first element of each group value 0..n-1 (-1 where absent)."""
    out = np.full(n, -1, dtype=np.int64)
    rev = np.arange(group.size - 1, -1, -1)
    out[group[rev]] = rev
    return out


def _next_in_face(h: np.ndarray) -> np.ndarray:
    """The half-edge after ``h`` in its triangle."""
    return h - h % 3 + (h + 1) % 3


@dataclass(frozen=True)
class _Loops:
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


def _cycle_min(succ: np.ndarray) -> np.ndarray:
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


def _nearest_mark_back(succ: np.ndarray, mark: np.ndarray, walk: int = 16) -> tuple[np.ndarray, np.ndarray]:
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


def _bit_length(x: np.ndarray) -> np.ndarray:
    """Number of bits of each non-negative integer below 2**53 (0 for 0), (n,) int64."""
    return np.frexp(np.asarray(x, dtype=np.float64))[1].astype(np.int64)


def _rotate_to(start: np.ndarray, stop: np.ndarray, step) -> np.ndarray:
    """Follow ``step`` from every ``start`` until an element with ``stop`` set (lock-step, vectorised)."""
    cur = np.array(start, dtype=np.int64, copy=True)
    active = np.flatnonzero(~stop[cur])
    while active.size:
        c = step(cur[active])
        cur[active] = c
        active = active[~stop[c]]
    return cur


def _loops_from_succ(succ: np.ndarray, mark: np.ndarray) -> _Loops:
    """Loops and runs between marked elements of the boundary permutation ``succ`` (indices into itself).

    Runs come from the nearest mark back; the loops through marks are the cycles of the much
    shorter permutation of runs (run -> the run after its last element); a loop without a
    mark is one run, started at its smallest element.
    """
    nb = succ.size
    mark = np.asarray(mark, dtype=bool)
    head, unmarked = _nearest_mark_back(succ, mark)
    loop_heads = []
    if unmarked.size:
        local = np.full(nb, -1, dtype=np.int64)
        local[unmarked] = np.arange(unmarked.size)
        smallest = unmarked[_cycle_min(local[succ[unmarked]])]
        head[unmarked] = smallest
        loop_heads.append(unmarked[smallest == unmarked])
    runs = np.flatnonzero(mark)
    if runs.size:
        rank = np.full(nb, -1, dtype=np.int64)
        rank[runs] = np.arange(runs.size)
        ends = np.flatnonzero(mark[succ])
        next_run = np.empty(runs.size, dtype=np.int64)
        next_run[rank[head[ends]]] = rank[succ[ends]]
        loop_heads.append(runs[_cycle_min(next_run) == np.arange(runs.size)])
    loop_heads = np.sort(np.concatenate(loop_heads)) if loop_heads else np.zeros(0, np.int64)
    return _Loops(loop_heads=loop_heads, head=head)


@dataclass
class _Boundary:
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


def _zero_cell_sequences(b: _Boundary):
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


def _fan_triangles(offsets, counts, seq, anchor):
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


def _fan_anchors(offsets: np.ndarray, counts: np.ndarray, seq: np.ndarray, arc_pairs: np.ndarray,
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
    key = np.minimum(mine, other) * n_patches + np.maximum(mine, other)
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


def _canonical_rotation(tri: np.ndarray) -> np.ndarray:
    """Rotate each triangle (keeping its orientation) so its smallest index comes first."""
    r = np.argmin(tri, axis=1)
    idx = (r[:, None] + np.arange(3)[None, :]) % 3
    return np.take_along_axis(tri, idx, axis=1)


def _complex(b: _Boundary, p: int, disk_counts=None, connected: np.ndarray | None = None):
    """Arcs, 0-cells, dual triangles and closed-ball checks from a labelling's boundary.

    Parameters
    ----------
    b : _Boundary
    p : int
        Number of patches.
    disk_counts : tuple of (p,) int64, optional
        ``(n_faces, n_inside_vertices)`` of every patch (inside: on no patch boundary);
        None skips the disk checks.
    connected : (p,) bool, optional
        Whether each patch is connected, when the counts cannot tell (surfaces of several
        components).

    Returns
    -------
    See :func:`dual_topology` (``face_zero_cell`` in the vertex space of ``b``, mapped
    through ``b.vertex_ids``).
    """
    nb = b.src.size
    cut = b.twin >= 0
    lo_side = cut & (b.hp < b.tp)
    mark = b.zero[b.src]
    loops = _loops_from_succ(b.succ, mark)
    # a run between 0-cells has one neighbour patch all along, so the runs on the side of
    # the smaller patch are the arcs, each started by its head
    is_head = lo_side & (loops.head == np.arange(nb))
    arc_heads = np.flatnonzero(is_head)
    arc_rank = np.cumsum(is_head) - 1
    n_arcs = int(arc_heads.size)
    closed = ~b.zero[b.src[arc_heads]]
    closed_loops = int(np.count_nonzero(closed))
    last = np.flatnonzero(lo_side & b.zero[b.dst])
    end_v = np.full(n_arcs, -1, dtype=np.int64)
    end_v[arc_rank[loops.head[last]]] = b.dst[last]
    start_v = b.src[arc_heads]
    self_arcs = int(np.count_nonzero(~closed & (start_v == end_v)))
    arc_pair = b.hp[arc_heads].astype(np.int64) * p + b.tp[arc_heads]  # hp < tp on this side
    pairs, arcs_per_pair = unique_ints(arc_pair, return_counts=True)
    multi_arc_pairs = int(np.count_nonzero(arcs_per_pair > 1))
    n_ends = np.where(closed, 0, 2)

    # dual triangles
    zverts, offsets, counts, seq = _zero_cell_sequences(b)
    boundary_z = b.on_surface_boundary[zverts]
    nz = zverts.size
    if nz:
        anchor = _fan_anchors(offsets, counts, seq, pairs, p)
        tri, towner = _fan_triangles(offsets, counts, seq, anchor)
    else:
        tri, towner = np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    face_zero_cell = b.vertex_ids[zverts[towner]]
    degenerate = (tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])
    keys = np.sort(tri[~degenerate], axis=1)
    if keys.size:
        _, tri_key_of, tri_key_count = unique_ints(row_keys(keys), return_inverse=True, return_counts=True)
        duplicates = int(keys.shape[0] - tri_key_count.size)
        duplicated_tris = keys[tri_key_count[tri_key_of] > 1]
    else:
        duplicates, duplicated_tris = 0, np.zeros((0, 3), np.int64)

    # dangling arcs: arcs whose patch pair is an edge of no dual triangle
    te = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    te_keys = unique_ints(np.minimum(te[:, 0], te[:, 1]) * p + np.maximum(te[:, 0], te[:, 1]))
    at = np.minimum(np.searchsorted(te_keys, arc_pair), max(te_keys.size - 1, 0))
    in_triangle = (te_keys[at] == arc_pair) if te_keys.size else np.zeros(n_arcs, dtype=bool)
    dangling = int(np.count_nonzero((n_ends > 0) & ~in_triangle))

    # patches and the surface boundary
    non_disk = 0
    bad = np.zeros(p, dtype=bool)
    if disk_counts is not None and p:
        # an interior 0-cell of three patches cannot repeat one (neighbours differ, cyclically)
        may_repeat = (counts > 3) | boundary_z
        seq_owner = np.repeat(np.arange(nz, dtype=np.int64), counts)
        sel = may_repeat[seq_owner]
        seq_keys = np.sort(seq_owner[sel] * p + seq[sel])
        repeated = seq_keys[1:][seq_keys[1:] == seq_keys[:-1]] % p if seq_keys.size > 1 else seq_keys[:0]
        pinched = np.zeros(p, dtype=bool)
        pinched[repeated] = True
        # Euler characteristic of every patch's closure, vertices counted once per run of
        # the patch's triangles around them (exact without pinches)
        n_faces, n_inside = disk_counts
        n_bnd = np.bincount(b.hp, minlength=p)
        n_edges = (3 * n_faces + n_bnd) // 2
        euler = n_inside + n_bnd - n_edges + n_faces
        n_loops = np.bincount(b.hp[loops.loop_heads], minlength=p)
        disk = (euler == 1) & (n_loops == 1) & ~pinched
        if connected is not None:
            disk &= connected
        non_disk = int(np.count_nonzero(~disk))
        bad |= ~disk
    bstart = np.flatnonzero(b.is_surface & b.zero[b.src])
    runs = np.bincount(b.hp[bstart], minlength=p)
    pinches = int(np.count_nonzero(runs > 1))

    # the patches taking part in any violation
    bad |= runs > 1
    bad_arc = closed | (~closed & (start_v == end_v)) | ((n_ends > 0) & ~in_triangle)
    if multi_arc_pairs:
        bad_arc |= (arcs_per_pair > 1)[np.searchsorted(pairs, arc_pair)]
    bad[arc_pair[bad_arc] // max(p, 1)] = True
    bad[arc_pair[bad_arc] % max(p, 1)] = True
    bad[tri[degenerate].ravel()] = True
    bad[duplicated_tris.ravel()] = True

    report = ClosedBallReport(
        n_patches=p, n_arcs=n_arcs, n_zero_cells=int(nz), n_boundary_zero_cells=int(np.count_nonzero(boundary_z)),
        high_valence_zero_cells=int(np.count_nonzero((counts > 3) & ~boundary_z)),
        closed_loops=closed_loops, dangling_arcs=dangling, multi_arc_pairs=multi_arc_pairs, self_arcs=self_arcs,
        duplicate_triangles=duplicates, degenerate_triangles=int(np.count_nonzero(degenerate)),
        non_disk_patches=non_disk, boundary_pinches=pinches,
    )
    return _canonical_rotation(tri), face_zero_cell.astype(np.int64), report, bad


def dual_topology(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray,
                  halfedges: HalfEdges | None = None, check_patches: bool = True):
    """The cell complex and dual triangles of a labelling, without positions.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    face_patch : (nf,) int64
    halfedges : HalfEdges, optional
        Precomputed connectivity of ``faces`` (reuse it across labellings).
    check_patches : bool
        Count non-disk patches (connected components and boundary loops of every patch).

    Returns
    -------
    patch_ids : (p,) int64
    tri : (t, 3) int64
        Dual triangles over indices into ``patch_ids``.
    face_zero_cell : (t,) int64
    report : ClosedBallReport
    bad : (p,) bool
        Patches taking part in a violation.
    """
    nv = int(np.asarray(vertices).shape[0])
    he = halfedges if halfedges is not None else HalfEdges(faces, nv)
    patch_ids, fp = unique_labels(face_patch)
    p = int(patch_ids.size)
    fp = fp.reshape(-1).astype(np.int32 if p < 2 ** 31 else np.int64)  # int32 halves the memory traffic
    hp = np.repeat(fp, 3)
    tp = fp[he.twin_face]  # own patch across the surface boundary
    cut_half = tp != hp
    bnd_half = cut_half | he.is_boundary_half

    # cut edges (the half-edge with the smaller patch on its left) and 0-cells
    ce = np.flatnonzero(cut_half & (hp < tp))
    degree = np.bincount(he.src[ce], minlength=nv) + np.bincount(he.dst[ce], minlength=nv)
    zero = np.where(he.on_boundary, degree >= 1, degree >= 3)

    # the boundary of every patch: next boundary half-edge around each end vertex
    bh = np.flatnonzero(bnd_half)
    cur = _rotate_to(_next_in_face(bh), bnd_half, lambda c: _next_in_face(he.twin[c]))
    index = np.full(bnd_half.size, -1, dtype=np.int64)
    index[bh] = np.arange(bh.size)
    twin = he.twin[bh]
    b = _Boundary(src=he.src[bh], dst=he.dst[bh], hp=hp[bh], tp=tp[bh], is_surface=he.is_boundary_half[bh],
                  twin=np.where(twin >= 0, index[twin], -1), succ=index[cur], zero=zero,
                  on_surface_boundary=he.on_boundary, vertex_ids=np.arange(nv, dtype=np.int64))
    disk_counts, connected = None, None
    if check_patches and p:
        n_faces = np.bincount(fp, minlength=p)
        on_patch_boundary = np.zeros(nv, dtype=bool)
        on_patch_boundary[b.src] = True
        corner = he.vertex_corner
        inside = np.flatnonzero(~on_patch_boundary & (corner >= 0))
        disk_counts = (n_faces, np.bincount(hp[corner[inside]], minlength=p))
        if he.n_components > 1:
            # connectivity: faces joined across edges inside a patch. On a connected surface
            # it follows from the counts: a patch of several pieces with one boundary loop in
            # all has a closed piece, i.e. a whole component of the surface, and more.
            nf = fp.size
            inner = np.flatnonzero(~bnd_half & (he.twin > np.arange(he.twin.size)))
            fcomp = _components(nf, inner // 3, he.twin[inner] // 3)
            first_f = _first_per_group(fcomp, int(fcomp.max(initial=-1)) + 1)
            connected = np.bincount(fp[first_f], minlength=p) == 1
    tri, zc, report, bad = _complex(b, p, disk_counts, connected)
    return patch_ids, tri, zc, report, bad


def dual_mesh(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray,
              positions: np.ndarray | None = None, halfedges: HalfEdges | None = None,
              check_patches: bool = True) -> DualMesh:
    """Dual triangulation of a per-triangle patch labelling.

    Parameters
    ----------
    vertices : (nv, 3) float64
        Vertices of an oriented manifold triangle mesh (e.g. a tree's refined mesh).
    faces : (nf, 3) int64
    face_patch : (nf,) int64
        Patch label of every triangle (any antichain of a tree, or any labelling).
    positions : (p, 3) float64, optional
        Dual vertex positions in the order of ``np.unique(face_patch)``; default the
        patches' area-weighted centroids.
    halfedges : HalfEdges, optional
        Precomputed connectivity of ``faces``.
    check_patches : bool
        Count non-disk patches (the most expensive check).

    Returns
    -------
    DualMesh
    """
    patch_ids, tri, zc, report, bad = dual_topology(vertices, faces, face_patch, halfedges, check_patches)
    if positions is None:
        positions = patch_centroids(vertices, faces, face_patch)
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape != (patch_ids.size, 3):
        raise ValueError(f"positions must be ({patch_ids.size}, 3), got {positions.shape}")
    return DualMesh(vertices=positions, faces=tri, patch_ids=patch_ids, report=report, face_zero_cell=zc,
                    bad_patches=bad)


def closed_ball_levels(tree: FiedlerTree, check_patches: bool = True) -> LevelsReport:
    """Closed-ball report of every level of a tree.

    Returns
    -------
    LevelsReport
        Per-level reports and the first level from which the property holds at every
        finer level (up to the tree's depth).
    """
    reports = []
    bad_nodes = np.zeros(tree.n_nodes, dtype=bool)
    for j in range(tree.depth + 1):
        patch_ids, _, _, report, bad = level_topology(tree, j, check_patches)
        reports.append(report)
        culprits = patch_ids[bad]
        bad_nodes[culprits[level_of(culprits) == j]] = True
    first = None
    for j in range(len(reports) - 1, -1, -1):
        if not reports[j].ok:
            break
        first = j
    return LevelsReport(reports=reports, first_good_level=first, bad_nodes=bad_nodes)


# ------------------------------------------------------------------ from a tree
_HALFEDGES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_POSITIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_BOUNDARIES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def tree_halfedges(tree: FiedlerTree) -> HalfEdges:
    """The half-edge connectivity of a tree's refined mesh, computed once per tree."""
    he = _HALFEDGES.get(tree)
    if he is None:
        he = HalfEdges(tree.faces, tree.vertices.shape[0])
        _HALFEDGES[tree] = he
    return he


def tree_positions(tree: FiedlerTree, alpha: float = 0.0) -> np.ndarray:
    """Dual vertex position of every node, (n_nodes, 3) float64, computed once per tree and alpha."""
    cache = _POSITIONS.setdefault(tree, {})
    key = float(alpha)
    if key not in cache:
        cache[key] = node_positions(tree, key)
        cache[key].setflags(write=False)
    return cache[key]


class TreeBoundaries:
    """Everything about a tree's refined mesh that does not depend on the level, built once.

    Every patch boundary of every antichain runs along edges where the triangles' leaf
    labels differ (or along the surface boundary): these *candidate* half-edges, their
    vertices, the order of the candidates around each vertex and the coarsest level at
    which each is cut are found once, in linear time. A level then costs operations on its
    own boundary half-edges only (plus one byte-compare pass over the candidates), and
    finding the next half-edge along a patch's boundary skips only candidates of finer cuts.

    Attributes
    ----------
    half : (c,) int32 (int64 on huge meshes, as every index array below)
        Candidate half-edges, ascending.
    leaf, twin_leaf : (c,) int32
        Leaf label of the triangle on the left of each candidate, and across it (own on
        the surface boundary).
    face, twin_face : (c,) int32
    cut_level : (c,) int16
        Coarsest level at which the candidate lies on a patch boundary (0 on the surface
        boundary): it does at every finer level.
    twin : (c,) int32
        Index of the opposite candidate, -1 on the surface boundary.
    is_surface : (c,) bool
    first, after : (c,) int32
        Index of the first candidate met turning clockwise around the end vertex from the
        next half-edge in the triangle (``first``), and around the start vertex from the
        candidate itself, exclusive (``after``; itself on the surface boundary).
    src, dst : (c,) int32
        Compact indices of the end vertices into ``vertex_ids``.
    vertex_ids : (w,) int64
        Vertices on a candidate (sorted).
    on_surface_boundary : (w,) bool
    node_faces, node_inside : (n_nodes,) int64
        Triangles of every node's patch, and vertices all of whose triangles lie in it
        (off the surface boundary): the same in every antichain holding the node.
    simple : bool
        Whether the fast path applies (one connected component and at least one candidate).
    """

    def __init__(self, tree: FiedlerTree, he: HalfEdges) -> None:
        from fiedler.core.dual.embedding import sum_up_tree

        leaf = np.asarray(tree.labels, dtype=np.int64)
        hl = np.repeat(leaf, 3)
        tl = leaf[he.twin_face]
        is_cand = (hl != tl) | he.is_boundary_half
        half = np.flatnonzero(is_cand)
        self.half = half
        self.leaf, self.twin_leaf = hl[half], tl[half]
        self.face, self.twin_face = half // 3, he.twin_face[half]
        index = np.full(is_cand.size, -1, dtype=np.int64)
        index[half] = np.arange(half.size)
        twin = he.twin[half]
        self.twin = np.where(twin >= 0, index[twin], -1)
        self.is_surface = he.is_boundary_half[half]
        # two leaves first differ one level below their common ancestor (two distinct leaves
        # are never one above the other)
        lv, tlv = level_of(self.leaf), level_of(self.twin_leaf)
        m = np.minimum(lv, tlv)
        differ = (self.leaf >> (lv - m)) ^ (self.twin_leaf >> (tlv - m))
        cut = m - _bit_length(differ) + 1
        self.cut_level = np.where(self.is_surface, 0, cut).astype(np.int16)

        def step(c):
            return _next_in_face(he.twin[c])

        self.first = index[_rotate_to(_next_in_face(half), is_cand, step)]
        inner = twin >= 0
        after = half.copy()
        after[inner] = _rotate_to(step(half[inner]), is_cand, step)
        self.after = index[after]

        nv = he.n_vertices
        on_cand = np.zeros(nv, dtype=bool)
        on_cand[he.src[half]] = True
        self.vertex_ids = np.flatnonzero(on_cand).astype(np.int64)
        compact = np.cumsum(on_cand) - 1
        self.src, self.dst = compact[he.src[half]], compact[he.dst[half]]
        self.on_surface_boundary = he.on_boundary[self.vertex_ids]

        # the smallest node holding all triangles around each vertex: the leaf of its
        # triangles off the candidates, else the common ancestor of the leaves on the left of
        # its outgoing candidates (one per wedge between cuts)
        n = tree.n_nodes
        order = np.argsort(self.src, kind="stable")
        starts = np.flatnonzero(np.diff(self.src[order], prepend=-1))
        grouped = self.leaf[order]
        glv = level_of(grouped)
        # at the group's shallowest level the subtrees are ranges: the extremes' ancestor is everyone's
        top = np.minimum.reduceat(glv, starts)
        at_top = grouped >> (glv - np.repeat(top, np.diff(np.append(starts, grouped.size))))
        lo_, hi_ = np.minimum.reduceat(at_top, starts), np.maximum.reduceat(at_top, starts)
        lca = lo_ >> _bit_length(lo_ ^ hi_)
        inside = np.flatnonzero(~on_cand & (he.vertex_corner >= 0))
        holder = np.concatenate([leaf[he.vertex_corner[inside] // 3], lca[~self.on_surface_boundary]])
        counts = np.stack([np.bincount(leaf, minlength=n), np.bincount(holder, minlength=n)], axis=1)
        sums = np.rint(sum_up_tree(counts.astype(np.float64))).astype(np.int64)
        self.node_faces, self.node_inside = sums[:, 0], sums[:, 1]
        self.n_nodes = n
        self.simple = bool(half.size) and he.n_components == 1
        if max(he.src.size, n) < 2 ** 31:  # halve the memory kept per tree
            for name in ("half", "leaf", "twin_leaf", "face", "twin_face", "twin", "first", "after", "src", "dst"):
                setattr(self, name, getattr(self, name).astype(np.int32))

    def patches(self, lab: np.ndarray):
        """Sorted patch labels present in ``lab`` and the label-to-index lookup, (n_nodes,)."""
        present = np.zeros(self.n_nodes, dtype=bool)
        present[lab] = True
        patch_ids = np.flatnonzero(present).astype(np.int64)
        small = np.int32 if patch_ids.size < 2 ** 31 else np.int64
        return patch_ids, (np.cumsum(present) - 1).astype(small)

    def topology(self, bh: np.ndarray, hp_b: np.ndarray, tp_b: np.ndarray, patch_ids: np.ndarray,
                 check_patches: bool = True):
        """:func:`dual_topology` of a labelling from its boundary candidates.

        Parameters
        ----------
        bh : (b,) int64
            The candidates on a patch boundary (ascending).
        hp_b, tp_b : (b,) int32
            Patch index (into ``patch_ids``) on their left and across them (own on the surface).
        patch_ids : (p,) int64
        check_patches : bool
        """
        p = int(patch_ids.size)
        src, dst = self.src[bh], self.dst[bh]
        lo = np.flatnonzero(hp_b < tp_b)
        nw = self.vertex_ids.size
        degree = np.bincount(src[lo], minlength=nw) + np.bincount(dst[lo], minlength=nw)
        zero = np.where(self.on_surface_boundary, degree >= 1, degree >= 3)
        bnd = np.zeros(self.half.size, dtype=bool)
        bnd[bh] = True
        succ = _rotate_to(self.first[bh], bnd, lambda c: self.after[c])
        index = np.full(self.half.size, -1, dtype=np.int64)
        index[bh] = np.arange(bh.size)
        twin = self.twin[bh]
        b = _Boundary(src=src, dst=dst, hp=hp_b, tp=tp_b, is_surface=self.is_surface[bh],
                      twin=np.where(twin >= 0, index[twin], -1), succ=index[succ], zero=zero,
                      on_surface_boundary=self.on_surface_boundary, vertex_ids=self.vertex_ids)
        disk_counts = (self.node_faces[patch_ids], self.node_inside[patch_ids]) if check_patches and p else None
        tri, zc, report, bad = _complex(b, p, disk_counts)
        return patch_ids, tri, zc, report, bad


def tree_boundaries(tree: FiedlerTree) -> TreeBoundaries:
    """The level-independent boundary structure of a tree (see :class:`TreeBoundaries`), built once per tree."""
    tb = _BOUNDARIES.get(tree)
    if tb is None:
        tb = TreeBoundaries(tree, tree_halfedges(tree))
        _BOUNDARIES[tree] = tb
    return tb


def antichain_topology(tree: FiedlerTree, face_patch: np.ndarray, check_patches: bool = True):
    """:func:`dual_topology` of an antichain of a tree (per-triangle node labels), on the candidates only."""
    tb = tree_boundaries(tree)
    fp = np.asarray(face_patch, dtype=np.int64).reshape(-1)
    if not tb.simple or fp.size != tree.faces.shape[0] or (fp.size and (fp.min() < 1 or fp.max() >= tb.n_nodes)):
        return dual_topology(tree.vertices, tree.faces, fp, tree_halfedges(tree), check_patches)
    lab, twin_lab = fp[tb.face], fp[tb.twin_face]
    patch_ids, lookup = tb.patches(lab)
    hp, tp = lookup[lab], lookup[twin_lab]
    bh = np.flatnonzero((hp != tp) | tb.is_surface)
    if patch_ids.size < 2 and bh.size == 0:
        return dual_topology(tree.vertices, tree.faces, fp, tree_halfedges(tree), check_patches)
    return tb.topology(bh, hp[bh], tp[bh], patch_ids, check_patches)


def level_topology(tree: FiedlerTree, level: int, check_patches: bool = True):
    """:func:`dual_topology` of the patches of ``level`` (see :meth:`FiedlerTree.labels_at`), without a per-triangle pass."""
    tb = tree_boundaries(tree)
    bh = np.flatnonzero(tb.cut_level <= level) if tb.simple else np.zeros(0, np.int64)
    if bh.size == 0:
        return dual_topology(tree.vertices, tree.faces, tree.labels_at(level), tree_halfedges(tree), check_patches)
    lab, twin_lab = ancestor_at(tb.leaf[bh], level), ancestor_at(tb.twin_leaf[bh], level)
    patch_ids, lookup = tb.patches(lab)
    return tb.topology(bh, lookup[lab], lookup[twin_lab], patch_ids, check_patches)


def antichain_mesh(tree: FiedlerTree, face_patch: np.ndarray, alpha: float = 0.0,
                   check_patches: bool = True, clean: bool = False) -> DualMesh:
    """Dual mesh of any antichain of a tree given as per-triangle node labels.

    Parameters
    ----------
    tree : FiedlerTree
    face_patch : (nf,) int64
        Heap label of every refined triangle's patch (nodes of mixed levels allowed).
    alpha : float
        0: patch centroids; 1: quadric points (section 4.2).
    check_patches : bool
        Count non-disk patches (see :func:`dual_topology`).
    clean : bool
        Apply :func:`clean_dual` (flips, smoothing within the patches, repair of the worst
        triangles) when the closed-ball property holds; flipped triangles get
        ``face_zero_cell == -1``. Off by default: it costs several times the extraction.

    Returns
    -------
    DualMesh
    """
    patch_ids, tri, zc, report, bad = antichain_topology(tree, face_patch, check_patches)
    return _tree_mesh(tree, patch_ids, tri, zc, report, bad, alpha, clean)


def _tree_mesh(tree, patch_ids, tri, zc, report, bad, alpha, clean) -> DualMesh:
    positions = np.array(tree_positions(tree, alpha)[patch_ids])
    mesh = DualMesh(vertices=positions, faces=tri, patch_ids=patch_ids, report=report, face_zero_cell=zc,
                    bad_patches=bad)
    return clean_dual(tree, mesh)[0] if clean else mesh


def level_mesh(tree: FiedlerTree, level: int, alpha: float = 0.0, check_patches: bool = True,
               clean: bool = False) -> DualMesh:
    """Uniform dual mesh of a tree at ``level`` (branches that ended above it keep their leaf).

    See :func:`antichain_mesh` for the parameters.
    """
    patch_ids, tri, zc, report, bad = level_topology(tree, level, check_patches)
    return _tree_mesh(tree, patch_ids, tri, zc, report, bad, alpha, clean)


# ------------------------------------------------------------------ optional clean-up
def improve_by_flips(vertices: np.ndarray, faces: np.ndarray, max_passes: int = 50,
                     min_gain: float = 1e-6, vertex_normals: np.ndarray | None = None) -> tuple[np.ndarray, int]:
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

    Returns
    -------
    faces : (m, 3) int64
        The new triangles (same count and orientation).
    n_flips : int
    """
    from fiedler.core.mesh.quality import radius_ratio

    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64, copy=True).reshape(-1, 3)
    nv = v.shape[0]
    total = 0
    focus = None  # after a pass only edges near its candidates can change
    for _ in range(int(max_passes)):
        if f.shape[0] < 2:
            break
        he = HalfEdges(f, nv)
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
        edge_keys = np.sort(np.minimum(he.src, he.dst) * nv + np.maximum(he.src, he.dst))
        new_key = np.minimum(c, d) * nv + np.maximum(c, d)
        pos = np.minimum(np.searchsorted(edge_keys, new_key), edge_keys.size - 1)
        exists = edge_keys[pos] == new_key
        degree = np.bincount(np.concatenate([he.src, he.dst]), minlength=nv) // 2
        degree += np.bincount(he.src[he.twin < 0], minlength=nv)  # boundary edges counted once
        old_rr = np.minimum(radius_ratio(v, f[fa]), radius_ratio(v, f[fb]))
        t1 = np.stack([c, a, d], axis=1)
        t2 = np.stack([d, b, c], axis=1)
        new_rr = np.minimum(radius_ratio(v, t1), radius_ratio(v, t2))

        def _normal(tri):
            n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
            return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

        na, nb, n1, n2 = _normal(f[fa]), _normal(f[fb]), _normal(t1), _normal(t2)
        mean = na + nb
        mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
        old_dihedral = np.einsum("ij,ij->i", na, nb)
        new_dihedral = np.einsum("ij,ij->i", n1, n2)
        ok = ((c != d) & ~exists & (degree[a] > 3) & (degree[b] > 3)
              & (new_rr > old_rr + min_gain)
              & (np.einsum("ij,ij->i", n1, mean) > 0.5) & (np.einsum("ij,ij->i", n2, mean) > 0.5)
              & (new_dihedral >= np.minimum(old_dihedral, 0.8)))
        if vertex_normals is not None:
            ok &= _faces_agree(n1, t1, vertex_normals) & _faces_agree(n2, t2, vertex_normals)
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            break
        gain = new_rr[cand] - old_rr[cand]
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
        f[fa[e]] = t1[e]
        f[fb[e]] = t2[e]
        total += int(e.size)
    return f, total
def _faces_agree(normals: np.ndarray, tri: np.ndarray, vertex_normals: np.ndarray) -> np.ndarray:
    """Whether each triangle's normal, (m, 3), faces the way the sum of its corners' reference normals does."""
    ref = vertex_normals[tri[:, 0]] + vertex_normals[tri[:, 1]] + vertex_normals[tri[:, 2]]
    return np.einsum("ij,ij->i", normals, ref) > 0


_NORMALS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def tree_normals(tree: FiedlerTree) -> np.ndarray:
    """Area-weighted normal sum of every node's patch, (n_nodes, 3) float64, computed once per tree."""
    out = _NORMALS.get(tree)
    if out is None:
        from fiedler.core.dual.embedding import face_areas_normals, sum_up_tree

        area, n = face_areas_normals(tree.vertices, tree.faces)
        leaf = np.asarray(tree.labels)
        per_leaf = np.stack([np.bincount(leaf, weights=area * n[:, k], minlength=tree.n_nodes) for k in range(3)],
                            axis=1)
        out = sum_up_tree(per_leaf)
        out.setflags(write=False)
        _NORMALS[tree] = out
    return out


def closest_points_on_triangles(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point of every triangle ``(a, b, c)`` to its point (Ericson's region tests, vectorised).

    Parameters
    ----------
    points, a, b, c : (m, 3) float64

    Returns
    -------
    (m, 3) float64
    """
    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    ab, ac = b - a, c - a
    ap, bp, cp = points - a, points - b, points - c
    d1, d2 = dot(ab, ap), dot(ac, ap)
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / np.where(denom != 0, denom, 1.0), 0.0)
        w = np.where(denom != 0, vc / np.where(denom != 0, denom, 1.0), 0.0)
        out = a + ab * v[:, None] + ac * w[:, None]
        # edges and corners, lowest priority first (later assignments win, as Ericson's early returns)
        e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / np.where(e_bc, (d4 - d3) + (d5 - d6), 1.0)
        out[e_bc] = (b + (c - b) * t[:, None])[e_bc]
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / np.where(e_ac, d2 - d6, 1.0)
        out[e_ac] = (a + ac * t[:, None])[e_ac]
        in_c = (d6 >= 0) & (d5 <= d6)
        out[in_c] = c[in_c]
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / np.where(e_ab, d1 - d3, 1.0)
        out[e_ab] = (a + ab * t[:, None])[e_ab]
        in_b = (d3 >= 0) & (d4 <= d3)
        out[in_b] = b[in_b]
        in_a = (d1 <= 0) & (d2 <= 0)
        out[in_a] = a[in_a]
    bad = ~np.isfinite(out).all(axis=1)
    out[bad] = a[bad]
    return out


_FACE_ORDER: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _subtree_face_order(tree: FiedlerTree) -> np.ndarray:
    """Refined triangles ordered so that every node's triangles are contiguous (once per tree), (nf,) int64."""
    order = _FACE_ORDER.get(tree)
    if order is None:
        leaf = np.asarray(tree.labels, dtype=np.int64)
        key = leaf << (tree.depth - level_of(leaf))  # in-order position of the leaf at the deepest level
        order = np.argsort(key, kind="stable")
        order.setflags(write=False)
        _FACE_ORDER[tree] = order
    return order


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
    owner, new_run, a, b, c = _prepared if _prepared is not None else _patch_surfaces(tree, patch_ids)
    q = np.asarray(points, dtype=np.float64)[owner]
    close = closest_points_on_triangles(q, a, b, c)
    diff = close - q
    d = np.einsum("ij,ij->i", diff, diff)
    best = np.minimum.reduceat(d, np.flatnonzero(new_run))
    is_best = d == best[np.cumsum(new_run) - 1]
    first = np.full(len(patch_ids), -1, dtype=np.int64)
    idx = np.flatnonzero(is_best)[::-1]
    first[owner[idx]] = idx
    return close[first]


def _patch_surfaces(tree: FiedlerTree, patch_ids: np.ndarray):
    """Refined triangles in subtree order with their patch index, run starts and corners."""
    order, start, count = _patch_face_runs(tree, patch_ids)
    by_start = np.argsort(start, kind="stable")
    owner = np.repeat(by_start, count[by_start])
    new_run = np.ones(owner.size, dtype=bool)
    new_run[1:] = owner[1:] != owner[:-1]
    f = np.asarray(tree.faces)[order]
    v = tree.vertices
    return owner, new_run, v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]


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
    from fiedler.core.mesh.quality import radius_ratio

    x = np.array(mesh.vertices, dtype=np.float64, copy=True)
    f = np.asarray(mesh.faces, dtype=np.int64)
    p = x.shape[0]
    if f.shape[0] == 0:
        return x, 0
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    edges = np.concatenate([edges, edges[:, ::-1]])
    keys = unique_ints(edges[:, 0] * p + edges[:, 1])
    ea, eb = keys // p, keys % p
    n_nb = np.bincount(ea, minlength=p)
    moved = np.zeros(p, dtype=bool)
    prepared = _patch_surfaces(tree, mesh.patch_ids)
    ref = tree_normals(tree)[mesh.patch_ids]

    def normals(pos):
        n = np.cross(pos[f[:, 1]] - pos[f[:, 0]], pos[f[:, 2]] - pos[f[:, 0]])
        return n

    for _ in range(int(iterations)):
        rr_old = radius_ratio(x, f)
        fn_old = normals(x)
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
        un_old = fn_old / np.maximum(np.linalg.norm(fn_old, axis=1, keepdims=True), 1e-300)
        agree_old = _faces_agree(un_old, f, ref)
        for _round in range(64):
            y = np.where(accept[:, None], proposal, x)
            fn = normals(y)
            un = fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
            bad = ((radius_ratio(y, f) < floor) | (np.einsum("ij,ij->i", un, un_old) < 0.5)
                   | (agree_old & ~_faces_agree(un, f, ref)))
            bad &= accept[f].any(axis=1)
            if not bad.any():
                break
            accept[f[bad].ravel()] = False
        else:
            accept[:] = False
        y = np.where(accept[:, None], proposal, x)
        moved |= accept & (np.abs(y - x).max(axis=1) > 0)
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
    order = _subtree_face_order(tree)
    leaf = np.asarray(tree.labels, dtype=np.int64)[order]
    depth_key = leaf << (tree.depth - level_of(leaf))
    ids = np.asarray(patch_ids, dtype=np.int64)
    p_lo = ids << (tree.depth - level_of(ids))
    p_hi = (ids + 1) << (tree.depth - level_of(ids))
    start = np.searchsorted(depth_key, p_lo, side="left")
    return np.asarray(order), start, np.searchsorted(depth_key, p_hi, side="left") - start


def repair_worst(tree: FiedlerTree, patch_ids: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                 below: float = 0.5, rounds: int = 8) -> tuple[np.ndarray, int]:
    """Move the vertices of bad triangles to the best point of their own patch.

    For every vertex of a triangle with radius ratio below ``below``, the centroids of its
    patch's refined triangles (points of the patch) are tried as its position; the one that
    most raises the smallest radius ratio of the vertex's triangles is taken if it raises
    it, lowers no triangle below ``min(its old radius ratio, below)`` and turns none by more
    than 60 degrees. Each round moves vertices that share no triangle (the best gain of
    their neighbourhood), so the smallest radius ratio never decreases.

    Returns
    -------
    vertices : (p, 3) float64
    n_moves : int
    """
    from fiedler.core.mesh.quality import radius_ratio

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

    def unit_normals(corners):
        n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    for _ in range(int(rounds)):
        rr = radius_ratio(x, f)
        worst = np.flatnonzero(rr < below)
        if worst.size == 0:
            break
        cand_v = unique_ints(f[worst].ravel())
        # (vertex, candidate point) pairs
        n_c = run_count[cand_v]
        pair_v = np.repeat(cand_v, n_c)
        pair_first = np.concatenate([[0], np.cumsum(n_c)[:-1]])
        pair_face = order[np.repeat(run_start[cand_v] - pair_first, n_c) + np.arange(pair_v.size)]
        pair_pos = tv[tf[pair_face]].mean(axis=1)
        # (pair, incident triangle) rows
        deg = inc_ptr[pair_v + 1] - inc_ptr[pair_v]
        row_pair = np.repeat(np.arange(pair_v.size), deg)
        row_first = np.concatenate([[0], np.cumsum(deg)[:-1]])
        row_tri = inc_f[np.repeat(inc_ptr[pair_v] - row_first, deg) + np.arange(row_pair.size)]
        corners = x[f[row_tri]]
        is_me = f[row_tri] == pair_v[row_pair][:, None]
        corners = np.where(is_me[:, :, None], pair_pos[row_pair][:, None, :], corners)
        a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
        la, lb, lc = np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1), np.linalg.norm(b - a, axis=1)
        num = np.clip(lb + lc - la, 0, None) * np.clip(lc + la - lb, 0, None) * np.clip(la + lb - lc, 0, None)
        den = la * lb * lc
        new_rr = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
        old_n = unit_normals(x[f[row_tri]])
        new_n = unit_normals(corners)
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


def clean_dual(tree: FiedlerTree, mesh: DualMesh, iterations: int = 3) -> tuple[DualMesh, dict]:
    """The light clean-up of a tree's dual mesh: flips, smoothing within the patches, repair, flips.

    :func:`improve_by_flips`, then :func:`smooth_in_patches`, flips again,
    :func:`repair_worst` on the triangles still below 0.5 and a last round of flips. Every
    vertex stays on its own patch (a moved one lies on the patch's refined triangles), the
    connectivity keeps its topology (the same vertices, triangle count, orientation and Euler
    characteristic), no triangle is made to face against the normals of its patches
    (:func:`tree_normals`) and the smallest radius ratio never decreases. A mesh that violates the closed-ball property is returned unchanged.

    Returns
    -------
    DualMesh
        Triangles changed by a flip get ``face_zero_cell == -1``.
    stats : dict
        ``flips``, ``moved`` (vertices moved by the smoothing) and ``repaired`` (moves of the repair).
    """
    if not mesh.report.ok or mesh.faces.shape[0] == 0:
        return mesh, {"flips": 0, "moved": 0, "repaired": 0}
    ref = tree_normals(tree)[mesh.patch_ids]
    try:
        tri, n1 = improve_by_flips(mesh.vertices, mesh.faces, vertex_normals=ref)
    except FiedlerError:  # not a manifold after all (e.g. built with check_patches=False)
        return mesh, {"flips": 0, "moved": 0, "repaired": 0}
    staged = DualMesh(vertices=mesh.vertices, faces=tri, patch_ids=mesh.patch_ids, report=mesh.report)
    x, moved = smooth_in_patches(tree, staged, iterations=iterations)
    tri, n2 = improve_by_flips(x, tri, vertex_normals=ref)
    x, repaired = repair_worst(tree, mesh.patch_ids, x, tri)
    tri, n3 = improve_by_flips(x, tri, vertex_normals=ref)
    zc = np.where((tri == mesh.faces).all(axis=1), mesh.face_zero_cell, -1) if mesh.face_zero_cell.size else \
        mesh.face_zero_cell
    out = DualMesh(vertices=x, faces=tri, patch_ids=mesh.patch_ids, report=mesh.report, face_zero_cell=zc,
                   bad_patches=mesh.bad_patches)
    return out, {"flips": int(n1 + n2 + n3), "moved": int(moved), "repaired": int(repaired)}


# ------------------------------------------------------------------ uniform meshes with repair
@dataclass(frozen=True, eq=False)
class UniformMesh:
    """Result of :func:`uniform_mesh`: a level's dual mesh, repaired where the level violates the closed-ball property.

    Attributes
    ----------
    mesh : DualMesh
        The returned mesh (cleaned when asked and the closed-ball property holds).
    level : int
    level_report : ClosedBallReport
        The plain level's closed-ball report (before any repair).
    level_patches : int
        Patches of the plain level.
    repaired : bool
        Whether ``mesh`` is the dual of a repaired (nearly uniform) antichain.
    replaced : int
        Patches of the level replaced by a coarser node (0 unless ``repaired``).
    merges : int
        Patches fewer than the level has: ``level_patches - len(mesh.patch_ids)``.
    merged_nodes : (m,) int64
        The coarser nodes of the repaired antichain that replace level patches (sorted).
    bad_patches : int
        Level patches that take part in a violation (``level_report`` is not ok iff > 0).
    rounds : int
        Repair rounds run (one per coarser step; 0 without a repair).
    failed : bool
        A repair was tried but the antichain still had violations after ``max_rounds``:
        ``mesh`` is then the plain level's, with its violations counted.
    clean_stats : dict | None
        :func:`clean_dual`'s statistics when the clean-up ran.
    """

    mesh: DualMesh
    level: int
    level_report: ClosedBallReport
    level_patches: int
    repaired: bool = False
    replaced: int = 0
    merges: int = 0
    merged_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bad_patches: int = 0
    rounds: int = 0
    failed: bool = False
    clean_stats: dict | None = None

    def summary(self) -> str:
        """One line describing the repair ("" when the level needed none)."""
        if self.repaired:
            return (f"repaired: {self.replaced} patches merged into their parents ({self.merges} vertices fewer) "
                    f"to keep the closed-ball property")
        if self.failed:
            return (f"not repaired: merging the {self.bad_patches} violating patches into their parents did not "
                    f"remove the violations; level {self.level} is left as it is")
        return ""

    def as_dict(self) -> dict:
        """Plain dict for JSON reports."""
        return {"level": self.level, "repaired": self.repaired, "replaced_patches": self.replaced,
                "merges": self.merges, "merged_nodes": [int(k) for k in self.merged_nodes],
                "level_patches": self.level_patches, "level_bad_patches": self.bad_patches,
                "level_violations": self.level_report.violations, "rounds": self.rounds, "failed": self.failed,
                "level_closed_ball": self.level_report.as_dict()}


def coarsest_merged_ancestor(labels: np.ndarray, merged: np.ndarray) -> np.ndarray:
    """Replace every label by its coarsest ancestor marked in ``merged`` (itself if none is).

    Parameters
    ----------
    labels : (n,) int64
        Heap labels.
    merged : (n_nodes,) bool
        Nodes whose whole subtree becomes one patch.

    Returns
    -------
    (n,) int64
    """
    labels = np.asarray(labels, dtype=np.int64)
    out = labels.copy()
    if labels.size == 0:
        return out
    lv = level_of(labels)
    for j in range(int(lv.max()) - 1, -1, -1):  # deep to shallow: the coarsest hit is written last
        anc = ancestor_at(labels, j)
        hit = (lv > j) & merged[anc]
        out[hit] = anc[hit]
    return out


def uniform_mesh(tree: FiedlerTree, level: int, repair: bool = True, clean: bool = True, alpha: float = 0.0,
                 max_rounds: int = 6) -> UniformMesh:
    """Dual mesh of a level, with its sporadic closed-ball violations repaired by merging.

    The plain level mesh (:func:`level_mesh`) is kept when the closed-ball property holds.
    Otherwise every patch taking part in a violation (:attr:`DualMesh.bad_patches`) is
    replaced, with its sibling (the sibling's whole subtree when it is split further), by
    their parent, the dual of that nearly uniform antichain is built
    (:func:`antichain_mesh`'s machinery) and checked again; patches of the new antichain that
    still take part in a violation are merged into their own parents in turn, up to
    ``max_rounds`` rounds. If that reaches an antichain without violations, its dual is a
    manifold with the input's Euler characteristic and ``merges`` vertices fewer than the
    level; if not (e.g. coarse levels of a surface of higher genus, where no nearby
    antichain has the property), the plain level mesh is returned with its violations
    counted and ``failed`` set. The clean-up (:func:`clean_dual`) runs only on a mesh without
    violations.

    Parameters
    ----------
    tree : FiedlerTree
    level : int
    repair : bool
        False gives the plain level mesh, violations and all.
    clean : bool
        Apply :func:`clean_dual` to a mesh without violations.
    alpha : float
        Dual vertex positions, 0 (centroids) .. 1 (quadric points).
    max_rounds : int
        Merge rounds tried (each goes at most one level coarser).

    Returns
    -------
    UniformMesh
    """
    level = int(level)
    level_ids, tri, zc, report, bad = level_topology(tree, level, True)
    mesh = _tree_mesh(tree, level_ids, tri, zc, report, bad, alpha, False)
    result = dict(level=level, level_report=report, level_patches=int(level_ids.size),
                  bad_patches=int(np.count_nonzero(bad)))
    if not report.ok and repair:
        merged = np.zeros(tree.n_nodes, dtype=bool)
        split = np.asarray(tree.node_split)
        face_index = np.searchsorted(level_ids, tree.labels_at(level))
        culprits = level_ids[bad]
        repaired = None
        rounds = 0
        for rounds in range(1, max(int(max_rounds), 1) + 1):
            parents = unique_ints(culprits >> 1)
            parents = parents[(parents >= 1) & ~merged[parents]]
            parents = parents[split[parents]]
            if parents.size == 0:
                break
            merged[parents] = True
            mapped = coarsest_merged_ancestor(level_ids, merged)
            patch_ids, tri, zc, rep, bad_now = antichain_topology(tree, mapped[face_index], True)
            if rep.ok:
                repaired = (mapped, _tree_mesh(tree, patch_ids, tri, zc, rep, bad_now, alpha, False))
                break
            culprits = patch_ids[bad_now]
        if repaired is not None:
            mapped, mesh = repaired
            changed = mapped != level_ids
            result.update(repaired=True, replaced=int(np.count_nonzero(changed)),
                          merges=int(level_ids.size - mesh.patch_ids.size),
                          merged_nodes=unique_ints(mapped[changed]), rounds=rounds)
        else:
            result.update(failed=True, rounds=rounds)
    stats = None
    if clean and mesh.report.ok:
        mesh, stats = clean_dual(tree, mesh)
    return UniformMesh(mesh=mesh, clean_stats=stats, **result)
