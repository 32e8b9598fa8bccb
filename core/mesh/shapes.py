"""Analytic test surfaces, triangulated and consistently oriented (normals point outwards).

Every function returns ``(vertices, faces)``: ``(n, 3) float64`` and ``(m, 3) int64``.
"""

from __future__ import annotations

import numpy as np


def icosphere(subdivisions: int = 4, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere from a subdivided icosahedron: ``10 * 4**s + 2`` vertices."""
    t = (1.0 + 5.0 ** 0.5) / 2.0
    v = np.array([
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
        [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
        [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ], dtype=np.float64)
    f = np.array([
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ], dtype=np.int64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        v, f = _midpoint_subdivide(v, f)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * radius, f


def _midpoint_subdivide(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle in four at its edge midpoints (shared between neighbours)."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    keys = np.sort(edges, axis=1)
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    mid = len(v) + inverse.reshape(3, -1).T  # (m, 3): midpoint of edges 01, 12, 20
    v = np.concatenate([v, 0.5 * (v[unique[:, 0]] + v[unique[:, 1]])])
    a, b, c = f.T
    ab, bc, ca = mid.T
    f = np.concatenate([
        np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
        np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1),
    ])
    return v, f


def ellipsoid(a: float, b: float, c: float, subdivisions: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Ellipsoid with semi-axes ``a, b, c`` along x, y, z (a scaled icosphere)."""
    v, f = icosphere(subdivisions)
    return v * np.array([a, b, c], dtype=np.float64), f


def rectangle(a: float, b: float, nx: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat rectangle ``[0, a] x [0, b]`` in the plane z = 0, normals along +z.

    The grid has ``(nx + 1) * (ny + 1)`` vertices; cells are split along
    alternating diagonals so the mesh has no preferred direction.
    """
    x, y = np.meshgrid(np.linspace(0.0, a, nx + 1), np.linspace(0.0, b, ny + 1), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    p00 = i * (ny + 1) + j
    p10 = p00 + (ny + 1)
    p01 = p00 + 1
    p11 = p10 + 1
    alt = ((i + j) % 2).astype(bool)
    t1 = np.where(alt[:, None], np.stack([p00, p10, p11], 1), np.stack([p00, p10, p01], 1))
    t2 = np.where(alt[:, None], np.stack([p00, p11, p01], 1), np.stack([p10, p11, p01], 1))
    return v, np.concatenate([t1, t2]).astype(np.int64)


def torus(major: float = 1.0, minor: float = 0.35, n_major: int = 64, n_minor: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Torus around the z axis: ``n_major * n_minor`` vertices, genus 1."""
    u, w = np.meshgrid(
        np.arange(n_major) * 2 * np.pi / n_major, np.arange(n_minor) * 2 * np.pi / n_minor, indexing="ij"
    )
    r = major + minor * np.cos(w)
    v = np.stack([r * np.cos(u), r * np.sin(u), minor * np.sin(w)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    i, j = i.ravel(), j.ravel()
    p00 = i * n_minor + j
    p10 = ((i + 1) % n_major) * n_minor + j
    p01 = i * n_minor + (j + 1) % n_minor
    p11 = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor
    f = np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])
    return v, f.astype(np.int64)


def cylinder(radius: float = 1.0, height: float = 10.0, n_around: int = 32, n_along: int = 160,
             capped: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Cylinder around the z axis from ``z = 0`` to ``z = height``.

    Open (two boundary loops) unless ``capped``, in which case each end is closed by
    a fan around a centre vertex.
    """
    u, z = np.meshgrid(np.arange(n_around) * 2 * np.pi / n_around, np.linspace(0, height, n_along + 1), indexing="ij")
    v = np.stack([radius * np.cos(u), radius * np.sin(u), z], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_around), np.arange(n_along), indexing="ij")
    i, j = i.ravel(), j.ravel()
    rows = n_along + 1
    p00 = i * rows + j
    p10 = ((i + 1) % n_around) * rows + j
    f = [np.stack([p00, p10, p10 + 1], 1), np.stack([p00, p10 + 1, p00 + 1], 1)]
    if capped:
        bottom, top = len(v), len(v) + 1
        v = np.concatenate([v, [[0.0, 0.0, 0.0], [0.0, 0.0, height]]])
        ring = np.arange(n_around) * rows
        nxt = np.roll(ring, -1)
        f.append(np.stack([np.full(n_around, bottom), nxt, ring], 1))
        f.append(np.stack([np.full(n_around, top), ring + n_along, nxt + n_along], 1))
    return v, np.concatenate(f).astype(np.int64)


def bumpy_torus(n_major: int = 128, n_minor: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """The bundled sample surface: a torus with bumps of several sizes, genus 1.

    Large lobes and small bumps give the tree something to find at coarse and at
    fine levels, and the detail coefficients something to light up.
    """
    v, f = torus(1.0, 0.38, n_major, n_minor)
    u = np.arctan2(v[:, 1], v[:, 0])
    ring = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], axis=1)
    radial = v - ring * 1.0
    w = np.arctan2(radial[:, 2], np.einsum("ij,ij->i", radial, ring))
    bump = 0.22 * np.sin(3 * u) * np.cos(w) + 0.06 * np.sin(11 * u) * np.sin(5 * w) ** 2
    v = ring * 1.0 + radial * (1.0 + bump)[:, None]
    return v, f
