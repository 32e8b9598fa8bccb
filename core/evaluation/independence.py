"""Mesh independence (paper section 3.2): closest-label transfer and direct, matched, hierarchical agreement.

For two meshings A and B of one surface, every refined triangle of A's tree gets the
level-``j`` label of the closest refined triangle of B's tree (closest point to its centroid,
exact on B's triangles). Two agreements are reported, as the fraction of A's area:

* ``direct``: A's label equals the transferred B label;
* ``matched``: each patch of A is paired with at most one patch of B (Hungarian method
  on the overlap-area matrix, maximising the matched area) and the overlap of the pairs
  is counted. It forgives siblings that swapped order between the meshings.

Besides, ``hierarchical`` pairs the two trees top-down, deciding at every matched node
whether B's two children are in A's order or swapped (whichever overlaps more); it is a
matching that respects the tree, between the two others. ``direct_outward`` is the
direct agreement after both trees were relabelled with a geometric child order
(:func:`~fiedler.core.evaluation.child_order.outward_child_swaps`), a candidate canonical
order for the builder. A second meshing to compare with is made by
:func:`fiedler.core.dual.relax.second_meshing`.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix

from fiedler.core.dual.relax import (
    REMESH_MODES,  # the second meshings to compare with, re-exported
)
from fiedler.core.errors import FiedlerError
from fiedler.core.evaluation.child_order import outward_child_swaps, reorder_labels
from fiedler.core.mesh.geometry import closest_triangles
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, level_of

__all__ = ["MAX_MATCH_PATCHES", "REMESH_MODES", "transfer_faces", "direct_agreement", "matched_agreement",
           "hierarchical_agreement",
           "mesh_independence"]

MAX_MATCH_PATCHES = 5000  # a dense overlap matrix of 5000 x 5000 is 200 MB


def transfer_faces(tree_a: FiedlerTree, tree_b: FiedlerTree) -> np.ndarray:
    """For every refined triangle of A, the closest refined triangle of B (to its centroid).

    Returns
    -------
    (nf_a,) int64
    """
    centroids = np.asarray(tree_a.vertices)[np.asarray(tree_a.faces)].mean(axis=1)
    return closest_triangles(centroids, tree_b.vertices, tree_b.faces)[0]


def direct_agreement(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray) -> float:
    """Area fraction where the two labellings are equal."""
    area = np.asarray(area, dtype=np.float64)
    return float(area[np.asarray(labels_a) == np.asarray(labels_b)].sum() / area.sum())


def _overlap(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray):
    """Patches of both labellings and their (a, b) overlap areas as a sparse matrix."""
    ua, ia = np.unique(labels_a, return_inverse=True)
    ub, ib = np.unique(labels_b, return_inverse=True)
    matrix = coo_matrix((area, (ia.ravel(), ib.ravel())), shape=(ua.size, ub.size)).tocsr()
    return ua, ub, matrix


def matched_agreement(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray) -> float:
    """Area fraction covered by one-to-one matched patch pairs (Hungarian on the overlaps).

    Parameters
    ----------
    labels_a, labels_b : (n,) int64
        Two labellings of the same triangles.
    area : (n,) float64
        Triangle areas.
    """
    area = np.asarray(area, dtype=np.float64)
    ua, ub, matrix = _overlap(labels_a, labels_b, area)
    if max(ua.size, ub.size) > MAX_MATCH_PATCHES:
        raise FiedlerError(f"too many patches ({max(ua.size, ub.size)}) for a one-to-one matching")
    dense = matrix.toarray()
    rows, cols = linear_sum_assignment(dense, maximize=True)
    return float(dense[rows, cols].sum() / area.sum())


def hierarchical_agreement(labels_a_leaf: np.ndarray, labels_b_leaf: np.ndarray, area: np.ndarray,
                           levels: int) -> np.ndarray:
    """Tree-respecting agreement at every level 0..``levels``.

    Parameters
    ----------
    labels_a_leaf : (n,) int64
        Leaf label of A on every triangle.
    labels_b_leaf : (n,) int64
        Leaf label of B transferred onto the same triangles.
    area : (n,) float64
    levels : int

    Returns
    -------
    (levels + 1,) float64
        At level ``j``, the area fraction where A's label equals B's label after B's
        children were swapped wherever that overlaps A better (decided top-down).
    """
    area = np.asarray(area, dtype=np.float64)
    total = area.sum()
    la = np.asarray(labels_a_leaf, dtype=np.int64)
    lb = np.asarray(labels_b_leaf, dtype=np.int64)
    depth_b = level_of(lb)
    translated = np.ones_like(lb)  # B's label at the current level, written in A's numbering
    out = np.zeros(levels + 1)
    out[0] = 1.0
    a_level = np.asarray(la, dtype=np.int64)
    for level in range(1, levels + 1):
        a_j = a_level >> np.maximum(level_of(a_level) - level, 0)
        deeper = depth_b >= level
        bit = (lb >> np.maximum(depth_b - level, 0)) & 1
        b_parent = lb >> np.maximum(depth_b - level + 1, 0)
        straight = 2 * translated + bit
        swapped = 2 * translated + (1 - bit)
        # Per B parent: area agreeing with A when kept straight, and when swapped.
        key = np.where(deeper, b_parent, 0)
        n = int(key.max()) + 1 if key.size else 1
        keep = np.bincount(key, weights=area * (deeper & (a_j == straight)), minlength=n)
        swap = np.bincount(key, weights=area * (deeper & (a_j == swapped)), minlength=n)
        choose_swap = swap > keep
        translated = np.where(deeper, np.where(choose_swap[key], swapped, straight), translated)
        out[level] = area[a_j == translated].sum() / total
    return out


def mesh_independence(tree_a: FiedlerTree, tree_b: FiedlerTree, levels: list[int] | None = None) -> list[dict]:
    """Agreement of two trees of one surface, level by level, in both directions.

    Parameters
    ----------
    tree_a, tree_b : FiedlerTree
        Trees of two meshings of the same surface (same coordinates).
    levels : list of int, optional
        Levels to compare; default ``1 .. min(depth_a, depth_b)``.

    Returns
    -------
    list of dict
        One dict per level: ``level``, ``patches_a``, ``patches_b``, and for each of
        ``direct``, ``matched``, ``hierarchical``, ``direct_outward`` the mean of the two
        directions (A's area with B's labels carried over, and the reverse), plus
        ``*_ab`` and ``*_ba``. ``matched`` is None at levels with more than
        ``MAX_MATCH_PATCHES`` patches.
    """
    depth = min(tree_a.depth, tree_b.depth)
    levels = list(range(1, depth + 1)) if levels is None else [int(j) for j in levels]
    outward = {id(t): reorder_labels(t.labels, outward_child_swaps(t)) for t in (tree_a, tree_b)}
    sides = []
    for x, y in ((tree_a, tree_b), (tree_b, tree_a)):
        nearest = transfer_faces(x, y)
        area = x.face_areas()
        hier = hierarchical_agreement(x.labels, np.asarray(y.labels)[nearest], area, max(levels + [0]))
        sides.append((x, y, nearest, area, hier))

    rows = []
    for level in levels:
        row = {"level": level, "patches_a": int(tree_a.patches_at(level).size),
               "patches_b": int(tree_b.patches_at(level).size)}
        for tag, (x, y, nearest, area, hier) in zip(("ab", "ba"), sides, strict=True):
            own = x.labels_at(level)
            other = y.labels_at(level)[nearest]
            row[f"direct_{tag}"] = direct_agreement(own, other, area)
            try:
                row[f"matched_{tag}"] = matched_agreement(own, other, area)
            except FiedlerError:
                row[f"matched_{tag}"] = None  # too many patches for a dense assignment
            row[f"hierarchical_{tag}"] = float(hier[level])
            row[f"direct_outward_{tag}"] = direct_agreement(
                ancestor_at(outward[id(x)], level), ancestor_at(outward[id(y)], level)[nearest], area)
        for name in ("direct", "matched", "hierarchical", "direct_outward"):
            pair = (row[f"{name}_ab"], row[f"{name}_ba"])
            row[name] = None if None in pair else 0.5 * (pair[0] + pair[1])
        rows.append(row)
    return rows
