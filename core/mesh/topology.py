"""Combinatorics of triangle meshes: edge keys, edges, triangle adjacency, connected components.

The one home of these primitives. An undirected edge ``{a, b}`` of a mesh of ``n`` vertices
has the key ``min(a, b) * n + max(a, b)`` (:func:`edge_keys`); the directed half-edge
``a -> b`` has ``a * n + b`` (:func:`directed_keys`). Half-edge ``3 t + i`` of triangle ``t``
runs from corner ``i`` to corner ``i + 1``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = [
    "FacePairs", "edge_keys", "directed_keys", "half_edges", "face_edge_keys", "face_pairs",
    "components", "face_components",
]


class FacePairs(NamedTuple):
    """Pairs of triangles that share an edge: ``first[i]`` and ``second[i]``, (p,) int64 each."""

    first: np.ndarray
    second: np.ndarray


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Key of every undirected edge ``{a, b}``, ``min * n + max``, (k,) int64."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    return np.minimum(a, b) * int(n) + np.maximum(a, b)


def directed_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Key of every directed edge ``a -> b``, ``a * n + b``, (k,) int64."""
    return np.asarray(a, dtype=np.int64) * int(n) + np.asarray(b, dtype=np.int64)


def half_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end vertex of every half-edge ``3 t + i`` (corner ``i`` to ``i + 1``), (3m,) int64 each."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return f.reshape(-1), f[:, [1, 2, 0]].reshape(-1)


def face_edge_keys(faces: np.ndarray, n: int) -> np.ndarray:
    """Undirected key of edge ``i`` (corner ``i`` to ``i + 1``) of every triangle, (m, 3) int64."""
    src, dst = half_edges(faces)
    return edge_keys(src, dst, n).reshape(-1, 3)


def face_pairs(faces: np.ndarray, n: int) -> FacePairs:
    """Pairs of triangles sharing an edge, each shared edge once (the first two triangles on it).

    Parameters
    ----------
    faces : (m, 3) int64
    n : int
        Number of vertices (bounds the keys).
    """
    src, dst = half_edges(faces)
    key = edge_keys(src, dst, n)
    order = np.argsort(key)
    ks = key[order]
    equal = ks[1:] == ks[:-1]
    if (equal[1:] & equal[:-1]).any():  # an edge of three triangles or more: its first two, in order
        order = np.argsort(key, kind="stable")
        same = np.flatnonzero(ks[1:] == ks[:-1])
        return FacePairs(order[same] // 3, order[same + 1] // 3)
    # Every edge has at most two half-edges: the lower one first, as a stable sort gives.
    same = np.flatnonzero(equal)
    a, b = order[same], order[same + 1]
    return FacePairs(np.minimum(a, b) // 3, np.maximum(a, b) // 3)


def components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected component of each of ``n`` nodes joined by the edges ``(a[i], b[i])``, (n,) int64.

    Components are numbered 0, 1, ... in the order of their smallest node.
    """
    a = np.asarray(a, dtype=np.int64)
    graph = sp.coo_matrix((np.ones(a.size, dtype=np.int8), (a, np.asarray(b, dtype=np.int64))), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


def face_components(faces: np.ndarray, n: int, labels: np.ndarray | None = None,
                    pairs: FacePairs | None = None) -> np.ndarray:
    """Edge-connected component of every triangle, (m,) int64.

    With ``labels`` ((m,) int64, e.g. patch labels) two triangles are joined only when they
    share an edge and a label, so the result splits every patch into its pieces.
    ``pairs`` (from :func:`face_pairs`) saves recomputing the adjacency.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    first, second = face_pairs(f, n) if pairs is None else pairs
    if labels is not None:
        keep = labels[first] == labels[second]
        first, second = first[keep], second[keep]
    return components(f.shape[0], first, second)
