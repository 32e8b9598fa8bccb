"""Dual meshes of a tree's antichains: the level-independent boundary structure, built once per tree.

From a tree (:func:`level_mesh`, :func:`antichain_mesh`) the level-independent part is built
once per tree (:class:`TreeBoundaries`: the candidate half-edges where leaf labels differ, their
order around each vertex, the level at which each is first cut, per-node face and inner-vertex
counts), so a level costs operations on its own patch boundaries only. The per-tree data
(half-edges, boundaries, node positions) is kept in the tree's own cache. The optional
clean-up (:func:`fiedler.core.dual.cleanup.clean_dual`) flips edges and moves every dual
vertex within its own patch. :func:`closed_ball_levels` checks every level of a tree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.dual.boundary import Boundary, next_in_face, rotate_to
from fiedler.core.dual.cleanup import clean_dual
from fiedler.core.dual.complex import (
    DualMesh,
    HalfEdges,
    Topology,
    cell_complex,
    dual_topology,
)
from fiedler.core.dual.embedding import node_positions
from fiedler.core.mesh.topology import face_components
from fiedler.core.tree.tree import (
    FiedlerTree,
    ancestor_at,
    common_ancestor,
    level_of,
    sum_up_tree,
)

__all__ = ["LevelsReport", "TreeBoundaries", "tree_halfedges", "tree_positions", "tree_boundaries",
           "antichain_topology", "level_topology", "antichain_mesh", "level_mesh", "tree_mesh", "closed_ball_levels"]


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
        :attr:`~fiedler.core.dual.complex.DualMesh.bad_patches`).
    """

    reports: list
    first_good_level: int | None
    bad_nodes: np.ndarray | None = None

    def as_dict(self) -> dict:
        """Plain dict for JSON reports: ``first_good_level`` and every level's counts."""
        return {"first_good_level": self.first_good_level,
                "levels": [dict(level=j, **r.as_dict()) for j, r in enumerate(self.reports)]}


def tree_halfedges(tree: FiedlerTree) -> HalfEdges:
    """The half-edge connectivity of a tree's refined mesh, computed once per tree."""
    he = tree._cache.get("dual.halfedges")
    if he is None:
        he = tree._cache["dual.halfedges"] = HalfEdges(tree.faces, tree.vertices.shape[0])
    return he


def tree_positions(tree: FiedlerTree, alpha: float = 0.0) -> np.ndarray:
    """Dual vertex position of every node, (n_nodes, 3) float64, computed once per tree and alpha."""
    cache = tree._cache.setdefault("dual.positions", {})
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
        cut = level_of(common_ancestor(self.leaf, self.twin_leaf)) + 1
        self.cut_level = np.where(self.is_surface, 0, cut).astype(np.int16)

        def step(c):
            return next_in_face(he.twin[c])

        self.first = index[rotate_to(next_in_face(half), is_cand, step)]
        inner = twin >= 0
        after = half.copy()
        after[inner] = rotate_to(step(half[inner]), is_cand, step)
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
        order = np.argsort(self.src)  # only minima and maxima per vertex are taken: any order in a group
        starts = np.flatnonzero(np.diff(self.src[order], prepend=-1))
        grouped = self.leaf[order]
        glv = level_of(grouped)
        # at the group's shallowest level the subtrees are ranges: the extremes' ancestor is everyone's
        top = np.minimum.reduceat(glv, starts)
        at_top = grouped >> (glv - np.repeat(top, np.diff(np.append(starts, grouped.size))))
        lo_, hi_ = np.minimum.reduceat(at_top, starts), np.maximum.reduceat(at_top, starts)
        lca = common_ancestor(lo_, hi_)  # both at the same level
        inside = np.flatnonzero(~on_cand & (he.vertex_corner >= 0))
        holder = np.concatenate([leaf[he.vertex_corner[inside] // 3], lca[~self.on_surface_boundary]])
        counts = np.stack([np.bincount(leaf, minlength=n), np.bincount(holder, minlength=n)], axis=1)
        sums = np.rint(sum_up_tree(counts.astype(np.float64))).astype(np.int64)
        self.node_faces, self.node_inside = sums[:, 0], sums[:, 1]
        self.n_nodes = n
        self.simple = bool(half.size) and _pieces(tree) == 1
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
                 check_patches: bool = True) -> Topology:
        """:func:`~fiedler.core.dual.complex.dual_topology` of a labelling from its boundary candidates.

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
        succ = rotate_to(self.first[bh], bnd, lambda c: self.after[c])
        index = np.full(self.half.size, -1, dtype=np.int64)
        index[bh] = np.arange(bh.size)
        twin = self.twin[bh]
        b = Boundary(src=src, dst=dst, hp=hp_b, tp=tp_b, is_surface=self.is_surface[bh],
                      twin=np.where(twin >= 0, index[twin], -1), succ=index[succ], zero=zero,
                      on_surface_boundary=self.on_surface_boundary, vertex_ids=self.vertex_ids)
        disk_counts = (self.node_faces[patch_ids], self.node_inside[patch_ids]) if check_patches and p else None
        return cell_complex(b, p, disk_counts)._replace(patch_ids=patch_ids)


def _pieces(tree: FiedlerTree) -> int:
    """Edge-connected pieces of a tree's refined mesh, counted on the input's triangles.

    The cuts split triangles and their edges, never the surface, so the refined mesh has the
    input's pieces; the input has several times fewer triangles to count them on.
    """
    comp = face_components(tree.input_faces, tree.input_vertices.shape[0])
    return int(comp.max(initial=-1)) + 1


def tree_boundaries(tree: FiedlerTree) -> TreeBoundaries:
    """The level-independent boundary structure of a tree (see :class:`TreeBoundaries`), built once per tree."""
    tb = tree._cache.get("dual.boundaries")
    if tb is None:
        tb = tree._cache["dual.boundaries"] = TreeBoundaries(tree, tree_halfedges(tree))
    return tb


def antichain_topology(tree: FiedlerTree, face_patch: np.ndarray, check_patches: bool = True) -> Topology:
    """:func:`~fiedler.core.dual.complex.dual_topology` of an antichain of a tree.

    The antichain is given as per-triangle node labels; only the candidate half-edges are visited.
    """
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


def level_topology(tree: FiedlerTree, level: int, check_patches: bool = True) -> Topology:
    """:func:`~fiedler.core.dual.complex.dual_topology` of the patches of ``level``, without a per-triangle pass.

    The patches are those of :meth:`FiedlerTree.labels_at`.
    """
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
        Apply :func:`~fiedler.core.dual.cleanup.clean_dual` (flips, smoothing within the patches, repair of the worst
        triangles) when the closed-ball property holds; flipped triangles get
        ``face_zero_cell == -1``. Off by default: it costs several times the extraction.

    Returns
    -------
    DualMesh
    """
    return tree_mesh(tree, antichain_topology(tree, face_patch, check_patches), alpha, clean)


def tree_mesh(tree: FiedlerTree, topology: Topology, alpha: float = 0.0, clean: bool = False) -> DualMesh:
    """The :class:`~fiedler.core.dual.complex.DualMesh` of a complex of ``tree``'s nodes.

    Its vertices are at the nodes' positions.

    Parameters
    ----------
    tree : FiedlerTree
    topology : Topology
        From :func:`antichain_topology` or :func:`level_topology`.
    alpha : float
        0: patch centroids; 1: quadric points.
    clean : bool
        Apply :func:`~fiedler.core.dual.cleanup.clean_dual`.
    """
    mesh = topology.to_mesh(np.array(tree_positions(tree, alpha)[topology.patch_ids]))
    return clean_dual(tree, mesh)[0] if clean else mesh


def level_mesh(tree: FiedlerTree, level: int, alpha: float = 0.0, check_patches: bool = True,
               clean: bool = False) -> DualMesh:
    """Uniform dual mesh of a tree at ``level`` (branches that ended above it keep their leaf).

    See :func:`antichain_mesh` for the parameters.
    """
    return tree_mesh(tree, level_topology(tree, level, check_patches), alpha, clean)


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
        topo = level_topology(tree, j, check_patches)
        reports.append(topo.report)
        culprits = topo.patch_ids[topo.bad_patches]
        bad_nodes[culprits[level_of(culprits) == j]] = True
    first = None
    for j in range(len(reports) - 1, -1, -1):
        if not reports[j].ok:
            break
        first = j
    return LevelsReport(reports=reports, first_good_level=first, bad_nodes=bad_nodes)
