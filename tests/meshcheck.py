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
