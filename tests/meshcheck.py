"""Topology checks shared by the core tests (plain numpy, no project code)."""

from __future__ import annotations

import numpy as np


def edge_valence(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) and how many triangles contain each."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges, counts


def oriented_consistently(faces: np.ndarray) -> bool:
    """True when no directed edge appears twice (neighbours traverse shared edges oppositely)."""
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, counts = np.unique(d, axis=0, return_counts=True)
    return bool((counts == 1).all())


def euler_characteristic(faces: np.ndarray) -> int:
    edges, _ = edge_valence(faces)
    return int(len(np.unique(faces)) - len(edges) + len(faces))


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def straddling_triangles(v, f, corner, active, res) -> tuple[int, int]:
    """Refined triangles of a cut whose parent's function takes both signs on their corners.

    Returns their number and the number of new triangles of active parents.
    """
    new = np.arange(res.n_kept, len(res.faces))
    par = res.parent[new]
    keep = active[par]
    new, par = new[keep], par[keep]
    P = v[f[par]]
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    n = np.cross(e1, e2)
    nn = (n * n).sum(axis=1)
    values = []
    for c in range(3):
        x = res.vertices[res.faces[new, c]] - P[:, 0]
        b1 = (np.cross(x, e2) * n).sum(axis=1) / nn
        b2 = (np.cross(e1, x) * n).sum(axis=1) / nn
        values.append((1 - b1 - b2) * corner[par, 0] + b1 * corner[par, 1] + b2 * corner[par, 2])
    values = np.stack(values, axis=1)
    tol = 1e-9 * np.abs(corner[par]).max(axis=1)
    return int(((values.min(axis=1) < -tol) & (values.max(axis=1) > tol)).sum()), len(new)
