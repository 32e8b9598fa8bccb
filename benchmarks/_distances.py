"""Exact (float64) distances from points to a triangle mesh, for the meshing benchmark.

:class:`ExactDistance` first asks :class:`~fiedler.core.dual.surface.SurfaceProjector` for the
closest point on the ``k`` triangles with the nearest centroids, which gives an upper bound ``u``
of the true distance. That answer is *certified* exact when the ``k``-th nearest centroid is
farther than ``u + R`` (``R`` the largest centroid-to-corner distance of any triangle): every other
triangle then lies entirely farther than ``u``. Points that are not certified (points far from the
surface, such as pyacvd's vertices off a curved input, or inputs with a few very long triangles)
are answered by trying every triangle whose centroid lies within ``u + R_t`` of the point (a ball
query on the same k-d tree), so the result is the true closest distance for every point, up to
float64 round-off (about 1e-16 of the diagonal).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fiedler.core.dual.surface import SurfaceProjector
from fiedler.core.mesh.geometry import closest_points_on_triangles


class ExactDistance:
    """Closest distance from points to the triangle mesh ``(v, f)``, float64, exact for every point."""

    def __init__(self, v: np.ndarray, f: np.ndarray, k: int = 16) -> None:
        self.v = np.asarray(v, dtype=np.float64)
        self.f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
        self.projector = SurfaceProjector(self.v, self.f, k=k)
        self.k = self.projector.k
        corners = self.v[self.f]
        centroids = corners.mean(axis=1)
        self.radius = np.linalg.norm(corners - centroids[:, None, :], axis=2).max(axis=1)
        self.r_max = float(self.radius.max())
        self.kd = cKDTree(centroids)
        self.certified = 0  # points answered by the k nearest triangles (last call)
        self.searched = 0  # points that needed the ball search (last call)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if q.shape[0] == 0:
            return np.zeros(0)
        d = np.linalg.norm(self.projector(q) - q, axis=1)
        if self.k >= len(self.f):
            self.certified, self.searched = q.shape[0], 0
            return d
        kth, _ = self.kd.query(q, k=self.k)
        kth = np.asarray(kth).reshape(q.shape[0], -1)[:, -1]
        slack = 1e-12 * (1.0 + d + self.r_max)
        todo = np.flatnonzero(kth <= d + self.r_max + slack)
        self.certified, self.searched = q.shape[0] - todo.size, todo.size
        for i in todo:
            cand = np.asarray(self.kd.query_ball_point(q[i], d[i] + self.r_max + slack[i]), dtype=np.int64)
            cen = self.kd.data[cand]
            cand = cand[np.linalg.norm(cen - q[i], axis=1) <= d[i] + self.radius[cand] + slack[i]]
            for start in range(0, cand.size, 200_000):
                t = cand[start:start + 200_000]
                tri = self.f[t]
                rep = np.broadcast_to(q[i], (t.size, 3))
                c = closest_points_on_triangles(np.ascontiguousarray(rep), self.v[tri[:, 0]], self.v[tri[:, 1]],
                                                self.v[tri[:, 2]])
                d[i] = min(d[i], float(np.linalg.norm(c - q[i], axis=1).min()))
        return d


def brute_force(points: np.ndarray, v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The closest distance to every triangle, tried one by one (for checking on small meshes)."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.empty(q.shape[0])
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    for i in range(q.shape[0]):
        p = closest_points_on_triangles(np.ascontiguousarray(np.broadcast_to(q[i], a.shape)), a, b, c)
        out[i] = np.linalg.norm(p - q[i], axis=1).min()
    return out
