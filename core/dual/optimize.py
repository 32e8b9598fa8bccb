"""Vertex moves on the input surface that raise the radius ratios directly: the last step of a uniform mesh.

The relaxation (:mod:`fiedler.core.dual.surface`) moves every vertex towards a centre, a proxy
for quality that leaves the coarsest meshes (a few vertices per handle or boundary loop) short
of equilateral. :func:`optimize_quality` instead tries, for every vertex, points of the input
surface around it (a ring of tangent steps, projected back onto the input; along the boundary
for boundary vertices) and takes the one whose triangles have the highest sum of radius
ratios, with a penalty below :data:`SOFT_FLOOR`, that lowers none of them below ``min(0.5,
their worst)`` and folds none; vertices that share no triangle move together (the best gain of
their one-ring), so the score of the mesh never decreases. Flips between sweeps keep the
connectivity Delaunay-like; a guard undoes moves that would leave an input point farther from
the mesh than it was before.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from fiedler.core.dual.cleanup import improve_by_flips
from fiedler.core.dual.surface import SurfaceProjector
from fiedler.core.mesh.geometry import closest_points_on_triangles, face_cross, face_normals

__all__ = ["SOFT_FLOOR", "OptimizeResult", "largest_gap", "optimize_quality"]

#: Radius ratios below this are penalised (four times their shortfall) in a vertex's score.
SOFT_FLOOR = 0.6

_ANGLES = 12
_RADII = (0.04, 0.12, 0.3)


class OptimizeResult(NamedTuple):
    """What :func:`optimize_quality` made.

    Attributes
    ----------
    vertices : (p, 3) float64
    faces : (m, 3) int64
    moves : int
        Vertex moves made.
    flips : int
    """

    vertices: np.ndarray
    faces: np.ndarray
    moves: int
    flips: int


def _triangle_rr(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Radius ratio of triangles given by their corners ((..., 3) float64 each), (...) float64."""
    la = np.linalg.norm(b - c, axis=-1)
    lb = np.linalg.norm(c - a, axis=-1)
    lc = np.linalg.norm(a - b, axis=-1)
    num = np.clip(lb + lc - la, 0.0, None) * np.clip(lc + la - lb, 0.0, None) * np.clip(la + lb - lc, 0.0, None)
    den = la * lb * lc
    with np.errstate(divide="ignore", invalid="ignore"):
        rr = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return np.clip(rr, 0.0, 1.0)


def _score(rr: np.ndarray) -> np.ndarray:
    return rr + 4.0 * np.minimum(rr - SOFT_FLOOR, 0.0)


def _vertex_normals(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    p = x.shape[0]
    cross = np.repeat(face_cross(x, f), 3, axis=0)
    vn = np.stack([np.bincount(f.ravel(), weights=cross[:, k], minlength=p) for k in range(3)], axis=1)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)


class _Cover(NamedTuple):
    """The guard points' closest triangles, (q,) int64, and distances, (q,) float64, to a mesh."""

    triangle: np.ndarray
    distance: np.ndarray


def _cover(x: np.ndarray, f: np.ndarray, points: np.ndarray) -> _Cover:
    close = SurfaceProjector(x, f, k=6).closest(points)
    return _Cover(close.triangle, np.linalg.norm(close.point - points, axis=1))


def largest_gap(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> float:
    """Largest distance of points ((q, 3) float64) to a mesh, as :func:`optimize_quality`'s guard measures it."""
    return float(_cover(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64),
                        np.asarray(points, dtype=np.float64)).distance.max())


def _covered_flips(x: np.ndarray, f: np.ndarray, vertex_normals: np.ndarray | None, points: np.ndarray | None,
                   bound: float) -> tuple[np.ndarray, int, _Cover | None]:
    """Quality flips (:func:`~fiedler.core.dual.cleanup.improve_by_flips`), none at all where they uncover a point.

    Returns the faces, the flips made and the guard points' cover of the mesh (None without points).
    """
    g, n = improve_by_flips(x, f, max_passes=8, vertex_normals=vertex_normals)
    if points is None or not np.isfinite(bound):
        return g, n, None
    cover = _cover(x, g, points)
    if n and cover.distance.max() > bound:
        return f, 0, _cover(x, f, points)
    return g, n, cover


def _keeps_covered(x: np.ndarray, f: np.ndarray, proj: np.ndarray, points: np.ndarray, cover: _Cover,
                   bound: float) -> np.ndarray:
    """Which candidates ((p, k, 3) float64) keep the points within ``bound`` of their triangle, (p, k) bool.

    Every point beyond a quarter of ``bound`` from the mesh is paired with the corners of its
    closest triangle; candidate ``k`` of a corner fails if the point ends farther than
    ``bound`` from every triangle of that corner with the corner moved there (the point's own
    triangle among them: an upper bound on its new distance, since the movers share no triangle).
    """
    p, k = proj.shape[:2]
    ok = np.ones((p, k), dtype=bool)
    d = cover.distance
    # a corner moved by s moves every point of its triangles by at most s: only points within
    # the largest step of a corner from the bound can leave it
    reach = np.linalg.norm(proj - x[:, None, :], axis=2).max(axis=1)
    pair_v = f[cover.triangle].ravel()
    pair_q = np.repeat(np.arange(points.shape[0]), 3)
    keep = d[pair_q] + reach[pair_v] > bound
    if not keep.any():
        return ok
    pair_v, pair_q = pair_v[keep], pair_q[keep]
    q = points
    corner_v = f.ravel()
    order = np.argsort(corner_v, kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(corner_v, minlength=p))])
    count = ptr[pair_v + 1] - ptr[pair_v]
    rep = np.repeat(np.arange(pair_v.size), count)
    within = np.arange(rep.size) - np.repeat(np.cumsum(count) - count, count)
    corner = order[ptr[pair_v][rep] + within]
    tri, slot = corner // 3, corner % 3
    b = x[f[tri, (slot + 1) % 3]]
    c = x[f[tri, (slot + 2) % 3]]
    qq = q[pair_q[rep]]
    near = np.empty((rep.size, k))
    for j in range(k):
        a = proj[pair_v[rep], j]
        cp = closest_points_on_triangles(qq, a, b, c)
        near[:, j] = np.einsum("ij,ij->i", cp - qq, cp - qq)
    best = np.full((pair_v.size, k), np.inf)
    np.minimum.at(best, rep, near)
    far = best > bound * bound
    np.logical_and.at(ok, pair_v, ~far)
    return ok


def optimize_quality(vertices: np.ndarray, faces: np.ndarray, project: Callable[[np.ndarray], np.ndarray],
                     project_boundary: Callable[[np.ndarray], np.ndarray], on_boundary: np.ndarray,
                     guard_points: np.ndarray | None = None, bound: float | None = None,
                     vertex_normals: np.ndarray | None = None, sweeps: int = 40) -> OptimizeResult:
    """Move vertices on the surface to raise their triangles' radius ratios.

    Parameters
    ----------
    vertices : (p, 3) float64
        On the surface.
    faces : (m, 3) int64
        An oriented manifold mesh.
    project : callable
        (q, 3) float64 points to their closest points on the surface, (q, 3) float64.
    project_boundary : callable
        The same onto the surface's boundary curves.
    on_boundary : (p,) bool
        The mesh's boundary vertices (they move along the boundary only).
    guard_points : (q, 3) float64, optional
        Points of the input (e.g. its vertices) that must stay within ``bound`` of the mesh:
        a candidate is refused if a point whose closest triangle has the vertex as a corner
        would end farther than that from the moved triangles.
    bound : float, optional
        Default: the guard points' largest distance to the mesh as given (the input is never
        less covered than before).
    vertex_normals : (p, 3) float64, optional
        Reference normals for the flips (:func:`~fiedler.core.dual.cleanup.improve_by_flips`).
    sweeps : int
        Rounds of flips and moves.

    Returns
    -------
    OptimizeResult
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.array(faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    on_bnd = np.asarray(on_boundary, dtype=bool)
    moves = flips = 0
    if guard_points is not None:
        guard_points = np.asarray(guard_points, dtype=np.float64)
        if bound is None:
            bound = float(_cover(x, f, guard_points).distance.max())
    else:
        bound = np.inf
    theta = np.arange(_ANGLES) * (2.0 * np.pi / _ANGLES)
    ring = np.concatenate([[(0.0, 0.0)], [(r * np.cos(t), r * np.sin(t)) for r in _RADII for t in theta]])
    for _sweep in range(int(sweeps)):
        f, n, cover = _covered_flips(x, f, vertex_normals, guard_points, bound)
        flips += n
        vn = _vertex_normals(x, f)
        # corners: vertex, the other two corners in order
        cv = f.ravel()
        co1 = f[:, [1, 2, 0]].ravel()
        co2 = f[:, [2, 0, 1]].ravel()
        cface = np.repeat(np.arange(f.shape[0]), 3)
        e_len = np.linalg.norm(x[co1] - x[cv], axis=1)
        h = np.bincount(cv, weights=e_len, minlength=p) / np.maximum(np.bincount(cv, minlength=p), 1)
        # candidates: tangent ring, projected; boundary vertices along their boundary
        t1 = np.cross(vn, np.where(np.abs(vn[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
        t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
        t2 = np.cross(vn, t1)
        k = ring.shape[0]
        cand = (x[:, None, :] + h[:, None, None] * (ring[None, :, :1] * t1[:, None, :]
                                                     + ring[None, :, 1:] * t2[:, None, :]))
        flat = cand.reshape(-1, 3)
        proj = project(flat).reshape(p, k, 3)
        if on_bnd.any():
            b = np.flatnonzero(on_bnd)
            proj[b] = project_boundary(cand[b].reshape(-1, 3)).reshape(b.size, k, 3)
        proj[:, 0] = x
        old_n = face_normals(x, f)
        rr_c = _triangle_rr(proj[cv], x[co1][:, None, :], x[co2][:, None, :])  # (3m, k)
        nrm = np.cross(x[co1][:, None, :] - proj[cv], x[co2][:, None, :] - proj[cv])
        nn = np.linalg.norm(nrm, axis=2)
        fold = (np.einsum("ijk,ik->ij", nrm, old_n[cface]) < 0.5 * nn) | (rr_c < 1e-3)
        score = np.zeros((p, k))
        np.add.at(score, cv, _score(rr_c))
        worst = np.full((p, k), np.inf)
        np.minimum.at(worst, cv, rr_c)
        bad = np.zeros((p, k), dtype=bool)
        np.logical_or.at(bad, cv, fold)
        floor = np.minimum(worst[:, :1], 0.5)
        ok = ~bad & (worst >= floor - 1e-12)
        ok[:, 0] = True
        score = np.where(ok, score, -np.inf)
        rows = np.arange(p)
        for _check in range(6):
            best = np.argmax(score, axis=1)
            mover = (best > 0) & (score[rows, best] - score[:, 0] > 1e-9)
            if cover is None or not mover.any():
                break
            chosen = np.where(mover[:, None], proj[rows, best], x)
            failed = mover & ~_keeps_covered(x, f, chosen[:, None, :], guard_points, cover, bound)[:, 0]
            if not failed.any():
                break
            score[failed, best[failed]] = -np.inf
        else:
            mover &= ~failed
        if not mover.any():
            break
        gain = np.where(mover, score[rows, best] - score[:, 0], -np.inf)
        # a maximal set of movers that share no triangle, the best gains first
        pick = np.zeros(p, dtype=bool)
        free = mover.copy()
        while free.any():
            g = np.where(free, gain, -np.inf)
            top = np.full(f.shape[0], -np.inf)
            np.maximum.at(top, cface, g[cv])
            ring_top = np.full(p, -np.inf)
            np.maximum.at(ring_top, cv, top[cface])
            new = free & (g >= ring_top)
            # ties: the lowest index of each triangle
            first = np.full(f.shape[0], p)
            np.minimum.at(first, cface, np.where(new[cv], cv, p))
            alone = np.ones(p, dtype=bool)
            np.logical_and.at(alone, cv, (first[cface] == cv) | ~new[cv])
            new &= alone
            if not new.any():
                break
            pick |= new
            touched = np.zeros(f.shape[0], dtype=bool)
            np.logical_or.at(touched, cface, new[cv])
            blocked = np.zeros(p, dtype=bool)
            np.logical_or.at(blocked, cv, touched[cface])
            free &= ~blocked
        y = x.copy()
        y[pick] = proj[pick, best[pick]]
        moves += int(np.count_nonzero(pick))
        x = y
    f, n, _ = _covered_flips(x, f, vertex_normals, guard_points, bound)
    flips += n
    return OptimizeResult(x, f, moves, flips)
