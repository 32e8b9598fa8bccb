"""The Fiedler tree: the refined mesh, the finest label of every triangle, and per-node data.

Nodes carry heap labels: the root is 1 (level 0) and node ``k`` at level ``j`` has the
children ``2k`` and ``2k + 1`` at level ``j + 1``; node ``k`` is at level
``floor(log2(k))``. Per-node arrays are indexed by the label itself, so they have
length ``2 ** (levels + 1)`` and entry 0 is unused.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from fiedler.core.mesh.geometry import face_areas

__all__ = [
    "StopReason", "SplitKind", "FiedlerTree", "level_of", "ancestor_at", "bit_length", "common_ancestor",
    "sum_up_tree", "level_seed",
]


class StopReason(enum.IntEnum):
    """Why a node was not split (``NONE`` for nodes that were split)."""

    NONE = 0
    MAX_LEVEL = 1  #: the requested number of levels was reached
    TOO_FEW_TRIANGLES = 2  #: fewer triangles than the builder's minimum
    NO_SIGN_CHANGE = 3  #: the Fiedler vector did not change sign (nothing to cut)
    SOLVER_FAILED = 4  #: the eigen solve gave no usable vector
    EMPTY_SIDE = 5  #: one side of the cut had no area
    CANCELLED = 6  #: the build was stopped before this node was reached
    FINER_THAN_INPUT = 7  #: the patch covers under 1/16 of the input triangles it touches: nothing left to split


class SplitKind(enum.IntEnum):
    """How a node that was split was split."""

    NONE = 0
    FIEDLER = 1  #: exact cut along the zero set of the Fiedler vector
    COMPONENTS = 2  #: the patch was disconnected: its components were grouped in two


def level_of(labels: np.ndarray) -> np.ndarray:
    """Level of each heap label.

    Parameters
    ----------
    labels : (n,) int64
        Heap labels, all >= 1.

    Returns
    -------
    (n,) int64
        ``floor(log2(label))``.
    """
    labels = np.asarray(labels, dtype=np.int64)
    # frexp is exact for integers below 2**53: label = m * 2**e with 0.5 <= m < 1.
    return np.frexp(labels.astype(np.float64))[1].astype(np.int64) - 1


def ancestor_at(labels: np.ndarray, level: int) -> np.ndarray:
    """Label of each node's ancestor at ``level`` (the node itself when it is coarser).

    Parameters
    ----------
    labels : (n,) int64
        Heap labels.
    level : int
        The level to read at, >= 0.

    Returns
    -------
    (n,) int64
        ``label >> (level_of(label) - level)`` where the node is deeper than
        ``level``, else ``label``: a branch that ended above ``level`` keeps its leaf.
    """
    labels = np.asarray(labels, dtype=np.int64)
    shift = np.maximum(level_of(labels) - int(level), 0)
    return labels >> shift


def bit_length(x: np.ndarray) -> np.ndarray:
    """Number of bits of each non-negative integer below 2**53 (0 for 0), (n,) int64."""
    return np.frexp(np.asarray(x, dtype=np.float64))[1].astype(np.int64)


def common_ancestor(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Label of the deepest common ancestor of the nodes ``a[i]`` and ``b[i]``, (n,) int64."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    da, db = level_of(a), level_of(b)
    a = a >> np.maximum(da - db, 0)
    b = b >> np.maximum(db - da, 0)
    return a >> bit_length(a ^ b)


def sum_up_tree(leaf_values: np.ndarray) -> np.ndarray:
    """Add every node's values into its parent, from the deepest level up.

    Parameters
    ----------
    leaf_values : (n_nodes,) or (n_nodes, k) float64
        Values indexed by heap label (row 0 unused), non-zero only where a triangle's
        finest label is; ``n_nodes`` a power of two.

    Returns
    -------
    (n_nodes,) or (n_nodes, k) float64
        Row ``k`` is the sum over the whole subtree of node ``k``.
    """
    acc = np.array(leaf_values, dtype=np.float64, copy=True)
    n = acc.shape[0]
    top = int(level_of(np.array([max(n - 1, 1)]))[0])
    for level in range(top, 0, -1):
        lo, hi = 1 << level, min(1 << (level + 1), n)
        child = acc[lo:hi]
        acc[lo >> 1:hi >> 1] += child[0::2] + child[1::2]
    return acc


def level_seed(seed: int, level: int) -> int:
    """Seed of the near-zero perturbation at one level of a build seeded with ``seed``.

    The builder and anything that recomputes a level's Fiedler vectors (the viewer's
    Fiedler colouring) use this, so both draw the same random numbers.
    """
    return int(seed) + 7919 * int(level)


@dataclass(frozen=True, eq=False)
class FiedlerTree:
    """A built Fiedler tree (immutable: every array is read-only).

    Attributes
    ----------
    vertices : (nv, 3) float64
        Vertices of the refined mesh. The first ``n_input_vertices`` rows are the
        input vertices, unchanged; the others lie on nodal lines.
    faces : (nf, 3) int64
        Triangles of the refined mesh, oriented as the input.
    labels : (nf,) int64
        Finest heap label of every refined triangle (its leaf).
    input_faces : (nf0, 3) int64
        Triangles of the input mesh (indices into the first ``n_input_vertices``).
    levels : int
        Number of levels requested; nodes exist at levels ``0 .. levels``.
    node_area : (2 ** (levels + 1),) float64
        Surface area of every node's patch; 0 where the node does not exist.
    node_eigenvalue : (2 ** (levels + 1),) float64
        Fiedler eigenvalue of every node that was solved; NaN elsewhere.
    node_nodal_length : (2 ** (levels + 1),) float64
        Length of the cut that split the node; 0 for nodes not cut.
    node_split : (2 ** (levels + 1),) bool
        Whether the node has children.
    node_split_kind : (2 ** (levels + 1),) int8
        A :class:`SplitKind` for every node.
    node_reason : (2 ** (levels + 1),) int8
        A :class:`StopReason` for every existing node that was not split.
    level_seconds : (levels,) float64
        Wall time spent splitting each level (level ``j`` makes level ``j + 1``).
    seed : int
        Seed of the random perturbation of near-zero Fiedler values.
    source : str
        Name of the input (a file path, or a description).
    face_origin : (nf,) int64 or None
        Index of the input triangle that holds each refined triangle; None for trees
        made without it (files written before it was stored).
    cut : str
        How the patches were solved: ``"exact"`` (on the refined mesh, the paper's method)
        or ``"symbolic"`` (on the input's hat functions restricted to the patch;
        :mod:`fiedler.core.tree.builder`). Both give a refined mesh cut exactly along
        the nodal lines.
    """

    vertices: np.ndarray
    faces: np.ndarray
    labels: np.ndarray
    input_faces: np.ndarray
    levels: int
    node_area: np.ndarray
    node_eigenvalue: np.ndarray
    node_nodal_length: np.ndarray
    node_split: np.ndarray
    node_split_kind: np.ndarray
    node_reason: np.ndarray
    level_seconds: np.ndarray
    seed: int = 0
    source: str = ""
    n_input_vertices: int = field(default=0)
    face_origin: np.ndarray | None = None
    cut: str = "exact"
    #: Derived data computed once per tree (half-edges, boundaries, positions, normals of the
    #: dual meshes), owned by the tree so it lives and dies with it; not part of its value.
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in (
            "vertices", "faces", "labels", "input_faces", "node_area", "node_eigenvalue",
            "node_nodal_length", "node_split", "node_split_kind", "node_reason", "level_seconds",
        ):
            array = np.array(getattr(self, name), copy=True)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if self.face_origin is not None:
            origin = np.array(self.face_origin, dtype=np.int64, copy=True)
            origin.setflags(write=False)
            object.__setattr__(self, "face_origin", origin)

    # ------------------------------------------------------------------ queries
    @property
    def n_nodes(self) -> int:
        """Length of the per-node arrays, ``2 ** (levels + 1)``."""
        return int(self.node_area.shape[0])

    @property
    def node_exists(self) -> np.ndarray:
        """(n_nodes,) bool: whether each heap label is a node of the tree."""
        return self.node_area > 0

    @property
    def depth(self) -> int:
        """Deepest level that has at least one node."""
        return int(level_of(self.labels).max()) if self.labels.size else 0

    def labels_at(self, level: int) -> np.ndarray:
        """Heap label of every refined triangle at ``level``.

        Returns
        -------
        (nf,) int64
            The triangle's ancestor at ``level``; where its branch ended above
            ``level``, its leaf label.
        """
        return ancestor_at(self.labels, level)

    def patches_at(self, level: int) -> np.ndarray:
        """Sorted labels of the patches that cover the surface at ``level``.

        Returns
        -------
        (p,) int64
        """
        present = np.zeros(self.n_nodes, dtype=bool)
        present[self.labels_at(level)] = True
        return np.flatnonzero(present).astype(np.int64)

    def nodes_at(self, level: int) -> np.ndarray:
        """Sorted labels of the nodes that exist exactly at ``level``.

        Returns
        -------
        (p,) int64
        """
        lo, hi = 1 << level, min(1 << (level + 1), self.n_nodes)
        if lo >= self.n_nodes:
            return np.zeros(0, dtype=np.int64)
        return lo + np.flatnonzero(self.node_exists[lo:hi]).astype(np.int64)

    def input_topology(self) -> dict:
        """:func:`fiedler.core.mesh.quality.topology` of the input mesh (its Euler characteristic,
        components, boundary edges...), computed once per tree (``_cache``)."""
        out = self._cache.get("input.topology")
        if out is None:
            from fiedler.core.mesh.quality import topology

            out = self._cache["input.topology"] = topology(self.input_vertices, self.input_faces)
        return out

    def input_labels(self, level: int) -> np.ndarray:
        """Heap label of every input triangle at ``level``: the patch holding most of its area.

        Ties go to the smaller label, so the result is deterministic.

        Returns
        -------
        (nf0,) int64

        Raises
        ------
        ValueError
            The tree does not know which input triangle holds each refined one
            (``face_origin`` is None: a tree file written before it was stored).
        """
        if self.face_origin is None:
            raise ValueError("this tree does not record which input triangle holds each refined one "
                             "(a tree file from an older version): build it again")
        labels = self.labels_at(level)
        origin = self.face_origin
        n_input = int(self.input_faces.shape[0])
        out = np.zeros(n_input, dtype=np.int64)
        if not labels.size:
            return out
        order = np.lexsort((labels, origin))
        o, lab = origin[order], labels[order]
        start = np.flatnonzero(np.r_[True, (o[1:] != o[:-1]) | (lab[1:] != lab[:-1])])
        pair_area = np.add.reduceat(self.face_areas()[order], start)
        pair_origin, pair_label = o[start], lab[start]
        # per origin the largest area, the smaller label first among equals (stable sort)
        best = np.lexsort((pair_label, -pair_area, pair_origin))
        first = np.r_[True, pair_origin[best][1:] != pair_origin[best][:-1]]
        out[pair_origin[best][first]] = pair_label[best][first]
        return out

    def face_areas(self) -> np.ndarray:
        """Area of every refined triangle, (nf,) float64."""
        return face_areas(self.vertices, self.faces)

    @property
    def input_vertices(self) -> np.ndarray:
        """(n_input_vertices, 3) float64: the input mesh's vertices."""
        return self.vertices[: self.n_input_vertices]

    def summary(self) -> dict:
        """Counts per level, for ``fiedler info`` and the statistics panel."""
        rows = []
        for level in range(self.levels + 1):
            nodes = self.nodes_at(level)
            patches = self.patches_at(level)
            split = nodes[self.node_split[nodes]] if nodes.size else nodes
            ratio = np.zeros(0)
            if split.size and level < self.levels:
                a = self.node_area[2 * split]
                b = self.node_area[2 * split + 1]
                ratio = np.minimum(a, b) / np.maximum(a, b)
            rows.append({
                "level": level,
                "nodes": int(nodes.size),
                "patches": int(patches.size),
                "split": int(split.size),
                "balance_median": float(np.median(ratio)) if ratio.size else None,
                "balance_min": float(ratio.min()) if ratio.size else None,
                "seconds": float(self.level_seconds[level]) if level < len(self.level_seconds) else None,
            })
        return {
            "source": self.source,
            "input": {"V": int(self.n_input_vertices), "F": int(self.input_faces.shape[0])},
            "refined": {"V": int(self.vertices.shape[0]), "F": int(self.faces.shape[0])},
            "levels": int(self.levels),
            "depth": self.depth,
            "seed": int(self.seed),
            "seconds": float(np.sum(self.level_seconds)),
            "per_level": rows,
        }
