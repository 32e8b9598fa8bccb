"""Combinatorics of triangle meshes: edge keys, half-edges, boundary loops, triangle adjacency, components.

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

from fiedler.core.errors import FiedlerError

__all__ = [
    "FacePairs", "edge_keys", "directed_keys", "half_edges", "face_edge_keys", "face_pairs",
    "components", "face_components", "BoundaryLoops", "boundary_loops", "HalfEdges",
]


class FacePairs(NamedTuple):
    """Pairs of triangles that share an edge: ``first[i]`` and ``second[i]``, (p,) int64 each."""

    first: np.ndarray
    second: np.ndarray


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Key of every undirected edge ``{a, b}``, ``min * n + max``, (k,) int64."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    key = np.minimum(a, b)
    key *= int(n)
    key += np.maximum(a, b)
    return key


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
    del src, dst  # a cut mesh's last level peaks here: no more than two (3m,) arrays at a time
    order = np.argsort(key)
    equal = key[order]
    equal = equal[1:] == equal[:-1]
    if (equal[1:] & equal[:-1]).any():  # an edge of three triangles or more: its first two, in order
        order = np.argsort(key, kind="stable")
        same = np.flatnonzero(equal)
        return FacePairs(order[same] // 3, order[same + 1] // 3)
    del key
    # Every edge has at most two half-edges: the lower one first, as a stable sort gives.
    same = np.flatnonzero(equal)
    del equal
    a, b = order[same], order[same + 1]
    del order, same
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


class BoundaryLoops(NamedTuple):
    """The boundary of a manifold triangle mesh as half-edges and loops.

    Attributes
    ----------
    src, dst : (k,) int64
        Start and end vertex of every boundary half-edge (the mesh on its left).
    loop : (k,) int64
        The loop of every boundary half-edge, 0 .. ``n_loops - 1``.
    n_loops : int
    """

    src: np.ndarray
    dst: np.ndarray
    loop: np.ndarray
    n_loops: int


def boundary_loops(faces: np.ndarray, n: int) -> BoundaryLoops:
    """Boundary half-edges of a manifold mesh of ``n`` vertices, grouped into loops.

    Parameters
    ----------
    faces : (m, 3) int64
    n : int

    Returns
    -------
    BoundaryLoops
    """
    src, dst = half_edges(faces)
    keys = edge_keys(src, dst, n)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    lone = counts[inverse] == 1
    src, dst = src[lone], dst[lone]
    if src.size == 0:
        return BoundaryLoops(src, dst, np.zeros(0, dtype=np.int64), 0)
    comp = components(n, src, dst)
    labels, loop = np.unique(comp[src], return_inverse=True)
    return BoundaryLoops(src, dst, loop.astype(np.int64), int(labels.size))


class HalfEdges:
    """Half-edge connectivity of an oriented manifold triangle mesh.

    Half-edge ``h = 3 * f + i`` runs from ``faces[f, i]`` to ``faces[f, (i + 1) % 3]``; it is
    also corner ``i`` of face ``f``.

    The one home of half-edges: built once, then updated locally by :meth:`flip` (the two
    triangles of each flipped edge and their four outer neighbours), with the mesh's sorted
    unique edge keys, vertex degrees and boundary loops kept alongside.

    Attributes
    ----------
    faces : (nf, 3) int64
        Updated in place by :meth:`flip`.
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
        self.src, self.dst = half_edges(f)
        key = edge_keys(self.src, self.dst, nv)
        order = np.argsort(key)  # the twins pair both ways: any order of a pair gives the same ones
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
        self.next_corner = self.twin.reshape(-1, 3)[:, [2, 0, 1]].reshape(-1)  # twin of the previous half-edge
        self.on_boundary = np.zeros(nv, dtype=bool)
        self.on_boundary[self.src[self.twin < 0]] = True
        self._n_components: int | None = None
        self.is_boundary_half = self.twin < 0
        self.twin_face = self.twin // 3
        self.twin_face[self.is_boundary_half] = np.flatnonzero(self.is_boundary_half) // 3
        self.vertex_corner = np.full(nv, -1, dtype=np.int64)
        self.vertex_corner[self.src] = h
        self._edge_keys: np.ndarray | None = None
        self._sorted_keys: np.ndarray | None = skey  # every half-edge's key, sorted (until a flip)
        self._degree: np.ndarray | None = None
        self._loops: BoundaryLoops | None = None

    @property
    def n_components(self) -> int:
        """Number of edge-connected components of the mesh (computed once)."""
        if self._n_components is None:
            inner = np.flatnonzero(self.twin > np.arange(self.twin.size))
            comp = components(self.faces.shape[0], inner // 3, self.twin[inner] // 3)
            self._n_components = int(comp.max(initial=-1)) + 1
        return self._n_components

    @property
    def edge_keys(self) -> np.ndarray:
        """Sorted key (:func:`edge_keys`) of every edge once, (e,) int64; updated by :meth:`flip`."""
        if self._edge_keys is None and self._sorted_keys is not None:
            s = self._sorted_keys
            self._edge_keys = s[np.r_[True, s[1:] != s[:-1]]] if s.size else s
        elif self._edge_keys is None:
            self._edge_keys = np.unique(edge_keys(self.src, self.dst, self.n_vertices))
        return self._edge_keys

    @property
    def degree(self) -> np.ndarray:
        """Edges at every vertex, (nv,) int64; updated by :meth:`flip`."""
        if self._degree is None:
            d = np.bincount(np.concatenate([self.src, self.dst]), minlength=self.n_vertices) // 2
            d += np.bincount(self.src[self.twin < 0], minlength=self.n_vertices)  # boundary edges counted once
            self._degree = d
        return self._degree

    def boundary_loops(self) -> BoundaryLoops:
        """The boundary half-edges grouped into loops (:class:`BoundaryLoops`), computed once (flips keep them)."""
        if self._loops is None:
            self._loops = boundary_loops(self.faces, self.n_vertices)
        return self._loops

    def has_edges(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each ``{a[i], b[i]}`` is an edge of the mesh, (k,) bool."""
        keys = self.edge_keys
        new_key = edge_keys(a, b, self.n_vertices)
        if keys.size == 0:
            return np.zeros(new_key.shape, dtype=bool)
        pos = np.minimum(np.searchsorted(keys, new_key), keys.size - 1)
        return keys[pos] == new_key

    def flip(self, h: np.ndarray) -> None:
        """Flip interior edges ``h`` ((k,) int64 half-edges whose quads share no vertex), in place.

        Half-edge ``h`` runs ``a -> b`` in triangle ``(a, b, c)``, its twin in ``(b, a, d)``: the
        triangles become ``(c, a, d)`` and ``(d, b, c)`` in the same rows. Only the six
        half-edges of the two rows and their four outer twins change.
        """
        h = np.asarray(h, dtype=np.int64)
        if h.size == 0:
            return
        self._sorted_keys = None
        f, twin = self.faces, self.twin
        t = twin[h]
        fa, fb = h // 3, t // 3
        h1, h2 = 3 * fa + (h + 1) % 3, 3 * fa + (h + 2) % 3
        t1, t2 = 3 * fb + (t + 1) % 3, 3 * fb + (t + 2) % 3
        a, b = self.src[h], self.dst[h]
        c, d = self.dst[h1], self.dst[t1]
        outer = np.stack([twin[h2], twin[t1], twin[t2], twin[h1]], axis=1)  # of c->a, a->d, d->b, b->c
        f[fa] = np.stack([c, a, d], axis=1)
        f[fb] = np.stack([d, b, c], axis=1)
        new = np.stack([3 * fa, 3 * fa + 1, 3 * fb, 3 * fb + 1], axis=1)  # c->a, a->d, d->b, b->c
        rows = np.concatenate([3 * fa + k for k in range(3)] + [3 * fb + k for k in range(3)])
        self.src[rows] = f.reshape(-1)[rows]
        self.dst[rows] = f[:, [1, 2, 0]].reshape(-1)[rows]
        twin[new] = outer
        has = outer >= 0
        twin[outer[has]] = new[has]
        twin[3 * fa + 2] = 3 * fb + 2
        twin[3 * fb + 2] = 3 * fa + 2
        self.is_boundary_half[rows] = twin[rows] < 0
        self.twin_face[rows] = np.where(twin[rows] >= 0, twin[rows] // 3, rows // 3)
        self.twin_face[outer[has]] = new[has] // 3
        for face in (fa, fb):
            self.next_corner[(3 * face[:, None] + np.arange(3)).ravel()] = \
                twin.reshape(-1, 3)[face][:, [2, 0, 1]].ravel()
        o = outer[has]  # corner after o in its face: the twin of o is its next corner
        self.next_corner[3 * (o // 3) + (o % 3 + 1) % 3] = twin[o]
        self.vertex_corner[a] = 3 * fa + 1
        self.vertex_corner[b] = 3 * fb + 1
        self.vertex_corner[c] = 3 * fa
        self.vertex_corner[d] = 3 * fb
        if self._degree is not None:
            np.subtract.at(self._degree, a, 1)
            np.subtract.at(self._degree, b, 1)
            np.add.at(self._degree, c, 1)
            np.add.at(self._degree, d, 1)
        if self._edge_keys is not None:
            n = self.n_vertices
            gone = np.isin(self._edge_keys, edge_keys(a, b, n))
            keys = self._edge_keys[~gone]
            added = np.sort(edge_keys(c, d, n))
            self._edge_keys = np.insert(keys, np.searchsorted(keys, added), added)
