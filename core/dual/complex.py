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

The same complex of an antichain of a tree is built faster from the tree's level-independent
boundary structure (:mod:`fiedler.core.dual.extraction`); the clean-up and the repaired
uniform meshes are in :mod:`fiedler.core.dual.cleanup` and :mod:`fiedler.core.dual.uniform`.

All steps are vectorised: half-edge twins from sorted edge keys; the boundary of every
patch walked in lock-step (the next patch-boundary half-edge around each end vertex), its
loops found by pointer doubling on that permutation and cut into arcs at the 0-cells;
the patches around every 0-cell by a lock-step walk around its vertex. Patch disk checks
count the Euler characteristic and boundary loops of every patch (plus, on a surface of
several components, a sparse connected-components pass).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np

from fiedler.core.dual.boundary import (
    Boundary,
    canonical_rotation,
    fan_anchors,
    fan_triangles,
    first_per_group,
    loops_from_succ,
    next_in_face,
    rotate_to,
    zero_cell_sequences,
)
from fiedler.core.dual.embedding import patch_centroids
from fiedler.core.mesh.arrays import row_keys, unique_ints, unique_labels
from fiedler.core.mesh.topology import HalfEdges, components, directed_keys, edge_keys

__all__ = ["ClosedBallReport", "DualMesh", "Topology", "HalfEdges", "cell_complex", "dual_topology", "dual_mesh"]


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

    def kinds(self) -> str:
        """The violations by kind, e.g. ``"2 dangling arcs, 4 boundary pinches"`` ("" without any)."""
        return ", ".join(f"{getattr(self, name)} {name.replace('_', ' ')}" for name in self.VIOLATIONS
                         if getattr(self, name))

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


class Topology(NamedTuple):
    """The cell complex of a labelling without positions: what :func:`dual_topology` returns.

    Attributes
    ----------
    patch_ids : (p,) int64
        Sorted patch labels; the dual vertices.
    faces : (t, 3) int64
        Dual triangles over indices into ``patch_ids``, oriented like the input.
    face_zero_cell : (t,) int64
        The refined-mesh vertex (0-cell) each dual triangle comes from.
    report : ClosedBallReport
    bad_patches : (p,) bool
        Patches taking part in a closed-ball violation.
    """

    patch_ids: np.ndarray
    faces: np.ndarray
    face_zero_cell: np.ndarray
    report: ClosedBallReport
    bad_patches: np.ndarray

    def to_mesh(self, positions: np.ndarray) -> DualMesh:
        """The :class:`DualMesh` of this complex with the dual vertices at ``positions``, (p, 3) float64."""
        return DualMesh(vertices=positions, faces=self.faces, patch_ids=self.patch_ids, report=self.report,
                        face_zero_cell=self.face_zero_cell, bad_patches=self.bad_patches)


def cell_complex(b: Boundary, p: int, disk_counts=None, connected: np.ndarray | None = None) -> Topology:
    """Arcs, 0-cells, dual triangles and closed-ball checks from a labelling's boundary.

    Parameters
    ----------
    b : Boundary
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
    Topology
        With empty ``patch_ids`` (the caller knows them); ``face_zero_cell`` in the vertex
        space of ``b``, mapped through ``b.vertex_ids``.
    """
    nb = b.src.size
    cut = b.twin >= 0
    lo_side = cut & (b.hp < b.tp)
    mark = b.zero[b.src]
    loops = loops_from_succ(b.succ, mark)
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
    arc_pair = directed_keys(b.hp[arc_heads], b.tp[arc_heads], p)  # hp < tp on this side
    pairs, arcs_per_pair = unique_ints(arc_pair, return_counts=True)
    multi_arc_pairs = int(np.count_nonzero(arcs_per_pair > 1))
    n_ends = np.where(closed, 0, 2)

    # dual triangles
    zverts, offsets, counts, seq = zero_cell_sequences(b)
    boundary_z = b.on_surface_boundary[zverts]
    nz = zverts.size
    if nz:
        anchor = fan_anchors(offsets, counts, seq, pairs, p)
        tri, towner = fan_triangles(offsets, counts, seq, anchor)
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
    te_keys = unique_ints(edge_keys(te[:, 0], te[:, 1], p))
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
        seq_keys = np.sort(directed_keys(seq_owner[sel], seq[sel], p))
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
    return Topology(np.zeros(0, np.int64), canonical_rotation(tri), face_zero_cell.astype(np.int64), report, bad)


def dual_topology(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray,
                  halfedges: HalfEdges | None = None, check_patches: bool = True) -> Topology:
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
    Topology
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
    cur = rotate_to(next_in_face(bh), bnd_half, lambda c: next_in_face(he.twin[c]))
    index = np.full(bnd_half.size, -1, dtype=np.int64)
    index[bh] = np.arange(bh.size)
    twin = he.twin[bh]
    b = Boundary(src=he.src[bh], dst=he.dst[bh], hp=hp[bh], tp=tp[bh], is_surface=he.is_boundary_half[bh],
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
            fcomp = components(nf, inner // 3, he.twin[inner] // 3)
            first_f = first_per_group(fcomp, int(fcomp.max(initial=-1)) + 1)
            connected = np.bincount(fp[first_f], minlength=p) == 1
    return cell_complex(b, p, disk_counts, connected)._replace(patch_ids=patch_ids)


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
    topo = dual_topology(vertices, faces, face_patch, halfedges, check_patches)
    patch_ids = topo.patch_ids
    if positions is None:
        positions = patch_centroids(vertices, faces, face_patch)
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape != (patch_ids.size, 3):
        raise ValueError(f"positions must be ({patch_ids.size}, 3), got {positions.shape}")
    return topo.to_mesh(positions)
