"""Vertex moves on the input surface that raise the radius ratios directly: the last step of a uniform mesh.

The relaxation (:mod:`fiedler.core.dual.surface`) moves every vertex towards a centre, a proxy
for quality that leaves the coarsest meshes (a few vertices per handle or boundary loop) short
of equilateral. :func:`optimize_quality` instead tries, for every vertex, points of the input
surface around it (a ring of tangent steps, projected back onto the input; along the boundary
for boundary vertices) and takes the one whose triangles have the highest sum of radius
ratios, with a penalty below :data:`SOFT_FLOOR`, that lowers none of them below ``min(0.5,
their worst)`` and folds none; vertices that share no triangle move together (the best gain of
their one-ring), so the score of the mesh never decreases. Flips between sweeps keep the
connectivity Delaunay-like; a guard refuses moves that would leave an input point farther from
the mesh than the bound. :func:`improve_cover` uses the same candidates the other way round:
the corners nearest the input points farthest from the mesh move towards them, within a budget
of radius ratio.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from fiedler.core.dual.cleanup import improve_by_flips
from fiedler.core.dual.surface import SurfaceProjector
from fiedler.core.mesh.arrays import any_of_three, rows_differ, run_ranks
from fiedler.core.mesh.geometry import (
    closest_points_on_triangles,
    cross3,
    distances3,
    face_normals,
    radius_ratio,
    radius_ratio_of_sides,
    row_norms,
    vertex_normals,
)

__all__ = ["SOFT_FLOOR", "OptimizeResult", "largest_gap", "optimize_quality", "improve_cover"]

#: Radius ratios below this are penalised (four times their shortfall) in a vertex's score.
SOFT_FLOOR = 0.6

#: A guard point whose triangle changed is searched again on the mesh only where its distance to
#: that triangle (an upper bound) is above this fraction of the guard's bound.
SEARCH_ABOVE = 0.5

#: The coverage step screens each candidate on this many of a corner's points (those that can end
#: farthest), then confirms the best on all of them, at most ``COVER_CHECKS`` candidates a corner.
COVER_SCREEN = 24
COVER_CHECKS = 4
#: ... of the candidates that keep the quality, only the ones stepping most towards the corner's farthest point.
COVER_DIRECTIONS = 8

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
    bound : float
        The guard's bound (the guard points' largest distance to the input mesh where none was
        given; inf without guard points).
    """

    vertices: np.ndarray
    faces: np.ndarray
    moves: int
    flips: int
    bound: float = float("inf")


def _score(rr: np.ndarray) -> np.ndarray:
    return rr + 4.0 * np.minimum(rr - SOFT_FLOOR, 0.0)


class _Cover(NamedTuple):
    """The guard points' closest triangles, (q,) int64, distances, (q,) float64, and the barycentric
    weights of their closest points in those triangles, (q, 3) float64."""

    triangle: np.ndarray
    distance: np.ndarray
    weights: np.ndarray


def _weights(x: np.ndarray, tri: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Barycentric weights, (q, 3), of points on triangles ``tri`` ((q, 3) corner indices)."""
    a, b, c = x[tri[:, 0]], x[tri[:, 1]], x[tri[:, 2]]
    n = cross3(b - a, c - a)
    nn = np.maximum(np.einsum("ij,ij->i", n, n), 1e-300)
    wa = np.einsum("ij,ij->i", cross3(c - b, point - b), n) / nn
    wb = np.einsum("ij,ij->i", cross3(a - c, point - c), n) / nn
    return np.clip(np.stack([wa, wb, 1.0 - wa - wb], axis=1), 0.0, 1.0)


def _cover(x: np.ndarray, f: np.ndarray, points: np.ndarray) -> _Cover:
    close = SurfaceProjector(x, f, k=6).closest(points)
    return _Cover(close.triangle, row_norms(close.point - points),
                  _weights(x, f[close.triangle], close.point))


def largest_gap(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> float:
    """Largest distance of points ((q, 3) float64) to a mesh, as :func:`optimize_quality`'s guard measures it."""
    return float(_cover(np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64),
                        np.asarray(points, dtype=np.float64)).distance.max())


def _refresh_cover(x: np.ndarray, f: np.ndarray, points: np.ndarray, cover: _Cover, stale: np.ndarray,
                   beyond: float = np.inf, search_above: float = 0.0) -> _Cover:
    """``cover`` updated where its triangles are ``stale`` ((m,) bool: moved or flipped), locally.

    A point whose triangle did not change keeps it and its exact distance to it. A point whose
    triangle changed is measured again on that triangle (one closest point, no search): the
    exact distance to a triangle of the mesh, so an upper bound of its distance to the mesh,
    and a guard on it stays safe. Only the points whose bound is above ``search_above`` (the
    ones a guard or the largest gap can see) are searched again on the mesh, and the points
    farther than ``beyond`` too (a moved triangle may now be nearer); ``search_above`` 0
    searches every changed point.
    """
    changed = stale[cover.triangle]
    if not changed.any() and not np.isfinite(beyond):
        return cover
    tri, dist, w = cover.triangle, cover.distance.copy(), cover.weights
    if search_above > 0.0 and changed.any():
        idx = np.flatnonzero(changed)
        corners = f[tri[idx]]
        cp = closest_points_on_triangles(points[idx], x[corners[:, 0]], x[corners[:, 1]], x[corners[:, 2]])
        dist[idx] = row_norms(cp - points[idx])
        w = w.copy()
        w[idx] = _weights(x, corners, cp)
        search = np.flatnonzero((changed & (dist > search_above)) | (dist > beyond))
    else:
        search = np.flatnonzero(changed | (cover.distance > beyond))
    if search.size == 0:
        return _Cover(tri, dist, w)
    if search.size > points.shape[0] // 2:
        return _cover(x, f, points)
    close = SurfaceProjector(x, f, k=6).closest(points[search])
    tri, w = tri.copy(), w.copy() if w is cover.weights else w
    tri[search] = close.triangle
    dist[search] = row_norms(close.point - points[search])
    w[search] = _weights(x, f[close.triangle], close.point)
    return _Cover(tri, dist, w)


def _covered_flips(x: np.ndarray, f: np.ndarray, vertex_normals: np.ndarray | None, points: np.ndarray | None,
                   bound: float, cover: _Cover | None = None) -> tuple[np.ndarray, int, _Cover | None]:
    """Quality flips (:func:`~fiedler.core.dual.cleanup.improve_by_flips`), none at all where they uncover a point.

    ``cover``, the guard points' cover of ``(x, f)`` if known, is updated where the flips
    changed triangles instead of searched again. Returns the faces, the flips made and the
    guard points' cover of the mesh (None without points).
    """
    g, n = improve_by_flips(x, f, max_passes=8, vertex_normals=vertex_normals)
    if points is None or not np.isfinite(bound):
        return g, n, None
    if cover is None:
        cover = _cover(x, f, points)
    if not n:
        return g, n, cover
    new = _refresh_cover(x, g, points, cover, rows_differ(g, f), search_above=SEARCH_ABOVE * bound)
    if new.distance.max() > bound:
        return f, 0, cover
    return g, n, new


def _pair_distances(x: np.ndarray, f: np.ndarray, cr: _Corners, proj: np.ndarray, points: np.ndarray, cover: _Cover,
                    threshold: float, only: np.ndarray | None = None, top: int = 0) -> np.ndarray:
    """Largest squared distance of a corner's points to its moved triangles, per candidate, (p, k) float64.

    Every point is paired with the corners of its closest triangle; for candidate ``k`` of a
    corner, a point's new distance is bounded by its distance to the corner's triangles with
    the corner moved there (its own triangle among them: an upper bound, since the movers share
    no triangle). Only points that can end beyond ``threshold`` are paired (a corner moved by
    ``s`` moves a point's closest point on its triangle by its barycentric weight ``w`` times
    ``s``, so its distance grows by at most ``w s``); ``-inf`` where a corner has none.
    With ``only`` ((p,) bool) only those corners are paired (the other rows are ``-inf``); with
    ``top`` > 0 each corner keeps only its ``top`` points that can end farthest (``d + w s``):
    a screen whose values are at most the full ones.
    """
    p, k = proj.shape[:2]
    out = np.full((p, k), -np.inf)
    d = cover.distance
    reach = distances3(proj, x[:, None, :]).max(axis=1)
    pair_v = f[cover.triangle].ravel()
    pair_q = np.repeat(np.arange(points.shape[0]), 3)
    can = d[pair_q] + cover.weights.ravel() * reach[pair_v]
    keep = can > threshold
    if only is not None:
        keep &= np.asarray(only, dtype=bool)[pair_v]
    if not keep.any():
        return out
    pair_v, pair_q, can = pair_v[keep], pair_q[keep], can[keep]
    if top > 0:
        order = np.lexsort((pair_q, -can, pair_v))  # per corner, the farthest first (ties: the lower point)
        pair_v, pair_q = pair_v[order], pair_q[order]
        rank = run_ranks(pair_v)
        pair_v, pair_q = pair_v[rank < top], pair_q[rank < top]
    order, ptr = cr.by_vertex, cr.ptr
    count = ptr[pair_v + 1] - ptr[pair_v]
    rep = np.repeat(np.arange(pair_v.size), count)
    within = np.arange(rep.size) - np.repeat(np.cumsum(count) - count, count)
    corner = order[ptr[pair_v][rep] + within]
    tri, slot = corner // 3, corner % 3
    b = x[f[tri, (slot + 1) % 3]]
    c = x[f[tri, (slot + 2) % 3]]
    qq = points[pair_q[rep]]
    near = np.empty((rep.size, k))
    for j in range(k):
        cp = closest_points_on_triangles(qq, proj[pair_v[rep], j], b, c)
        near[:, j] = np.einsum("ij,ij->i", cp - qq, cp - qq)
    best = np.full((pair_v.size, k), np.inf)
    np.minimum.at(best, rep, near)
    np.maximum.at(out, pair_v, best)
    return out


class _Corners(NamedTuple):
    """Every corner of a mesh: its vertex, the next two corners' vertices and its triangle, (3m,) int64 each;
    the corners in the order of their vertices (stable), (3m,) int64, and where each vertex's begin, (p + 1,) int64."""

    v: np.ndarray
    next1: np.ndarray
    next2: np.ndarray
    face: np.ndarray
    by_vertex: np.ndarray
    ptr: np.ndarray


def _corners(f: np.ndarray, p: int) -> _Corners:
    v = f.ravel()
    return _Corners(v, f[:, [1, 2, 0]].ravel(), f[:, [2, 0, 1]].ravel(), np.repeat(np.arange(f.shape[0]), 3),
                    np.argsort(v, kind="stable"), np.concatenate([[0], np.cumsum(np.bincount(v, minlength=p))]))


def _ring_offsets() -> np.ndarray:
    """The candidate steps in the tangent plane, in local edge lengths: (k, 2) float64, the first (0, 0)."""
    theta = np.arange(_ANGLES) * (2.0 * np.pi / _ANGLES)
    return np.concatenate([[(0.0, 0.0)], [(r * np.cos(t), r * np.sin(t)) for r in _RADII for t in theta]])


def _tangent_steps(x: np.ndarray, f: np.ndarray, cr: _Corners, only: np.ndarray | None = None) -> np.ndarray:
    """The candidate steps of every vertex in its tangent plane, not projected, (p, k, 3) float64.

    With ``only`` ((p,) bool), the other vertices' steps are all their own place.
    """
    p = x.shape[0]
    vn = vertex_normals(x, f)
    # the mean edge length of the vertices asked for: their corners only (each one's in the same order)
    c = slice(None) if only is None else np.flatnonzero(np.asarray(only, dtype=bool)[cr.v])
    e_len = row_norms(x[cr.next1[c]] - x[cr.v[c]])
    h = np.bincount(cr.v[c], weights=e_len, minlength=p) / np.maximum(np.bincount(cr.v[c], minlength=p), 1)
    ring = _ring_offsets()
    out = np.repeat(x[:, None, :], ring.shape[0], axis=1)
    rows = np.arange(p) if only is None else np.flatnonzero(only)
    n = vn[rows]
    t1 = cross3(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    t1 /= np.maximum(row_norms(t1)[:, None], 1e-300)
    t2 = cross3(n, t1)
    out[rows] = x[rows, None, :] + h[rows, None, None] * (ring[None, :, :1] * t1[:, None, :]
                                                          + ring[None, :, 1:] * t2[:, None, :])
    return out


def _candidates(x: np.ndarray, f: np.ndarray, cr: _Corners, project: Callable[[np.ndarray], np.ndarray],
                project_boundary: Callable[[np.ndarray], np.ndarray], on_bnd: np.ndarray,
                only: np.ndarray | None = None) -> np.ndarray:
    """Candidate positions of every vertex, (p, k, 3) float64: tangent steps projected, the first its own place.

    With ``only`` ((p,) bool), the other vertices' candidates are all their own place.
    """
    p = x.shape[0]
    sel = np.ones(p, dtype=bool) if only is None else np.asarray(only, dtype=bool)
    proj = _tangent_steps(x, f, cr, sel)
    k = proj.shape[1]
    inner = np.flatnonzero(sel & ~on_bnd)
    if inner.size:
        proj[inner] = project(proj[inner].reshape(-1, 3)).reshape(inner.size, k, 3)
    b = np.flatnonzero(sel & on_bnd)
    if b.size:
        proj[b] = project_boundary(proj[b].reshape(-1, 3)).reshape(b.size, k, 3)
    proj[:, 0] = x
    return proj


def _screened_candidates(x: np.ndarray, f: np.ndarray, cr: _Corners, project: Callable[[np.ndarray], np.ndarray],
                         project_boundary: Callable[[np.ndarray], np.ndarray], on_bnd: np.ndarray,
                         only: np.ndarray, keep: int) -> np.ndarray:
    """The ``keep`` most promising candidates of every vertex, projected, (p, keep + 1, 3) float64, the first its place.

    The screen: the one-ring scores (:func:`_rings`) of the tangent steps *before* projection
    (the boundary vertices' after their projection onto the boundary, few); only the
    ``keep`` best that fold nothing are projected onto the input (rows of vertices outside
    ``only`` are their own place).
    """
    sel = np.asarray(only, dtype=bool)
    cand = _tangent_steps(x, f, cr, sel)
    b = np.flatnonzero(sel & on_bnd)
    if b.size:
        cand[b] = project_boundary(cand[b].reshape(-1, 3)).reshape(b.size, cand.shape[1], 3)
    cand[:, 0] = x
    rings = _rings(x, f, cr, cand, sel)
    rows = np.flatnonzero(sel)
    score = np.where(rings.ok[rows], rings.score[rows], -np.inf)
    score[:, 0] = np.inf  # the own place first, always kept
    order = np.argsort(-score, axis=1, kind="stable")[:, :keep + 1]
    out = np.repeat(x[:, None, :], keep + 1, axis=1)
    out[rows] = cand[rows[:, None], order]
    inner = np.flatnonzero(sel & ~on_bnd)
    if inner.size:
        out[inner, 1:] = project(out[inner, 1:].reshape(-1, 3)).reshape(inner.size, keep, 3)
    out[:, 0] = x
    return out


class _Rings(NamedTuple):
    """Per vertex and candidate, (p, k) each: its triangles' radius ratios summed, penalised, worst; folds."""

    total: np.ndarray
    score: np.ndarray
    worst: np.ndarray
    ok: np.ndarray


def _rings(x: np.ndarray, f: np.ndarray, cr: _Corners, proj: np.ndarray, only: np.ndarray | None = None) -> _Rings:
    """One-ring quality of every candidate; ``ok``: folds nothing, no triangle below ``min(0.5, the worst)``.

    With ``only`` ((p,) bool), the rows of the other vertices are meaningless.
    """
    p, k = proj.shape[:2]
    c = np.arange(cr.v.size) if only is None else np.flatnonzero(np.asarray(only, dtype=bool)[cr.v])
    cv, b, d = cr.v[c], x[cr.next1[c]], x[cr.next2[c]]
    old_n = face_normals(x, f[cr.face[c]])
    # plane by plane ((corners, k) each, contiguous): the candidate corner a, the fixed corners b, d;
    # the same numbers as triangle_radius_ratio(a, b, d) and cross3(b - a, d - a), bit for bit
    u = [b[:, i, None] - proj[cv, :, i] for i in range(3)]  # b - a
    w = [d[:, i, None] - proj[cv, :, i] for i in range(3)]  # d - a
    lb = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    lc = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    rr_c = radius_ratio_of_sides(distances3(d, b)[:, None], lb, lc)  # (corners, k)
    nrm = np.stack([u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]], axis=-1)
    fold = (np.einsum("ijk,ik->ij", nrm, old_n) < 0.5 * row_norms(nrm)) | (rr_c < 1e-3)
    sc = _score(rr_c)
    total = np.zeros((p, k))
    score = np.zeros((p, k))
    worst = np.full((p, k), np.inf)
    bad = np.zeros((p, k), dtype=bool)
    # each vertex's corners summed one rank at a time, in their order: the sums np.add.at would
    # make, bit for bit, without its per-element cost
    order = np.argsort(cv, kind="stable")
    rank = run_ranks(cv[order])
    for j in range(int(rank.max(initial=-1)) + 1):
        pos = order[rank == j]
        rows = cv[pos]
        total[rows] += rr_c[pos]
        score[rows] += sc[pos]
        worst[rows] = np.minimum(worst[rows], rr_c[pos])
        bad[rows] |= fold[pos]
    ok = ~bad & (worst >= np.minimum(worst[:, :1], 0.5) - 1e-12)
    ok[:, 0] = True
    return _Rings(total, score, worst, ok)


def _independent(mover: np.ndarray, gain: np.ndarray, f: np.ndarray, cr: _Corners) -> np.ndarray:
    """A maximal set of movers ((p,) bool) that share no triangle, the best ``gain`` first, (p,) bool."""
    p = mover.size
    pick = np.zeros(p, dtype=bool)
    free = mover.copy()
    # only the triangles of movers can matter: every corner of a free vertex is among theirs
    c = (3 * np.flatnonzero(any_of_three(mover[f]))[:, None] + np.arange(3)).ravel()
    cv, cf = cr.v[c], cr.face[c]
    while free.any():
        g = np.where(free, gain, -np.inf)
        top = np.full(f.shape[0], -np.inf)
        np.maximum.at(top, cf, g[cv])
        ring_top = np.full(p, -np.inf)
        np.maximum.at(ring_top, cv, top[cf])
        new = free & (g >= ring_top)
        first = np.full(f.shape[0], p)  # ties: the lowest index of each triangle
        np.minimum.at(first, cf, np.where(new[cv], cv, p))
        alone = np.ones(p, dtype=bool)
        np.logical_and.at(alone, cv, (first[cf] == cv) | ~new[cv])
        new &= alone
        if not new.any():
            break
        pick |= new
        touched = np.zeros(f.shape[0], dtype=bool)
        np.logical_or.at(touched, cf, new[cv])
        blocked = np.zeros(p, dtype=bool)
        np.logical_or.at(blocked, cv, touched[cf])
        free &= ~blocked
    return pick


def optimize_quality(vertices: np.ndarray, faces: np.ndarray, project: Callable[[np.ndarray], np.ndarray],
                     project_boundary: Callable[[np.ndarray], np.ndarray], on_boundary: np.ndarray,
                     guard_points: np.ndarray | None = None, bound: float | None = None,
                     vertex_normals: np.ndarray | None = None, sweeps: int = 40,
                     active: np.ndarray | None = None, screen: int = 0, tail: float = 0.0) -> OptimizeResult:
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
    active : (p,) bool, optional
        Only these vertices move (default: all).
    screen : int
        0: every candidate is projected onto the surface and scored. n > 0: the candidates
        are screened by their score before projection and only the ``n`` best of each vertex
        are projected and scored (:func:`_screened_candidates`).
    tail : float
        Stop after a sweep that raised the mean score of the triangles (radius ratio, penalised
        below :data:`SOFT_FLOOR`) by less than this (0: run every sweep that moves).

    Returns
    -------
    OptimizeResult
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.array(faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    on_bnd = np.asarray(on_boundary, dtype=bool)
    moves = flips = 0
    cover = None
    if guard_points is not None:
        guard_points = np.asarray(guard_points, dtype=np.float64)
        cover = _cover(x, f, guard_points)
        if bound is None:
            bound = float(cover.distance.max())
    else:
        bound = np.inf
    act = np.ones(p, dtype=bool) if active is None else np.asarray(active, dtype=bool)
    dirty = act.copy()  # vertices whose one-ring changed since their candidates were last scored
    for _sweep in range(int(sweeps)):
        g, n, cover = _covered_flips(x, f, vertex_normals, guard_points, bound, cover)
        if n:
            dirty[g[rows_differ(g, f)].ravel()] = True
        f = g
        flips += n
        dirty &= act
        if not dirty.any():
            break
        cr = _corners(f, p)
        # a vertex whose one-ring did not change since the last sweep has the same candidates and
        # scores as then, when it did not move: only the changed ones are scored again
        proj = (_screened_candidates(x, f, cr, project, project_boundary, on_bnd, dirty, screen) if screen
                else _candidates(x, f, cr, project, project_boundary, on_bnd, dirty))
        rings = _rings(x, f, cr, proj, dirty)
        score = np.where(rings.ok, rings.score, -np.inf)
        score[~dirty, 1:] = -np.inf
        rows = np.arange(p)
        passed = np.zeros(p, dtype=bool)  # a mover's guard does not depend on the other movers' choices
        for _check in range(6):
            best = np.argmax(score, axis=1)
            mover = (best > 0) & (score[rows, best] - score[:, 0] > 1e-9)
            if cover is None or not mover.any():
                break
            todo = mover & ~passed  # only the movers whose best candidate changed are measured again
            chosen = np.where(todo[:, None], proj[rows, best], x)
            reach = _pair_distances(x, f, cr, chosen[:, None, :], guard_points, cover, bound)[:, 0]
            failed = todo & (reach > bound * bound)
            passed |= todo & ~failed
            if not failed.any():
                break
            score[failed, best[failed]] = -np.inf
        else:
            mover &= ~failed
        if not mover.any():
            break
        gains = np.where(mover, score[rows, best] - score[:, 0], -np.inf)
        pick = _independent(mover, gains, f, cr)
        x = x.copy()
        x[pick] = proj[pick, best[pick]]
        moves += int(np.count_nonzero(pick))
        if float(gains[pick].sum()) < tail * f.shape[0]:
            break  # the sweep raised the mean score by less than ``tail``: the rest cannot pay
        touched = any_of_three(pick[f])
        dirty[:] = False
        dirty[f[touched].ravel()] = True
        dirty |= mover & ~pick  # movers left out by a neighbour's move try again
        if cover is not None:
            cover = _refresh_cover(x, f, guard_points, cover, touched, search_above=SEARCH_ABOVE * bound)
    f, n, _ = _covered_flips(x, f, vertex_normals, guard_points, bound, cover)
    flips += n
    return OptimizeResult(x, f, moves, flips, float(bound))


def improve_cover(vertices: np.ndarray, faces: np.ndarray, project: Callable[[np.ndarray], np.ndarray],
                  project_boundary: Callable[[np.ndarray], np.ndarray], on_boundary: np.ndarray,
                  points: np.ndarray, target: tuple[float, float] = (0.95, 0.5), band: float = 0.9,
                  sweeps: int = 15, screen: int = COVER_SCREEN, directions: int = COVER_DIRECTIONS) -> OptimizeResult:
    """Move the corners nearest the input points farthest from the mesh towards them, keeping the quality.

    Each sweep takes the points ((q, 3) float64) farther from the mesh than ``band`` times the
    farthest, and lets every corner of their closest triangles try the candidates of
    :func:`optimize_quality`; a corner takes the one that most lowers the largest distance of
    its points to its triangles, if that lowers it, leaves none of them farther than the
    farthest point was, folds no triangle, lowers none below ``min(target[1], its worst)``
    and keeps the mean radius ratio of the mesh at ``target[0]`` or above (the movers with the
    largest gains first; vertices that share no triangle move together). The faces do not change.

    Parameters
    ----------
    vertices : (p, 3) float64
    faces : (m, 3) int64
    project, project_boundary : callable
        As for :func:`optimize_quality`.
    on_boundary : (p,) bool
    points : (q, 3) float64
    target : (float, float)
        The radius-ratio mean and smallest the mesh keeps (it should meet them on entry).
    band : float
    sweeps : int
    screen : int
        Every candidate is first judged on the corner's ``screen`` points that can end farthest,
        then only the best on all of them (0: every candidate on all of them).
    directions : int
        Only this many of a corner's candidates that keep the quality are judged, those that step
        most towards its farthest point (0: all).

    Returns
    -------
    OptimizeResult
        ``flips`` is 0.
    """
    x = np.array(vertices, dtype=np.float64, copy=True)
    f = np.asarray(faces, dtype=np.int64)
    pts = np.asarray(points, dtype=np.float64)
    p = x.shape[0]
    on_bnd = np.asarray(on_boundary, dtype=bool)
    rr = radius_ratio(x, f)
    slack = float(rr.sum()) - float(target[0]) * f.shape[0]
    moves = 0
    cover = None
    cr = _corners(f, p)  # the faces do not change
    for _sweep in range(int(sweeps)):
        if slack <= 0:
            break
        cover = _cover(x, f, pts) if cover is None else cover
        gap = float(cover.distance.max())
        mover = np.zeros(p, dtype=bool)
        mover[f[cover.triangle[cover.distance > band * gap]].ravel()] = True
        proj = _candidates(x, f, cr, project, project_boundary, on_bnd, mover)
        rings = _rings(x, f, cr, proj, mover)
        rows = np.arange(p)
        # screen 1: of the candidates that keep the quality, the ``directions`` that step most
        # towards the corner's farthest point; screen 2: each judged on the corner's ``screen``
        # points that can end farthest; confirm: the best judged on all of them, the next where that fails
        fair = (rings.ok & (rings.worst >= np.minimum(rings.worst[:, :1], target[1]) - 1e-12) & mover[:, None])
        fair[:, 0] = False
        pv, pq = f[cover.triangle].ravel(), np.repeat(np.arange(pts.shape[0]), 3)
        on = mover[pv]
        pv, pq = pv[on], pq[on]
        last = np.lexsort((pq, cover.distance[pq], pv))
        pv, pq = pv[last], pq[last]
        end = np.flatnonzero(np.r_[pv[1:] != pv[:-1], True])
        far_point = x.copy()
        far_point[pv[end]] = pts[pq[end]]
        # only the movers' rows: the others have no fair candidate and keep their own place
        m = np.flatnonzero(mover)
        toward = np.einsum("pkj,pj->pk", proj[m] - x[m, None, :], far_point[m] - x[m])
        width = min(directions, proj.shape[1]) if directions else proj.shape[1]
        cols = np.tile(np.r_[0, np.arange(width)], (p, 1))
        cols[m, 1:] = np.argsort(-np.where(fair[m], toward, -np.inf), axis=1, kind="stable")[:, :width]
        proj, fair = proj[rows[:, None], cols], fair[rows[:, None], cols]
        near = np.sqrt(np.maximum(_pair_distances(x, f, cr, proj, pts, cover, band * gap, mover, screen), 0.0))
        gain = near[:, :1] - near
        valid = fair & (near <= gap) & (gain > 1e-9 * gap)
        valid[:, 0] = False
        gain = np.where(valid, gain, -np.inf)
        far0 = np.full(p, -np.inf)  # a corner's farthest point now (its own triangle's distance)
        np.maximum.at(far0, f[cover.triangle].ravel(), np.repeat(cover.distance, 3))
        best_gain = np.full(p, -np.inf)
        best = np.zeros(p, dtype=np.int64)
        todo = mover.copy()
        for _check in range(COVER_CHECKS):
            pick_j = np.argmax(gain, axis=1)
            todo &= np.isfinite(gain[rows, pick_j])
            if not todo.any():
                break
            full = np.sqrt(np.maximum(_pair_distances(x, f, cr, proj[rows, pick_j][:, None, :], pts, cover, band * gap,
                                                      todo)[:, 0], 0.0))
            ok = todo & (full <= gap) & (far0 - full > 1e-9 * gap)
            best[ok], best_gain[ok] = pick_j[ok], (far0 - full)[ok]
            todo &= ~ok
            gain[todo, pick_j[todo]] = -np.inf
        can = np.isfinite(best_gain)
        if not can.any():
            break
        pick = _independent(can, np.where(can, best_gain, -np.inf), f, cr)
        idx = np.flatnonzero(pick)
        idx = idx[np.lexsort((idx, -best_gain[idx], -far0[idx]))]  # the farthest points' corners first
        cost = rings.total[idx, 0] - rings.total[idx, cols[idx, best[idx]]]
        take = idx[np.cumsum(cost) <= slack]
        if take.size == 0:
            break
        slack -= float((rings.total[take, 0] - rings.total[take, cols[take, best[take]]]).sum())
        x = x.copy()
        x[take] = proj[take, best[take]]
        moves += int(take.size)
        moved = np.zeros(p, dtype=bool)
        moved[take] = True
        cover = _refresh_cover(x, f, pts, cover, any_of_three(moved[f]), 0.5 * band * gap, 0.5 * band * gap)
    return OptimizeResult(x, f.copy(), moves, 0)
