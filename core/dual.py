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

from fiedler.core.embedding import node_positions, patch_centroids
from fiedler.core.errors import FiedlerError
from fiedler.core.arrays import row_keys, unique_ints, unique_labels
from fiedler.core.tree import FiedlerTree, level_of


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
        prev_he = h - (h % 3) + (h + 2) % 3
        self.next_corner = self.twin[prev_he]
        self.on_boundary = np.zeros(nv, dtype=bool)
        self.on_boundary[self.src[self.twin < 0]] = True
        self._n_components: int | None = None
        self.is_boundary_half = self.twin < 0
        self.twin_face = np.where(self.is_boundary_half, h // 3, self.twin // 3)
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
    halfedges : (b,) int64
        The patch-boundary half-edges (patch on their left), ascending.
    succ : (b,) int64
        Index (into ``halfedges``) of the next half-edge along the same patch's boundary.
    loop : (b,) int64
        Smallest index of each element's loop.
    loop_heads : (l,) int64
        One element per loop (its smallest index).
    head : (b,) int64
        The element starting each element's run between 0-cells (a loop without 0-cells is
        one run, started at its smallest element).
    """

    halfedges: np.ndarray
    succ: np.ndarray
    loop: np.ndarray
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


def _nearest_mark_back(pred: np.ndarray, mark: np.ndarray) -> np.ndarray:
    """For every element the nearest marked element going backwards (itself if marked).

    Every cycle of ``pred`` must hold a mark.
    """
    small = np.int32 if pred.size < 2 ** 31 else np.int64
    ptr = np.where(mark, np.arange(pred.size, dtype=small), pred.astype(small))
    while True:
        new = ptr[ptr]
        if np.array_equal(new, ptr):
            return ptr.astype(np.int64)
        ptr = new


def _boundary_loops(he: HalfEdges, bnd_half: np.ndarray, zero: np.ndarray) -> _Loops:
    """Walk every patch's boundary: successors, loops and runs between 0-cells."""
    bh = np.flatnonzero(bnd_half)
    cur = _next_in_face(bh)
    active = np.flatnonzero(~bnd_half[cur])
    while active.size:
        c = _next_in_face(he.twin[cur[active]])
        cur[active] = c
        active = active[~bnd_half[c]]
    index = np.full(bnd_half.size, -1, dtype=np.int64)
    index[bh] = np.arange(bh.size)
    succ = index[cur]
    loop = _cycle_min(succ)
    loop_heads = np.flatnonzero(loop == np.arange(bh.size))
    mark = zero[he.src[bh]]
    marked_loops = np.zeros(bh.size, dtype=bool)
    marked_loops[loop[mark]] = True
    mark[loop_heads[~marked_loops[loop_heads]]] = True
    pred = np.empty(bh.size, dtype=np.int64)
    pred[succ] = np.arange(bh.size)
    head = _nearest_mark_back(pred, mark)
    return _Loops(halfedges=bh, succ=succ, loop=loop, loop_heads=loop_heads, head=head)


def _patch_disk_checks(he: HalfEdges, fp: np.ndarray, n_patches: int, bnd_half: np.ndarray,
                       pinched: np.ndarray, loops: "_Loops") -> np.ndarray:
    """Whether each patch is a topological disk, (p,) bool.

    A patch is a disk when its closure has Euler characteristic 1, its boundary is one
    loop, it touches itself at no vertex (``pinched``, found from the 0-cell sequences)
    and, on a surface of several components, it is connected. Vertices are counted once
    per run of the patch's triangles around them, which is exact without pinches.
    """
    nf = fp.size
    hp = np.repeat(fp, 3)
    n_faces = np.bincount(fp, minlength=n_patches)
    bh = loops.halfedges
    n_bnd = np.bincount(hp[bh], minlength=n_patches)
    n_edges = (3 * n_faces + n_bnd) // 2
    on_patch_boundary = np.zeros(he.n_vertices, dtype=bool)
    on_patch_boundary[he.src[bh]] = True
    corner = he.vertex_corner
    inside = np.flatnonzero(~on_patch_boundary & (corner >= 0))
    n_verts = np.bincount(hp[corner[inside]], minlength=n_patches) + n_bnd
    euler = n_verts - n_edges + n_faces
    n_loops = np.bincount(hp[loops.halfedges[loops.loop_heads]], minlength=n_patches)
    disk = (euler == 1) & (n_loops == 1) & ~pinched
    if he.n_components > 1:
        # connectivity: faces joined across edges inside a patch. On a connected surface
        # it follows from the counts: a patch of several pieces with one boundary loop in
        # all has a closed piece, i.e. a whole component of the surface, and more.
        inner = np.flatnonzero(~bnd_half & (he.twin > np.arange(he.twin.size)))
        fcomp = _components(nf, inner // 3, he.twin[inner] // 3)
        first_f = _first_per_group(fcomp, int(fcomp.max(initial=-1)) + 1)
        disk &= np.bincount(fp[first_f], minlength=n_patches) == 1
    return disk


def _zero_cell_sequences(he: HalfEdges, hp: np.ndarray, zero: np.ndarray, cut_half: np.ndarray):
    """Patches around every 0-cell vertex, counter-clockwise, consecutive repeats removed.

    Returns
    -------
    zverts : (z,) int64
        The 0-cell vertices (sorted).
    offsets, counts : (z,) int64
        Where each 0-cell's sequence starts in ``seq`` and its length.
    seq : (s,) int64
        Patch indices.
    """
    zverts = np.flatnonzero(zero)
    nz = zverts.size
    zindex = np.full(he.n_vertices, -1, dtype=np.int64)
    zindex[zverts] = np.arange(nz)
    # start: interior 0-cells after a patch change (outgoing half-edge is cut); boundary
    # 0-cells at the first corner of the fan (outgoing half-edge on the boundary)
    bh = np.flatnonzero(cut_half | he.is_boundary_half)
    src = he.src[bh]
    cand = bh[np.where(he.on_boundary[src], he.is_boundary_half[bh], True) & zero[src]]
    start = np.full(nz, -1, dtype=np.int64)
    start[zindex[he.src[cand[::-1]]]] = cand[::-1]
    rec_z, rec_p = [], []
    last = np.full(nz, -1, dtype=np.int64)
    cur = start.copy()
    active = np.flatnonzero(start >= 0)
    guard = 0
    while active.size and guard <= he.src.size:
        c = cur[active]
        p = hp[c]
        new = p != last[active]
        rec_z.append(active[new])
        rec_p.append(p[new])
        last[active] = p
        nxt = he.next_corner[c]
        cur[active] = nxt
        active = active[(nxt >= 0) & (nxt != start[active])]
        guard += 1
    z = np.concatenate(rec_z) if rec_z else np.zeros(0, np.int64)
    s = np.concatenate(rec_p).astype(np.int64) if rec_p else np.zeros(0, np.int64)
    order = np.argsort(z, kind="stable")
    z, s = z[order], s[order]
    counts = np.bincount(z, minlength=nz).astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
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
    lo_side = cut_half & (hp < tp)
    ce = np.flatnonzero(lo_side)
    degree = np.bincount(he.src[ce], minlength=nv) + np.bincount(he.dst[ce], minlength=nv)
    zero = np.where(he.on_boundary, degree >= 1, degree >= 3)

    # patch boundary loops, cut into arcs at the 0-cells
    loops = _boundary_loops(he, bnd_half, zero)
    bh = loops.halfedges
    on_lo = lo_side[bh]
    arc_heads, arc_of = unique_ints(loops.head[on_lo], return_inverse=True)
    n_arcs = int(arc_heads.size)
    closed = ~zero[he.src[bh[arc_heads]]]
    closed_loops = int(np.count_nonzero(closed))
    lo_elems = np.flatnonzero(on_lo)
    last = lo_elems[zero[he.dst[bh[lo_elems]]]]
    end_v = np.full(n_arcs, -1, dtype=np.int64)
    end_v[arc_of[np.searchsorted(lo_elems, last)]] = he.dst[bh[last]]
    start_v = he.src[bh[arc_heads]]
    self_arcs = int(np.count_nonzero(~closed & (start_v == end_v)))
    head_he = bh[arc_heads]
    arc_pair = hp[head_he].astype(np.int64) * p + tp[head_he]  # hp < tp on this side
    pairs, arcs_per_pair = unique_ints(arc_pair, return_counts=True)
    multi_arc_pairs = int(np.count_nonzero(arcs_per_pair > 1))
    n_ends = np.where(closed, 0, 2)

    # dual triangles
    zverts, offsets, counts, seq = _zero_cell_sequences(he, hp, zero, cut_half)
    boundary_z = he.on_boundary[zverts]
    nz = zverts.size
    if nz:
        anchor = _fan_anchors(offsets, counts, seq, pairs, p)
        tri, towner = _fan_triangles(offsets, counts, seq, anchor)
    else:
        tri, towner = np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    face_zero_cell = zverts[towner]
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
    if check_patches and p:
        seq_owner = np.repeat(np.arange(nz, dtype=np.int64), counts)
        seq_keys = np.sort(seq_owner * p + seq)
        repeated = seq_keys[1:][seq_keys[1:] == seq_keys[:-1]] % p if seq_keys.size > 1 else seq_keys[:0]
        pinched = np.zeros(p, dtype=bool)
        pinched[repeated] = True
        not_disk = ~_patch_disk_checks(he, fp, p, bnd_half, pinched, loops)
        non_disk = int(np.count_nonzero(not_disk))
        bad |= not_disk
    bstart = bh[he.is_boundary_half[bh] & zero[he.src[bh]]]
    runs = np.bincount(hp[bstart], minlength=p)
    pinches = int(np.count_nonzero(runs > 1))

    # the patches taking part in any violation
    bad |= runs > 1
    bad_arc = closed | (~closed & (start_v == end_v)) | ((n_ends > 0) & ~in_triangle)
    bad_arc |= (arcs_per_pair > 1)[np.searchsorted(pairs, arc_pair)] if n_arcs else bad_arc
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
    return patch_ids, _canonical_rotation(tri), face_zero_cell.astype(np.int64), report, bad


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
    he = tree_halfedges(tree)
    reports = []
    bad_nodes = np.zeros(tree.n_nodes, dtype=bool)
    for j in range(tree.depth + 1):
        patch_ids, _, _, report, bad = dual_topology(tree.vertices, tree.faces, tree.labels_at(j), he, check_patches)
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
        Apply :func:`improve_by_flips` when the closed-ball property holds; flipped
        triangles get ``face_zero_cell == -1``.

    Returns
    -------
    DualMesh
    """
    patch_ids, tri, zc, report, bad = dual_topology(tree.vertices, tree.faces, face_patch, tree_halfedges(tree),
                                               check_patches)
    positions = np.array(tree_positions(tree, alpha)[patch_ids])
    if clean and report.ok:
        new, _ = improve_by_flips(positions, tri)
        zc = np.where((new == tri).all(axis=1), zc, -1)
        tri = new
    return DualMesh(vertices=positions, faces=tri, patch_ids=patch_ids, report=report, face_zero_cell=zc,
                    bad_patches=bad)


def level_mesh(tree: FiedlerTree, level: int, alpha: float = 0.0, check_patches: bool = True,
               clean: bool = False) -> DualMesh:
    """Uniform dual mesh of a tree at ``level`` (branches that ended above it keep their leaf).

    See :func:`antichain_mesh` for the parameters.
    """
    return antichain_mesh(tree, tree.labels_at(level), alpha, check_patches, clean)


# ------------------------------------------------------------------ optional clean-up
def improve_by_flips(vertices: np.ndarray, faces: np.ndarray, max_passes: int = 50,
                     min_gain: float = 1e-6) -> tuple[np.ndarray, int]:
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

    Returns
    -------
    faces : (m, 3) int64
        The new triangles (same count and orientation).
    n_flips : int
    """
    from fiedler.core.quality import radius_ratio

    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64, copy=True).reshape(-1, 3)
    nv = v.shape[0]
    total = 0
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
        cand = np.flatnonzero(ok)
        if cand.size == 0:
            break
        gain = new_rr[cand] - old_rr[cand]
        # the best candidate of each of its four vertices (ties: lowest edge) is flipped
        quad = np.stack([a[cand], b[cand], c[cand], d[cand]], axis=1)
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
