"""Which triangle of a surface a ray through a pixel meets first (picking), with numpy only.

VTK's cell picker tests the triangles one by one (0.6 s on igea's 509K refined triangles);
here one float32 pass over bounding spheres keeps the few the ray can meet, and Möller-Trumbore
runs on those. :class:`Triangles` is made once per scene (on the worker that makes the scene).
"""

from __future__ import annotations

import numpy as np


class Triangles:
    """A surface's triangles prepared for ray picks: corners, edges and bounding spheres.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        self.v0 = v[f[:, 0]]
        self.e1 = v[f[:, 1]] - self.v0
        self.e2 = v[f[:, 2]] - self.v0
        centre = self.v0 + (self.e1 + self.e2) / 3.0
        radius = np.sqrt(np.max([np.einsum("ij,ij->i", c - centre, c - centre)
                                 for c in (self.v0, self.v0 + self.e1, self.v0 + self.e2)], axis=0))
        self.centre = centre.astype(np.float32)
        #: Squared bounding radius, padded for float32 rounding.
        self.radius2 = ((radius * 1.001 + 1e-6 * (np.abs(centre).max() + 1.0)) ** 2).astype(np.float32)


def ray_triangles(triangles: Triangles, origin: np.ndarray, direction: np.ndarray) -> int:
    """The first triangle a ray meets, or -1: the triangles whose bounding sphere the ray
    crosses (one float32 pass over all of them), then Möller-Trumbore on those.

    Parameters
    ----------
    triangles : Triangles
    origin, direction : (3,) float64
        The ray ``origin + t direction``, ``t >= 0``.
    """
    direction = np.asarray(direction, dtype=np.float64)
    unit = (direction / np.linalg.norm(direction)).astype(np.float32)
    w = triangles.centre - origin.astype(np.float32)
    across = np.cross(w, unit)
    near = np.flatnonzero(np.einsum("ij,ij->i", across, across) <= triangles.radius2)
    if near.size == 0:
        return -1
    v0, e1, e2 = triangles.v0[near], triangles.e1[near], triangles.e2[near]
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    w = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t >= 0)
    if not hit.any():
        return -1
    candidates = np.flatnonzero(hit)
    return int(near[candidates[np.argmin(t[candidates])]])
