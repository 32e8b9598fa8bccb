"""Uniform meshes of a tree level, with its closed-ball violations repaired at the level's size.

:func:`uniform_mesh` is the level mesh as ``fiedler remesh`` makes it: where a level has
closed-ball violations (two patches sharing two arcs around a handle, a patch that is not a
disk, a patch pinched against the surface boundary), the patches of each violation are
replaced by their children, grandchildren or parents, whichever removes it with the fewest
vertices added or lost (:func:`~fiedler.core.dual.repair.repair_antichain`), so the dual of
that nearly uniform antichain is a manifold with the input's Euler characteristic and close
to ``2 ** level`` vertices; what changed is reported (:class:`UniformRepair`). Where the
repaired antichain is still off the size, edge collapses bring its dual to it. Where no
option helps, the plain level is kept, its violations counted. :func:`finish_uniform` then
cleans, relaxes and (:mod:`fiedler.core.dual.optimize`) raises the quality and the coverage.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fiedler.core.dual.cleanup import clean_dual, tree_normals
from fiedler.core.dual.complex import ClosedBallReport, DualMesh
from fiedler.core.dual.extraction import level_topology, tree_mesh
from fiedler.core.dual.optimize import improve_cover, largest_gap, optimize_quality
from fiedler.core.dual.rebalance import boundary_loops, collapse_to_size, rebalance_boundary
from fiedler.core.dual.repair import balance_antichain, coarsest_merged_ancestor, repair_antichain  # noqa: F401
from fiedler.core.dual.result import MeshResult
from fiedler.core.dual.surface import (
    RelaxOptions,
    SurfaceProjector,
    boundary_projector,
    distance_to_surface,
    relax_dual,
    surface_projector,
)
from fiedler.core.mesh.geometry import largest_distance_to_mesh, radius_ratio
from fiedler.core.tree.tree import FiedlerTree, level_of

__all__ = ["QUALITY_TARGET", "SMOOTHING_ONLY", "GAP_STEPS", "GUARD_POINTS", "REBALANCE_RATIOS", "REBALANCE_ROUNDS",
           "REBALANCE_GAP", "COVER_ROUNDS", "UniformRepair", "coarsest_merged_ancestor", "within_tolerance",
           "finish_uniform", "uniform_mesh"]


@dataclass(frozen=True, eq=False)
class UniformRepair:
    """How :func:`uniform_mesh` made a level's mesh: its :attr:`MeshResult.details`.

    Attributes
    ----------
    level : int
    level_report : ClosedBallReport
        The plain level's closed-ball report (before any repair).
    level_patches : int
        Patches of the plain level.
    repaired : bool
        Whether the mesh is the dual of a repaired antichain (some level patches replaced by
        their descendants or ancestors).
    replaced : int
        Level patches replaced by a coarser node (merged with their siblings).
    merges : int
        Vertices lost to merging: level patches under coarser nodes minus those nodes.
    refined : int
        Level patches replaced by their children or grandchildren.
    splits : int
        Vertices gained by refining: the finer nodes minus the patches they replace.
    merged_nodes : (m,) int64
        The coarser nodes of the repaired antichain that replace level patches (sorted).
    bad_patches : int
        Level patches that take part in a violation (``level_report`` is not ok iff > 0).
    rounds : int
        Repair rounds run (0 without a repair).
    failed : bool
        A repair was tried but the antichain still had violations after ``max_rounds``:
        the mesh is then the plain level's, with its violations counted.
    choices : dict
        Per option of :data:`~fiedler.core.dual.repair.OPTIONS` (and ``"none"``), how many
        violations (clusters of bad patches) took it, summed over the rounds.
    source_level : int
        The level whose (repaired) patches the mesh was made from: ``level`` itself, or the
        first finer level whose repair worked when this one's did not (then coarsened to the
        level's size by :func:`~fiedler.core.dual.repair.balance_antichain`); -1 without a repair.
    balanced : int
        Splits and merges of :func:`~fiedler.core.dual.repair.balance_antichain` that brought
        the repaired antichain to the level's number of patches.
    collapsed : int
        Edges collapsed (:func:`~fiedler.core.dual.rebalance.collapse_to_size`) where the
        repaired antichain was still off the level's size by more than :func:`within_tolerance`
        allows: its dual (or, with too few patches, the repaired dual of the first finer level
        with enough, ``source_level``) brought down to the level's number of patches.
    clean_stats : dict | None
        :func:`~fiedler.core.dual.cleanup.clean_dual`'s statistics when the clean-up ran.
    """

    level: int
    level_report: ClosedBallReport
    level_patches: int
    repaired: bool = False
    replaced: int = 0
    merges: int = 0
    refined: int = 0
    splits: int = 0
    merged_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bad_patches: int = 0
    rounds: int = 0
    failed: bool = False
    choices: dict = field(default_factory=dict)
    source_level: int = -1
    balanced: int = 0
    collapsed: int = 0
    clean_stats: dict | None = None

    @property
    def vertices_asked(self) -> int:
        """``2 ** level``: the vertices a uniform mesh of the level should have."""
        return 2 ** int(self.level)

    @property
    def vertices_given(self) -> int:
        """Vertices of the mesh: the level's patches, less the merged, plus the refined ones, less the collapsed."""
        return int(self.level_patches - self.merges + self.splits - self.collapsed)

    def summary(self) -> str:
        """One line describing the repair ("" when the level needed none)."""
        if self.repaired:
            parts = []
            if self.refined:
                parts.append(f"{self.refined} patches replaced by their children ({self.splits} vertices more)")
            if self.replaced:
                parts.append(f"{self.replaced} patches merged into their parents ({self.merges} vertices fewer)")
            if self.collapsed:
                parts.append(f"{self.collapsed} edges collapsed")
            return (f"repaired: {' and '.join(parts)} to keep the closed-ball property; "
                    f"{self.vertices_given} vertices for {self.vertices_asked} asked")
        if self.failed:
            return (f"not repaired: refining or merging the {self.bad_patches} violating patches did not "
                    f"remove the violations; level {self.level} is left as it is")
        return ""

    def as_dict(self) -> dict:
        """Plain dict for JSON reports."""
        return {"level": self.level, "repaired": self.repaired, "replaced_patches": self.replaced,
                "merges": self.merges, "refined_patches": self.refined, "splits": self.splits,
                "vertices_asked": self.vertices_asked, "vertices_given": self.vertices_given,
                "merged_nodes": [int(k) for k in self.merged_nodes],
                "level_patches": self.level_patches, "level_bad_patches": self.bad_patches,
                "level_violations": self.level_report.violations, "rounds": self.rounds, "failed": self.failed,
                "choices": {k: int(v) for k, v in self.choices.items()}, "source_level": self.source_level,
                "balanced": self.balanced, "collapsed": self.collapsed,
                "level_closed_ball": self.level_report.as_dict()}


def _changes(tree: FiedlerTree, level: int, level_ids: np.ndarray, new_ids: np.ndarray) -> dict:
    """How an antichain differs from the level's: nodes coarser and finer, patches replaced by each."""
    new = ~np.isin(new_ids, level_ids)
    coarser = new_ids[new & (level_of(new_ids) < level)]
    finer = new_ids[new & (level_of(new_ids) > level)]
    gone = level_ids[~np.isin(level_ids, new_ids)]
    mask = np.zeros(tree.n_nodes, dtype=bool)
    mask[coarser] = True
    up = coarsest_merged_ancestor(gone, mask) != gone
    replaced, refined = int(np.count_nonzero(up)), int(np.count_nonzero(~up))
    return dict(replaced=replaced, merges=replaced - int(coarser.size), refined=refined,
                splits=int(finer.size) - refined, merged_nodes=coarser)


def within_tolerance(given: int, asked: int) -> bool:
    """Whether a mesh of ``given`` vertices has the size asked for: within 5 % or 4 vertices."""
    return abs(int(given) - int(asked)) <= max(4, 0.05 * int(asked))


def _repaired_antichain(tree: FiedlerTree, level: int, plain, target: int, max_rounds: int, max_finer: int = 2):
    """A closed-ball antichain of about ``target`` patches near ``level``.

    The level's own patches repaired (:func:`~fiedler.core.dual.repair.repair_antichain`) and
    brought to ``target`` (:func:`~fiedler.core.dual.repair.balance_antichain`); where that
    is off by more than :func:`within_tolerance` allows, the next finer levels (at most
    ``max_finer``), repaired and coarsened to ``target``, until one is within it. The closest to ``target`` wins.

    Returns ``(face_patch, topology, rounds, choices, source_level, balanced)``; the
    topology is not ok when nothing worked.
    """
    best = None
    rounds, choices = 0, {}
    for source in range(level, min(level + max_finer, tree.depth) + 1):
        topo = plain if source == level else level_topology(tree, source, True)
        fp = tree.labels_at(source)
        if not topo.report.ok:
            out = repair_antichain(tree, fp, topo, max_rounds=max_rounds)
            rounds += out.rounds
            for key, value in out.choices.items():
                choices[key] = choices.get(key, 0) + value
            fp, topo = out.face_patch, out.topology
        if not topo.report.ok:
            if best is None and source == level:
                best = (fp, topo, level, 0)
            continue
        fp, topo, balanced = balance_antichain(tree, fp, topo, target)
        off = abs(int(topo.patch_ids.size) - target)
        if best is None or not best[1].report.ok or off < abs(int(best[1].patch_ids.size) - target):
            best = (fp, topo, source, balanced)
        if within_tolerance(topo.patch_ids.size, target):
            break
    fp, topo, source, balanced = best
    return fp, topo, rounds, choices, source, balanced


#: The quality a relaxed uniform mesh aims at: radius ratio mean and smallest (issue 13).
QUALITY_TARGET = (0.95, 0.5)

#: The relaxation without the Lloyd rounds (smoothing only), tried where the Lloyd rounds miss
#: :data:`QUALITY_TARGET`: on the coarsest levels, where a few vertices cover each handle.
SMOOTHING_ONLY = RelaxOptions(lloyd=0, iterations=20, guard=False)

#: Boundary edge lengths (in mean edge lengths) the boundary rebalancing of an open mesh aims
#: at, one candidate each (:func:`~fiedler.core.dual.rebalance.rebalance_boundary`).
REBALANCE_RATIOS = (1.0, 1.15, 1.3)

#: Rounds of the boundary rebalancing, each from the best mesh of the round before.
REBALANCE_ROUNDS = 4

#: A rebalanced mesh is kept only if no input vertex is farther from it than this many times
#: the farthest one from the mesh before.
REBALANCE_GAP = 1.1


def _meets(rr: np.ndarray) -> bool:
    """Whether radius ratios ((m,) float64) meet :data:`QUALITY_TARGET`."""
    return bool(rr.size) and float(rr.mean()) >= QUALITY_TARGET[0] and float(rr.min()) >= QUALITY_TARGET[1]


def _relax(tree: FiedlerTree, mesh: DualMesh, options: RelaxOptions | None = None,
           ) -> tuple[DualMesh, dict, np.ndarray]:
    """:func:`~fiedler.core.dual.surface.relax_dual`: the relaxed mesh, its stats (``lloyd``: whether
    the Lloyd rounds ran) and its radius ratios, (m,) float64."""
    relaxed, more = relax_dual(tree, mesh, options)
    more["lloyd"] = options is None or options.lloyd > 0
    return relaxed, more, radius_ratio(relaxed.vertices, relaxed.faces)


#: The quality optimisation watches at most this many of the input's vertices (every k-th).
GUARD_POINTS = 20000

#: Where the direct quality step misses :data:`QUALITY_TARGET` keeping the input as covered as
#: the relaxation left it, it goes on with the farthest input vertex allowed this many times
#: farther, one step after the other, until the target is met.
GAP_STEPS = (1.0, 1.25, 1.5, 2.0)


def _boundary_mask(mesh: DualMesh) -> np.ndarray:
    """The mesh's boundary vertices, (p,) bool."""
    on = np.zeros(mesh.vertices.shape[0], dtype=bool)
    on[boundary_loops(mesh.faces, mesh.vertices.shape[0]).src] = True
    return on


def _surface_distances(tree: FiedlerTree, vertices: np.ndarray) -> dict:
    """``distance_mean`` and ``distance_max`` of vertices ((p, 3) float64) to the input, in bounding-box diagonals."""
    diag = float(np.linalg.norm(np.ptp(tree.input_vertices, axis=0))) or 1.0
    dist = distance_to_surface(vertices, surface_projector(tree)) / diag
    return {"distance_mean": float(dist.mean()), "distance_max": float(dist.max())}


def _moved(mesh: DualMesh, vertices: np.ndarray, faces: np.ndarray) -> DualMesh:
    """``mesh`` with new positions and faces; ``face_zero_cell`` -1 where a triangle changed."""
    zc = mesh.face_zero_cell
    if zc.size:
        zc = np.where((faces == mesh.faces).all(axis=1), zc, -1)
    return DualMesh(vertices=vertices, faces=faces, patch_ids=mesh.patch_ids, report=mesh.report,
                    face_zero_cell=zc, bad_patches=mesh.bad_patches)


def _optimize_best(tree: FiedlerTree, mesh: DualMesh, more: dict, rr: np.ndarray,
                   floor: float) -> tuple[DualMesh, dict, np.ndarray]:
    """A relaxed mesh that misses :data:`QUALITY_TARGET`, its radius ratios raised directly.

    :func:`~fiedler.core.dual.optimize.optimize_quality`: every vertex tries points of the input
    around it and takes the one that most raises its triangles' radius ratios, without leaving
    any of :data:`GUARD_POINTS` input vertices farther from the mesh than the farthest one was
    (then, where the target is still missed, :data:`GAP_STEPS` times that).
    Kept where the mean radius ratio rises and no triangle falls below ``floor``; ``more``
    gains ``optimized``, the vertex moves made (0: not run or not kept).
    """
    more = dict(more, optimized=0)
    if _meets(rr):
        return mesh, more, rr
    on_bnd = _boundary_mask(mesh)
    watch = _guard_points(tree)
    start = largest_gap(mesh.vertices, mesh.faces, watch)
    x, f, moves, flips = mesh.vertices, mesh.faces, 0, 0
    for factor in GAP_STEPS:
        out = optimize_quality(x, f, surface_projector(tree), boundary_projector(tree), on_bnd, guard_points=watch,
                               bound=factor * start, vertex_normals=tree_normals(tree)[mesh.patch_ids])
        x, f, moves, flips = out.vertices, out.faces, moves + out.moves, flips + out.flips
        new_rr = radius_ratio(x, f)
        if _meets(new_rr):
            break
    out = out._replace(moves=moves, flips=flips)
    if not out.moves or new_rr.mean() <= rr.mean() or (rr.min() >= floor and new_rr.min() < floor):
        return mesh, more, rr
    more.update(optimized=out.moves, flips=more.get("flips", 0) + out.flips, **_surface_distances(tree, out.vertices))
    return _moved(mesh, out.vertices, out.faces), more, new_rr


def _input_gap(tree: FiedlerTree, vertices: np.ndarray, faces: np.ndarray) -> float:
    """Largest distance of the input's vertices to a mesh ((p, 3) float64, (m, 3) int64), float."""
    return largest_distance_to_mesh(tree.input_vertices, vertices, faces)


def _rebalance_best(tree: FiedlerTree, mesh: DualMesh, more: dict, rr: np.ndarray, floor: float,
                    options: RelaxOptions | None = None) -> tuple[DualMesh, dict, np.ndarray]:
    """A relaxed open mesh with boundary vertices moved inside and relaxed again, where that pays.

    For each ratio of :data:`REBALANCE_RATIOS`, :func:`~fiedler.core.dual.rebalance.rebalance_boundary`
    then :func:`_relax` (with ``options``), for :data:`REBALANCE_ROUNDS` rounds (each from the best mesh so
    far, while one improves); the candidate with the highest mean radius ratio is kept if it
    beats ``mesh`` (``rr``, (m,) float64), keeps every triangle at ``floor`` or above where
    ``mesh`` did and leaves no input vertex farther from it than :data:`REBALANCE_GAP` times the
    farthest one from ``mesh``. A mesh without boundary, or one that meets :data:`QUALITY_TARGET`
    already, is returned as it is (each round costs up to three relaxations). ``more`` gains
    ``rebalanced``: the collapse-and-split pairs made in the mesh kept.
    """
    more = dict(more, rebalanced=0)
    if _meets(rr) or not boundary_loops(mesh.faces, mesh.vertices.shape[0]).n_loops:
        return mesh, more, rr
    gap = None
    best = (bool(rr.min() >= floor), float(rr.mean()))
    keep = (mesh, more, rr)
    total = 0
    for _round in range(REBALANCE_ROUNDS):
        start, found = keep[0], False
        for ratio in REBALANCE_RATIOS:
            r = rebalance_boundary(start.vertices, start.faces, surface_projector(tree), boundary_projector(tree),
                                   ratio)
            if r.collapsed + r.grown == 0:
                continue
            order = np.argsort(start.patch_ids[r.source], kind="stable")  # patch ids stay sorted
            rank = np.empty_like(order)
            rank[order] = np.arange(order.size)
            bad = start.bad_patches[r.source[order]] if start.bad_patches.size else start.bad_patches
            moved = DualMesh(vertices=r.vertices[order], faces=rank[r.faces],
                             patch_ids=start.patch_ids[r.source[order]], report=start.report,
                             face_zero_cell=np.full(r.faces.shape[0], -1, dtype=np.int64), bad_patches=bad)
            cand, cand_more, cand_rr = _relax(tree, moved, options)
            key = (bool(cand_rr.min() >= floor), float(cand_rr.mean()))
            if key <= best or (best[0] and not key[0]):
                continue
            gap = _input_gap(tree, mesh.vertices, mesh.faces) if gap is None else gap
            if _input_gap(tree, cand.vertices, cand.faces) > REBALANCE_GAP * gap:
                continue
            best, found = key, True
            keep = (cand, dict(cand_more, rebalanced=total + r.collapsed + r.grown), cand_rr)
        if not found:
            break
        total = keep[1]["rebalanced"]
    return keep


#: Rounds of the coverage step (:func:`_cover_better`) after the relaxation.
COVER_ROUNDS = 2


def _grow(mask: np.ndarray, faces: np.ndarray, rings: int) -> np.ndarray:
    """The vertices within ``rings`` one-rings of ``mask`` ((p,) bool), (p,) bool."""
    out = np.asarray(mask, dtype=bool).copy()
    for _ in range(int(rings)):
        out[faces[out[faces].any(axis=1)].ravel()] = True
    return out


def _cover_better(tree: FiedlerTree, mesh: DualMesh, more: dict, rr: np.ndarray) -> tuple[DualMesh, dict, np.ndarray]:
    """A mesh that meets :data:`QUALITY_TARGET` with the input's farthest points covered better.

    :data:`COVER_ROUNDS` rounds of :func:`~fiedler.core.dual.optimize.improve_cover` (the corners
    nearest the farthest input vertices move towards them, spending at most half of the mean
    radius ratio above the target, no triangle below 0.6 that was not), then
    :func:`~fiedler.core.dual.optimize.optimize_quality` on the vertices moved and their neighbours
    (the input no less covered than after the move). Kept where the input's largest
    distance to the mesh drops and the mesh still meets the target; ``more`` gains ``covered``,
    the coverage moves kept.
    """
    more = dict(more, covered=0)
    if not _meets(rr):
        return mesh, more, rr
    on_bnd = _boundary_mask(mesh)
    watch = _guard_points(tree)
    # the points well inside the largest gap cannot reach it in these few moves (the result is checked on all)
    near = distance_to_surface(watch, SurfaceProjector(mesh.vertices, mesh.faces, k=6))
    watch = watch[near > 0.25 * near.max()]
    surface, curve = surface_projector(tree), boundary_projector(tree)
    ref = tree_normals(tree)[mesh.patch_ids]
    x, f, moves, flips = mesh.vertices, mesh.faces, 0, 0
    for _round in range(COVER_ROUNDS):
        now = radius_ratio(x, f)
        c = improve_cover(x, f, surface, curve, on_bnd, watch,
                          target=(QUALITY_TARGET[0] + 0.5 * (float(now.mean()) - QUALITY_TARGET[0]), 0.6))
        if not c.moves:
            break
        active = _grow(np.any(c.vertices != x, axis=1), f, 1)
        o = optimize_quality(c.vertices, c.faces, surface, curve, on_bnd, guard_points=watch, vertex_normals=ref,
                             sweeps=6, active=active)
        if not _meets(radius_ratio(o.vertices, o.faces)):
            break
        x, f, moves, flips = o.vertices, o.faces, moves + c.moves + o.moves, flips + o.flips
    if not moves or _input_gap(tree, x, f) >= _input_gap(tree, mesh.vertices, mesh.faces):
        return mesh, more, rr
    more.update(covered=moves, flips=more.get("flips", 0) + flips, **_surface_distances(tree, x))
    return _moved(mesh, x, f), more, radius_ratio(x, f)


def _guard_points(tree: FiedlerTree) -> np.ndarray:
    """At most :data:`GUARD_POINTS` of the input's vertices (every k-th), (q, 3) float64."""
    watch = np.asarray(tree.input_vertices, dtype=np.float64)
    return watch[::max(1, -(-watch.shape[0] // GUARD_POINTS))]


def _best_relaxation(tree: FiedlerTree, mesh: DualMesh, floor: float) -> tuple[DualMesh, dict, np.ndarray]:
    """The relaxed mesh :func:`finish_uniform` keeps: its stats and radius ratios, (m,) float64.

    The relaxation with Lloyd rounds where it meets :data:`QUALITY_TARGET`. Otherwise, from
    that relaxation and from the one by smoothing only (:data:`SMOOTHING_ONLY`): the radius
    ratios raised directly (:func:`_optimize_best`), and on an open mesh also the boundary
    rebalanced (:func:`_rebalance_best`) then raised. Of the candidates that meet the target,
    the one the input is closest to (the largest distance of its vertices to the mesh) is
    kept; if none does, the highest mean radius ratio with no triangle below ``floor``.
    """
    relaxed, more, rr = _relax(tree, mesh)
    if _meets(rr):
        return relaxed, dict(more, rebalanced=0, optimized=0), rr
    candidates = []
    is_open = bool(boundary_loops(mesh.faces, mesh.vertices.shape[0]).n_loops)
    for options in (None, SMOOTHING_ONLY):
        if options is not None:
            relaxed, more, rr = _relax(tree, mesh, options)
        candidates.append(_optimize_best(tree, relaxed, dict(more, rebalanced=0), rr, floor))
        if is_open:
            moved, moved_more, moved_rr = _rebalance_best(tree, relaxed, more, rr, floor, options)
            if moved_more["rebalanced"]:
                candidates.append(_optimize_best(tree, moved, moved_more, moved_rr, floor))
    meeting = [c for c in candidates if _meets(c[2])]
    if meeting:
        gaps = [_input_gap(tree, c[0].vertices, c[0].faces) for c in meeting]
        return meeting[int(np.argmin(gaps))]
    return max(candidates, key=lambda c: (bool(c[2].min() >= floor), float(c[2].mean())))


def finish_uniform(tree: FiedlerTree, mesh, relax: bool = True, in_patches: bool | None = None) -> tuple:
    """The clean-up of a uniform mesh.

    :func:`~fiedler.core.dual.cleanup.clean_dual`, then :func:`~fiedler.core.dual.surface.relax_dual`
    (Lloyd rounds on the input, then the guarded polish). Where that misses
    :data:`QUALITY_TARGET`, the radius ratios are raised directly
    (:func:`~fiedler.core.dual.optimize.optimize_quality`, the input no less covered), on an
    open mesh also after moving boundary vertices into the interior (boundary edges collapsed,
    as many interior edges split: :func:`~fiedler.core.dual.rebalance.rebalance_boundary`), and
    where that is not enough from the relaxation by smoothing only (:data:`SMOOTHING_ONLY`);
    the candidate meeting the target that covers the input best is kept
    (:func:`_best_relaxation`). The vertex count, Euler characteristic and boundary loops stay.

    Parameters
    ----------
    tree : FiedlerTree
    mesh : DualMesh or MeshResult
        Without closed-ball violations (else returned unchanged).
    relax : bool
        Run the relaxation on the input surface after the in-patch clean-up.
    in_patches : bool, optional
        False skips the in-patch clean-up: for a mesh whose vertices no longer stand for an
        antichain covering the surface (after :func:`~fiedler.core.dual.rebalance.collapse_to_size`).
        Default: False for a :func:`uniform_mesh` result whose ``details.collapsed`` > 0.

    Returns
    -------
    mesh : DualMesh
    stats : dict
        The clean-up's counts, plus the relaxation's prefixed ``relax_`` and its
        ``distance_mean`` / ``distance_max`` to the input (bounding-box diagonals);
        ``relax_lloyd`` is False where the smoothing-only relaxation was kept;
        ``relax_rebalanced`` counts the collapse-and-split pairs of the mesh kept (0: none);
        ``relax_optimized`` the moves of the direct quality step, ``relax_covered`` those of the
        coverage step (0: not run or not kept); ``relax_kept`` is False where the relaxed mesh had a triangle below
        ``min(0.5, the clean-up's worst)`` and the cleaned mesh was kept instead.
    """
    if in_patches is None:
        in_patches = not getattr(getattr(mesh, "details", None), "collapsed", 0)
    if in_patches:
        out, stats = clean_dual(tree, mesh)
    else:
        out, stats = mesh, {"flips": 0, "moved": 0, "repaired": 0}
    if relax and out.report.ok and out.faces.shape[0]:
        # the relaxation must not leave a triangle worse than min(0.5, the clean-up's worst)
        floor = min(0.5, float(radius_ratio(out.vertices, out.faces).min())) - 1e-12
        relaxed, more, rr = _best_relaxation(tree, out, floor)
        relaxed, more, rr = _cover_better(tree, relaxed, more, rr)
        stats = dict(stats)
        for key, value in more.items():
            stats[key if key.startswith("distance") else f"relax_{key}"] = value
        stats["relax_kept"] = bool(rr.min() >= floor)
        if stats["relax_kept"]:
            out = relaxed
        else:
            stats.update(_surface_distances(tree, out.vertices))
    return out, stats


def _collapsed_dual(mesh: DualMesh, vertices: np.ndarray, faces: np.ndarray, source: np.ndarray) -> DualMesh:
    """The dual ``mesh`` after collapses: its rows ``source`` ((q,) int64) at new positions and faces."""
    bad = mesh.bad_patches[source] if mesh.bad_patches.size else mesh.bad_patches
    return DualMesh(vertices=vertices, faces=faces, patch_ids=mesh.patch_ids[source], report=mesh.report,
                    face_zero_cell=np.full(faces.shape[0], -1, dtype=np.int64), bad_patches=bad)


def _collapsed_to_size(tree: FiedlerTree, level: int, mesh: DualMesh, target: int, alpha: float,
                       max_rounds: int) -> tuple[DualMesh, dict]:
    """A repaired dual that is off ``target`` vertices brought to it by edge collapses.

    With too many vertices, ``mesh`` itself; with too few, the repaired (uncleaned) uniform
    mesh of the first finer level (at most two finer) with at least ``target``. Returns the
    mesh and the fields of :class:`UniformRepair` that change (empty, and ``mesh`` as it
    was, where the collapses do not come within :func:`within_tolerance` of ``target``);
    ``"antichain"`` holds the patch ids before the collapses.
    """
    source, start = level, mesh
    if mesh.vertices.shape[0] < target:
        start = None
        for finer in range(level + 1, min(level + 2, tree.depth) + 1):
            m = uniform_mesh(tree, finer, clean=False, alpha=alpha, max_rounds=max_rounds)
            if m.report.ok and m.vertices.shape[0] >= target:
                source, start = finer, m
                break
        if start is None:
            return mesh, {}
    c = collapse_to_size(start.vertices, start.faces, target, surface_projector(tree))
    if not within_tolerance(c.vertices.shape[0], target):
        return mesh, {}
    out = _collapsed_dual(start, c.vertices, c.faces, c.source)
    return out, dict(collapsed=c.collapsed, source_level=source, antichain=np.asarray(start.patch_ids))


def uniform_mesh(tree: FiedlerTree, level: int, repair: bool = True, clean: bool = True, alpha: float = 0.0,
                 max_rounds: int = 8, relax: bool = True) -> MeshResult:
    """Dual mesh of a level, with its closed-ball violations repaired at (nearly) the level's size.

    The plain level mesh (:func:`~fiedler.core.dual.extraction.level_mesh`) is kept when the
    closed-ball property holds. Otherwise :func:`~fiedler.core.dual.repair.repair_antichain`
    replaces the patches of every violation by their children, their grandchildren or their
    parents (with their siblings), whichever removes it with the fewest vertices added or
    lost, round after round. If that reaches an antichain without violations, its dual is a
    manifold with the input's Euler characteristic and about ``2 ** level`` vertices
    (``details.vertices_given``); if not, the plain level mesh is returned with its
    violations counted and ``failed`` set. The clean-up
    (:func:`~fiedler.core.dual.cleanup.clean_dual`) runs only on a mesh without violations.

    Parameters
    ----------
    tree : FiedlerTree
    level : int
    repair : bool
        False gives the plain level mesh, violations and all.
    clean : bool
        Clean a mesh without violations (:func:`finish_uniform`: the in-patch clean-up,
        then, with ``relax``, the relaxation on the input surface).
    alpha : float
        Dual vertex positions, 0 (centroids) .. 1 (quadric points).
    max_rounds : int
        Repair rounds tried.
    relax : bool
        With ``clean``: relax the mesh on the input surface
        (:func:`~fiedler.core.dual.surface.relax_dual`: Lloyd rounds on the input, then flips
        and guarded tangential smoothing, no longer restricted to the patches), for radius
        ratios of about 0.95 and the input covered as a CVT remesher covers it.

    Returns
    -------
    MeshResult
        ``kind="uniform"``, ``target = 2 ** level``; ``details`` is the :class:`UniformRepair`.
    """
    level = int(level)
    plain = level_topology(tree, level, True)
    level_ids = plain.patch_ids
    mesh = tree_mesh(tree, plain, alpha)
    result = dict(level=level, level_report=plain.report, level_patches=int(level_ids.size),
                  bad_patches=int(np.count_nonzero(plain.bad_patches)))
    if not plain.report.ok and repair:
        fp, topo, rounds, choices, source, balanced = _repaired_antichain(tree, level, plain, int(level_ids.size),
                                                                          max_rounds)
        result.update(rounds=rounds, choices=choices, source_level=source)
        if topo.report.ok:
            mesh = tree_mesh(tree, topo, alpha)
            result.update(repaired=True, balanced=balanced, **_changes(tree, level, level_ids, topo.patch_ids))
            target = int(level_ids.size)
            if not within_tolerance(mesh.vertices.shape[0], target):
                mesh, more = _collapsed_to_size(tree, level, mesh, target, alpha, max_rounds)
                if more:
                    result.update(more)
                    result.update(_changes(tree, level, level_ids, more.pop("antichain")))
                    result.pop("antichain", None)
        else:
            result.update(failed=True)
    stats = None
    if clean and mesh.report.ok:
        mesh, stats = finish_uniform(tree, mesh, relax, in_patches=not result.get("collapsed"))
    return MeshResult.from_dual(mesh, kind="uniform", target=2 ** level,
                                details=UniformRepair(clean_stats=stats, **result))
