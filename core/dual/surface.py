"""Relaxation of a tree's dual mesh on the input surface: the tree seeds it, the surface keeps it.

The dual of a level (:mod:`fiedler.core.dual.uniform`) has the right size and topology but
triangles of mean radius ratio about 0.84 (0.93 after the in-patch clean-up of
:mod:`fiedler.core.dual.cleanup`). :func:`relax_dual` goes further, as an isotropic remesher
does, without changing the vertex count or the topology: rounds of quality-improving edge
flips (:func:`~fiedler.core.dual.cleanup.improve_by_flips`) and tangential moves of every
vertex towards the area-weighted centre of its one-ring (``"centroid"``, tangential
area-weighted smoothing) or towards the area-weighted mean of its triangles' circumcentres
(``"odt"``, the optimal-Delaunay / CVT-like Lloyd step), each vertex then projected back onto
the input surface (its closest point; not restricted to its own patch). Moves that would fold
a triangle are undone. Boundary vertices move along the boundary only. Everything is
vectorised and deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.dual.cleanup import improve_by_flips, repair_worst, tree_normals
from fiedler.core.dual.complex import DualMesh
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import (
    closest_points_on_triangles,
    face_areas,
    face_cross,
    face_normals,
    radius_ratio,
)
from fiedler.core.mesh.topology import edge_keys, half_edges
from fiedler.core.tree.tree import FiedlerTree

__all__ = ["RelaxOptions", "SurfaceProjector", "BoundaryProjector", "surface_projector", "boundary_projector",
           "relax_dual", "distance_to_surface"]


@dataclass(frozen=True)
class RelaxOptions:
    """Knobs of :func:`relax_dual`.

    Attributes
    ----------
    method : str
        ``"centroid"`` (tangential area-weighted smoothing) or ``"odt"`` (area-weighted
        circumcentres: the optimal-Delaunay-triangulation / Lloyd-like step).
    iterations : int
        Rounds of flips and moves.
    step : float
        Fraction of the way to the target moved per round.
    valence : bool
        Each round starts with valence-improving flips (towards 6, 4 on the boundary) before
        the quality-improving ones.
    repair_below : float
        Afterwards, the vertices of triangles below this radius ratio try the points of
        their patch (:func:`~fiedler.core.dual.cleanup.repair_worst`); 0 skips it.
    """

    method: str = "centroid"
    iterations: int = 20
    step: float = 1.0
    valence: bool = True
    repair_below: float = 0.5
    snap_boundary: bool = False


class SurfaceProjector:
    """Closest points on a fixed triangle mesh, for points near it (numpy and scipy only).

    Each query tries the ``k`` triangles whose centroids are nearest (a k-d tree built once)
    and keeps the closest point on them
    (:func:`~fiedler.core.mesh.geometry.closest_points_on_triangles`): exact for points
    closer to the surface than about a triangle's size, as the relaxation's always are.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    k : int
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, k: int = 12) -> None:
        from scipy.spatial import cKDTree

        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        if f.shape[0] == 0:
            raise FiedlerError("cannot project onto a surface without triangles")
        v = np.asarray(vertices, dtype=np.float64)
        self.a, self.b, self.c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        self.k = int(min(k, f.shape[0]))
        self._kd = cKDTree((self.a + self.b + self.c) / 3.0)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Closest surface point of every point, (q, 3) float64."""
        q = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if q.shape[0] == 0:
            return q.copy()
        _, idx = self._kd.query(q, k=self.k)
        idx = idx.reshape(q.shape[0], -1)
        rep = np.repeat(q, idx.shape[1], axis=0)
        t = idx.ravel()
        close = closest_points_on_triangles(rep, self.a[t], self.b[t], self.c[t]).reshape(q.shape[0], -1, 3)
        d = np.einsum("ijk,ijk->ij", close - q[:, None, :], close - q[:, None, :])
        return close[np.arange(q.shape[0]), np.argmin(d, axis=1)]


class BoundaryProjector:
    """Closest points on the boundary curves of a triangle mesh (its edges of one triangle).

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    k : int
        Segments tried per query (the nearest by midpoint).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, k: int = 8) -> None:
        from scipy.spatial import cKDTree

        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        _, src, dst = _boundary(f, v.shape[0])
        self.a, self.b = v[src], v[dst]
        self.empty = src.size == 0
        self.k = int(min(k, max(src.size, 1)))
        self._kd = cKDTree(0.5 * (self.a + self.b)) if not self.empty else None

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Closest boundary point of every point, (k, 3) float64 (the points themselves without a boundary)."""
        q = np.asarray(points, dtype=np.float64)
        if self.empty or q.shape[0] == 0:
            return q.copy()
        _, idx = self._kd.query(q, k=self.k)
        idx = idx.reshape(q.shape[0], -1)
        a, b = self.a[idx], self.b[idx]
        ab = b - a
        t = np.einsum("ijk,ijk->ij", q[:, None, :] - a, ab) / np.maximum(np.einsum("ijk,ijk->ij", ab, ab), 1e-300)
        c = a + np.clip(t, 0.0, 1.0)[:, :, None] * ab
        d = np.einsum("ijk,ijk->ij", c - q[:, None, :], c - q[:, None, :])
        return c[np.arange(q.shape[0]), np.argmin(d, axis=1)]


def boundary_projector(tree: FiedlerTree) -> BoundaryProjector:
    """The :class:`BoundaryProjector` of a tree's input surface, built once per tree."""
    proj = tree._cache.get("dual.boundary_projector")
    if proj is None:
        proj = tree._cache["dual.boundary_projector"] = BoundaryProjector(tree.input_vertices, tree.input_faces)
    return proj


def surface_projector(tree: FiedlerTree) -> SurfaceProjector:
    """The :class:`SurfaceProjector` of a tree's input surface, built once per tree."""
    proj = tree._cache.get("dual.projector")
    if proj is None:
        proj = tree._cache["dual.projector"] = SurfaceProjector(tree.input_vertices, tree.input_faces)
    return proj


def distance_to_surface(points: np.ndarray, projector: SurfaceProjector) -> np.ndarray:
    """Distance of every point to the projector's surface, (k,) float64."""
    return np.linalg.norm(projector(points) - np.asarray(points, dtype=np.float64), axis=1)


def _scatter(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum of the rows of ``values`` ((k, 3)) per ``index`` ((k,) into ``n``), (n, 3)."""
    return np.stack([np.bincount(index, weights=values[:, k], minlength=n) for k in range(3)], axis=1)


def _circumcentres(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Circumcentre of every triangle, (m, 3) float64 (the centroid for degenerate ones)."""
    a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    ab, ac = b - a, c - a
    n = np.cross(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    num = (np.einsum("ij,ij->i", ac, ac)[:, None] * np.cross(n, ab)
           + np.einsum("ij,ij->i", ab, ab)[:, None] * np.cross(ac, n))
    ok = nn > 1e-300
    out = (a + b + c) / 3.0
    out[ok] = a[ok] + num[ok] / (2.0 * nn[ok, None])
    return out


def _boundary(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundary vertices, (n,) bool, and the boundary half-edges' ends, (k,) int64 each, of a manifold mesh."""
    src, dst = half_edges(f)
    _, inverse, counts = unique_ints(edge_keys(src, dst, n), return_inverse=True, return_counts=True)
    lone = counts[inverse] == 1
    src, dst = src[lone], dst[lone]
    on = np.zeros(n, dtype=bool)
    on[src] = True
    return on, src, dst


def _boundary_targets(x: np.ndarray, vn: np.ndarray, b_src: np.ndarray, b_dst: np.ndarray,
                      f: np.ndarray) -> np.ndarray:
    """Targets of the boundary vertices, (p, 3): evenly along the boundary, at the interior's edge length.

    Each boundary vertex goes to the mean of its two boundary neighbours, shifted in the
    tangent plane across the boundary so that its boundary edges approach the mean edge
    length ``h`` of the mesh: a loop of turning angle ``phi`` per vertex and edges ``s``
    grows by ``s / phi`` per unit shift, so the shift is ``(h - s) / phi`` towards the side
    where the loop is longer (at most ``h / 2``; none where the boundary is straight).
    Rows of other vertices are meaningless.
    """
    p = x.shape[0]
    prev = np.full(p, -1, dtype=np.int64)
    nxt = np.full(p, -1, dtype=np.int64)
    nxt[b_src] = b_dst
    prev[b_dst] = b_src
    on = (prev >= 0) & (nxt >= 0)
    out = x.copy()
    i = np.flatnonzero(on)
    a, c = x[prev[i]], x[nxt[i]]
    mid = 0.5 * (a + c)
    tangent = c - a
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
    inward = np.cross(vn[i], tangent)  # the mesh lies on the left of its boundary half-edges
    s = 0.5 * (np.linalg.norm(x[i] - a, axis=1) + np.linalg.norm(c - x[i], axis=1))
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    h = float(np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1).mean())
    phi = 2.0 * np.einsum("ij,ij->i", mid - x[i], inward) / np.maximum(s, 1e-300)  # < 0 around a hole
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(np.abs(phi) > 1e-3, -(h - s) / phi, 0.0)
    shift = np.clip(shift, -0.5 * h, 0.5 * h)
    out[i] = mid + shift[:, None] * inward
    return out


def _safe_move(x: np.ndarray, proposal: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, int]:
    """Move to ``proposal`` ((p, 3)) except the vertices of triangles that would turn by over 60 degrees or flatten.

    Returns the new positions and the number of moves undone.
    """
    un_old = face_normals(x, f)
    accept = np.ones(x.shape[0], dtype=bool)
    for _round in range(64):
        y = np.where(accept[:, None], proposal, x)
        un = face_normals(y, f)
        fold = (np.einsum("ij,ij->i", un, un_old) < 0.5) | (radius_ratio(y, f) < 1e-3)
        fold &= accept[f].any(axis=1)
        if not fold.any():
            break
        accept[f[fold].ravel()] = False
    else:
        accept[:] = False
    return np.where(accept[:, None], proposal, x), int(np.count_nonzero(~accept))


def relax_dual(tree: FiedlerTree, mesh: DualMesh, options: RelaxOptions | None = None) -> tuple[DualMesh, dict]:
    """Flips and tangential moves on the input surface until the triangles are nearly equilateral.

    Parameters
    ----------
    tree : FiedlerTree
    mesh : DualMesh
        A dual mesh of an antichain of ``tree`` without closed-ball violations (or a
        :class:`~fiedler.core.dual.result.MeshResult`); a mesh with violations is returned as it is.
    options : RelaxOptions, optional

    Returns
    -------
    DualMesh
        Same vertex count, triangle count, orientation and Euler characteristic; every
        vertex on the input surface; ``face_zero_cell`` -1 where a triangle changed.
    stats : dict
        ``flips``, ``moved`` (vertices that moved), ``reverted`` (moves undone because they
        would fold a triangle), ``repaired`` (moves of the final repair), ``distance_mean``
        and ``distance_max`` (of the vertices to the input surface, over the input's
        bounding-box diagonal).
    """
    o = options if options is not None else RelaxOptions()
    if o.method not in ("centroid", "odt"):
        raise FiedlerError(f"unknown relaxation method {o.method!r}; choose centroid or odt")
    stats = {"flips": 0, "moved": 0, "reverted": 0, "repaired": 0}
    if not mesh.report.ok or mesh.faces.shape[0] == 0:
        return mesh, stats
    surface, curve = surface_projector(tree), boundary_projector(tree)
    x = np.array(mesh.vertices, dtype=np.float64, copy=True)
    f = np.array(mesh.faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    ref = tree_normals(tree)[mesh.patch_ids]
    on_bnd, b_src, b_dst = _boundary(f, p)

    def project(points):
        out = surface(points)
        if on_bnd.any() and o.snap_boundary:
            out[on_bnd] = curve(points[on_bnd])
        return out

    x, undone = _safe_move(x, project(x), f)
    stats["reverted"] += undone
    moved = np.zeros(p, dtype=bool)
    for _ in range(int(o.iterations)):
        try:
            f, n_flips = improve_by_flips(x, f, max_passes=8, vertex_normals=ref, valence=o.valence)
        except FiedlerError:
            break
        stats["flips"] += n_flips
        area = face_areas(x, f)
        centre = _circumcentres(x, f) if o.method == "odt" else x[f].mean(axis=1)
        w = np.repeat(area, 3)
        corner = f.ravel()
        target = _scatter(corner, np.repeat(centre, 3, axis=0) * w[:, None], p)
        wsum = np.bincount(corner, weights=w, minlength=p)
        target /= np.maximum(wsum, 1e-300)[:, None]
        vn = _scatter(corner, np.repeat(face_cross(x, f), 3, axis=0), p)
        vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
        if on_bnd.any():
            target[on_bnd] = _boundary_targets(x, vn, b_src, b_dst, f)[on_bnd]
        delta = o.step * (target - x)
        delta -= np.einsum("ij,ij->i", delta, vn)[:, None] * vn
        y, undone = _safe_move(x, project(x + delta), f)
        stats["reverted"] += undone
        moved |= np.abs(y - x).max(axis=1) > 0
        x = y
    f, n_flips = improve_by_flips(x, f, vertex_normals=ref)
    stats["flips"] += n_flips
    if o.repair_below > 0:
        x, stats["repaired"] = repair_worst(tree, mesh.patch_ids, x, f, below=o.repair_below,
                                               neighbours=True, max_points=256)
        f, n_flips = improve_by_flips(x, f, vertex_normals=ref)
        stats["flips"] += n_flips
    stats["moved"] = int(np.count_nonzero(moved))
    diag = float(np.linalg.norm(np.ptp(tree.input_vertices, axis=0))) or 1.0
    dist = distance_to_surface(x, surface) / diag
    stats["distance_mean"], stats["distance_max"] = float(dist.mean()), float(dist.max())
    zc = mesh.face_zero_cell
    if zc.size:
        zc = np.where((f == mesh.faces).all(axis=1), zc, -1)
    return DualMesh(vertices=x, faces=f, patch_ids=mesh.patch_ids, report=mesh.report, face_zero_cell=zc,
                    bad_patches=mesh.bad_patches), stats
