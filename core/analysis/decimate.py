"""Quadric-error meshing on the Fiedler tree (paper section 4.1, item 2).

Start from the finest patches (the leaves). Merging two siblings into their parent removes
one patch; its cost is the parent's quadric error: the sum of the area-weighted plane
quadrics of its triangles (the sum of its children's), evaluated at the parent's quadric
point (or centroid). Merges are taken cheapest first, finest first on ties; a parent
becomes a candidate once both its children are patches, and the process stops at the
target number of patches. The dual of the resulting antichain is the mesh.

Because a parent's quadric is the sum of its children's, its minimum error is at least
either child's, so the priority-queue order is (up to the regularisation of the quadric
point) the order of the error made monotone up the tree. That makes the whole
selection one vectorised pass: the keys are made monotone bottom-up
(``key[k] = max(error[k], key[2k], key[2k+1])``), internal nodes are sorted by
``(key, deeper first, label)`` and the first ``leaves - N`` of them are merged; this set is
closed under taking children, so it is exactly what the queue would pop.

Nodes that take part in a closed-ball violation at their own level (see
:func:`fiedler.core.dual.extraction.closed_ball_levels`) are never left as patches: their key is that
of their nearest good ancestor, so they are merged only together with it. If the mixed
antichain still has violations, its offending merged patches are barred too and the
selection is redone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.dual.embedding import (
    node_centroids,
    node_quadrics,
    quadric_error,
    quadric_points,
)
from fiedler.core.dual.extraction import antichain_mesh, closed_ball_levels
from fiedler.core.dual.result import MeshResult
from fiedler.core.tree.tree import FiedlerTree, level_of

__all__ = ["Decimation", "merge_keys", "select_antichain", "decimate"]


@dataclass(frozen=True, eq=False)
class Decimation:
    """How :func:`decimate` chose its antichain: its :attr:`~fiedler.core.dual.result.MeshResult.details`.

    Attributes
    ----------
    face_patch : (nf,) int64
        Heap label of every refined triangle's patch (the antichain).
    nodes : (p,) int64
        The antichain's node labels, sorted (equal to the result's ``patch_ids``).
    min_level : int
        The coarsest level a patch was allowed to be at.
    max_error : float
        The largest merge cost accepted (0 when nothing was merged).
    """

    face_patch: np.ndarray
    nodes: np.ndarray
    min_level: int
    max_error: float


def merge_keys(tree: FiedlerTree, point: str = "quadric") -> np.ndarray:
    """Monotone merge cost of every node.

    Parameters
    ----------
    tree : FiedlerTree
    point : {"quadric", "centroid"}
        Where each node's quadric is evaluated.

    Returns
    -------
    (n_nodes,) float64
        ``max(error[k], key[2k], key[2k+1])`` for split nodes; ``-inf`` for leaves and
        labels that are not nodes.
    """
    if point not in ("quadric", "centroid"):
        raise ValueError(f"point must be 'quadric' or 'centroid', not {point!r}")
    split = np.flatnonzero(np.asarray(tree.node_split))
    key = np.full(tree.n_nodes, -np.inf)
    if split.size == 0:
        return key
    quadrics = node_quadrics(tree)[split]
    x = node_centroids(tree)[split]
    if point == "quadric":
        x = quadric_points(quadrics, x)
    key[split] = np.maximum(quadric_error(quadrics, x), 0.0)
    levels = level_of(split)
    for level in range(int(levels.max()), -1, -1):
        k = split[levels == level]
        hi = 2 * k + 1 < tree.n_nodes
        k = k[hi]
        key[k] = np.maximum(key[k], np.maximum(key[2 * k], key[2 * k + 1]))
    return key


def _fuse_bad(key: np.ndarray, tree: FiedlerTree, bad: np.ndarray, min_level: int) -> np.ndarray:
    """Give every bad split node the key of its nearest good allowed ancestor (inf if none).

    A bad node is then merged only together with that ancestor (ties go deeper first), so
    it is never left as a patch of the antichain. The keys stay monotone up the tree.
    """
    eff = key.copy()
    split = np.asarray(tree.node_split)
    allowed = split & (level_of(np.maximum(np.arange(tree.n_nodes), 1)) >= min_level)
    allowed[0] = False
    for level in range(0, tree.depth + 1):
        lo, hi = 1 << level, min(1 << (level + 1), tree.n_nodes)
        k = np.arange(lo, hi, dtype=np.int64)
        k = k[bad[k] & split[k]]
        parent = k >> 1
        eff[k] = np.where(allowed[parent], eff[parent], np.inf)
    return eff


def select_antichain(tree: FiedlerTree, n_patches: int, min_level: int = 0, point: str = "quadric",
                     bad_nodes: np.ndarray | None = None):
    """The antichain of the cheapest merges down to (about) ``n_patches`` patches.

    Parameters
    ----------
    tree : FiedlerTree
    n_patches : int
    min_level : int
        No patch coarser than this level.
    point : {"quadric", "centroid"}
    bad_nodes : (n_nodes,) bool, optional
        Nodes that must not be patches (they take part in closed-ball violations): they
        are merged only together with their nearest good ancestor, which can leave a few
        patches fewer than asked.

    Returns
    -------
    face_patch : (nf,) int64
    max_error : float
    """
    labels = np.asarray(tree.labels)
    n_leaves = int(np.count_nonzero(np.bincount(labels, minlength=tree.n_nodes)))
    key = merge_keys(tree, point)
    bad = None
    if bad_nodes is not None:
        bad = np.asarray(bad_nodes, dtype=bool) & np.asarray(tree.node_split)
        key = _fuse_bad(key, tree, bad, int(min_level))
    split = np.flatnonzero(np.asarray(tree.node_split))
    split_level = level_of(split) if split.size else np.zeros(0, np.int64)
    allowed = split[(split_level >= int(min_level)) & np.isfinite(key[split])]
    allowed_level = level_of(allowed) if allowed.size else np.zeros(0, np.int64)
    order = np.lexsort((allowed, -allowed_level, key[allowed]))
    n_merges = int(np.clip(n_leaves - int(n_patches), 0, allowed.size))
    while True:
        chosen = allowed[order[:n_merges]]
        merged = np.zeros(tree.n_nodes, dtype=bool)
        merged[chosen] = True
        if bad is None:
            break
        tops = chosen[~merged[chosen >> 1]]
        n_bad = int(np.count_nonzero(bad[tops]))
        if n_bad == 0 or n_merges >= allowed.size:
            break
        n_merges = min(n_merges + n_bad, allowed.size)
    rep = np.arange(tree.n_nodes, dtype=np.int64)
    for level in range(1, tree.depth + 1):
        lo, hi = 1 << level, min(1 << (level + 1), tree.n_nodes)
        k = np.arange(lo, hi, dtype=np.int64)
        parent = k >> 1
        take = merged[parent] | (rep[parent] != parent)
        rep[k[take]] = rep[parent[take]]
    max_error = float(key[chosen].max()) if chosen.size else 0.0
    return rep[labels], max_error


def decimate(tree: FiedlerTree, n_vertices: int, alpha: float = 0.0, min_level: int = 0,
             point: str = "quadric", max_rounds: int = 4) -> MeshResult:
    """Quadric-error mesh of a tree with (about) ``n_vertices`` vertices.

    Nodes that take part in a closed-ball violation at their own level are never left as
    patches; if the mixed-level antichain still has violations, the patches involved are
    barred as well and the selection is redone (up to ``max_rounds`` times).

    Parameters
    ----------
    tree : FiedlerTree
    n_vertices : int
        Target number of patches (dual vertices). With fewer leaves than that, the leaves
        are used; barred nodes can leave a few patches fewer than asked.
    alpha : float
        Dual vertex positions, 0 (centroids) to 1 (quadric points).
    min_level : int
        Coarsest level a patch may be at.
    point : {"quadric", "centroid"}
        Where each node's quadric error is evaluated.
    max_rounds : int

    Returns
    -------
    MeshResult
        ``kind="decimate"``, ``target = n_vertices``; ``details`` is the :class:`Decimation`.
    """
    if int(n_vertices) < 1:
        raise ValueError("n_vertices must be at least 1")
    bad = closed_ball_levels(tree).bad_nodes.copy()
    for _ in range(max(int(max_rounds), 1)):
        face_patch, max_error = select_antichain(tree, int(n_vertices), int(min_level), point, bad)
        mesh = antichain_mesh(tree, face_patch, alpha)
        culprits = mesh.patch_ids[mesh.bad_patches]
        culprits = culprits[np.asarray(tree.node_split)[culprits] & ~bad[culprits]]
        if mesh.report.ok or culprits.size == 0:
            break
        bad[culprits] = True
    details = Decimation(face_patch=face_patch, nodes=mesh.patch_ids, min_level=int(min_level), max_error=max_error)
    return MeshResult.from_dual(mesh, kind="decimate", target=int(n_vertices), details=details)
