"""Haar-like multiscale analysis on a Fiedler tree (paper, section 5).

A signal is a function on the surface, given per refined triangle (its mean over the
triangle) or per vertex of the refined mesh (a piecewise-linear function, whose mean
over a triangle is the mean of its three corner values). Scalar signals have shape
``(n,)``, vector signals ``(n, d)``.

The finest scaling coefficient of a leaf is the area-weighted mean of the signal over
its patch. Going up, equations (3) and (4) of the paper give for every split node ``k``

    c_k = |g_2k| / |g_k| c_2k + |g_2k+1| / |g_k| c_2k+1,        d_k = c_2k - c_2k+1

and the inverse transform, equations (5) and (6), is

    c_2k = c_k + |g_2k+1| / |g_k| d_k,        c_2k+1 = c_k - |g_2k| / |g_k| d_k.

Coefficients live in arrays indexed by heap label: a leaf (also one above the deepest
level, where its branch ended early) has a scaling coefficient and no detail (NaN); a
label that is no node of the tree is NaN in both. Patch areas are the sums of the
refined triangle areas, so that ``|g_k| = |g_2k| + |g_2k+1|`` holds exactly and the
inverse transform returns the leaf coefficients to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import face_normals
from fiedler.core.tree.tree import FiedlerTree, sum_up_tree

__all__ = [
    "HaarCoefficients",
    "face_signal",
    "haar_analysis",
    "haar_synthesis",
    "smoothed",
    "feature_measure",
    "normal_analysis",
    "position_analysis",
    "smoothed_normals",
    "smoothed_positions",
    "faces_to_vertices",
    "patch_structure",
    "PatchStructure",
]


@dataclass(frozen=True, eq=False)
class PatchStructure:
    """Which heap labels are nodes, leaves and split nodes of a tree, and their areas.

    Attributes
    ----------
    n_nodes : int
        Length of the per-node arrays (``tree.n_nodes``).
    area : (n_nodes,) float64
        Patch area (sum of refined triangle areas); 0 for labels that are no node.
    exists : (n_nodes,) bool
        Whether the label is a node (a leaf or an ancestor of one).
    split : (n_nodes,) bool
        Whether the node has at least one child node.
    depth : int
        Deepest level of a leaf.
    """

    n_nodes: int
    area: np.ndarray
    exists: np.ndarray
    split: np.ndarray
    depth: int


def patch_structure(tree: FiedlerTree) -> PatchStructure:
    """Nodes, split nodes and patch areas of ``tree``.

    Which labels are nodes and which were split are the tree's own arrays
    (``tree.node_exists``, ``tree.node_split``). The areas are the sums of the refined
    triangle areas up the tree (:func:`~fiedler.core.tree.tree.sum_up_tree`), not
    ``tree.node_area``: that records each patch's area when it was made, before deeper
    cuts refined its triangles, so it equals the sum of its children's only to rounding,
    while the transform needs ``|g_k| = |g_2k| + |g_2k+1|`` exactly.

    Returns
    -------
    PatchStructure
    """
    n_nodes = tree.n_nodes
    labels = np.asarray(tree.labels, dtype=np.int64)
    if labels.size == 0:
        raise FiedlerError("the tree has no triangles to analyse")
    if labels.min() < 1 or labels.max() >= n_nodes:
        raise FiedlerError("the tree's triangle labels are outside its node range")
    summed = sum_up_tree(np.bincount(labels, weights=tree.face_areas(), minlength=n_nodes))
    summed.setflags(write=False)
    return PatchStructure(n_nodes=n_nodes, area=summed, exists=tree.node_exists, split=tree.node_split,
                          depth=tree.depth)


def _get(array: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``array[index]`` with 0 for indices past the end."""
    out = np.zeros(index.shape + array.shape[1:], dtype=array.dtype)
    inside = index < array.shape[0]
    out[inside] = array[index[inside]]
    return out


@dataclass(frozen=True, eq=False)
class HaarCoefficients:
    """Scaling and detail coefficients of one signal on one tree (read-only arrays).

    Attributes
    ----------
    scaling : (n_nodes,) or (n_nodes, d) float64
        ``c_k`` for every node; NaN for labels that are no node.
    detail : (n_nodes,) or (n_nodes, d) float64
        ``d_k = c_2k - c_2k+1`` for every split node; NaN for leaves and non-nodes.
    area : (n_nodes,) float64
        Patch area ``|g_k|`` used by the transform (0 for non-nodes).
    split : (n_nodes,) bool
        Whether each node has children (has a detail coefficient).
    exists : (n_nodes,) bool
        Whether each label is a node.
    depth : int
        Deepest leaf level.
    """

    scaling: np.ndarray
    detail: np.ndarray
    area: np.ndarray
    split: np.ndarray
    exists: np.ndarray
    depth: int

    def __post_init__(self) -> None:
        for name in ("scaling", "detail", "area", "split", "exists"):
            array = np.array(getattr(self, name), copy=True)
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @property
    def n_nodes(self) -> int:
        """Length of the per-node arrays."""
        return int(self.area.shape[0])

    @property
    def is_vector(self) -> bool:
        """Whether the signal has several components."""
        return self.scaling.ndim == 2


def face_signal(tree: FiedlerTree, values: np.ndarray, where: str = "auto") -> np.ndarray:
    """Mean of a signal over every refined triangle.

    Parameters
    ----------
    tree : FiedlerTree
    values : (nf,) / (nf, d) or (nv,) / (nv, d) float64
        Per refined triangle, or per refined vertex (piecewise linear).
    where : {"auto", "faces", "vertices"}
        How to read ``values``; "auto" decides from the length (faces first when the
        refined mesh has as many vertices as triangles).

    Returns
    -------
    (nf,) or (nf, d) float64
    """
    values = np.asarray(values, dtype=np.float64)
    nf, nv = tree.faces.shape[0], tree.vertices.shape[0]
    if values.ndim not in (1, 2):
        raise FiedlerError(f"a signal must be (n,) or (n, d), not of shape {values.shape}")
    n = values.shape[0]
    if where == "auto":
        where = "faces" if n == nf else "vertices" if n == nv else ""
    if where == "faces" and n == nf:
        return values
    if where == "vertices" and n == nv:
        return values[tree.faces].mean(axis=1)
    raise FiedlerError(
        f"a signal of length {n} matches neither the {nf} triangles nor the {nv} vertices of the tree")


def _leaf_means(tree: FiedlerTree, face_values: np.ndarray, structure: PatchStructure) -> np.ndarray:
    """Area-weighted mean of ``face_values`` over every leaf, NaN elsewhere."""
    areas = tree.face_areas()
    labels = np.asarray(tree.labels, dtype=np.int64)
    n_nodes = structure.n_nodes
    columns = face_values.reshape(face_values.shape[0], -1)
    leaf_area = np.bincount(labels, weights=areas, minlength=n_nodes)
    leaf_count = np.bincount(labels, minlength=n_nodes).astype(np.float64)
    out = np.full((n_nodes, columns.shape[1]), np.nan)
    leaves = unique_ints(labels)
    positive = leaf_area[leaves] > 0
    for c in range(columns.shape[1]):
        weighted = np.bincount(labels, weights=areas * columns[:, c], minlength=n_nodes)
        plain = np.bincount(labels, weights=columns[:, c], minlength=n_nodes)
        # A leaf of zero area (only degenerate triangles) takes the plain mean.
        out[leaves, c] = np.where(positive, weighted[leaves] / np.where(positive, leaf_area[leaves], 1.0),
                                  plain[leaves] / np.maximum(leaf_count[leaves], 1.0))
    return out


def haar_analysis(tree: FiedlerTree, values: np.ndarray, where: str = "auto",
                  structure: PatchStructure | None = None) -> HaarCoefficients:
    """Forward Haar transform of a signal on the tree, equations (3) and (4).

    Parameters
    ----------
    tree : FiedlerTree
    values : (nf,) / (nf, d) or (nv,) / (nv, d) float64
        The signal (see :func:`face_signal`).
    where : {"auto", "faces", "vertices"}
    structure : PatchStructure, optional
        Precomputed :func:`patch_structure` of ``tree`` (to analyse several signals).

    Returns
    -------
    HaarCoefficients
        Arrays of shape ``(n_nodes,)`` for a scalar signal, ``(n_nodes, d)`` for a vector one.
    """
    face_values = face_signal(tree, values, where)
    vector = face_values.ndim == 2
    s = structure if structure is not None else patch_structure(tree)
    scaling = _leaf_means(tree, face_values, s)
    detail = np.full_like(scaling, np.nan)
    area = s.area
    for level in range(s.depth - 1, -1, -1):
        lo, hi = 1 << level, min(1 << (level + 1), s.n_nodes)
        nodes = lo + np.flatnonzero(s.split[lo:hi])
        if nodes.size == 0:
            continue
        left, right = 2 * nodes, 2 * nodes + 1
        a_left, a_right = _get(area, left), _get(area, right)
        c_left, c_right = _get(scaling, left), _get(scaling, right)
        # A split node whose other child is missing (zero area) passes its child through.
        c_left = np.where((a_left > 0)[:, None], c_left, c_right)
        c_right = np.where((a_right > 0)[:, None], c_right, c_left)
        total = (a_left + a_right)[:, None]
        weighted = (a_left[:, None] * c_left + a_right[:, None] * c_right) / np.where(total > 0, total, 1.0)
        scaling[nodes] = np.where(total > 0, weighted, 0.5 * (c_left + c_right))
        detail[nodes] = c_left - c_right
    if not vector:
        scaling, detail = scaling[:, 0], detail[:, 0]
    return HaarCoefficients(scaling=scaling, detail=detail, area=area, split=s.split, exists=s.exists,
                            depth=s.depth)


def haar_synthesis(coefficients: HaarCoefficients, keep_below: int | None = None) -> np.ndarray:
    """Inverse Haar transform, equations (5) and (6), from the root down.

    Parameters
    ----------
    coefficients : HaarCoefficients
    keep_below : int, optional
        Use the details of nodes at levels ``< keep_below`` and treat finer details as
        zero. ``None`` (or any value > the depth) keeps every detail and reproduces the
        leaf coefficients.

    Returns
    -------
    (n_nodes,) or (n_nodes, d) float64
        Reconstructed scaling coefficient of every node (NaN for non-nodes). With
        ``keep_below = j`` every node at level >= j carries the scaling coefficient of
        its level-``j`` ancestor.
    """
    c = coefficients
    scaling = np.array(c.scaling, dtype=np.float64).reshape(c.n_nodes, -1)
    detail = np.array(c.detail, dtype=np.float64).reshape(c.n_nodes, -1)
    out = np.full_like(scaling, np.nan)
    out[1] = scaling[1]
    limit = c.depth if keep_below is None else int(keep_below)
    for level in range(0, c.depth):
        lo, hi = 1 << level, min(1 << (level + 1), c.n_nodes)
        nodes = lo + np.flatnonzero(c.split[lo:hi])
        if nodes.size == 0:
            continue
        left, right = 2 * nodes, 2 * nodes + 1
        a_left, a_right = _get(c.area, left), _get(c.area, right)
        total = (a_left + a_right)[:, None]
        zero = total == 0
        a_left = np.where(zero[:, 0], 1.0, a_left)
        a_right = np.where(zero[:, 0], 1.0, a_right)
        total = np.where(zero, 2.0, total)
        d = detail[nodes] if level < limit else np.zeros((nodes.size, out.shape[1]))
        d = np.nan_to_num(d)
        parent = out[nodes]
        has_left, has_right = left < c.n_nodes, right < c.n_nodes
        out[left[has_left]] = (parent + a_right[:, None] / total * d)[has_left]
        out[right[has_right]] = (parent - a_left[:, None] / total * d)[has_right]
    out[~c.exists] = np.nan
    return out[:, 0] if c.scaling.ndim == 1 else out


def smoothed(tree: FiedlerTree, coefficients: HaarCoefficients, level: int) -> np.ndarray:
    """The signal reconstructed with the details of levels < ``level`` only, per triangle.

    Every refined triangle gets the reconstructed coefficient of its leaf, which is
    the area-weighted mean of the signal over its level-``level`` patch.

    Returns
    -------
    (nf,) or (nf, d) float64
    """
    nodes = haar_synthesis(coefficients, keep_below=level)
    return nodes[np.asarray(tree.labels, dtype=np.int64)]


def faces_to_vertices(tree: FiedlerTree, face_values: np.ndarray) -> np.ndarray:
    """Area-weighted average of per-triangle values over the triangles around each vertex.

    Parameters
    ----------
    face_values : (nf,) or (nf, d) float64

    Returns
    -------
    (nv,) or (nv, d) float64
    """
    face_values = np.asarray(face_values, dtype=np.float64)
    columns = face_values.reshape(face_values.shape[0], -1)
    nv = tree.vertices.shape[0]
    areas = np.repeat(tree.face_areas(), 3)
    corners = np.asarray(tree.faces, dtype=np.int64).ravel()
    weight = np.bincount(corners, weights=areas, minlength=nv)
    out = np.empty((nv, columns.shape[1]))
    for c in range(columns.shape[1]):
        out[:, c] = np.bincount(corners, weights=areas * np.repeat(columns[:, c], 3), minlength=nv)
    out /= np.where(weight > 0, weight, 1.0)[:, None]
    return out[:, 0] if face_values.ndim == 1 else out


def normal_analysis(tree: FiedlerTree, structure: PatchStructure | None = None) -> HaarCoefficients:
    """Haar coefficients of the unit triangle normals of the refined mesh, (n_nodes, 3)."""
    return haar_analysis(tree, face_normals(tree.vertices, tree.faces), where="faces", structure=structure)


def position_analysis(tree: FiedlerTree, structure: PatchStructure | None = None) -> HaarCoefficients:
    """Haar coefficients of the vertex coordinates, (n_nodes, 3).

    The scaling coefficient of a node is the centre of mass of its patch.
    """
    return haar_analysis(tree, tree.vertices, where="vertices", structure=structure)


def feature_measure(coefficients: HaarCoefficients) -> np.ndarray:
    """Norm of the detail vector of every node (section 5, Fig. 9).

    Parameters
    ----------
    coefficients : HaarCoefficients
        Usually :func:`normal_analysis` of the tree.

    Returns
    -------
    (n_nodes,) float64
        ``||d_k||`` for split nodes; NaN for leaves and non-nodes.
    """
    detail = coefficients.detail
    if detail.ndim == 1:
        return np.abs(detail)
    return np.linalg.norm(detail, axis=1)


def smoothed_normals(tree: FiedlerTree, level: int, coefficients: HaarCoefficients | None = None) -> np.ndarray:
    """Unit normals per refined triangle, reconstructed from the details above ``level``.

    Returns
    -------
    (nf, 3) float64
        The mean normal of each triangle's level-``level`` patch, normalised.
    """
    coefficients = coefficients if coefficients is not None else normal_analysis(tree)
    n = smoothed(tree, coefficients, level)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def smoothed_positions(tree: FiedlerTree, level: int, coefficients: HaarCoefficients | None = None) -> np.ndarray:
    """Centre of mass of each refined triangle's level-``level`` patch.

    Returns
    -------
    (nf, 3) float64
    """
    coefficients = coefficients if coefficients is not None else position_analysis(tree)
    return smoothed(tree, coefficients, level)
