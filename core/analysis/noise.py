"""The paper's noise model (section 4.3, Fig. 8): perturbed normals, displaced vertices.

Every noisy vertex gets its normal turned about a random axis perpendicular to it by a
random angle in ``[0, max_angle]``, and moves along the turned normal by a random
signed distance in ``[-amount * h, amount * h]``, where ``h`` is the mean edge length of
the mesh. The angle bound grows with the amount, ``max_angle = min(amount, 1) * 45``
degrees unless given: the larger the noise, the more the displacement also leaves the
normal direction. With ``region="half"`` only the vertices on one side of the plane
through the area centroid, perpendicular to the largest principal axis, are moved.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import face_areas, vertex_normals
from fiedler.core.mesh.topology import face_edge_keys

__all__ = ["REGIONS", "mean_edge_length", "principal_axis", "noise_region", "add_noise"]

REGIONS = ("all", "half")


def mean_edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean length of the unique edges of a mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    n = v.shape[0]
    keys = unique_ints(face_edge_keys(faces, n))  # sorted like the (min, max) rows
    a, b = keys // max(n, 1), keys % max(n, 1)
    return float(np.linalg.norm(v[a] - v[b], axis=1).mean()) if keys.size else 0.0


def principal_axis(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area centroid and largest principal axis of the surface.

    The axis is the eigenvector of the largest eigenvalue of the area-weighted
    covariance of the triangle centroids, signed so that its largest component is
    positive.

    Returns
    -------
    centroid : (3,) float64
    axis : (3,) float64
        Unit vector.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    area = face_areas(v, f)
    centres = v[f].mean(axis=1)
    weight = area / area.sum() if area.sum() > 0 else np.full(area.shape, 1.0 / max(area.size, 1))
    centroid = weight @ centres
    d = centres - centroid
    cov = (d * weight[:, None]).T @ d
    axis = np.linalg.eigh(cov)[1][:, -1]
    if axis[np.argmax(np.abs(axis))] < 0:
        axis = -axis
    return centroid, axis


def noise_region(vertices: np.ndarray, faces: np.ndarray, region: str = "all") -> np.ndarray:
    """Which vertices the noise moves.

    Returns
    -------
    (n,) bool
        All True for "all"; for "half", the vertices on the positive side of the plane
        through the area centroid perpendicular to the largest principal axis.
    """
    if region not in REGIONS:
        raise FiedlerError(f"unknown noise region {region!r}; choose one of {', '.join(REGIONS)}")
    v = np.asarray(vertices, dtype=np.float64)
    if region == "all":
        return np.ones(v.shape[0], dtype=bool)
    centroid, axis = principal_axis(v, faces)
    return (v - centroid) @ axis > 0


def add_noise(vertices: np.ndarray, faces: np.ndarray, amount: float, region: str = "all", seed: int = 0,
              max_angle_deg: float | None = None) -> np.ndarray:
    """Noisy copy of the vertices (the faces stay the same).

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    amount : float
        Largest displacement as a multiple of the mean edge length, >= 0.
    region : {"all", "half"}
    seed : int
        Seed of the numpy Generator; the same inputs give the same output.
    max_angle_deg : float, optional
        Largest rotation of a normal; default ``45 * min(amount, 1)`` degrees.

    Returns
    -------
    (n, 3) float64
    """
    amount = float(amount)
    if not np.isfinite(amount) or amount < 0:
        raise FiedlerError(f"the noise amount must be a finite number >= 0, not {amount}")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    moved = noise_region(v, f, region)
    out = v.copy()
    if amount == 0 or not moved.any():
        return out
    rng = np.random.default_rng(seed)
    h = mean_edge_length(v, f)
    max_angle = np.radians(45.0 * min(amount, 1.0) if max_angle_deg is None else float(max_angle_deg))
    # Draw for every vertex, so a vertex's noise does not depend on the region.
    n = v.shape[0]
    raw_axis = rng.normal(size=(n, 3))
    angle = rng.uniform(0.0, max_angle, size=n)
    shift = rng.uniform(-amount * h, amount * h, size=n)
    normal = vertex_normals(v, f)
    normal[~normal.any(axis=1)] = (0.0, 0.0, 1.0)  # no triangle, or normals that cancel: turn about z
    axis = raw_axis - np.einsum("ij,ij->i", raw_axis, normal)[:, None] * normal
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    axis = np.divide(axis, length, out=np.zeros_like(axis), where=length > 1e-12)
    # Rodrigues with the axis perpendicular to the normal: n' = n cos + (a x n) sin.
    turned = normal * np.cos(angle)[:, None] + np.cross(axis, normal) * np.sin(angle)[:, None]
    out[moved] += (shift[:, None] * turned)[moved]
    return out
