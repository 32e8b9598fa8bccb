"""A second meshing of a surface without a tree: Delaunay flips, tangential relaxation, QEM.

The remeshers of the mesh-independence measurements (paper section 3.2,
:mod:`fiedler.core.evaluation.independence`): :func:`second_meshing` makes a different
meshing of the same surface by refining, by Open3D's quadric decimation
(:func:`qem_simplify`) or by relaxing that on the input surface (:func:`relax_on_surface`),
each followed by :func:`delaunay_flips`. Vertices are ``(n, 3) float64``, triangles
``(m, 3) int64``.
"""

from __future__ import annotations

import numpy as np

from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import closest_triangles, vertex_normals
from fiedler.core.mesh.topology import directed_keys, edge_keys, half_edges

__all__ = ["REMESH_MODES", "qem_simplify", "delaunay_flips", "second_meshing", "relax_on_surface"]

REMESH_MODES = ("refine", "coarsen", "relax")


def qem_simplify(vertices: np.ndarray, faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D's quadric-error decimation to about ``n_vertices`` vertices.

    The triangle target keeps the input's triangles-per-vertex ratio; one correction
    step brings the vertex count closer.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    import open3d as o3d

    v = np.array(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    ratio = f.shape[0] / max(v.shape[0], 1)
    target = int(round(ratio * n_vertices))
    out = None
    for _ in range(3):
        out = mesh.simplify_quadric_decimation(target_number_of_triangles=max(target, 4))
        out.remove_unreferenced_vertices()
        got = len(out.vertices)
        if got == 0 or abs(got - n_vertices) <= 0.005 * n_vertices:
            break
        target = int(round(target * n_vertices / got))
    return np.asarray(out.vertices, dtype=np.float64), np.asarray(out.triangles, dtype=np.int64)


def _halfedges(faces: np.ndarray, nv: int):
    """Start, end and opposite corner, face and directed key of every half-edge ``3 t + i``, (3m,) int64 each."""
    a, b = half_edges(faces)
    c = faces[:, [2, 0, 1]].ravel()
    face = np.repeat(np.arange(faces.shape[0]), 3)
    return a, b, c, face, directed_keys(a, b, nv)


def _angle(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Angle at ``p`` of the triangles ``(p, q, r)``."""
    u, w = q - p, r - p
    return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))


def delaunay_flips(vertices: np.ndarray, faces: np.ndarray, seed: int = 0, tolerance: float = 0.05,
                   max_rounds: int = 50) -> tuple[np.ndarray, int]:
    """Random Delaunay-improving edge flips that keep the surface where it is.

    An interior edge ``ab`` between ``(a, b, c1)`` and ``(b, a, c2)`` is flipped to
    ``c1 c2`` when its opposite angles sum to more than pi, the lines ``ab`` and ``c1c2``
    are closer than ``tolerance`` times the mean edge length (the quad is nearly flat,
    so the surface barely moves), both new triangles face the old normals and the edge
    ``c1 c2`` does not exist yet. Each round flips a random independent set of such edges
    (no triangle in two flips; seeded).

    Returns
    -------
    faces : (m, 3) int64
        Same count as the input, oriented the same way.
    n_flips : int
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    nv = v.shape[0]
    rng = np.random.default_rng(seed)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    h = float(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean())
    total = 0
    for _ in range(max_rounds):
        a, b, c, face, key = _halfedges(f, nv)
        order = np.argsort(key)
        sorted_key = key[order]
        twin_key = directed_keys(b, a, nv)
        pos = np.searchsorted(sorted_key, twin_key)
        pos = np.minimum(pos, sorted_key.size - 1)
        has_twin = sorted_key[pos] == twin_key
        # Each edge once (a < b), manifold edges only (one half-edge each way).
        first = np.searchsorted(sorted_key, key)
        counts = np.bincount(first, minlength=key.size)
        single = (counts[first] == 1) & (counts[pos] == 1)
        cand = np.flatnonzero(has_twin & (a < b) & single)
        if cand.size == 0:
            break
        twin = order[pos[cand]]
        ea, eb, c1, c2 = a[cand], b[cand], c[cand], c[twin]
        t1, t2 = face[cand], face[twin]
        ok = c1 != c2
        pa, pb, p1, p2 = v[ea], v[eb], v[c1], v[c2]
        ok &= _angle(p1, pa, pb) + _angle(p2, pb, pa) > np.pi + 1e-9
        cross = np.cross(pb - pa, p2 - p1)
        cn = np.linalg.norm(cross, axis=1)
        gap = np.abs(np.einsum("ij,ij->i", cross, p1 - pa)) / np.where(cn > 0, cn, 1.0)
        ok &= (cn > 0) & (gap < tolerance * h)
        n_old = np.cross(pb - pa, p1 - pa) + np.cross(pa - pb, p2 - pb)
        n_new1 = np.cross(pa - p1, p2 - p1)
        n_new2 = np.cross(pb - p2, p1 - p2)
        ok &= (np.einsum("ij,ij->i", n_new1, n_old) > 0) & (np.einsum("ij,ij->i", n_new2, n_old) > 0)
        new_key = edge_keys(c1, c2, nv)
        undirected = unique_ints(edge_keys(a, b, nv))
        ok &= ~np.isin(new_key, undirected)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            break
        priority = rng.random(idx.size)
        best = np.full(f.shape[0], -1.0)
        np.maximum.at(best, t1[idx], priority)
        np.maximum.at(best, t2[idx], priority)
        chosen = idx[(best[t1[idx]] == priority) & (best[t2[idx]] == priority)]
        _, first = np.unique(new_key[chosen], return_index=True)
        chosen = chosen[np.sort(first)]
        f[t1[chosen]] = np.stack([c1[chosen], ea[chosen], c2[chosen]], axis=1)
        f[t2[chosen]] = np.stack([c2[chosen], eb[chosen], c1[chosen]], axis=1)
        total += int(chosen.size)
    return f, total


def second_meshing(vertices: np.ndarray, faces: np.ndarray, mode: str = "refine", seed: int = 0,
                   fraction: float = 0.5, tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A different meshing of the same surface, for the mesh-independence benchmark.

    ``mode="refine"`` (about double the vertices): a random (seeded) ``fraction`` of the
    triangles gets a new vertex at its centroid (split in three), then
    :func:`delaunay_flips` reconnects the mesh. Every new vertex lies exactly on the
    input surface and flips only act on nearly flat quads, so the surface is the same to
    within ``tolerance`` mean edge lengths while the connectivity and the sampling differ
    everywhere (irregular vertex density, other edges).

    ``mode="coarsen"`` (about half the vertices): Open3D's quadric decimation to half
    the vertex count, then the same flips. The vertices move off the input surface by a
    small fraction of an edge (QEM places them on the local planes).

    ``mode="relax"`` (about half the vertices): "coarsen", then
    :func:`relax_on_surface`: no vertex stays where an input vertex was, the sampling is
    even, and every vertex lies on the input surface. The hardest of the three, closest
    to an independent isotropic remesh.

    Both "refine" and "coarsen" keep most vertices at (or next to) input vertices, so
    they test the independence from the connectivity more than from the sampling.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    if mode == "refine":
        pick = rng.random(f.shape[0]) < float(fraction)
        chosen = f[pick]
        centre = np.arange(v.shape[0], v.shape[0] + chosen.shape[0])
        new_v = np.concatenate([v, v[chosen].mean(axis=1)])
        a, b, c = chosen[:, 0], chosen[:, 1], chosen[:, 2]
        new_f = np.concatenate([f[~pick], np.stack([a, b, centre], 1), np.stack([b, c, centre], 1),
                                np.stack([c, a, centre], 1)])
    elif mode in ("coarsen", "relax"):
        new_v, new_f = qem_simplify(v, f, max(v.shape[0] // 2, 4))
    else:
        raise FiedlerError(f"unknown remeshing mode {mode!r}; choose one of {', '.join(REMESH_MODES)}")
    new_f, _ = delaunay_flips(new_v, new_f, seed=seed, tolerance=tolerance)
    if mode == "relax":
        new_v, new_f = relax_on_surface(new_v, new_f, v, f, seed=seed, tolerance=tolerance)
    return new_v, new_f


def relax_on_surface(vertices: np.ndarray, faces: np.ndarray, surface_vertices: np.ndarray,
                     surface_faces: np.ndarray, iterations: int = 8, step: float = 0.6, seed: int = 0,
                     tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Tangential smoothing of a mesh kept on a reference surface, with Delaunay flips.

    Each iteration moves every interior vertex ``step`` of the way to the mean of its
    neighbours, tangentially (the normal part of the move is dropped), projects it back
    to the closest point of the reference surface, then flips edges
    (:func:`delaunay_flips`). Boundary vertices stay. The vertices end at new places on
    the surface, spread evenly: a simple isotropic remesh.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    from scipy.sparse import csr_matrix

    v = np.array(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    n = v.shape[0]
    for it in range(int(iterations)):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        directed, count = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
        boundary = np.zeros(n, dtype=bool)
        boundary[directed[count == 1].ravel()] = True
        pairs = np.concatenate([directed, directed[:, ::-1]])
        adjacency = csr_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        degree = np.asarray(adjacency.sum(axis=1)).ravel()
        mean = (adjacency @ v) / np.maximum(degree, 1)[:, None]
        normal = vertex_normals(v, f)
        move = mean - v
        move -= np.einsum("ij,ij->i", move, normal)[:, None] * normal
        move[boundary | (degree == 0)] = 0.0
        v = closest_triangles(v + step * move, surface_vertices, surface_faces)[1]
        f, _ = delaunay_flips(v, f, seed=seed + it + 1, tolerance=tolerance)
    return v, f
