"""Per-triangle geometry: cross products, areas, normals, side lengths, radius ratio, angles, closest points.

The one home of these quantities: every other module calls them and none recomputes a
normal or an area inline. Inputs are ``vertices`` ``(n, 3) float64`` and ``faces``
``(m, 3) int64``; outputs are per triangle, in the order of ``faces``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fiedler.core.errors import FiedlerError

__all__ = [
    "AreasNormals", "row_norms", "cross3", "distances3", "face_cross", "face_areas", "face_normals",
    "face_areas_normals",
    "vertex_normals",
    "edge_lengths", "radius_ratio", "triangle_radius_ratio", "radius_ratio_of_sides", "angles",
    "closest_points_on_triangles",
    "distances_to_mesh", "largest_distance_to_mesh", "closest_triangles", "ClosestPoints", "ProximityIndex",
    "kd_query",
]

#: k-d tree queries of at least this many points run on every core (the answers are the same;
#: below it the threads cost more than they save).
THREADED_QUERY = 2048


class AreasNormals(NamedTuple):
    """Area and unit normal of every triangle."""

    areas: np.ndarray  #: (m,) float64
    normals: np.ndarray  #: (m, 3) float64, zero rows for degenerate triangles


def row_norms(x: np.ndarray) -> np.ndarray:
    """Length of every 3-vector of ``x`` ((..., 3) float64), (...) float64.

    ``np.linalg.norm(x, axis=-1)`` bit for bit (the same three squares summed in order), several
    times faster on the short rows of a mesh.
    """
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of 3-vectors ((..., 3) float64 each, broadcast), (..., 3) float64: ``np.cross`` bit for bit, faster."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _planes(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three coordinates of ``p - q`` ((..., 3) each, broadcast), each (...) float64.

    Subtracted plane by plane: broadcasting a (k, 1, 3) against a (k, j, 3) array runs numpy's
    inner loop over the rows of three, several times slower than over the planes.
    """
    return p[..., 0] - q[..., 0], p[..., 1] - q[..., 1], p[..., 2] - q[..., 2]


def distances3(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``|p - q|`` of 3-vectors ((..., 3) each, broadcast), (...) float64: ``row_norms(p - q)`` bit for bit."""
    d0, d1, d2 = _planes(p, q)
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


def face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(p1 - p0) x (p2 - p0)`` of every triangle: twice its area times its unit normal.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64

    Returns
    -------
    (m, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    p0 = v[f[:, 0]]
    e1, e2 = v[f[:, 1]] - p0, v[f[:, 2]] - p0
    cross = np.empty_like(e1)  # np.cross is several times slower on long arrays
    cross[:, 0] = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    cross[:, 1] = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    cross[:, 2] = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    return cross


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area of every triangle, (m,) float64."""
    cross = face_cross(vertices, faces)
    return 0.5 * np.sqrt(np.einsum("ij,ij->i", cross, cross))


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> AreasNormals:
    """Area and unit normal of every triangle (:class:`AreasNormals`)."""
    cross = face_cross(vertices, faces)
    norm = np.sqrt(np.einsum("ij,ij->i", cross, cross))
    normals = np.divide(cross, norm[:, None], out=np.zeros_like(cross), where=norm[:, None] > 0)
    return AreasNormals(0.5 * norm, normals)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normal of every triangle, (m, 3) float64 (zero rows for degenerate triangles)."""
    return face_areas_normals(vertices, faces).normals


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit normal at every vertex, (n, 3) float64 (zero where no triangle is).

    Each vertex gets the sum of the cross products of its triangles (area-weighted
    normals), normalised.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    cross = np.repeat(face_cross(v, f), 3, axis=0)
    corner = f.ravel()
    acc = np.stack([np.bincount(corner, weights=cross[:, k], minlength=v.shape[0]) for k in range(3)], axis=1)
    return acc / np.maximum(row_norms(acc)[:, None], 1e-300)


def edge_lengths(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Length of the side opposite every corner, (m, 3) float64."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return np.stack([
        row_norms(p2 - p1),
        row_norms(p0 - p2),
        row_norms(p1 - p0),
    ], axis=1)


def radius_ratio(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Radius ratio ``2 r / R`` of every triangle (inradius over circumradius, times two).

    Returns
    -------
    (m,) float64
        In ``[0, 1]``: 1 for an equilateral triangle, 0 for one with a zero-length side.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    return triangle_radius_ratio(v[f[:, 0]], v[f[:, 1]], v[f[:, 2]])


def triangle_radius_ratio(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Radius ratio ``2 r / R`` of triangles given by their corners, ``(..., 3)`` float64 each, (...) float64.

    Uses ``2 r / R = (b + c - a)(c + a - b)(a + b - c) / (a b c)`` for the side lengths
    ``a, b, c``; 0 for a triangle with a zero-length side.
    """
    return radius_ratio_of_sides(distances3(c, b), distances3(a, c), distances3(b, a))


def radius_ratio_of_sides(la: np.ndarray, lb: np.ndarray, lc: np.ndarray) -> np.ndarray:
    """Radius ratio ``2 r / R`` of triangles given by their side lengths (float64 arrays, broadcast), in [0, 1].

    ``(b + c - a)(c + a - b)(a + b - c) / (a b c)``; 0 for a triangle with a zero-length side.
    """
    num = np.clip(lb + lc - la, 0.0, None) * np.clip(lc + la - lb, 0.0, None) * np.clip(la + lb - lc, 0.0, None)
    den = la * lb * lc
    with np.errstate(divide="ignore", invalid="ignore"):
        rr = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return np.clip(rr, 0.0, 1.0)


def angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angles of every triangle in radians, (m, 3) float64 (0 at degenerate corners).

    Column ``i`` is the angle at corner ``i``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    out = np.empty((f.shape[0], 3), dtype=np.float64)
    for i in range(3):
        e1 = v[f[:, (i + 1) % 3]] - v[f[:, i]]
        e2 = v[f[:, (i + 2) % 3]] - v[f[:, i]]
        out[:, i] = np.arctan2(row_norms(cross3(e1, e2)), np.einsum("ij,ij->i", e1, e2))
    return out


def closest_points_on_triangles(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point of every triangle ``(a, b, c)`` to its point (Ericson's region tests, vectorised).

    Parameters
    ----------
    points, a, b, c : (m, 3) float64

    Returns
    -------
    (m, 3) float64
    """
    def dot(x, y):
        return np.einsum("ij,ij->i", x, y)

    ab, ac = b - a, c - a
    ap = points - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    # (p - b) = ap - ab and (p - c) = ap - ac: the other four products from three more
    ab2, ac2, abac = dot(ab, ab), dot(ac, ac), dot(ab, ac)
    d3, d4 = d1 - ab2, d2 - abac
    d5, d6 = d1 - abac, d2 - ac2
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        safe = np.where(denom != 0, denom, 1.0)
        v = np.where(denom != 0, vb / safe, 0.0)
        w = np.where(denom != 0, vc / safe, 0.0)
        # edges and corners, lowest priority first (later ones win, as Ericson's early returns):
        # every region's point as a + v ab + w ac
        e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / np.where(e_bc, (d4 - d3) + (d5 - d6), 1.0)
        v = np.where(e_bc, 1.0 - t, v)
        w = np.where(e_bc, t, w)
        e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / np.where(e_ac, d2 - d6, 1.0)
        v = np.where(e_ac, 0.0, v)
        w = np.where(e_ac, t, w)
        in_c = (d6 >= 0) & (d5 <= d6)
        v = np.where(in_c, 0.0, v)
        w = np.where(in_c, 1.0, w)
        e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / np.where(e_ab, d1 - d3, 1.0)
        v = np.where(e_ab, t, v)
        w = np.where(e_ab, 0.0, w)
        in_b = (d3 >= 0) & (d4 <= d3)
        v = np.where(in_b, 1.0, v)
        w = np.where(in_b, 0.0, w)
        in_a = (d1 <= 0) & (d2 <= 0)
        v = np.where(in_a, 0.0, v)
        w = np.where(in_a, 0.0, w)
        out = a + ab * v[:, None] + ac * w[:, None]
    out[in_b] = b[in_b]  # the corners exactly
    out[in_c & ~in_b & ~in_a & ~e_ab] = c[in_c & ~in_b & ~in_a & ~e_ab]
    bad = ~(np.isfinite(out[:, 0]) & np.isfinite(out[:, 1]) & np.isfinite(out[:, 2]))  # .all(axis=1) is slow here
    out[bad] = a[bad]
    return out


def kd_query(kd, points: np.ndarray, k: int = 1, **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """``kd.query(points, k, **kwargs)`` of a :class:`scipy.spatial.cKDTree`, on every core for large queries.

    Every point's answer is independent of the others', so it is the same whichever thread
    computes it: the distances ((q,) or (q, k) float64) and indices ((q,) or (q, k) int64) bit for bit.
    """
    q = np.asarray(points)
    workers = -1 if q.shape[0] >= THREADED_QUERY else 1
    return kd.query(q, k=k, workers=workers, **kwargs)


def _open3d_scene(vertices: np.ndarray, faces: np.ndarray):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)))
    return scene


def closest_triangles(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on a triangle mesh to every query point (Open3D's ray-casting scene, one thread).

    Parameters
    ----------
    points : (n, 3) float64
    vertices : (nv, 3) float64
    faces : (nf, 3) int64

    Returns
    -------
    triangle : (n,) int64
        Index of the closest triangle.
    closest : (n, 3) float64
        The closest point (single precision accuracy).
    """
    import open3d as o3d

    if np.asarray(faces).shape[0] == 0:
        raise FiedlerError("cannot find closest points on a mesh without triangles")
    scene = _open3d_scene(vertices, faces)
    query = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
    answer = scene.compute_closest_points(query, nthreads=1)
    return answer["primitive_ids"].numpy().astype(np.int64), answer["points"].numpy().astype(np.float64)


def distances_to_mesh(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, k: int = 16,
                      batch: int = 1 << 21) -> np.ndarray:
    """Exact (float64) distance of every point to a triangle mesh, numpy and scipy only.

    Each point tries the ``k`` triangles with the nearest centroids; the answer is certain when
    the ``k``-th centroid is farther than the distance found plus the largest centroid-to-corner
    radius of a triangle (every other triangle then lies farther). The points left try four
    times as many, and so on up to every triangle.

    Parameters
    ----------
    points : (n, 3) float64
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    k : int
    batch : int
        At most this many point-triangle pairs at once (bounds the memory).

    Returns
    -------
    (n,) float64
    """
    return _exact_distances(points, vertices, faces, k, batch)


def largest_distance_to_mesh(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, k: int = 16,
                             batch: int = 1 << 21) -> float:
    """Exact largest distance of the points to a triangle mesh (:func:`distances_to_mesh`'s maximum), float.

    Faster: a point whose distance on its nearest triangles is already no more than a certain
    distance of another point is not refined.
    """
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if q.shape[0] == 0:
        return 0.0
    # distances on the 4 nearest triangles bound every point's from above; exact ones from the
    # largest bound down, until no bound left exceeds the largest exact distance
    upper = _exact_distances(q, vertices, faces, 4, batch, rounds=1)
    order = np.argsort(-upper, kind="stable")
    best, chunk = 0.0, 256
    for start in range(0, order.size, chunk):
        idx = order[start:start + chunk]
        if upper[idx[0]] <= best:
            break
        best = max(best, float(_exact_distances(q[idx], vertices, faces, k, batch).max()))
    return best


def _exact_distances(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, k: int, batch: int,
                     rounds: int = 64) -> np.ndarray:
    """:func:`distances_to_mesh`; after ``rounds`` rounds the distances left are upper bounds."""
    from scipy.spatial import cKDTree

    q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if f.shape[0] == 0:
        raise FiedlerError("cannot find distances to a mesh without triangles")
    corners = v[f]
    centroids = (corners[:, 0] + corners[:, 1] + corners[:, 2]) / 3.0  # corners.mean(axis=1) bit for bit, faster
    reach = float(distances3(corners, centroids[:, None, :]).max())
    kd = cKDTree(centroids)
    out = np.full(q.shape[0], np.inf)
    todo = np.arange(q.shape[0])
    kk = int(min(max(k, 1), f.shape[0]))
    for _round in range(int(rounds)):
        if not todo.size:
            break
        step = max(1, int(batch) // kk)
        left = []
        for start in range(0, todo.size, step):
            idx = todo[start:start + step]
            dist, tri = kd_query(kd, q[idx], k=kk)
            dist, tri = np.asarray(dist).reshape(idx.size, -1), np.asarray(tri).reshape(idx.size, -1)
            t = tri.ravel()
            rep = np.repeat(q[idx], kk, axis=0)
            close = closest_points_on_triangles(rep, v[f[t, 0]], v[f[t, 1]], v[f[t, 2]])
            d = np.sqrt(np.einsum("ij,ij->i", close - rep, close - rep)).reshape(idx.size, kk).min(axis=1)
            out[idx] = d
            if kk < f.shape[0]:
                left.append(idx[dist[:, -1] <= d + reach])
        todo = np.concatenate(left) if left else todo[:0]
        kk = int(min(4 * kk, f.shape[0]))
    return out


#: Extents :func:`unit_scale` leaves as they are.
SENSIBLE_EXTENTS = (2.0 ** -20, 2.0 ** 20)


def unit_scale(vertices: np.ndarray) -> float:
    """The power of two that brings a mesh to about unit size, 1.0 for a mesh of sensible size.

    Squared cross products (areas, cotangents) underflow for coordinates below about 1e-77 and
    overflow above 1e77; computed on ``vertices * unit_scale(vertices)`` they do not, and a
    power of two scales every number exactly (the same digits with another exponent), so
    results scaled back are bit for bit those of exact arithmetic at the original size. Meshes
    whose largest bounding-box side is within :data:`SENSIBLE_EXTENTS` get 1.0.
    """
    V = np.asarray(vertices, dtype=np.float64)
    extent = float(np.ptp(V, axis=0).max()) if V.size else 0.0
    if not np.isfinite(extent) or extent == 0.0 or SENSIBLE_EXTENTS[0] <= extent <= SENSIBLE_EXTENTS[1]:
        return 1.0
    return math.ldexp(1.0, -math.frexp(extent)[1])


class ClosestPoints(NamedTuple):
    """Closest points on a triangle mesh (:meth:`ProximityIndex.closest`).

    Attributes
    ----------
    triangle : (q,) int64
        The triangle each closest point lies on.
    point : (q, 3) float64
    """

    triangle: np.ndarray
    point: np.ndarray


class ProximityIndex:
    """Closest points and distances to one fixed triangle mesh: the one home of point-to-mesh distance.

    A k-d tree of the triangles' centroids is built once. Two modes:

    - approximate (:meth:`closest`, :meth:`__call__`, :meth:`distances` with ``exact=False``):
      each query tries the ``k`` triangles with the nearest centroids and keeps the closest
      point on them (exact for points closer to the surface than about a triangle's size; the
      point found always lies *on* the mesh);
    - exact (``exact=True``, :meth:`largest_distance`): certified as :func:`distances_to_mesh`
      (more triangles where the ``k``-th centroid could hide a closer one).

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    k : int
        Triangles tried per approximate query.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, k: int = 12) -> None:
        from scipy.spatial import cKDTree

        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if f.shape[0] == 0:
            raise FiedlerError("cannot project onto a surface without triangles")
        v = np.asarray(vertices, dtype=np.float64)
        self.vertices, self.faces = v, f
        self.a, self.b, self.c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        self.k = int(min(k, f.shape[0]))
        self._kd = cKDTree((self.a + self.b + self.c) / 3.0)

    def closest(self, points: np.ndarray, k: int | None = None) -> ClosestPoints:
        """Closest point of every point ((q, 3) float64) on the ``k`` nearest-centroid triangles, and its triangle."""
        q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if q.shape[0] == 0:
            return ClosestPoints(np.zeros(0, dtype=np.int64), q.copy())
        kk = self.k if k is None else int(min(k, self.a.shape[0]))
        _, idx = kd_query(self._kd, q, k=kk)
        idx = np.asarray(idx).reshape(q.shape[0], -1)
        rep = np.repeat(q, idx.shape[1], axis=0)
        t = idx.ravel()
        close = closest_points_on_triangles(rep, self.a[t], self.b[t], self.c[t])
        diff = (close - rep).reshape(q.shape[0], -1, 3)  # not broadcast: numpy's loop over rows of three is slow
        close = close.reshape(q.shape[0], -1, 3)
        d = np.einsum("ijk,ijk->ij", diff, diff)
        best = np.argmin(d, axis=1)
        rows = np.arange(q.shape[0])
        return ClosestPoints(idx[rows, best].astype(np.int64), close[rows, best])

    def __call__(self, points: np.ndarray, k: int | None = None) -> np.ndarray:
        """Closest point of every point on the mesh (approximate mode), (q, 3) float64."""
        return self.closest(points, k).point

    def distances(self, points: np.ndarray, exact: bool = False, k: int | None = None) -> np.ndarray:
        """Distance of every point ((q, 3) float64) to the mesh, (q,) float64: approximate, or exact (certified)."""
        q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if exact:
            return _exact_distances(q, self.vertices, self.faces, 16, 1 << 21)
        return row_norms(self(q, k) - q)

    def distance_bounds(self, points: np.ndarray) -> np.ndarray:
        """Upper bounds of the points' ((q, 3) float64) distances to the mesh, (q,) float64 (4 nearest triangles)."""
        return _exact_distances(np.asarray(points, dtype=np.float64).reshape(-1, 3), self.vertices, self.faces, 4,
                                1 << 21, rounds=1)

    def largest_distance(self, points: np.ndarray) -> float:
        """Exact largest distance of the points to the mesh (:func:`largest_distance_to_mesh`), float."""
        return largest_distance_to_mesh(points, self.vertices, self.faces)


def barycentric_coordinates(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(c, 3) float64 barycentric coordinates of ``points`` ((c, 3) float64) in the triangles
    ``corners`` ((c, 3, 3) float64), from the projection on each triangle's plane (the
    barycentre of a degenerate triangle)."""
    a = corners[:, 0]
    e1, e2, d = corners[:, 1] - a, corners[:, 2] - a, points - a
    g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (d * e1).sum(1), (d * e2).sum(1)
    det = g11 * g22 - g12 * g12
    ok = det > 0
    safe = np.where(ok, det, 1.0)
    u = np.where(ok, (g22 * r1 - g12 * r2) / safe, 1.0 / 3.0)
    v = np.where(ok, (g11 * r2 - g12 * r1) / safe, 1.0 / 3.0)
    return np.stack([1.0 - u - v, u, v], axis=1)
