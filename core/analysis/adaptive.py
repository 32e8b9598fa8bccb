"""Feature-sensitive and quadric-error meshing from a Fiedler tree (paper, sections 4.1 and 5).

Both start from the leaves of the tree and merge sibling patches greedily until the
surface is covered by the requested number of patches; the dual of that antichain is
the output mesh (one vertex per patch). A merge of ``2k`` and ``2k+1`` into ``k`` is a
candidate once both children are patches of the current antichain; candidates are
taken cheapest first:

* ``by="feature"``: the key is the feature measure ``||d_k||``, the norm of the Haar
  detail of the triangle normals at ``k`` (section 5);
* ``by="quadric"``: the key is the quadric error of ``k``'s patch (section 4.1, 2): the
  area-weighted sum of squared distances of its triangles' planes to its quadric point,
  made monotone up the tree, exactly as ``fiedler decimate`` ranks merges
  (:func:`tree_quadric_keys`). There is one quadric encoding, the rows of
  :func:`fiedler.core.dual.embedding.face_quadrics`.

To avoid high-valence vertices, the paper forbids merging into ``k`` while a child of a
neighbour of ``k`` still exists. We read this as a 2:1 balance rule: after the merge,
every patch next to ``k`` (sharing an edge of the refined mesh) must be at most one
level deeper than ``k``. A merge that breaks the rule is deferred and retried after a
neighbouring merge; if every remaining candidate is deferred before the target is
reached, the cheapest deferred merge is done anyway (counted in ``n_relaxed``).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from fiedler.core.analysis.decimate import merge_keys
from fiedler.core.analysis.wavelets import (
    PatchStructure,
    feature_measure,
    normal_analysis,
    patch_structure,
)
from fiedler.core.dual.embedding import node_centroids, node_quadrics, quadric_error
from fiedler.core.dual.extraction import antichain_mesh
from fiedler.core.dual.result import MeshResult
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.topology import face_pairs
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, level_of

__all__ = ["AdaptiveResult", "adaptive_patches", "feature_keys", "quadric_keys", "tree_quadric_keys",
           "patch_adjacency", "antichain_labels", "adaptive_mesh"]

METHODS = ("feature", "quadric")


@dataclass(frozen=True, eq=False)
class AdaptiveResult:
    """An antichain of the tree chosen for a target vertex count (the ``details`` of :func:`adaptive_mesh`'s result).

    Attributes
    ----------
    face_patch : (nf,) int64
        Heap label of the chosen patch of every refined triangle (input of ``dual_mesh``).
    patches : (p,) int64
        Sorted labels of the chosen patches.
    target : int
        Requested number of patches (dual vertices).
    by : str
        "feature" or "quadric".
    key : (n_nodes,) float64
        Merge key of every split node (NaN elsewhere).
    n_deferred : int
        How many times a merge was deferred by the balance rule.
    n_relaxed : int
        Merges done against the balance rule because every candidate was blocked.
    """

    face_patch: np.ndarray
    patches: np.ndarray
    target: int
    by: str
    key: np.ndarray
    n_deferred: int
    n_relaxed: int

    @property
    def n_patches(self) -> int:
        """Number of chosen patches."""
        return int(self.patches.size)

    def levels(self) -> np.ndarray:
        """(p,) int64: level of every chosen patch."""
        return level_of(self.patches)


def feature_keys(tree: FiedlerTree, structure: PatchStructure | None = None) -> np.ndarray:
    """Feature measure of every split node: ``||d_k||`` of the triangle normals.

    Returns
    -------
    (n_nodes,) float64
    """
    return feature_measure(normal_analysis(tree, structure=structure))


def quadric_keys(tree: FiedlerTree, structure: PatchStructure | None = None) -> np.ndarray:
    """Quadric error of every node's patch at its centre of mass.

    The quadric of a triangle is that of :func:`fiedler.core.dual.embedding.face_quadrics`
    (``area`` times the plane's squared distance); a node's quadric is the sum over its
    triangles.

    Parameters
    ----------
    tree : FiedlerTree
    structure : PatchStructure, optional
        Unused; kept so both key functions take the same arguments.

    Returns
    -------
    (n_nodes,) float64
        The error at the node's area-weighted centroid, >= 0 (NaN for non-nodes).
    """
    centroids = node_centroids(tree)
    exists = np.isfinite(centroids).all(axis=1)
    error = np.full(tree.n_nodes, np.nan)
    error[exists] = np.maximum(quadric_error(node_quadrics(tree)[exists], centroids[exists]), 0.0)
    return error


def patch_adjacency(faces: np.ndarray, face_patch: np.ndarray) -> np.ndarray:
    """Pairs of patches that share an edge of the mesh.

    Parameters
    ----------
    faces : (nf, 3) int64
    face_patch : (nf,) int64

    Returns
    -------
    (m, 2) int64
        Unique pairs ``(a, b)`` with ``a < b``, sorted.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    face_patch = np.asarray(face_patch, dtype=np.int64)
    first, second = face_pairs(faces, int(faces.max(initial=-1)) + 1)
    a, b = face_patch[first], face_patch[second]
    pairs = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    if pairs.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    return np.unique(pairs, axis=0)


def antichain_labels(labels: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Label of the alive ancestor (or self) of every leaf label.

    Parameters
    ----------
    labels : (nf,) int64
        Leaf label of every triangle.
    alive : (n_nodes,) bool
        An antichain: exactly one alive node on every root-to-leaf path.

    Returns
    -------
    (nf,) int64
    """
    labels = np.asarray(labels, dtype=np.int64)
    out = np.zeros_like(labels)
    for level in range(int(level_of(labels).max(initial=0)), -1, -1):  # the deepest alive ancestor wins
        anc = ancestor_at(labels, level)
        hit = (out == 0) & alive[anc]
        out[hit] = anc[hit]
    if np.any(out == 0):
        raise FiedlerError("the chosen patches do not cover the surface")
    return out


def adaptive_patches(tree: FiedlerTree, n_vertices: int, by: str = "feature",
                     key: np.ndarray | None = None, balance: bool = True, min_level: int = 0) -> AdaptiveResult:
    """Choose ``n_vertices`` patches of the tree by greedy merging (see the module text).

    Parameters
    ----------
    tree : FiedlerTree
    n_vertices : int
        Target number of patches, hence of dual vertices.
    by : {"feature", "quadric"}
        Merge keys :func:`feature_keys` or :func:`tree_quadric_keys`.
    key : (n_nodes,) float64, optional
        Own merge keys (lowest merged first), instead of ``by``'s.
    balance : bool
        Apply the 2:1 balance rule.
    min_level : int
        Never merge into a node coarser than this level (e.g. the first level where
        the closed-ball property holds); the result may then keep more patches than
        asked for.

    Returns
    -------
    AdaptiveResult
    """
    if by not in METHODS:
        raise FiedlerError(f"unknown adaptive method {by!r}; choose one of {', '.join(METHODS)}")
    s = patch_structure(tree)
    labels = np.asarray(tree.labels, dtype=np.int64)
    leaves = unique_ints(labels)
    n_vertices = int(n_vertices)
    if n_vertices < 4:
        raise FiedlerError(f"an adaptive mesh needs at least 4 vertices, not {n_vertices}")
    if n_vertices > leaves.size:
        raise FiedlerError(
            f"the tree has only {leaves.size} leaf patches, fewer than the {n_vertices} vertices asked for; "
            "build it with more levels")
    if key is None:
        key = feature_keys(tree, s) if by == "feature" else tree_quadric_keys(tree)
    key = np.asarray(key, dtype=np.float64)
    n_nodes = s.n_nodes
    alive = np.zeros(n_nodes, dtype=bool)
    alive[leaves] = True
    node_level = level_of(np.maximum(np.arange(n_nodes), 1))
    exists = np.asarray(s.exists)
    split = np.asarray(s.split)

    neighbours: dict[int, set[int]] = {int(k): set() for k in leaves}
    for a, b in patch_adjacency(tree.faces, labels).tolist():
        neighbours[a].add(b)
        neighbours[b].add(a)

    def children(k: int) -> list[int]:
        return [c for c in (2 * k, 2 * k + 1) if c < n_nodes and exists[c]]

    def ready(k: int) -> bool:
        return (split[k] and not alive[k] and node_level[k] >= min_level
                and all(alive[c] for c in children(k)))

    heap: list[tuple[float, int]] = []
    for k in np.unique(leaves >> 1).tolist():
        if k >= 1 and ready(k):
            heap.append((_heap_key(key[k]), k))
    heapq.heapify(heap)

    count = int(leaves.size)
    deferred: set[int] = set()
    n_deferred = n_relaxed = 0

    while count > n_vertices:
        forced = False
        if heap:
            _, k = heapq.heappop(heap)
            if not ready(k):
                continue
        elif deferred:
            # Every candidate is blocked: take the cheapest one anyway.
            k = min(deferred, key=lambda node: (_heap_key(key[node]), node))
            deferred.discard(k)
            if not ready(k):
                continue
            forced = True
        else:
            break
        kids = children(k)
        around = set().union(*(neighbours[c] for c in kids)) - set(kids)
        if balance and not forced and around:
            if max(int(node_level[n]) for n in around) > node_level[k] + 1:
                deferred.add(k)
                n_deferred += 1
                continue
        n_relaxed += int(forced)
        for c in kids:
            alive[c] = False
            for n in neighbours.pop(c):
                neighbours[n].discard(c)
        alive[k] = True
        deferred.discard(k)
        neighbours[k] = around
        for n in around:
            neighbours[n].add(k)
        count -= len(kids) - 1
        parent = k >> 1
        if parent >= 1 and ready(parent):
            heapq.heappush(heap, (_heap_key(key[parent]), parent))
        # Merges this one may have unblocked: parents of the patches next to k.
        for n in around:
            p = n >> 1
            if p in deferred:
                deferred.discard(p)
                heapq.heappush(heap, (_heap_key(key[p]), p))

    face_patch = antichain_labels(labels, alive)
    key_out = np.where(split, key, np.nan)
    return AdaptiveResult(face_patch=face_patch, patches=np.flatnonzero(alive).astype(np.int64), target=n_vertices,
                          by=by, key=key_out, n_deferred=n_deferred, n_relaxed=n_relaxed)


def _heap_key(value: float) -> float:
    """NaN keys (no detail) sort last."""
    return float(value) if np.isfinite(value) else float("inf")


def tree_quadric_keys(tree: FiedlerTree) -> np.ndarray:
    """Quadric merge keys of :func:`fiedler.core.analysis.decimate.merge_keys` (the error at each
    node's quadric point, made monotone up the tree), as used by ``fiedler decimate``, (n_nodes,) float64."""
    return np.asarray(merge_keys(tree), dtype=np.float64)


def adaptive_mesh(tree: FiedlerTree, n_vertices: int, by: str = "feature", balance: bool = True,
                  min_level: int = 0) -> MeshResult:
    """The adaptive antichain (:func:`adaptive_patches`) and its dual mesh (vertices at the patch centres of mass).

    Returns
    -------
    MeshResult
        ``kind="adaptive"``, ``target = n_vertices``; ``details`` is the :class:`AdaptiveResult`.
    """
    result = adaptive_patches(tree, n_vertices, by=by, balance=balance, min_level=min_level)
    mesh = antichain_mesh(tree, result.face_patch)
    return MeshResult.from_dual(mesh, kind="adaptive", target=int(n_vertices), details=result)
