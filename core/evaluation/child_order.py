"""Child-order experiments: a geometric, mesh-independent order of every node's two children.

A Fiedler vector's sign is arbitrary, so which child of a split is ``2k`` and which
``2k + 1`` depends on the meshing. :func:`axis_child_swaps` and :func:`outward_child_swaps`
propose geometric orders, :func:`reorder_labels` relabels a tree with them; the direct
agreement of :mod:`fiedler.core.evaluation.independence` measures how well they work.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.analysis.wavelets import patch_structure, position_analysis
from fiedler.core.tree.tree import FiedlerTree, level_of, sum_up_tree

__all__ = ["axis_child_swaps", "reorder_labels", "outward_child_swaps"]


def axis_child_swaps(tree: FiedlerTree) -> np.ndarray:
    """Which split nodes to swap so that children come in a geometric, mesh-independent order.

    The first child of a node is the one whose centre of mass lies further along the
    node's largest principal axis (area-weighted covariance of its triangle centroids,
    signed so that its largest component is positive). Unlike "larger area first",
    this does not flip when the two children have nearly equal areas, which Fiedler
    cuts make common.

    Returns
    -------
    (n_nodes,) bool
        True where the children ``2k`` and ``2k+1`` should trade labels.
    """
    s = patch_structure(tree)
    v = np.asarray(tree.vertices, dtype=np.float64)
    f = np.asarray(tree.faces, dtype=np.int64)
    area = tree.face_areas()
    c = v[f].mean(axis=1)
    labels = np.asarray(tree.labels, dtype=np.int64)
    first = np.stack([np.bincount(labels, weights=area * c[:, i], minlength=s.n_nodes) for i in range(3)], axis=1)
    rows, cols = np.triu_indices(3)
    second = np.stack([np.bincount(labels, weights=area * c[:, i] * c[:, j], minlength=s.n_nodes)
                       for i, j in zip(rows, cols, strict=True)], axis=1)
    first, second = sum_up_tree(first), sum_up_tree(second)
    swap = np.zeros(s.n_nodes, dtype=bool)
    nodes = np.flatnonzero(s.split)
    nodes = nodes[2 * nodes + 1 < s.n_nodes]
    if nodes.size == 0:
        return swap
    a = s.area[nodes][:, None]
    mean = first[nodes] / a
    cov = np.zeros((nodes.size, 3, 3))
    cov[:, rows, cols] = second[nodes] / a
    cov[:, cols, rows] = second[nodes] / a
    cov -= mean[:, :, None] * mean[:, None, :]
    axis = np.linalg.eigh(cov)[1][:, :, -1]
    sign = np.sign(axis[np.arange(nodes.size), np.argmax(np.abs(axis), axis=1)])
    axis *= np.where(sign == 0, 1.0, sign)[:, None]

    def along(child: np.ndarray) -> np.ndarray:
        ca = s.area[child]
        centre = first[child] / np.where(ca > 0, ca, 1.0)[:, None]
        return np.where(ca > 0, np.einsum("ij,ij->i", centre - mean, axis), -np.inf)

    swap[nodes] = along(2 * nodes + 1) > along(2 * nodes)
    return swap


def reorder_labels(labels: np.ndarray, swap: np.ndarray) -> np.ndarray:
    """Leaf labels after trading the children of every node where ``swap`` is True.

    Parameters
    ----------
    labels : (nf,) int64
        Leaf label of every triangle.
    swap : (n_nodes,) bool

    Returns
    -------
    (nf,) int64
        Labels of the same tree with the new child order (same levels).
    """
    labels = np.asarray(labels, dtype=np.int64)
    depth = level_of(labels)
    out = np.ones_like(labels)
    for level in range(1, int(depth.max()) + 1 if labels.size else 1):
        deeper = depth >= level
        old_parent = labels >> np.maximum(depth - level + 1, 0)
        bit = (labels >> np.maximum(depth - level, 0)) & 1
        flip = swap[np.where(deeper, old_parent, 0)]
        out = np.where(deeper, 2 * out + (bit ^ flip), out)
    return out


def outward_child_swaps(tree: FiedlerTree) -> np.ndarray:
    """Child order by distance from the sibling: the first child is the outer one.

    For a node ``k`` with sibling ``s``, the first child of ``k`` is the one whose centre
    of mass is further from the centre of mass of ``s``; the root's children follow
    :func:`axis_child_swaps`. Both children of a Fiedler cut usually lie at clearly
    different distances from the neighbouring patch, so the order rarely depends on the
    meshing (measured in ``benchmarks/bench_analysis.py``).

    Returns
    -------
    (n_nodes,) bool
        True where the children ``2k`` and ``2k+1`` should trade labels.
    """
    s = patch_structure(tree)
    swap = axis_child_swaps(tree)
    centre = position_analysis(tree, s).scaling
    nodes = np.flatnonzero(s.split)
    nodes = nodes[(nodes > 1) & (2 * nodes + 1 < s.n_nodes)]
    sibling = nodes ^ 1
    usable = s.exists[sibling]
    nodes, sibling = nodes[usable], sibling[usable]
    d_first = np.linalg.norm(centre[2 * nodes] - centre[sibling], axis=1)
    d_second = np.linalg.norm(centre[2 * nodes + 1] - centre[sibling], axis=1)
    swap[nodes] = np.nan_to_num(d_second, nan=-np.inf) > np.nan_to_num(d_first, nan=-np.inf)
    return swap
