"""Relaxation of a tree's dual mesh on the input surface: the tree seeds it, the surface keeps it.

The dual of a level (:mod:`fiedler.core.dual.uniform`) has the right size and topology but
triangles of mean radius ratio about 0.84 (0.93 after the in-patch clean-up of
:mod:`fiedler.core.dual.cleanup`). :func:`relax_dual` goes further, as an isotropic remesher
does, without changing the vertex count or the topology, in two phases:

1. Lloyd rounds on the input surface (a restricted centroidal Voronoi tessellation, what
   pyacvd computes): every input triangle goes to its nearest mesh vertex (facing its way),
   every vertex moves to the area-weighted centroid of the input triangles it got. That
   spreads the vertices by the *input's* area, so protrusions and tips, whose area the coarse
   mesh cuts off, get their vertices (the largest distance of the input to the mesh drops by
   a third to a half against smoothing alone).
2. Polish rounds: valence-improving edge flips
   (:func:`~fiedler.core.dual.cleanup.improve_by_flips`) and tangential moves of every vertex
   towards the area-weighted centre of its one-ring (``"centroid"``) or the area-weighted mean
   of its triangles' circumcentres (``"odt"``); a move that leaves an input point farther from
   the mesh than the Lloyd rounds left the farthest one is undone (``guard``), so the polish
   raises the radius ratios without giving the coverage back.

Each vertex is projected back onto the input surface after every move (its closest point; not
restricted to its own patch); moves that would fold a triangle are undone; boundary vertices
move along the boundary only. Everything is vectorised and deterministic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from fiedler.core.dual.cleanup import improve_by_flips, repair_worst, tree_normals
from fiedler.core.dual.complex import DualMesh
from fiedler.core.dual.embedding import node_moments
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.arrays import any_of_three, rows_differ
from fiedler.core.mesh.geometry import (
    ClosestPoints,
    ProximityIndex,
    cross3,
    face_areas,
    face_areas_normals,
    face_normals,
    kd_query,
    radius_ratio,
    row_norms,
    vertex_normals,
)
from fiedler.core.mesh.topology import HalfEdges, boundary_loops
from fiedler.core.tree.tree import FiedlerTree

__all__ = ["RelaxOptions", "ClosestPoints", "SurfaceSamples", "SurfaceProjector", "surface_samples",
           "BoundaryProjector", "surface_projector", "boundary_projector", "relax_dual", "distance_to_surface"]


#: The polish guard measures every watched input point every this many rounds (the others: only
#: the points beyond a quarter of the bound when last measured).
GUARD_REFRESH = 4


@dataclass(frozen=True)
class RelaxOptions:
    """Knobs of :func:`relax_dual`.

    Attributes
    ----------
    method : str
        Polish move: ``"centroid"`` (tangential area-weighted smoothing) or ``"odt"``
        (area-weighted circumcentres: the optimal-Delaunay-triangulation step).
    iterations : int
        Polish rounds of flips and moves.
    step : float
        Fraction of the way to the target moved per polish round.
    lloyd : int
        Lloyd rounds on the input surface before the polish (0: polish only), each after
        quality-improving flips.
    guard : bool
        Undo the polish moves that leave an input point farther from the mesh than the
        farthest one before the polish.
    coarse_lloyd : int
        The first this many Lloyd rounds use a quarter of the points (the rounds that move the
        vertices far need no fine sampling; the last ones place them on the fine one).
    samples_per_vertex : int
        The Lloyd rounds use about this many points of the surface per mesh vertex
        (:func:`surface_samples`: the patches of a finer tree level), at most ``max_samples``;
        the guard watches an eighth as many input vertices (every k-th one).
    max_samples : int
    valence : bool
        Each round starts with valence-improving flips (towards 6, 4 on the boundary) before
        the quality-improving ones.
    repair_below : float
        Afterwards, the vertices of triangles below this radius ratio try the points of
        their patch (:func:`~fiedler.core.dual.cleanup.repair_worst`); 0 skips it.
    snap_boundary : bool
        Project boundary vertices onto the input's boundary curves instead of its surface.
    project_k : int
        Input triangles tried per projection of a moved vertex (the proximity index's
        approximate mode: the point found lies on the input; the reported distances use the full search).
    """

    method: str = "centroid"
    iterations: int = 10
    step: float = 1.0
    lloyd: int = 15
    guard: bool = True
    coarse_lloyd: int = 10
    samples_per_vertex: int = 64
    max_samples: int = 2 ** 18
    valence: bool = True
    repair_below: float = 0.5
    snap_boundary: bool = False
    project_k: int = 4


class SurfaceSamples(NamedTuple):
    """The input surface as weighted points, for the Lloyd rounds of :func:`relax_dual`.

    Attributes
    ----------
    points : (m, 3) float64
        Area-weighted centroids of pieces of the surface (tree patches or refined triangles).
    areas : (m,) float64
    normals : (m, 3) float64
        Their unit (area-weighted mean) normals.
    vertices : (n, 3) float64
        The input's vertices (the points whose distance to the mesh the guard bounds).
    """

    points: np.ndarray
    areas: np.ndarray
    normals: np.ndarray
    vertices: np.ndarray


#: Closest points on the input surface: :class:`~fiedler.core.mesh.geometry.ProximityIndex` (kept name).
SurfaceProjector = ProximityIndex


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
        _, idx = kd_query(self._kd, q, k=self.k)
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


def surface_projector(tree: FiedlerTree) -> ProximityIndex:
    """The proximity index of a tree's input surface, built once per tree (``tree._cache``)."""
    proj = tree._cache.get("dual.projector")
    if proj is None:
        proj = tree._cache["dual.projector"] = SurfaceProjector(tree.input_vertices, tree.input_faces)
    return proj


def surface_samples(tree: FiedlerTree, n: int) -> SurfaceSamples:
    """About ``n`` points of a tree's surface with their areas, for the Lloyd rounds of :func:`relax_dual`.

    The patches of the first tree level with at least ``n`` nodes (their area-weighted
    centroids, areas and normals: points spread evenly by area), or past the deepest level
    the refined triangles (every k-th one, at most ``n``).
    """
    level = max(int(np.ceil(np.log2(max(int(n), 1)))), 0)
    if level <= tree.depth:
        key = f"dual.surface_samples.{level}"
        out = tree._cache.get(key)
        if out is None:
            moments = node_moments(tree)
            ids = np.arange(2 ** level, 2 ** (level + 1))
            ids = ids[ids < moments.shape[0]]
            ids = ids[moments[ids, 0] > 0]
            normals = tree_normals(tree)[ids]
            normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
            out = tree._cache[key] = SurfaceSamples(moments[ids, 1:] / moments[ids, :1], moments[ids, 0], normals,
                                                    tree.input_vertices)
        return out
    f = np.asarray(tree.faces, dtype=np.int64)[_stride(tree.faces.shape[0], n)]
    areas, normals = face_areas_normals(tree.vertices, f)
    return SurfaceSamples(tree.vertices[f].mean(axis=1), areas, normals, tree.input_vertices)


def _stride(n: int, cap: int) -> slice:
    """Every k-th of ``n`` items, k the smallest that keeps at most ``cap`` of them."""
    return slice(None, None, max(1, -(-int(n) // max(int(cap), 1))))


def _nearest_vertices(kd, x: np.ndarray, points: np.ndarray, guess: np.ndarray | None) -> np.ndarray:
    """The nearest of the vertices ``x`` ((p, 3), in the k-d tree ``kd``) to every point, (m,) int64.

    ``guess`` ((m,) int64, e.g. the owners of the last Lloyd round) is taken where the point
    lies strictly inside the ball of half the guess's distance to its nearest other vertex
    (every other vertex is then strictly farther: the same answer as the query, which runs
    only for the other points).
    """
    if guess is None or x.shape[0] < 2:
        return kd_query(kd, points)[1]
    half = 0.5 * kd_query(kd, x, k=2)[0][:, 1] * (1.0 - 1e-9)
    inside = row_norms(points - x[guess]) < half[guess]
    owner = guess.copy()
    rest = np.flatnonzero(~inside)
    if rest.size:
        owner[rest] = kd_query(kd, points[rest])[1]
    return owner


def _lloyd_targets(x: np.ndarray, vn: np.ndarray, points: np.ndarray, areas: np.ndarray,
                   normals: np.ndarray, k: int = 4, guess: np.ndarray | None = None,
                   weighted: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One Lloyd step on the input: the area-weighted centroid of the input points nearest each vertex, (p, 3).

    Each point goes to the nearest of its ``k`` nearest vertices whose normal (``vn``,
    (p, 3)) faces its own (``normals``), so the two sides of a thin part do not trade
    points; a vertex without points keeps its place. ``guess``: the nearest vertices of the
    last round (:func:`_nearest_vertices`); ``weighted``: ``points * areas[:, None]`` if known.
    Returns the targets and the nearest vertex of every point ((m,) int64, the next round's ``guess``).
    """
    from scipy.spatial import cKDTree

    p = x.shape[0]
    kd = cKDTree(x)
    nearest = _nearest_vertices(kd, x, points, guess)
    owner = nearest.copy()
    other = np.flatnonzero(np.einsum("ij,ij->i", vn[owner], normals) <= 0)  # facing away: try the next ones
    if other.size and p > 1:
        near = kd_query(kd, points[other], k=min(int(k), p))[1]
        agree = np.einsum("ijk,ik->ij", vn[near], normals[other]) > 0
        pick = np.where(agree.any(axis=1), agree.argmax(axis=1), 0)
        owner[other] = near[np.arange(other.size), pick]
    weight = np.bincount(owner, weights=areas, minlength=p)
    target = _scatter(owner, points * areas[:, None] if weighted is None else weighted, p) / \
        np.maximum(weight, 1e-300)[:, None]
    target[weight <= 0] = x[weight <= 0]
    return target, nearest


def _uncovering(x: np.ndarray, y: np.ndarray, f: np.ndarray, points: np.ndarray, bound: float,
                radius: float) -> np.ndarray:
    """The moves from ``x`` to ``y`` ((p, 3) each) that leave some of ``points`` farther than ``bound`` from the mesh.

    For every point farther than ``bound`` from the mesh at ``y``: the corners of its closest
    triangle and every vertex within ``radius`` of it (before or after its move) that moved.

    Returns
    -------
    (p,) bool
    """
    from scipy.spatial import cKDTree

    out = np.zeros(x.shape[0], dtype=bool)
    if points.shape[0] == 0:
        return out
    close = SurfaceProjector(y, f, k=6).closest(points)
    far = np.einsum("ij,ij->i", close.point - points, close.point - points) > bound * bound
    if not far.any():
        return out
    out[f[close.triangle[far]].ravel()] = True
    kd = cKDTree(points[far])
    for z in (x, y):
        out |= np.isfinite(kd_query(kd, z, distance_upper_bound=radius)[0])
    return out & rows_differ(y, x)


def distance_to_surface(points: np.ndarray, projector: ProximityIndex) -> np.ndarray:
    """Distance of every point to the projector's surface (its approximate mode), (k,) float64."""
    return projector.distances(points)


def _scatter(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum of the rows of ``values`` ((k, 3)) per ``index`` ((k,) into ``n``), (n, 3)."""
    return np.stack([np.bincount(index, weights=values[:, k], minlength=n) for k in range(3)], axis=1)


def _circumcentres(x: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Circumcentre of every triangle, (m, 3) float64 (the centroid for degenerate ones)."""
    a, b, c = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
    ab, ac = b - a, c - a
    n = cross3(ab, ac)
    nn = np.einsum("ij,ij->i", n, n)
    num = (np.einsum("ij,ij->i", ac, ac)[:, None] * cross3(n, ab)
           + np.einsum("ij,ij->i", ab, ab)[:, None] * cross3(ac, n))
    ok = nn > 1e-300
    out = (a + b + c) / 3.0
    out[ok] = a[ok] + num[ok] / (2.0 * nn[ok, None])
    return out


def _boundary(f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boundary vertices, (n,) bool, and the boundary half-edges' ends, (k,) int64 each, of a manifold mesh."""
    b = boundary_loops(f, n)
    on = np.zeros(n, dtype=bool)
    on[b.src] = True
    return on, b.src, b.dst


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
    tangent /= np.maximum(row_norms(tangent)[:, None], 1e-300)
    inward = cross3(vn[i], tangent)  # the mesh lies on the left of its boundary half-edges
    s = 0.5 * (row_norms(x[i] - a) + row_norms(c - x[i]))
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    h = float(row_norms(x[e[:, 0]] - x[e[:, 1]]).mean())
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
        fold &= any_of_three(accept[f])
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
        would fold a triangle), ``guarded`` (polish moves undone because they uncovered the
        input), ``repaired`` (moves of the final repair), ``distance_mean``
        and ``distance_max`` (of the vertices to the input surface, over the input's
        bounding-box diagonal).
    """
    o = options if options is not None else RelaxOptions()
    if o.method not in ("centroid", "odt"):
        raise FiedlerError(f"unknown relaxation method {o.method!r}; choose centroid or odt")
    stats = {"flips": 0, "moved": 0, "reverted": 0, "guarded": 0, "repaired": 0}
    if not mesh.report.ok or mesh.faces.shape[0] == 0:
        return mesh, stats
    surface, curve = surface_projector(tree), boundary_projector(tree)
    x = np.array(mesh.vertices, dtype=np.float64, copy=True)
    f = np.array(mesh.faces, dtype=np.int64, copy=True)
    p = x.shape[0]
    ref = tree_normals(tree)[mesh.patch_ids]
    on_bnd, b_src, b_dst = _boundary(f, p)

    def project(points):
        out = surface(points, k=o.project_k)
        if on_bnd.any() and o.snap_boundary:
            out[on_bnd] = curve(points[on_bnd])
        return out

    x, undone = _safe_move(x, project(x), f)
    stats["reverted"] += undone
    moved = np.zeros(p, dtype=bool)
    cap = min(int(o.samples_per_vertex) * p, int(o.max_samples))
    points, areas, normals, watch = surface_samples(tree, cap)
    coarse = surface_samples(tree, max(cap // 4, p)) if o.coarse_lloyd > 0 else None
    watch = watch[_stride(watch.shape[0], cap // 8)]
    bound, near = None, watch[:0]
    owners: dict[bool, np.ndarray] = {}  # the last Lloyd round's nearest vertex of every point, per sampling
    weighted: dict[bool, np.ndarray] = {}  # the points times their areas, per sampling
    rounds = int(o.lloyd) + int(o.iterations)
    try:  # one half-edge structure for every round's flips, updated by them
        he = HalfEdges(f, p) if f.shape[0] >= 2 else None
    except FiedlerError:  # not a manifold: no rounds
        he, rounds = None, 0
    for it in range(rounds):
        lloyd = it < int(o.lloyd)
        f, n_flips = improve_by_flips(x, f, max_passes=8, vertex_normals=ref, valence=o.valence and not lloyd,
                                      halfedges=he)
        stats["flips"] += n_flips
        vn = vertex_normals(x, f)
        if lloyd:
            fine = coarse is None or it >= int(o.coarse_lloyd)
            use = (points, areas, normals) if fine else coarse
            if fine not in weighted:
                weighted[fine] = use[0] * use[1][:, None]
            target, owners[fine] = _lloyd_targets(x, vn, use[0], use[1], use[2], guess=owners.get(fine),
                                                  weighted=weighted[fine])
            step = 1.0
        else:
            if o.guard:
                # the farthest input point from the mesh the Lloyd rounds left bounds the polish;
                # the moves of this round are checked against the points beyond a quarter of it
                # (every watched point measured every GUARD_REFRESH rounds, the others only those
                # beyond a quarter when last measured: the small polish moves bring no other that far)
                polish = it - int(o.lloyd)
                pool = watch if bound is None or polish % GUARD_REFRESH == 0 else near
                gap = pool - SurfaceProjector(x, f, k=6).closest(pool).point
                d = np.sqrt(np.einsum("ij,ij->i", gap, gap))
                bound = float(d.max()) if bound is None else bound
                near = pool[d > 0.25 * bound]
            area = face_areas(x, f)
            centre = _circumcentres(x, f) if o.method == "odt" else (x[f[:, 0]] + x[f[:, 1]] + x[f[:, 2]]) / 3.0
            w = np.repeat(area, 3)
            corner = f.ravel()
            target = _scatter(corner, np.repeat(centre, 3, axis=0) * w[:, None], p)
            target /= np.maximum(np.bincount(corner, weights=w, minlength=p), 1e-300)[:, None]
            step = o.step
        if on_bnd.any():
            target[on_bnd] = _boundary_targets(x, vn, b_src, b_dst, f)[on_bnd]
        delta = step * (target - x)
        delta -= np.einsum("ij,ij->i", delta, vn)[:, None] * vn
        y, undone = _safe_move(x, project(x + delta), f)
        stats["reverted"] += undone
        if bound is not None:
            for _round in range(3):
                back = _uncovering(x, y, f, near, bound, 1.5 * float(np.sqrt(area.mean() * 4.0 / np.sqrt(3.0))))
                if not back.any():
                    break
                y[back] = x[back]
                stats["guarded"] += int(np.count_nonzero(back))
        moved |= rows_differ(y, x)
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
