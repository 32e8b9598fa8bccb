"""Edge collapses and splits on a dual mesh: boundary vertices moved inside, and a mesh coarsened to a size.

The dual of a tree level on an open surface has too many vertices on its boundary for the
boundary's length: one per patch along it, where a patch's share of the boundary is shorter
than its diameter. After the relaxation its boundary edges are 0.75-0.88 of the mean edge
length and the triangles touching the boundary average radius ratio 0.82-0.87 against 0.94-0.97
inside. :func:`rebalance_boundary` collapses the shortest boundary edges of every loop with
more vertices than its length needs and splits as many of the longest interior edges, so the
vertex count, the Euler characteristic, the boundary loops and manifoldness are kept (the
boundary has one edge fewer per collapse, so the mesh one triangle more); loops with too few
vertices get them the other way round; the
relaxation (:func:`~fiedler.core.dual.surface.relax_dual`) runs again afterwards. A mesh
without boundary is returned unchanged.

- A boundary edge ``a -> b`` with its triangle ``(a, b, c)`` collapses into a vertex on the
  input's boundary near its midpoint (V - 1, E - 2, F - 1) when ``a`` and ``b`` have ``c`` as
  their only common neighbour (the link condition: the result is manifold and the loop keeps
  at least three edges) and no triangle around them turns by over 60 degrees or flattens.
- An interior edge ``u - v`` with triangles ``(u, v, w)`` and ``(v, u, z)`` splits at its
  midpoint, projected onto the input surface, into four triangles (V + 1, E + 3, F + 2).

:func:`collapse_to_size` uses the same collapse on interior edges, shortest first, to bring a
mesh with too many vertices (a repaired coarse level) down to the size asked for, keeping its
topology.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from fiedler.core.mesh.geometry import face_normals, radius_ratio
from fiedler.core.mesh.topology import BoundaryLoops, boundary_loops, edge_keys, half_edges

__all__ = ["BoundaryLoops", "boundary_loops", "Rebalanced", "rebalance_boundary", "Collapsed", "collapse_to_size"]


class Rebalanced(NamedTuple):
    """Result of :func:`rebalance_boundary`.

    Attributes
    ----------
    vertices : (p, 3) float64
        Same count as the input mesh.
    faces : (m + collapsed - grown, 3) int64
        Same orientation, Euler characteristic and boundary loops; one triangle more per
        boundary edge collapsed, one fewer per boundary edge split
        (``F = 2 V - 2 chi - boundary edges``).
    source : (p,) int64
        The input vertex each vertex replaces or was split next to (for per-vertex data such
        as patch ids).
    collapsed : int
        Boundary edges collapsed (and as many interior edges split).
    grown : int
        Boundary edges split (and as many interior edges collapsed).
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: np.ndarray
    collapsed: int
    grown: int = 0


def _edge_lengths_mean(x: np.ndarray, f: np.ndarray) -> float:
    """Mean length of the triangles' sides (each interior edge twice), float."""
    src, dst = half_edges(f)
    return float(np.linalg.norm(x[src] - x[dst], axis=1).mean())


def _balance(x: np.ndarray, b: BoundaryLoops, h: float, ratio: float) -> np.ndarray:
    """Boundary vertices per loop minus its length over ``ratio * h`` (at least 3), (n_loops,) int64."""
    length = np.bincount(b.loop, weights=np.linalg.norm(x[b.src] - x[b.dst], axis=1), minlength=b.n_loops)
    count = np.bincount(b.loop, minlength=b.n_loops)
    want = np.maximum(np.rint(length / (ratio * h)), 3)
    return (count - want).astype(np.int64)


def _try_collapse(x: np.ndarray, f: np.ndarray, a: int, b: int, point: np.ndarray) -> np.ndarray | None:
    """Faces after collapsing edge ``a - b`` into ``a`` at ``point`` (``b`` left unused), or None.

    A boundary edge (one triangle) or an edge between interior vertices (two). None where the
    link condition fails (``a`` and ``b`` share more neighbours than the edge's opposite
    corners) or a triangle around ``a`` or ``b`` would turn by over 60 degrees or fall below
    radius ratio 0.05.
    """
    star = np.flatnonzero((f == a).any(axis=1) | (f == b).any(axis=1))
    around_a = np.unique(f[(f == a).any(axis=1)])
    around_b = np.unique(f[(f == b).any(axis=1)])
    common = np.setdiff1d(np.intersect1d(around_a, around_b), [a, b])
    gone = star[(f[star] == a).any(axis=1) & (f[star] == b).any(axis=1)]
    if gone.size not in (1, 2) or common.size != gone.size:
        return None
    keep = np.setdiff1d(star, gone)
    before = face_normals(x, f[keep])
    g = f[keep].copy()
    g[g == b] = a
    y = x.copy()
    y[a] = point
    after = face_normals(y, g)
    if (np.einsum("ij,ij->i", before, after) < 0.5).any() or (radius_ratio(y, g) < 0.05).any():
        return None
    out = f.copy()
    out[keep] = g
    return np.delete(out, gone, axis=0)


def _edges(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every edge once as a half-edge, ``(src, dst, triangles)``: (e,) int64 each (triangles 1 or 2)."""
    src, dst = half_edges(f)
    _, first, counts = np.unique(edge_keys(src, dst, n), return_index=True, return_counts=True)
    return src[first], dst[first], counts


def _split(x: np.ndarray, f: np.ndarray, u: int, v: int, m: int) -> np.ndarray:
    """Faces after splitting interior edge ``u - v`` at new vertex ``m``, (m + 2, 3) int64."""
    rows = np.flatnonzero((f == u).any(axis=1) & (f == v).any(axis=1))
    new = []
    out = f.copy()
    for t in rows:
        tri = f[t]
        i = int(np.flatnonzero((tri != u) & (tri != v))[0])
        w, p, q = tri[i], tri[(i + 1) % 3], tri[(i + 2) % 3]  # the triangle is (w, p, q), edge p -> q
        out[t] = (w, p, m)
        new.append((w, m, q))
    return np.concatenate([out, np.asarray(new, dtype=np.int64)])


def _collapse_first(x: np.ndarray, f: np.ndarray, src: np.ndarray, dst: np.ndarray, blocked: set[int],
                    project: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, int] | None:
    """Collapse the first edge ``src[i] -> dst[i]`` (in order) that can collapse, into its start ``u``.

    ``x`` is updated in place (``u`` moves to the edge's midpoint, projected) and the edges
    found unable to collapse are added to ``blocked`` (keys ``u * p + v``). Returns the new faces
    and the vertex ``v`` left unused, or None where no edge can collapse.
    """
    p = x.shape[0]
    for u, v in zip(src.tolist(), dst.tolist(), strict=True):
        if u * p + v in blocked:
            continue
        point = project(0.5 * (x[u] + x[v])[None, :])[0]
        g = _try_collapse(x, f, u, v, point)
        if g is None:
            blocked.add(u * p + v)
            continue
        x[u] = point
        return g, v
    return None


def _collapse_shortest_inner(x: np.ndarray, f: np.ndarray, b: BoundaryLoops, blocked: set[int],
                            on_surface: Callable[[np.ndarray], np.ndarray]) -> tuple[np.ndarray, int] | None:
    """:func:`_collapse_first` over the edges between interior vertices, shortest first."""
    p = x.shape[0]
    on = np.zeros(p, dtype=bool)
    on[b.src] = True
    src, dst, counts = _edges(f, p)
    inner = np.flatnonzero((counts == 2) & ~on[src] & ~on[dst])
    inner = inner[np.argsort(np.linalg.norm(x[src[inner]] - x[dst[inner]], axis=1), kind="stable")]
    return _collapse_first(x, f, src[inner], dst[inner], blocked, on_surface)


def rebalance_boundary(vertices: np.ndarray, faces: np.ndarray, on_surface: Callable[[np.ndarray], np.ndarray],
                       on_boundary: Callable[[np.ndarray], np.ndarray], ratio: float = 1.0,
                       max_moves: int | None = None) -> Rebalanced:
    """Move boundary vertices of over-full loops into the interior, keeping V and the topology.

    Per boundary loop, the vertices beyond ``length / (ratio * h)`` (``h`` the mean edge
    length) are removed by collapsing its shortest boundary edges (one at a time, the lengths
    updated, skipping collapses that break the link condition or fold a triangle); as many of
    the mesh's longest interior edges are then split at their midpoints. Loops with fewer
    vertices than that get them the other way: the shortest edge between interior vertices
    collapses, the loop's longest boundary edge splits (on the input's boundary curve).

    Parameters
    ----------
    vertices : (p, 3) float64
    faces : (m, 3) int64
        A manifold, consistently oriented mesh.
    on_surface, on_boundary : callable
        ``(k, 3) float64 -> (k, 3) float64``: closest points on the input surface and on its
        boundary curves (the new vertices are placed there).
    ratio : float
        Boundary edge length aimed at, in mean edge lengths.
    max_moves : int, optional
        At most this many collapses each way (default: a quarter of the boundary vertices).

    Returns
    -------
    Rebalanced
        The input itself (``collapsed == grown == 0``) where there is no boundary or nothing to do.
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.array(faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    source = np.arange(p, dtype=np.int64)
    b = boundary_loops(f, p)
    if b.n_loops == 0:
        return Rebalanced(x, f, source, 0, 0)
    h = _edge_lengths_mean(x, f)
    balance = _balance(x, b, h, ratio)
    cap = b.src.size // 4 if max_moves is None else int(max_moves)
    budget = min(int(np.maximum(balance, 0).sum()), cap)
    removed = np.zeros(p, dtype=bool)
    done = 0
    blocked: set[int] = set()
    while done < budget:  # over-full loops: collapse their shortest boundary edges
        b = boundary_loops(f, p)
        over = _balance(x, b, h, ratio)
        length = np.linalg.norm(x[b.src] - x[b.dst], axis=1)
        order = np.argsort(length, kind="stable")
        order = order[over[b.loop[order]] > 0]
        step = _collapse_first(x, f, b.src[order], b.dst[order], blocked, on_boundary)
        if step is None:
            break
        f, c = step
        removed[c] = True
        done += 1
    for m in np.flatnonzero(removed):  # the removed vertices' slots take the split points
        src, dst, counts = _edges(f, p)
        inner = np.flatnonzero(counts == 2)
        e = inner[int(np.argmax(np.linalg.norm(x[src[inner]] - x[dst[inner]], axis=1)))]
        u, v = int(src[e]), int(dst[e])
        x[m] = on_surface(0.5 * (x[u] + x[v])[None, :])[0]
        source[m] = u
        f = _split(x, f, u, v, int(m))
    # under-full loops: collapse the shortest interior edges, split their longest boundary edges
    budget = min(int(np.maximum(-_balance(x, boundary_loops(f, p), h, ratio), 0).sum()), cap)
    blocked.clear()
    grown = 0
    while grown < budget:
        b = boundary_loops(f, p)
        under = -_balance(x, b, h, ratio)
        if not (under > 0).any():
            break
        step = _collapse_shortest_inner(x, f, b, blocked, on_surface)
        if step is None:
            break
        f, v = step
        length = np.where(under[b.loop] > 0, np.linalg.norm(x[b.src] - x[b.dst], axis=1), -1.0)
        e = int(np.argmax(length))
        a, c = int(b.src[e]), int(b.dst[e])
        x[v] = on_boundary(0.5 * (x[a] + x[c])[None, :])[0]
        source[v] = a
        f = _split(x, f, a, c, v)
        grown += 1
    return Rebalanced(x, f, source, done, grown)


class Collapsed(NamedTuple):
    """A mesh after :func:`collapse_to_size`.

    Attributes
    ----------
    vertices : (q, 3) float64
    faces : (m, 3) int64
    source : (q,) int64
        The input vertex each vertex is (the one an edge collapsed into keeps its index's row).
    collapsed : int
        Edges collapsed (``p - q``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: np.ndarray
    collapsed: int


def collapse_to_size(vertices: np.ndarray, faces: np.ndarray, target: int,
                     on_surface: Callable[[np.ndarray], np.ndarray]) -> Collapsed:
    """Collapse the shortest interior edges until the mesh has ``target`` vertices.

    One edge at a time, shortest first among those between interior vertices (the lengths
    updated), into a point on the input surface near its midpoint; collapses that break the
    link condition or fold a triangle are skipped, so the mesh stays manifold with the same
    Euler characteristic and boundary. Stops early where no edge can collapse.

    Parameters
    ----------
    vertices : (p, 3) float64
    faces : (m, 3) int64
        A manifold, consistently oriented mesh.
    target : int
    on_surface : callable
        ``(k, 3) float64 -> (k, 3) float64``: closest points on the input surface.

    Returns
    -------
    Collapsed
        The unused vertices removed and the faces renumbered (in the order of the kept vertices).
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.array(faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    alive = np.ones(p, dtype=bool)
    blocked: set[int] = set()
    while int(alive.sum()) > int(target):
        done = _collapse_shortest_inner(x, f, boundary_loops(f, p), blocked, on_surface)
        if done is None:
            break
        f, v = done
        alive[v] = False
    keep = np.flatnonzero(alive)
    rank = np.full(p, -1, dtype=np.int64)
    rank[keep] = np.arange(keep.size)
    return Collapsed(x[keep], rank[f], keep, int(p - keep.size))
