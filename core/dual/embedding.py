"""Positions of the dual vertices: patch centroids, quadric points and their interpolation.

Paper section 4.2. Every patch ``P`` (a union of refined triangles) gets

- its area-weighted centre of mass ``c = (1 / |P|) * integral_P x dA`` (``alpha = 0``),
- its quadric point: the minimiser of the sum of the area-weighted squared distances to
  the planes of its triangles (``alpha = 1``), with the ill-conditioned directions of the
  3x3 system left at the centroid (truncated pseudo-inverse),
- or ``(1 - alpha) * c + alpha * q`` in between.

The integrals are additive over triangles, so the values of every node of every level
come from the finest labels in linear time: sum per leaf, then add children ``2k`` and
``2k + 1`` into parent ``k`` level by level (the centroid is the Haar scaling coefficient
of the coordinate functions divided by the area).

Quadrics are stored as ``(n, 10)`` float64 rows ``[Axx, Axy, Axz, Ayy, Ayz, Azz, bx, by,
bz, c]`` for the error ``E(x) = x^T A x + 2 b.x + c``.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.mesh.arrays import unique_labels
from fiedler.core.mesh.geometry import face_areas_normals
from fiedler.core.tree.tree import FiedlerTree, sum_up_tree

__all__ = ["RCOND", "face_moments", "face_quadrics", "quadric_matrices", "quadric_error", "quadric_points",
           "interpolate", "patch_centroids", "patch_quadrics", "patch_positions", "node_moments", "node_centroids",
           "node_quadrics", "node_positions", "lift_to_surface"]

#: Eigenvalues of a quadric's 3x3 matrix below ``RCOND`` times its largest are ignored.
RCOND = 1e-3

_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def face_moments(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area and first moments of every triangle.

    Returns
    -------
    (m, 4) float64
        ``[area, area * cx, area * cy, area * cz]`` with ``c`` the triangle's centroid.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    out = np.empty((f.shape[0], 4))
    cx = e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1]
    cy = e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2]
    cz = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    out[:, 0] = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)
    p0 += p1
    p0 += p2
    out[:, 1:] = p0 * (out[:, :1] / 3.0)
    return out


def face_quadrics(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted plane quadric of every triangle.

    Returns
    -------
    (m, 10) float64
        ``area * [n n^T (upper), n d, d^2]`` for the plane ``n.x + d = 0``.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    area, n = face_areas_normals(v, f)
    d = -np.einsum("ij,ij->i", n, v[f[:, 0]])
    cols = [n[:, i] * n[:, j] for i, j in _UPPER] + [n[:, 0] * d, n[:, 1] * d, n[:, 2] * d, d * d]
    return area[:, None] * np.column_stack(cols)


def _group_sum(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    """Sum the rows of ``values`` (m, k) into ``n`` groups given by ``index`` (m,)."""
    return np.stack([np.bincount(index, weights=values[:, i], minlength=n) for i in range(values.shape[1])],
                    axis=1)


def quadric_matrices(quadrics: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unpack ``(n, 10)`` quadrics into ``A (n, 3, 3)``, ``b (n, 3)``, ``c (n,)``."""
    q = np.asarray(quadrics, dtype=np.float64)
    a = np.empty((q.shape[0], 3, 3))
    for col, (i, j) in enumerate(_UPPER):
        a[:, i, j] = q[:, col]
        a[:, j, i] = q[:, col]
    return a, q[:, 6:9], q[:, 9]


def quadric_error(quadrics: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``E(x) = x^T A x + 2 b.x + c`` for each quadric at its point, (n,) float64 (>= 0 up to rounding)."""
    a, b, c = quadric_matrices(quadrics)
    x = np.asarray(points, dtype=np.float64)
    return np.einsum("ni,nij,nj->n", x, a, x) + 2.0 * np.einsum("ni,ni->n", b, x) + c


def quadric_points(quadrics: np.ndarray, centroids: np.ndarray, rcond: float = RCOND) -> np.ndarray:
    """Minimiser of each quadric, regularised towards the centroid.

    Solves ``A x = -b`` as ``x = c + A^+ (-b - A c)`` with the pseudo-inverse truncated at
    ``rcond`` times the largest eigenvalue: directions in which the patch is (nearly)
    flat keep the centroid's coordinate, so a planar patch gives the centroid.

    Parameters
    ----------
    quadrics : (n, 10) float64
    centroids : (n, 3) float64
    rcond : float

    Returns
    -------
    (n, 3) float64
    """
    a, b, _ = quadric_matrices(quadrics)
    c0 = np.asarray(centroids, dtype=np.float64)
    if c0.shape[0] == 0:
        return c0.copy()
    w, u = np.linalg.eigh(a)
    top = w[:, -1:]
    keep = (w > rcond * top) & (top > 0)
    inv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    residual = -b - np.einsum("nij,nj->ni", a, c0)
    step = np.einsum("nij,nj,nkj,nk->ni", u, inv, u, residual)
    out = c0 + step
    bad = ~np.isfinite(out).all(axis=1)
    out[bad] = c0[bad]
    return out


def interpolate(centroids: np.ndarray, qpoints: np.ndarray, alpha: float) -> np.ndarray:
    """``(1 - alpha) * centroids + alpha * qpoints``, (n, 3) float64."""
    alpha = float(alpha)
    if alpha == 0.0:
        return np.array(centroids, dtype=np.float64, copy=True)
    return (1.0 - alpha) * np.asarray(centroids, dtype=np.float64) + alpha * np.asarray(qpoints, dtype=np.float64)


# ------------------------------------------------------------------ per patch
def patch_centroids(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray) -> np.ndarray:
    """Area-weighted centre of mass of every patch.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    face_patch : (nf,) int64
        Patch label of every triangle.

    Returns
    -------
    (p, 3) float64
        One row per label of ``np.unique(face_patch)``, in that (sorted) order.
    """
    index = unique_labels(face_patch)[1]
    sums = _group_sum(face_moments(vertices, faces), index.reshape(-1), int(index.max(initial=-1)) + 1)
    return _divide_moments(sums)


def _divide_moments(sums: np.ndarray) -> np.ndarray:
    area = sums[:, :1]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area > 0, sums[:, 1:] / np.where(area > 0, area, 1.0), np.nan)


def patch_quadrics(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray) -> np.ndarray:
    """Sum of the area-weighted plane quadrics of each patch's triangles.

    Returns
    -------
    (p, 10) float64
        Rows in the order of ``np.unique(face_patch)``.
    """
    index = unique_labels(face_patch)[1]
    return _group_sum(face_quadrics(vertices, faces), index.reshape(-1), int(index.max(initial=-1)) + 1)


def patch_positions(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray, alpha: float = 0.0,
                    rcond: float = RCOND) -> np.ndarray:
    """Dual vertex position of every patch: centroid, quadric point or in between.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    face_patch : (nf,) int64
    alpha : float
        0 gives the centroids, 1 the quadric points.

    Returns
    -------
    (p, 3) float64
        Rows in the order of ``np.unique(face_patch)``.
    """
    centroids = patch_centroids(vertices, faces, face_patch)
    if float(alpha) == 0.0:
        return centroids
    q = quadric_points(patch_quadrics(vertices, faces, face_patch), centroids, rcond)
    return interpolate(centroids, q, alpha)


# ------------------------------------------------------------------ every node of a tree
def node_moments(tree: FiedlerTree) -> np.ndarray:
    """Area and first moments of every node, (n_nodes, 4) float64 (read-only), in linear time, once per tree."""
    out = tree._cache.get("dual.node_moments")
    if out is None:
        leaves = _group_sum(face_moments(tree.vertices, tree.faces), np.asarray(tree.labels), tree.n_nodes)
        out = tree._cache["dual.node_moments"] = sum_up_tree(leaves)
        out.setflags(write=False)
    return out


def node_centroids(tree: FiedlerTree) -> np.ndarray:
    """Area-weighted centroid of every node of every level.

    Returns
    -------
    (n_nodes, 3) float64
        Indexed by heap label; NaN rows for labels that are not nodes.
    """
    return _divide_moments(node_moments(tree))


def node_quadrics(tree: FiedlerTree) -> np.ndarray:
    """Area-weighted quadric of every node, (n_nodes, 10) float64, indexed by heap label."""
    leaves = _group_sum(face_quadrics(tree.vertices, tree.faces), np.asarray(tree.labels), tree.n_nodes)
    return sum_up_tree(leaves)


def node_positions(tree: FiedlerTree, alpha: float = 0.0, rcond: float = RCOND) -> np.ndarray:
    """Dual vertex position of every node (see :func:`patch_positions`).

    Returns
    -------
    (n_nodes, 3) float64
        Indexed by heap label; NaN rows for labels that are not nodes.
    """
    centroids = node_centroids(tree)
    if float(alpha) == 0.0:
        return centroids
    exists = np.isfinite(centroids).all(axis=1)
    out = np.full_like(centroids, np.nan)
    q = quadric_points(node_quadrics(tree)[exists], centroids[exists], rcond)
    out[exists] = interpolate(centroids[exists], q, alpha)
    return out


# ------------------------------------------------------------------ lifted onto the surface
def lift_to_surface(vertices: np.ndarray, faces: np.ndarray, face_patch: np.ndarray,
                    positions: np.ndarray) -> np.ndarray:
    """Move every patch's point along the patch normal onto a quadratic fitted to the patch.

    A centre of mass lies inside a curved patch (by about ``rho**2 / 4R`` for a cap of
    radius ``rho`` on a sphere of radius ``R``), which pulls a dual mesh in. Here each
    patch gets a height field ``h(u, v) = a + b u + c v + d u**2 + e u v + f v**2`` over
    its tangent plane at ``positions`` (normal = the patch's mean normal), fitted by area-
    weighted least squares to its triangles' centroids, and the point moves to ``h(0, 0)``.
    The fit averages over the whole patch, so noise on the surface is averaged out too.
    Patches with fewer than 12 triangles keep their point.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    face_patch : (nf,) int64
    positions : (p, 3) float64
        One point per label of ``np.unique(face_patch)`` (e.g. :func:`patch_centroids`).

    Returns
    -------
    (p, 3) float64
    """
    index = unique_labels(face_patch)[1].reshape(-1)
    p = int(index.max(initial=-1)) + 1
    area, normals = face_areas_normals(vertices, faces)
    mean_normal = _group_sum(area[:, None] * normals, index, p)
    length = np.linalg.norm(mean_normal, axis=1, keepdims=True)
    n = np.divide(mean_normal, length, out=np.zeros_like(mean_normal), where=length > 0)
    # Tangent frame: t1 perpendicular to n, t2 = n x t1.
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t1 = np.cross(n, helper)
    t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
    t2 = np.cross(n, t1)
    centre = np.asarray(vertices, dtype=np.float64)[faces].mean(axis=1) - positions[index]
    u = np.einsum("ij,ij->i", centre, t1[index])
    v = np.einsum("ij,ij->i", centre, t2[index])
    h = np.einsum("ij,ij->i", centre, n[index])
    basis = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=1)
    gram = _group_sum((area[:, None, None] * basis[:, :, None] * basis[:, None, :]).reshape(-1, 36), index, p)
    rhs = _group_sum(area[:, None] * basis * h[:, None], index, p)
    gram = gram.reshape(-1, 6, 6)
    # Scale-free regularisation keeps tiny or flat patches well posed.
    gram += 1e-9 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(6)
    count = np.bincount(index, minlength=p)
    ok = (count >= 12) & (length[:, 0] > 0)
    lift = np.zeros(p)
    if ok.any():
        lift[ok] = np.linalg.solve(gram[ok], rhs[ok][:, :, None])[:, 0, 0]
    return np.asarray(positions, dtype=np.float64) + lift[:, None] * n
