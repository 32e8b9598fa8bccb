"""Noise robustness (paper section 4.3): distances to a clean surface, roughness, QEM beside the tree.

Distances between a mesh and the clean surface are measured from dense samples of the mesh
to the clean triangles (exact closest points, :func:`~fiedler.core.mesh.geometry.closest_triangles`),
and back for the Hausdorff distance. Vertices are ``(n, 3) float64``, triangles ``(m, 3) int64``.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.dual.embedding import lift_to_surface
from fiedler.core.dual.extraction import level_mesh
from fiedler.core.dual.relax import qem_simplify
from fiedler.core.mesh.geometry import closest_triangles, face_areas, face_cross
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.mesh.topology import face_pairs
from fiedler.core.tree.tree import FiedlerTree

__all__ = ["sample_surface", "surface_distance", "normal_roughness", "measure_mesh", "fiedler_level_mesh",
           "noise_robustness"]


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n_samples: int, seed: int = 0) -> np.ndarray:
    """The vertices plus ``n_samples`` points uniform by area on the triangles.

    Returns
    -------
    (nv + n_samples, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    area = face_areas(v, f)
    if n_samples <= 0 or area.sum() <= 0:
        return v.copy()
    tri = rng.choice(f.shape[0], size=n_samples, p=area / area.sum())
    r1, r2 = rng.random(n_samples), rng.random(n_samples)
    flip = r1 + r2 > 1
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    p = v[f[tri, 0]] + r1[:, None] * (v[f[tri, 1]] - v[f[tri, 0]]) + r2[:, None] * (v[f[tri, 2]] - v[f[tri, 0]])
    return np.concatenate([v, p])


def surface_distance(vertices: np.ndarray, faces: np.ndarray, clean_vertices: np.ndarray, clean_faces: np.ndarray,
                     n_samples: int = 200_000, seed: int = 0) -> dict:
    """Distance between a mesh and a reference (clean) surface.

    Returns
    -------
    dict
        ``mean``, ``rms`` and ``max`` of the distance from samples of the mesh to the
        clean surface; ``max_back`` from samples of the clean surface to the mesh;
        ``hausdorff`` = max of both; ``diagonal`` of the clean bounding box (all lengths
        in the mesh's units).
    """
    samples = sample_surface(vertices, faces, n_samples, seed)
    closest = closest_triangles(samples, clean_vertices, clean_faces)[1]
    d = np.linalg.norm(samples - closest, axis=1)
    back = sample_surface(clean_vertices, clean_faces, n_samples, seed + 1)
    d_back = np.linalg.norm(back - closest_triangles(back, vertices, faces)[1], axis=1)
    cv = np.asarray(clean_vertices, dtype=np.float64)
    return {"mean": float(d.mean()), "rms": float(np.sqrt(np.mean(d ** 2))), "max": float(d.max()),
            "max_back": float(d_back.max()), "hausdorff": float(max(d.max(), d_back.max())),
            "diagonal": float(np.linalg.norm(cv.max(axis=0) - cv.min(axis=0)))}


def normal_roughness(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean angle between the normals of triangles sharing an edge, in degrees.

    A smooth mesh of a smooth surface has a small value that grows slowly as the mesh
    gets coarser; noise left in a mesh raises it at any resolution.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = face_cross(v, f)
    # normalised like this, not by face_normals (one ulp apart), to keep the measured values bit for bit
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    first, second = face_pairs(f, v.shape[0])
    if first.size == 0:
        return 0.0
    cos = np.einsum("ij,ij->i", n[first], n[second])
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


def measure_mesh(vertices: np.ndarray, faces: np.ndarray, clean_vertices: np.ndarray, clean_faces: np.ndarray,
                 n_samples: int = 200_000, seed: int = 0) -> dict:
    """Size, quality, roughness and distance to a clean surface of one mesh.

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``quality`` (:func:`fiedler.core.mesh.quality.mesh_quality`),
        ``roughness`` (:func:`normal_roughness`, degrees) and ``distance``
        (:func:`surface_distance` to the clean surface).
    """
    return {"vertices": int(np.asarray(vertices).shape[0]), "faces": int(np.asarray(faces).shape[0]),
            "quality": mesh_quality(vertices, faces), "roughness": normal_roughness(vertices, faces),
            "distance": surface_distance(vertices, faces, clean_vertices, clean_faces, n_samples, seed)}


def fiedler_level_mesh(tree: FiedlerTree, level: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the uniform dual mesh of ``tree`` at ``level``."""
    dual = level_mesh(tree, level)
    return dual.vertices, dual.faces


def noise_robustness(clean_vertices: np.ndarray, clean_faces: np.ndarray, noisy_tree: FiedlerTree, level: int,
                     n_samples: int = 200_000, seed: int = 0) -> dict:
    """The level-``level`` Fiedler mesh of a noisy input beside Open3D QEM of the same input.

    Parameters
    ----------
    clean_vertices, clean_faces
        The clean surface.
    noisy_tree : FiedlerTree
        Tree of the noisy mesh (its input vertices are the noisy ones).
    level : int

    Returns
    -------
    dict
        ``fiedler`` (centroid embedding), ``fiedler_lifted`` (the same mesh with its
        vertices lifted onto a quadratic fitted to each patch,
        :func:`fiedler.core.dual.embedding.lift_to_surface`) and ``qem``
        (:func:`~fiedler.core.dual.relax.qem_simplify` to the Fiedler
        mesh's vertex count), each a :func:`measure_mesh` dict; ``noisy`` the same for
        the noisy input itself; ``level``.
    """
    fv, ff = fiedler_level_mesh(noisy_tree, level)
    lv = lift_to_surface(noisy_tree.vertices, noisy_tree.faces, noisy_tree.labels_at(level), fv)
    qv, qf = qem_simplify(noisy_tree.input_vertices, noisy_tree.input_faces, fv.shape[0])
    out = {"level": int(level)}
    for name, (v, f) in (("fiedler", (fv, ff)), ("fiedler_lifted", (lv, ff)), ("qem", (qv, qf)),
                         ("noisy", (noisy_tree.input_vertices, noisy_tree.input_faces))):
        out[name] = measure_mesh(v, f, clean_vertices, clean_faces, n_samples, seed)
    return out
