"""Triangle quality and topology statistics of a triangle mesh.

The radius ratio of a triangle is ``2 * inradius / circumradius``: 1 for an equilateral
triangle, 0 for a degenerate one. A triangle is "good" when its radius ratio is at
least 0.5 (the paper's Table 1). The per-triangle measures themselves
(:func:`~fiedler.core.mesh.geometry.radius_ratio`, :func:`~fiedler.core.mesh.geometry.angles`)
live in :mod:`fiedler.core.mesh.geometry`; this module turns them into statistics.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.mesh.arrays import row_keys, unique_ints
from fiedler.core.mesh.geometry import angles, face_cross, radius_ratio
from fiedler.core.mesh.topology import components as vertex_components
from fiedler.core.mesh.topology import directed_keys, edge_keys, half_edges

__all__ = ["GOOD_RADIUS_RATIO", "HISTOGRAM_BINS", "min_angle", "topology", "mesh_quality"]

GOOD_RADIUS_RATIO = 0.5
HISTOGRAM_BINS = 20


def min_angle(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smallest interior angle of every triangle, (m,) float64 in degrees."""
    return np.degrees(angles(vertices, faces).min(axis=1)) if len(faces) else np.zeros(0)


def _edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected edges with their face counts, and directed-duplicate count.

    Returns
    -------
    edges : (e, 2) int64
        Sorted vertex pairs.
    counts : (e,) int64
        Number of triangles on each edge.
    same_direction : int
        Number of edges used twice in the same direction (inconsistent orientation or
        non-manifold).
    """
    f = np.asarray(faces, dtype=np.int64)
    src, dst = half_edges(f)
    n = int(f.max(initial=-1)) + 1
    keys, counts = unique_ints(edge_keys(src, dst, n), return_counts=True)
    edges = np.stack([keys // max(n, 1), keys % max(n, 1)], axis=1)
    directed = unique_ints(directed_keys(src, dst, n), return_counts=True)[1]
    return edges, counts, int(np.count_nonzero(directed > 1))


def topology(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Topology counts of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64

    Returns
    -------
    dict
        ``V`` (all vertices), ``F``, ``E``, ``euler`` (``V - E + F``), ``boundary_edges``
        (edges of one triangle), ``nonmanifold_edges`` (edges of three or more),
        ``same_direction_edges`` (edges two triangles traverse in the same direction:
        orientation flips), ``duplicate_faces`` (triangles on the same vertex set as an
        earlier one), ``degenerate_faces`` (a repeated vertex or zero area),
        ``isolated_vertices``, ``components`` (connected components of the vertices
        used by triangles) and ``manifold`` (no non-manifold edge, no duplicate or
        degenerate triangle, consistent orientation).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n, m = v.shape[0], f.shape[0]
    if m:
        edges, counts, same_dir = _edges(f)
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        area2 = np.linalg.norm(face_cross(v, f), axis=1)
        scale = float(np.ptp(v, axis=0).max()) if n else 0.0
        degenerate = repeated | (area2 <= 1e-14 * scale * scale)
        dup = m - unique_ints(row_keys(np.sort(f, axis=1))).size
        used = unique_ints(f)
        labels = vertex_components(n, edges[:, 0], edges[:, 1])
        components = int(unique_ints(labels[used]).size)
        isolated = n - used.size
    else:
        edges, counts, same_dir = np.zeros((0, 2), np.int64), np.zeros(0, np.int64), 0
        degenerate = np.zeros(0, bool)
        dup, components, isolated = 0, 0, n
    boundary = int(np.count_nonzero(counts == 1))
    nonmanifold = int(np.count_nonzero(counts > 2))
    return {
        "V": int(n),
        "F": int(m),
        "E": int(edges.shape[0]),
        "euler": int(n - edges.shape[0] + m),
        "boundary_edges": boundary,
        "nonmanifold_edges": nonmanifold,
        "same_direction_edges": int(same_dir),
        "duplicate_faces": int(dup),
        "degenerate_faces": int(np.count_nonzero(degenerate)),
        "isolated_vertices": int(isolated),
        "components": components,
        "manifold": bool(nonmanifold == 0 and same_dir == 0 and dup == 0 and not degenerate.any()),
    }


def mesh_quality(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Triangle quality and topology of a mesh as a plain, JSON-ready dict.

    Returns
    -------
    dict
        The keys of :func:`topology`, plus ``rr_mean``, ``rr_min``, ``rr_good_pct``
        (percentage of triangles with radius ratio >= 0.5), ``rr_histogram`` (20 counts
        over ``[0, 1]``), ``min_angle_deg`` (smallest angle of the mesh) and
        ``min_angle_mean_deg`` (mean over triangles of their smallest angle).
    """
    out = topology(vertices, faces)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if f.shape[0]:
        rr = radius_ratio(vertices, f)
        ma = min_angle(vertices, f)
        hist = np.histogram(rr, bins=HISTOGRAM_BINS, range=(0.0, 1.0))[0]
        out.update({
            "rr_mean": float(rr.mean()),
            "rr_min": float(rr.min()),
            "rr_good_pct": float(100.0 * np.count_nonzero(rr >= GOOD_RADIUS_RATIO) / rr.size),
            "rr_histogram": [int(x) for x in hist],
            "min_angle_deg": float(ma.min()),
            "min_angle_mean_deg": float(ma.mean()),
        })
    else:
        out.update({"rr_mean": None, "rr_min": None, "rr_good_pct": None,
                    "rr_histogram": [0] * HISTOGRAM_BINS, "min_angle_deg": None, "min_angle_mean_deg": None})
    return out
