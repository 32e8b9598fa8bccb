"""Discrete Laplace-Beltrami operators: cotangent stiffness and barycentric lumped mass.

The weak form of the Laplace-Beltrami eigenproblem on a triangle mesh is
``L f = lambda M f`` with the cotangent stiffness matrix ``L`` (positive
semi-definite, rows summing to zero) and the diagonal lumped mass matrix ``M``
(a third of the area of every incident triangle, the barycentric dual area).
Boundaries are free (Neumann): nothing is imposed on boundary vertices.

Restricted to pieces (:func:`piece_triplets`): the hat functions of a mesh restricted
to a region made of pieces of its triangles (the symbolic cut of the Fiedler tree).
A hat's gradient is constant on a triangle, so a piece's stiffness is its
triangle's cotangent element matrix times the piece's area fraction; its lumped
mass at a corner is the exact integral of that corner's hat over the piece (the
piece's area times the hat at the piece's centroid, the hat being linear).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from fiedler.core.mesh.geometry import face_cross

__all__ = ["corner_cotangents", "stiffness_triplets", "piece_triplets", "laplacian"]


def corner_cotangents(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cotangent of the angle at every triangle corner, and the triangle areas.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64

    Returns
    -------
    cot : (m, 3) float64
        ``cot[t, i]`` is the cotangent of the angle of triangle ``t`` at corner ``i``.
    area : (m,) float64
    """
    p = vertices[faces]
    e0 = p[:, 2] - p[:, 1]  # opposite corner 0
    e1 = p[:, 0] - p[:, 2]
    e2 = p[:, 1] - p[:, 0]
    n = face_cross(vertices, faces)  # = e2 x -e1, bit for bit
    double_area = np.sqrt(np.einsum("ij,ij->i", n, n))
    safe = np.where(double_area > 0, double_area, 1.0)
    cot = np.stack([
        -np.einsum("ij,ij->i", e1, e2),
        -np.einsum("ij,ij->i", e2, e0),
        -np.einsum("ij,ij->i", e0, e1),
    ], axis=1) / safe[:, None]
    cot[double_area <= 0] = 0.0
    return cot, 0.5 * double_area


def stiffness_triplets(vertices: np.ndarray, faces: np.ndarray, corner_rows: np.ndarray | None = None,
                       cotangents: tuple[np.ndarray, np.ndarray] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Off-diagonal cotangent weights and lumped masses, ready for assembly.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    corner_rows : (m, 3) int64, optional
        Matrix row of every triangle corner; ``faces`` when omitted. Giving each
        patch its own copy of its vertices here assembles a block-diagonal
        operator with free boundaries on every patch.
    cotangents : ((m, 3) float64, (m,) float64), optional
        :func:`corner_cotangents` of these triangles, when already known.

    Returns
    -------
    rows, cols : (3 m,) int64
        The two ends of every triangle edge (each edge once per triangle).
    weights : (3 m,) float64
        Half the cotangent of the angle opposite that edge.
    corner_mass : (m,) float64
        A third of each triangle's area, the lumped mass of each of its corners.
    """
    cot, area = corner_cotangents(vertices, faces) if cotangents is None else cotangents
    idx = faces if corner_rows is None else corner_rows
    rows = np.concatenate([idx[:, 1], idx[:, 2], idx[:, 0]])
    cols = np.concatenate([idx[:, 2], idx[:, 0], idx[:, 1]])
    weights = 0.5 * np.concatenate([cot[:, 0], cot[:, 1], cot[:, 2]])
    return rows, cols, weights, area / 3.0


def piece_triplets(corner_rows: np.ndarray, cotangents: np.ndarray, fraction: np.ndarray,
                   corner_mass: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Off-diagonal weights and lumped masses of hat functions restricted to pieces of triangles.

    Parameters
    ----------
    corner_rows : (c, 3) int64
        Matrix row of every corner of each piece's triangle.
    cotangents : (c, 3) float64
        :func:`corner_cotangents` of each piece's (whole) triangle.
    fraction : (c,) float64
        Area of the piece over the area of its triangle, in [0, 1].
    corner_mass : (c, 3) float64
        Integral over the piece of each corner's hat function (the piece's area
        times the barycentric coordinates of its centroid).

    Returns
    -------
    rows, cols : (3 c,) int64
        The two ends of every triangle edge (each edge once per piece).
    weights : (3 c,) float64
        Half the cotangent of the angle opposite that edge, times the area fraction.
    mass : (3 c,) float64
        ``corner_mass`` raveled, row ``corner_rows.ravel()``'s share.
    """
    idx = corner_rows
    rows = np.concatenate([idx[:, 1], idx[:, 2], idx[:, 0]])
    cols = np.concatenate([idx[:, 2], idx[:, 0], idx[:, 1]])
    half = 0.5 * fraction
    weights = np.concatenate([half * cotangents[:, 0], half * cotangents[:, 1], half * cotangents[:, 2]])
    return rows, cols, weights, np.asarray(corner_mass, dtype=np.float64).ravel()


def laplacian(vertices: np.ndarray, faces: np.ndarray, corner_rows: np.ndarray | None = None,
              n: int | None = None) -> tuple[sp.csr_matrix, np.ndarray]:
    """Cotangent stiffness matrix and lumped mass diagonal.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (m, 3) int64
    corner_rows : (m, 3) int64, optional
        Matrix row of every corner (see :func:`stiffness_triplets`).
    n : int, optional
        Matrix size; ``len(vertices)`` by default.

    Returns
    -------
    L : (n, n) scipy.sparse.csr_matrix of float64
        Symmetric, positive semi-definite, every row sums to zero.
    mass : (n,) float64
        Diagonal of the lumped mass matrix; sums to the total area.
    """
    rows, cols, w, corner_mass = stiffness_triplets(vertices, faces, corner_rows)
    idx = faces if corner_rows is None else corner_rows
    size = len(vertices) if n is None else int(n)
    L = _assemble(rows, cols, w, size)
    mass = np.bincount(idx.ravel(), weights=np.repeat(corner_mass, 3), minlength=size)
    return L, mass


def _assemble(rows: np.ndarray, cols: np.ndarray, w: np.ndarray, size: int) -> sp.csr_matrix:
    """Symmetric Laplacian from edge weights: ``-w`` off the diagonal, row sums on it."""
    diag = np.bincount(rows, weights=w, minlength=size) + np.bincount(cols, weights=w, minlength=size)
    r = np.concatenate([rows, cols, np.arange(size)])
    c = np.concatenate([cols, rows, np.arange(size)])
    v = np.concatenate([-w, -w, diag])
    return sp.csr_matrix((v, (r, c)), shape=(size, size))
