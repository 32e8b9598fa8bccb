"""Analytic test surfaces, triangulated and consistently oriented (normals point outwards).

Every function returns ``(vertices, faces)``: ``(n, 3) float64`` and ``(m, 3) int64``.
"""

from __future__ import annotations

import math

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


def torus(major: float = 1.0, minor: float = 0.35, n_major: int = 64, n_minor: int = 24
          ) -> tuple[np.ndarray, np.ndarray]:
    """Torus around the z axis: ``n_major * n_minor`` vertices, genus 1."""
    u, w = np.meshgrid(
        np.arange(n_major) * 2 * np.pi / n_major, np.arange(n_minor) * 2 * np.pi / n_minor, indexing="ij"
    )
    r = major + minor * np.cos(w)
    v = np.stack([r * np.cos(u), r * np.sin(u), minor * np.sin(w)], axis=-1).reshape(-1, 3)
    return v, _torus_faces(n_major, n_minor)


def _torus_faces(n_major: int, n_minor: int) -> np.ndarray:
    """Triangles of an ``n_major`` x ``n_minor`` grid closed in both directions, (m, 3) int64."""
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    i, j = i.ravel(), j.ravel()
    p00 = i * n_minor + j
    p10 = ((i + 1) % n_major) * n_minor + j
    p01 = i * n_minor + (j + 1) % n_minor
    p11 = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor
    f = np.concatenate([np.stack([p00, p10, p11], 1), np.stack([p00, p11, p01], 1)])
    return f.astype(np.int64)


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
    fine levels, and the detail coefficients something to light up. The same bytes on every
    machine: the angles are whole fractions of a turn and their sines and cosines come from
    :func:`turn_cos_sin` (additions, multiplications and divisions only, which IEEE 754 rounds
    the same everywhere), not from the C library, whose last bit differs between CPUs.
    """
    f = _torus_faces(n_major, n_minor)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    i, j = i.ravel(), j.ravel()
    cos_u, sin_u = turn_cos_sin(i, n_major)
    cos_w, sin_w = turn_cos_sin(j, n_minor)
    sin_3u = turn_cos_sin(3 * i, n_major)[1]
    sin_11u = turn_cos_sin(11 * i, n_major)[1]
    sin_5w = turn_cos_sin(5 * j, n_minor)[1]
    bump = 0.22 * sin_3u * cos_w + 0.06 * sin_11u * (sin_5w * sin_5w)
    minor = 0.38 * (1.0 + bump)
    r = 1.0 + minor * cos_w
    return np.stack([r * cos_u, r * sin_u, minor * sin_w], axis=1), f


#: 1 / k! for the Taylor series of :func:`turn_cos_sin` (exact to the last bit on [-pi/4, pi/4]).
_INV_FACTORIAL = [1.0 / math.factorial(k) for k in range(20)]


def turn_cos_sin(k: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and sine of ``2 pi k / n`` (whole fractions of a turn), the same bits on every machine.

    The angle is reduced with integers to an octant around 0 (``|x| <= pi/4``, exactly
    symmetric), where Taylor series to degree 19 are exact to well below the last bit; only
    IEEE 754 additions, multiplications and divisions are used, which every CPU rounds alike
    (numpy's ``sin``/``cos`` use SIMD code paths whose last bit differs between CPUs).

    Parameters
    ----------
    k : (...) int64
    n : int
        Divisions of the turn.

    Returns
    -------
    cos, sin : (...) float64
    """
    k = np.asarray(k, dtype=np.int64)
    m = np.mod(8 * k, 8 * n)  # the angle in eighths of a turn, times n
    quarter = ((m + n) // (2 * n)) % 4  # nearest quarter turn
    rest = m - quarter * 2 * n  # what is left, in eighths of a turn times n: |rest| <= n
    rest = np.where(rest > 4 * n, rest - 8 * n, rest)
    x = rest.astype(np.float64) * (math.pi / 4.0) / float(n)
    x2 = x * x
    c = np.full_like(x, _INV_FACTORIAL[18])
    for deg in range(16, -1, -2):
        c = c * (-x2) + _INV_FACTORIAL[deg]
    s = np.full_like(x, _INV_FACTORIAL[19])
    for deg in range(17, 0, -2):
        s = s * (-x2) + _INV_FACTORIAL[deg]
    s = s * x
    cos = np.choose(quarter, [c, -s, -c, s])
    sin = np.choose(quarter, [s, c, -s, -c])
    return cos + 0.0, sin + 0.0


def cut_holes(vertices: np.ndarray, faces: np.ndarray, centres: np.ndarray, radius: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Remove the triangles within ``radius`` of any of ``centres``, keeping a manifold surface.

    Triangles whose centroid lies within ``radius`` (Euclidean) of a centre are removed;
    then, while some vertex has more than two boundary edges (two holes touching there),
    its triangles are removed too, and so are triangles with two or three boundary edges
    (slivers hanging into a hole). Unused vertices are dropped (the others keep their
    order).

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        A manifold triangle mesh.
    centres : (k, 3) float64
    radius : float

    Returns
    -------
    vertices : (n', 3) float64
    faces : (m', 3) int64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    mid = v[f].mean(axis=1)
    d2 = ((mid[:, None, :] - c[None, :, :]) ** 2).sum(axis=2).min(axis=1) if c.size else np.full(len(f), np.inf)
    f = f[d2 > float(radius) ** 2]
    for _ in range(100):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        keys, counts = np.unique(e[:, 0] * len(v) + e[:, 1], return_counts=True)
        ends = np.stack([keys // len(v), keys % len(v)], axis=1)[counts == 1].ravel()
        bad = np.bincount(ends, minlength=len(v)) > 2
        fk = np.sort(f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 3, 2), axis=2)
        on_bnd = np.isin(fk[:, :, 0] * len(v) + fk[:, :, 1], keys[counts == 1]).sum(axis=1) >= 2
        drop = bad[f].any(axis=1) | on_bnd
        if not drop.any():
            break
        f = f[~drop]
    used = np.zeros(len(v), dtype=bool)
    used[f.ravel()] = True
    index = np.cumsum(used) - 1
    return v[used], index[f].astype(np.int64)


def sphere_with_holes(n_holes: int = 5, hole_radius: float = 0.3, subdivisions: int = 4
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere with ``n_holes`` round holes spread evenly (Fibonacci points): ``n_holes`` boundary loops."""
    v, f = icosphere(subdivisions)
    k = np.arange(n_holes) + 0.5
    z = 1.0 - 2.0 * k / n_holes
    phi = np.pi * (1.0 + 5.0 ** 0.5) * k
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    centres = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
    return cut_holes(v, f, centres, hole_radius)
