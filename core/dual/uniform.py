"""Uniform meshes of a tree level: one pipeline of four named stages.

:func:`uniform_mesh` is the level mesh as ``fiedler remesh`` makes it, in this order:

1. :func:`choose_antichain` -- *how a level's dual is chosen*: the level's patches where they
   have the closed-ball property; otherwise each violation's patches replaced by their
   children, grandchildren or parents, whichever removes it with the fewest vertices changed
   (:func:`~fiedler.core.dual.repair.repair_antichain`), brought back to the level's size
   (:func:`~fiedler.core.dual.repair.balance_antichain`), and where that is off the size the
   first finer level that works (the finer-level fallback); none of it where no antichain of
   the tree can have the property (a leaf touching two boundary loops).
2. :func:`embed` -- the dual vertices at the patches' positions (``alpha``: centroids ..
   quadric points).
3. :func:`fit_size` -- edge collapses where the chosen antichain is still off ``2 ** level``.
4. :func:`improve` -- the in-patch clean-up, the relaxation on the input, and where it misses
   the target the rescue candidates (the direct quality step, the boundary rebalancing, the
   smoothing-only relaxation), then the coverage step.

Every constant is in one frozen :class:`UniformOptions`; one :class:`QualityPolicy` says what
meets the target, what is better and what each step must give to be kept; every step leaves a
:class:`StepRecord` (seconds, whether it ran or why not, whether it was kept, the quality), and
the result carries them (``details.steps``). The stopping rule of the quality step is
:attr:`UniformOptions.gap_steps` with :meth:`QualityPolicy.meets` in :func:`_direct_step`.
:func:`raw_dual` is the cheap part (stages 1-3): what a viewer can show at once.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from typing import NamedTuple

import numpy as np

from fiedler.core.dual.cleanup import clean_dual, tree_normals
from fiedler.core.dual.complex import ClosedBallReport, DualMesh, Topology
from fiedler.core.dual.extraction import level_topology, tree_mesh
from fiedler.core.dual.optimize import (
    COVER_DIRECTIONS,
    COVER_SCREEN,
    OptimizeResult,
    improve_cover,
    largest_gap,
    optimize_quality,
)
from fiedler.core.dual.rebalance import boundary_loops, collapse_to_size, rebalance_boundary
from fiedler.core.dual.repair import (
    balance_antichain,
    coarsest_merged_ancestor,
    repair_antichain,
    unrepairable_leaves,
)
from fiedler.core.dual.result import MeshResult
from fiedler.core.dual.surface import (
    ProximityIndex,
    RelaxOptions,
    boundary_projector,
    relax_dual,
    surface_projector,
)
from fiedler.core.mesh.arrays import any_of_three, rows_differ
from fiedler.core.mesh.geometry import kd_query, radius_ratio
from fiedler.core.tree.tree import FiedlerTree, level_of

__all__ = ["UniformOptions", "DEFAULT_OPTIONS", "QualityPolicy", "StepRecord", "Candidate", "AntichainChoice",
           "UniformRepair", "QUALITY_TARGET", "SMOOTHING_ONLY", "GAP_STEPS", "GUARD_POINTS", "REBALANCE_RATIOS",
           "REBALANCE_ROUNDS", "REBALANCE_GAP", "COVER_ROUNDS", "coarsest_merged_ancestor", "within_tolerance",
           "promised_size",
           "choose_antichain", "embed", "fit_size", "improve", "finish_uniform", "raw_dual", "uniform_mesh"]

#: ``progress(fraction, message)``: called as the pipeline goes (fraction 0 .. 1).
Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class UniformOptions:
    """Every constant of the uniform-mesh pipeline (the defaults are what ``fiedler remesh`` uses).

    Attributes
    ----------
    quality_target : (float, float)
        Radius-ratio mean and smallest a uniform mesh aims at (issue 13).
    size_tolerance : (float, int)
        A mesh has the size asked for within this fraction or this many vertices.
    max_rounds : int
        Repair rounds (:func:`~fiedler.core.dual.repair.repair_antichain`).
    max_finer : int
        Finer levels the antichain choice and the collapses may start from.
    relax : RelaxOptions
        The relaxation on the input (Lloyd rounds, then the guarded polish).
    smoothing_only : RelaxOptions
        The relaxation without Lloyd rounds, a rescue candidate where the Lloyd rounds miss the target.
    guard_points : int
        The quality and coverage steps watch at most this many input vertices (every k-th).
    gap_steps : tuple of float
        The direct quality step's stopping rule: it runs with the farthest input vertex allowed
        ``gap_steps[i]`` times as far as the relaxation left it, one factor after the other,
        until :meth:`QualityPolicy.meets`.
    optimize_sweeps : int
        Sweeps of one run of :func:`~fiedler.core.dual.optimize.optimize_quality`.
    optimize_screen : int
        Candidates per vertex the quality step projects onto the input and scores exactly, the
        most promising by their score before projection (0: all of them).
    optimize_tail : float
        The quality step stops after a sweep that raised the mean radius ratio by less than this.
    local_rings : int
        Where a candidate meets the mean radius ratio and only some triangles miss the smallest,
        the quality step first moves only the vertices within this many rings of them (the whole
        mesh where that misses the target).
    candidate_k : int
        Input triangles tried when a candidate move is projected on the input (the proximity
        index's approximate mode; the point found always lies on the input).
    rebalance_ratios : tuple of float
        Boundary edge lengths (in mean edge lengths) the boundary rebalancing tries.
    rebalance_rounds : int
    rebalance_gap : float
        A rebalanced mesh is kept only if the input's farthest vertex from it is at most this
        many times as far as from the mesh before.
    rebalance_quick : int
        Lloyd and polish rounds of the quick relaxation that judges each rebalanced candidate.
    rebalance_always : bool
        Rebalance an open mesh that the relaxation leaves short of the target even where a
        candidate already meets it (it may cover the input better); False: only where none does.
    cover_rounds : int
        Rounds of the coverage step (0: none).
    cover_spend : float
        The coverage step spends at most this fraction of the mean radius ratio above the target.
    cover_floor : float
        ... and lowers no triangle below this that was not.
    cover_band : float
        It watches the input vertices farther from the mesh than this fraction of the farthest.
    cover_sweeps : int
        Sweeps of the quality step after each coverage round (on the moved vertices).
    cover_screen : int
        The coverage step judges every candidate on a corner's this many input points that can
        end farthest, then confirms the best on all (0: every candidate on all).
    cover_directions : int
        ... and only the quality-keeping candidates that step most towards the corner's farthest
        point, this many (0: all).
    mesh_k : int
        Mesh triangles tried per input vertex where the distance of the input to the mesh is guarded.
    promise : int
        The quality target is promised from ``promise * (g + b + 1)`` vertices on (genus ``g``,
        ``b`` boundary loops of the input, :func:`promised_size`). A smaller mesh gets only the
        relaxation and the direct quality step on its screened candidates, watching at most
        ``small_guard_points`` input vertices: the other rescue candidates cannot pay there.
    small_guard_points : int
    """

    quality_target: tuple[float, float] = (0.95, 0.5)
    size_tolerance: tuple[float, int] = (0.05, 4)
    max_rounds: int = 8
    max_finer: int = 2
    relax: RelaxOptions = RelaxOptions()
    smoothing_only: RelaxOptions = RelaxOptions(lloyd=0, iterations=20, guard=False)
    guard_points: int = 20000
    gap_steps: tuple[float, ...] = (1.0, 1.25, 1.5, 2.0)
    optimize_sweeps: int = 40
    optimize_screen: int = 4
    optimize_tail: float = 2e-4
    local_rings: int = 2
    candidate_k: int = 4
    rebalance_ratios: tuple[float, ...] = (1.0, 1.15, 1.3)
    rebalance_rounds: int = 4
    rebalance_gap: float = 1.1
    rebalance_quick: int = 4
    rebalance_always: bool = False
    cover_rounds: int = 2
    cover_spend: float = 0.5
    cover_floor: float = 0.6
    cover_band: float = 0.25
    cover_sweeps: int = 6
    cover_screen: int = COVER_SCREEN
    cover_directions: int = COVER_DIRECTIONS
    mesh_k: int = 6
    promise: int = 16
    small_guard_points: int = 2000


DEFAULT_OPTIONS = UniformOptions()

# the former module constants, kept for callers that read them
QUALITY_TARGET = DEFAULT_OPTIONS.quality_target
SMOOTHING_ONLY = DEFAULT_OPTIONS.smoothing_only
GAP_STEPS = DEFAULT_OPTIONS.gap_steps
GUARD_POINTS = DEFAULT_OPTIONS.guard_points
REBALANCE_RATIOS = DEFAULT_OPTIONS.rebalance_ratios
REBALANCE_ROUNDS = DEFAULT_OPTIONS.rebalance_rounds
REBALANCE_GAP = DEFAULT_OPTIONS.rebalance_gap
COVER_ROUNDS = DEFAULT_OPTIONS.cover_rounds


@dataclass(frozen=True)
class QualityPolicy:
    """What meets the target, what is better, and what each step must give to be kept.

    Parameters
    ----------
    target : (float, float)
        Radius-ratio mean and smallest.
    """

    target: tuple[float, float] = DEFAULT_OPTIONS.quality_target

    def meets(self, rr: np.ndarray) -> bool:
        """Whether radius ratios ((m,) float64) meet the target."""
        return bool(rr.size) and float(rr.mean()) >= self.target[0] and float(rr.min()) >= self.target[1]

    @staticmethod
    def key(rr: np.ndarray, floor: float) -> tuple[bool, float]:
        """The order of "better": no triangle below ``floor`` first, then the higher mean."""
        return bool(rr.min() >= floor), float(rr.mean())

    def better(self, rr: np.ndarray, than: np.ndarray, floor: float) -> bool:
        """Whether radius ratios ``rr`` are better than ``than`` (:meth:`key`)."""
        return self.key(rr, floor) > self.key(than, floor)

    @staticmethod
    def keeps_direct(before: np.ndarray, after: np.ndarray, moves: int, floor: float) -> bool:
        """The direct quality step is kept where it moved, raised the mean and kept every triangle at ``floor``."""
        return bool(moves) and after.mean() > before.mean() and not (before.min() >= floor and after.min() < floor)

    def keeps_rebalanced(self, key: tuple[bool, float], best: tuple[bool, float], gap: float, gap_before: float,
                         ratio: float) -> bool:
        """A rebalanced mesh beats the best so far, keeps ``floor`` where it held and covers within ``ratio``."""
        return key > best and (key[0] or not best[0]) and gap <= ratio * gap_before

    def keeps_cover(self, rr: np.ndarray, gap: float, gap_before: float) -> bool:
        """The coverage step is kept where the input's largest distance drops and the mesh still meets the target."""
        return self.meets(rr) and gap < gap_before

    def choose(self, candidates: list[Candidate], gap: Callable[[Candidate], float], floor: float) -> Candidate:
        """Of the candidates meeting the target the one the input is closest to; else the best (:meth:`key`)."""
        meeting = [c for c in candidates if self.meets(c.rr)]
        if meeting:
            return meeting[int(np.argmin([gap(c) for c in meeting]))]
        return max(candidates, key=lambda c: self.key(c.rr, floor))


@dataclass(frozen=True)
class StepRecord:
    """What one step of the pipeline did.

    Attributes
    ----------
    stage : str
        ``"choose"``, ``"embed"``, ``"fit"`` or ``"improve"``.
    step : str
        The step's name (``"repair"``, ``"relax"``, ``"direct"``, ``"cover"``, ...).
    seconds : float
    ran : bool
        False where a cheap measure said the step could not pay (``note`` says which).
    kept : bool
        Whether its result went on down the pipeline.
    note : str
    vertices : int
        Vertices of its mesh (0: no mesh).
    rr_mean, rr_min : float
        Radius ratios of its mesh (NaN: no mesh).
    counts : dict
        The step's own counts (moves, flips, collapses, ...).
    """

    stage: str
    step: str
    seconds: float = 0.0
    ran: bool = True
    kept: bool = True
    note: str = ""
    vertices: int = 0
    rr_mean: float = float("nan")
    rr_min: float = float("nan")
    counts: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """Plain dict for JSON reports (NaN as None)."""
        def num(x):
            return None if x != x else round(float(x), 6)
        return {"stage": self.stage, "step": self.step, "seconds": round(float(self.seconds), 4), "ran": self.ran,
                "kept": self.kept, "note": self.note, "vertices": int(self.vertices), "rr_mean": num(self.rr_mean),
                "rr_min": num(self.rr_min), "counts": {k: (v if isinstance(v, (bool, str)) else float(v)
                                                            if isinstance(v, float) else int(v))
                                                        for k, v in self.counts.items()}}


class Candidate(NamedTuple):
    """A mesh a step of :func:`improve` made: its radius ratios, (m,) float64, and its statistics."""

    mesh: DualMesh
    rr: np.ndarray
    stats: dict


class _Log:
    """The records of one pipeline run, with timing and the progress callback."""

    def __init__(self, progress: Progress | None = None, span: tuple[float, float] = (0.0, 1.0)) -> None:
        self.records: list[StepRecord] = []
        self.progress = progress
        self.span = span
        self._t = time.perf_counter()

    def tell(self, fraction: float, message: str) -> None:
        if self.progress is not None:
            lo, hi = self.span
            self.progress(lo + (hi - lo) * min(max(float(fraction), 0.0), 1.0), message)

    def start(self) -> None:
        self._t = time.perf_counter()

    def add(self, stage: str, step: str, mesh=None, rr: np.ndarray | None = None, ran: bool = True,
            kept: bool = True, note: str = "", **counts) -> StepRecord:
        seconds = time.perf_counter() - self._t
        if mesh is not None and rr is None and mesh.faces.shape[0]:
            rr = radius_ratio(mesh.vertices, mesh.faces)
        rec = StepRecord(stage, step, seconds, ran, kept, note,
                         int(mesh.vertices.shape[0]) if mesh is not None else 0,
                         float(rr.mean()) if rr is not None and rr.size else float("nan"),
                         float(rr.min()) if rr is not None and rr.size else float("nan"), counts)
        self.records.append(rec)
        self._t = time.perf_counter()
        return rec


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
        A repair was tried but the antichain still had violations after ``max_rounds``, or
        none was tried because no antichain can have the closed-ball property (``rounds`` 0):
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
        The improve stage's statistics when it ran (:func:`finish_uniform`).
    steps : tuple of StepRecord
        What every step of the pipeline did, in order (:class:`StepRecord`): what ``fiedler
        remesh --json`` reports as ``steps`` and the viewer's statistics show.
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
    steps: tuple = ()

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
        if self.failed and not self.rounds:
            return (f"not repaired: no antichain of the tree has the closed-ball property (a leaf patch touches "
                    f"two boundary loops); level {self.level} is left as it is")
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
                "level_closed_ball": self.level_report.as_dict(),
                "steps": [s.as_dict() for s in self.steps]}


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


def promised_size(tree: FiedlerTree, options: UniformOptions = DEFAULT_OPTIONS) -> int:
    """``options.promise * (g + b + 1)``: the vertices from which a mesh of the tree's input is promised the target.

    ``g`` the input's genus, ``b`` its boundary loops (computed once per tree, ``tree._cache``).
    """
    gb = tree._cache.get("dual.genus_loops")
    if gb is None:
        v, f = tree.input_vertices, np.asarray(tree.input_faces, dtype=np.int64)
        t = tree.input_topology()
        b = int(boundary_loops(f, v.shape[0]).n_loops)
        gb = tree._cache["dual.genus_loops"] = ((2 * t["components"] - b - t["euler"]) // 2, b)
    return int(options.promise) * (gb[0] + gb[1] + 1)


def within_tolerance(given: int, asked: int, options: UniformOptions = DEFAULT_OPTIONS) -> bool:
    """Whether a mesh of ``given`` vertices has the size asked for: within 5 % or 4 vertices."""
    frac, count = options.size_tolerance
    return abs(int(given) - int(asked)) <= max(count, frac * int(asked))


# --- stage 1: choose the antichain ------------------------------------------------------------

class AntichainChoice(NamedTuple):
    """What :func:`choose_antichain` chose: the complex to embed and how it differs from the level.

    Attributes
    ----------
    topology : Topology
        The chosen antichain's complex (``report.ok`` unless nothing worked).
    plain : Topology
        The plain level's complex.
    fields : dict
        The fields of :class:`UniformRepair` it sets.
    """

    topology: Topology
    plain: Topology
    fields: dict


def _level_topology(tree: FiedlerTree, level: int) -> Topology:
    """The plain level's complex (patches checked), built once per tree and level (``tree._cache``)."""
    cache = tree._cache.setdefault("dual.level_topologies", {})
    topo = cache.get(int(level))
    if topo is None:
        topo = cache[int(level)] = level_topology(tree, int(level), True)
    return topo


def _repaired(tree: FiedlerTree, source: int, topo: Topology, options: UniformOptions):
    """A level's antichain repaired: ``(face_patch, topology, rounds, choices)``.

    Built once per tree, level and ``max_rounds`` (``tree._cache``): the choice of a level
    tries its neighbours' repairs, and :func:`fit_size` chooses a finer level's antichain again.
    """
    cache = tree._cache.setdefault("dual.repairs", {})
    key = (int(source), int(options.max_rounds))
    if key not in cache:
        fp = tree.labels_at(source)
        if topo.report.ok:
            cache[key] = (fp, topo, 0, {})
        else:
            out = repair_antichain(tree, fp, topo, max_rounds=options.max_rounds)
            cache[key] = (out.face_patch, out.topology, out.rounds, out.choices)
    fp, topo, rounds, choices = cache[key]
    return fp, topo, rounds, dict(choices)


def _balanced(tree: FiedlerTree, source: int, fp: np.ndarray, topo: Topology, target: int,
              options: UniformOptions) -> tuple[np.ndarray, Topology, int]:
    """:func:`~fiedler.core.dual.repair.balance_antichain` of a level's repair, once per tree, level and size."""
    cache = tree._cache.setdefault("dual.balanced", {})
    key = (int(source), int(options.max_rounds), int(target))
    if key not in cache:
        cache[key] = balance_antichain(tree, fp, topo, target)
    return cache[key]


def choose_antichain(tree: FiedlerTree, level: int, repair: bool = True,
                     options: UniformOptions = DEFAULT_OPTIONS, log: _Log | None = None) -> AntichainChoice:
    """Stage 1: the antichain whose dual is the level's mesh -- *how a level's dual is chosen*.

    The plain level where it has the closed-ball property (or with ``repair`` False).
    Otherwise its patches repaired (:func:`~fiedler.core.dual.repair.repair_antichain`) and
    balanced to the level's size (:func:`~fiedler.core.dual.repair.balance_antichain`); where
    that is off by more than :func:`within_tolerance` allows, the next finer levels (at most
    ``options.max_finer``, not past the tree's depth), repaired and coarsened to the size,
    until one is within it; the closest to the size wins. Where no repair works, the plain
    level with its violations (``failed``); no repair is tried where no antichain of the tree
    can have the property (:func:`~fiedler.core.dual.repair.unrepairable_leaves`).
    """
    log = log if log is not None else _Log()
    level = int(level)
    log.start()
    plain = _level_topology(tree, level)
    level_ids = plain.patch_ids
    target = int(level_ids.size)
    fields = dict(level=level, level_report=plain.report, level_patches=target,
                  bad_patches=int(np.count_nonzero(plain.bad_patches)))
    if plain.report.ok or not repair:
        log.add("choose", "level", note="the plain level" + ("" if plain.report.ok else ", violations and all"),
                patches=target, violations=int(plain.report.violations))
        return AntichainChoice(plain, plain, fields)
    stuck = unrepairable_leaves(tree)
    if stuck.size:
        fields.update(failed=True, source_level=level)
        log.add("choose", "repair", ran=False, kept=False,
                note=f"skipped: no antichain of the tree has the closed-ball property ({stuck.size} leaf patches, "
                     f"e.g. node {int(stuck[0])}, touch two boundary loops each: a patch holding one pinches "
                     f"against the boundary or is not a disk); level {level} is left with its violations "
                     f"({plain.report.kinds()})", leaves=int(stuck.size))
        return AntichainChoice(plain, plain, fields)
    best, left = None, plain.report
    rounds, choices = 0, {}
    last = min(level + options.max_finer, tree.depth)
    # the level, then the finer levels; where none is within the size (at a tree's deepest
    # levels no finer level may exist), the coarser levels repaired and split up to the size
    sources = list(range(level, last + 1)) + list(range(level - 1, max(level - options.max_finer, 2) - 1, -1))
    for source in sources:
        if source < level and best is not None and within_tolerance(best[0].patch_ids.size, target, options):
            break
        topo = plain if source == level else _level_topology(tree, source)
        fp, topo, r, c = _repaired(tree, source, topo, options)
        rounds += r
        for key, value in c.items():
            choices[key] = choices.get(key, 0) + value
        if not topo.report.ok:
            log.add("choose", "repair", ran=True, kept=False, note=f"level {source}: the repair left "
                    f"{topo.report.violations} violations ({topo.report.kinds()})", level=source, rounds=r)
            if source == level:
                left = topo.report
            continue
        fp, topo, balanced = _balanced(tree, source, fp, topo, target, options)
        off = abs(int(topo.patch_ids.size) - target)
        better = best is None or off < abs(int(best[0].patch_ids.size) - target)
        log.add("choose", "repair" if source == level else "finer level" if source > level else "coarser level",
                kept=better,
                note=f"level {source} repaired and balanced: {topo.patch_ids.size} patches for {target}",
                level=source, rounds=r, balanced=balanced)
        if better:
            best = (topo, source, balanced)
        if within_tolerance(topo.patch_ids.size, target, options):
            break
    fields.update(rounds=rounds, choices=choices)
    if best is None:
        fields.update(failed=True, source_level=level)
        note = (f"no repair of level {level}, of the finer levels up to {last} or of the coarser levels "
                f"down to {sources[-1]} removes the closed-ball violations (level {level} repaired: "
                f"{left.kinds()})")
        if left.boundary_pinches:
            note += ("; a boundary pinch no antichain removes is a patch between two boundary loops closer than "
                     "the tree's finest patches")
        log.add("choose", "fallback", kept=False, note=note)
        return AntichainChoice(plain, plain, fields)
    topo, source, balanced = best
    fields.update(repaired=True, balanced=balanced, source_level=source,
                  **_changes(tree, level, level_ids, topo.patch_ids))
    return AntichainChoice(topo, plain, fields)


# --- stage 2: embed ---------------------------------------------------------------------------

def embed(tree: FiedlerTree, topology: Topology, alpha: float = 0.0, log: _Log | None = None) -> DualMesh:
    """Stage 2: the dual mesh of a complex, its vertices at the patches' positions.

    ``alpha``: 0 the patches' centroids .. 1 their quadric points.
    """
    log = log if log is not None else _Log()
    log.start()
    mesh = tree_mesh(tree, topology, alpha)
    log.add("embed", "positions", mesh, note=f"alpha {alpha:g}")
    return mesh


# --- stage 3: fit the size --------------------------------------------------------------------

def _collapsed_dual(mesh: DualMesh, vertices: np.ndarray, faces: np.ndarray, source: np.ndarray) -> DualMesh:
    """The dual ``mesh`` after collapses: its rows ``source`` ((q,) int64) at new positions and faces."""
    bad = mesh.bad_patches[source] if mesh.bad_patches.size else mesh.bad_patches
    return DualMesh(vertices=vertices, faces=faces, patch_ids=mesh.patch_ids[source], report=mesh.report,
                    face_zero_cell=np.full(faces.shape[0], -1, dtype=np.int64), bad_patches=bad)


def fit_size(tree: FiedlerTree, choice: AntichainChoice, mesh: DualMesh, alpha: float = 0.0,
             options: UniformOptions = DEFAULT_OPTIONS, log: _Log | None = None) -> tuple[DualMesh, dict]:
    """Stage 3: a repaired dual off the level's size brought to it by edge collapses.

    With too many vertices, ``mesh`` itself; with too few, the repaired dual of the first
    finer level (at most ``options.max_finer``) with at least as many. Returns the mesh and the
    fields of :class:`UniformRepair` that change (none, and ``mesh`` as it was, where the mesh
    has the size or the collapses do not come within :func:`within_tolerance` of it).
    """
    log = log if log is not None else _Log()
    target = int(choice.plain.patch_ids.size)
    level = int(choice.fields["level"])
    if not choice.fields.get("repaired") or within_tolerance(mesh.vertices.shape[0], target, options):
        return mesh, {}
    log.start()
    source, start = level, mesh
    if mesh.vertices.shape[0] < target:
        start = None
        for finer in range(level + 1, min(level + options.max_finer, tree.depth) + 1):
            c = choose_antichain(tree, finer, True, options, _Log())
            if c.topology.report.ok and c.topology.patch_ids.size >= target:
                source, start = finer, tree_mesh(tree, c.topology, alpha)
                break
        if start is None:
            log.add("fit", "collapse", mesh, ran=False, kept=False,
                    note=f"{mesh.vertices.shape[0]} vertices for {target}: no finer level has enough to collapse")
            return mesh, {}
    c = collapse_to_size(start.vertices, start.faces, target, surface_projector(tree))
    if not within_tolerance(c.vertices.shape[0], target, options):
        log.add("fit", "collapse", mesh, kept=False, note=f"the collapses stopped at {c.vertices.shape[0]} vertices")
        return mesh, {}
    out = _collapsed_dual(start, c.vertices, c.faces, c.source)
    log.add("fit", "collapse", out, note=f"from level {source}", collapsed=c.collapsed)
    fields = dict(collapsed=c.collapsed, source_level=source)
    fields.update(_changes(tree, level, choice.plain.patch_ids, np.asarray(start.patch_ids)))
    return out, fields


# --- stage 4: improve -------------------------------------------------------------------------

class _Context(NamedTuple):
    """What the improve steps share: the tree's indices, the options and policy, the floor and the log."""

    tree: FiedlerTree
    options: UniformOptions
    policy: QualityPolicy
    floor: float
    log: _Log
    surface: ProximityIndex
    project: Callable[[np.ndarray], np.ndarray]
    watch: np.ndarray
    gaps: dict
    promised: bool
    reach: tuple[np.ndarray, np.ndarray]

    def gap(self, mesh: DualMesh) -> float:
        """Exact largest distance of the input's vertices to a mesh (float), measured once per mesh.

        The guard points first: their largest exact distance is a lower bound, and an input
        vertex at ``r`` from its nearest guard point is at most ``r`` farther than that point's
        upper bound; only the vertices whose bound exceeds the lower bound are measured too.
        """
        known = self.gaps.get(id(mesh))
        if known is None or known[0] is not mesh:
            index = ProximityIndex(mesh.vertices, mesh.faces)
            low = index.largest_distance(self.watch)
            if self.watch.shape[0] == self.tree.input_vertices.shape[0]:  # every input vertex is a guard point
                known = self.gaps[id(mesh)] = (mesh, low)
                return low
            nearest, r = self.reach
            rest = self.tree.input_vertices[index.distance_bounds(self.watch)[nearest] + r > low]
            known = self.gaps[id(mesh)] = (mesh, max(low, index.largest_distance(rest)) if rest.shape[0] else low)
        return known[1]

    def boundary_mask(self, mesh: DualMesh) -> np.ndarray:
        """The mesh's boundary vertices, (p,) bool."""
        on = np.zeros(mesh.vertices.shape[0], dtype=bool)
        on[boundary_loops(mesh.faces, mesh.vertices.shape[0]).src] = True
        return on

    def distances(self, vertices: np.ndarray) -> dict:
        """``distance_mean`` and ``distance_max`` of vertices to the input, in bounding-box diagonals."""
        diag = float(np.linalg.norm(np.ptp(self.tree.input_vertices, axis=0))) or 1.0
        dist = self.surface.distances(vertices) / diag
        return {"distance_mean": float(dist.mean()), "distance_max": float(dist.max())}


def _context(tree: FiedlerTree, options: UniformOptions, floor: float, log: _Log, vertices: int) -> _Context:
    surface = surface_projector(tree)
    promised = int(vertices) >= promised_size(tree, options)
    watch = np.asarray(tree.input_vertices, dtype=np.float64)
    cap = options.guard_points if promised else options.small_guard_points
    stride = max(1, -(-watch.shape[0] // cap))
    # with every input vertex a guard point, :meth:`_Context.gap` needs no bound of the others
    reach = (np.zeros(0, dtype=np.int64), np.zeros(0)) if stride == 1 else tree._cache.get(f"dual.guard_reach.{stride}")
    if reach is None:
        from scipy.spatial import cKDTree

        r, nearest = kd_query(cKDTree(watch[::stride]), watch)
        # the bound's round-off: distances are float64 sums of a few products
        reach = tree._cache[f"dual.guard_reach.{stride}"] = (nearest.astype(np.int64), r * (1 + 1e-9) + 1e-12)
    return _Context(tree, options, QualityPolicy(options.quality_target), floor, log, surface,
                    partial(surface.__call__, k=options.candidate_k), watch[::stride], {}, promised, reach)


def _moved(mesh: DualMesh, vertices: np.ndarray, faces: np.ndarray) -> DualMesh:
    """``mesh`` with new positions and faces; ``face_zero_cell`` -1 where a triangle changed."""
    zc = mesh.face_zero_cell
    if zc.size:
        zc = np.where((faces == mesh.faces).all(axis=1), zc, -1)
    return DualMesh(vertices=vertices, faces=faces, patch_ids=mesh.patch_ids, report=mesh.report,
                    face_zero_cell=zc, bad_patches=mesh.bad_patches)


def _relax(ctx: _Context, mesh: DualMesh, options: RelaxOptions, name: str) -> Candidate:
    """:func:`~fiedler.core.dual.surface.relax_dual` as a candidate (``lloyd``: whether Lloyd rounds ran)."""
    ctx.log.start()
    relaxed, more = relax_dual(ctx.tree, mesh, options)
    more["lloyd"] = options.lloyd > 0
    rr = radius_ratio(relaxed.vertices, relaxed.faces)
    ctx.log.add("improve", name, relaxed, rr, kept=False, flips=more["flips"], moved=more["moved"],
                guarded=more["guarded"])
    return Candidate(relaxed, rr, more)


def _direct_step(ctx: _Context, cand: Candidate, name: str = "direct") -> Candidate:
    """The direct quality step on a candidate that misses the target -- *its stopping rule is here*.

    :func:`~fiedler.core.dual.optimize.optimize_quality` (every vertex tries points of the input
    around it and takes the one that most raises its triangles' radius ratios) with the farthest
    of the guard points bounded by ``gap_steps[i]`` times where the relaxation left it, one
    factor after the other, stopping as soon as :meth:`QualityPolicy.meets`. Where the candidate
    meets the mean and only some triangles miss the smallest radius ratio, first only the vertices
    within ``local_rings`` rings of them move (:func:`_local_repair`: seconds less on a mesh of
    thousands with one sliver). Kept where :meth:`QualityPolicy.keeps_direct`; the stats gain
    ``optimized`` (moves kept, 0: none).
    """
    stats = dict(cand.stats, optimized=0)
    if ctx.policy.meets(cand.rr):
        return cand._replace(stats=stats)
    ctx.log.start()
    mesh = cand.mesh
    on_bnd = ctx.boundary_mask(mesh)
    ref = tree_normals(ctx.tree)[mesh.patch_ids]
    local = _local_repair(ctx, cand, on_bnd, ref) if float(cand.rr.mean()) >= ctx.policy.target[0] else None
    if local is not None:
        out = local.result
        stats.update(optimized=out.moves, flips=stats.get("flips", 0) + out.flips, **ctx.distances(out.vertices))
        done = Candidate(_moved(mesh, out.vertices, out.faces), local.rr, stats)
        ctx.log.add("improve", name, done.mesh, local.rr, kept=False,
                    note=f"local: the {local.active} vertices within {ctx.options.local_rings} rings of the "
                         f"triangles below {ctx.policy.target[1]:g}", moves=out.moves, flips=out.flips, full_runs=0)
        return done
    # the guard's start (its points' largest distance to the mesh): measured by the first run where its factor is 1
    start = None if ctx.options.gap_steps[0] == 1.0 else largest_gap(mesh.vertices, mesh.faces, ctx.watch)
    x, f, moves, flips = mesh.vertices, mesh.faces, 0, 0
    factor = ctx.options.gap_steps[0]
    full = 0
    for factor in ctx.options.gap_steps:
        # the screened candidates first (cheap); where they miss the target, every candidate at
        # the same bound before the bound is let out (a looser bound uncovers the input)
        for screen in dict.fromkeys((ctx.options.optimize_screen, 0) if ctx.promised else
                                    (ctx.options.optimize_screen,)):
            out = optimize_quality(x, f, ctx.project, boundary_projector(ctx.tree), on_bnd, guard_points=ctx.watch,
                                   bound=None if start is None else factor * start, vertex_normals=ref,
                                   sweeps=ctx.options.optimize_sweeps, screen=screen, tail=ctx.options.optimize_tail)
            start = out.bound if start is None else start
            x, f, moves, flips = out.vertices, out.faces, moves + out.moves, flips + out.flips
            full += screen == 0
            new_rr = radius_ratio(x, f)
            if ctx.policy.meets(new_rr):
                break
        if ctx.policy.meets(new_rr):
            break
    if not ctx.policy.keeps_direct(cand.rr, new_rr, moves, ctx.floor):
        ctx.log.add("improve", name, cand.mesh, cand.rr, kept=False, note="no gain", moves=moves)
        return cand._replace(stats=stats)
    stats.update(optimized=moves, flips=stats.get("flips", 0) + flips, **ctx.distances(x))
    out = Candidate(_moved(mesh, x, f), new_rr, stats)
    ctx.log.add("improve", name, out.mesh, new_rr, kept=False, note=f"gap bound x{factor:g}" + (
        f"; {full} runs with every candidate where the screened ones missed" if full else ""), moves=moves,
        flips=flips, full_runs=full)
    return out


class _LocalRepair(NamedTuple):
    """What :func:`_local_repair` made: the quality step's result, its radius ratios, (m,) float64,
    and the count of vertices that could move."""

    result: OptimizeResult
    rr: np.ndarray
    active: int


def _local_repair(ctx: _Context, cand: Candidate, on_bnd: np.ndarray, ref: np.ndarray) -> _LocalRepair | None:
    """The quality step on the vertices near the triangles below the target's smallest radius ratio.

    The guard's bound is the guard points' largest distance as the candidate leaves it (the
    input no less covered). None where it misses the target (then the whole mesh's quality
    step runs).
    """
    mesh = cand.mesh
    corners = np.zeros(mesh.vertices.shape[0], dtype=bool)
    corners[mesh.faces[cand.rr < ctx.policy.target[1]].ravel()] = True
    active = _grow(corners, mesh.faces, ctx.options.local_rings)
    # every sweep that moves runs: the few vertices' gains are small beside the whole mesh's tail
    out = optimize_quality(mesh.vertices, mesh.faces, ctx.project, boundary_projector(ctx.tree), on_bnd,
                           guard_points=ctx.watch, vertex_normals=ref, sweeps=ctx.options.optimize_sweeps,
                           active=active, screen=ctx.options.optimize_screen, tail=0.0)
    rr = radius_ratio(out.vertices, out.faces)
    if not (ctx.policy.meets(rr) and ctx.policy.keeps_direct(cand.rr, rr, out.moves, ctx.floor)):
        return None
    return _LocalRepair(out, rr, int(np.count_nonzero(active)))


def _rebalanced_mesh(start: DualMesh, r) -> DualMesh:
    """The dual ``start`` after :func:`~fiedler.core.dual.rebalance.rebalance_boundary` (patch ids kept sorted)."""
    order = np.argsort(start.patch_ids[r.source], kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    bad = start.bad_patches[r.source[order]] if start.bad_patches.size else start.bad_patches
    return DualMesh(vertices=r.vertices[order], faces=rank[r.faces], patch_ids=start.patch_ids[r.source[order]],
                    report=start.report, face_zero_cell=np.full(r.faces.shape[0], -1, dtype=np.int64),
                    bad_patches=bad)


def _rebalance_step(ctx: _Context, cand: Candidate, options: RelaxOptions, name: str = "rebalance") -> Candidate:
    """An open mesh's boundary vertices moved inside and relaxed again, where that pays.

    Each round, every ratio of ``rebalance_ratios``
    (:func:`~fiedler.core.dual.rebalance.rebalance_boundary`) is judged after a quick
    relaxation (``rebalance_quick`` rounds: the cheap measure); then they are relaxed in full
    (``options``), the most promising first, until one is kept
    (:meth:`QualityPolicy.keeps_rebalanced`; relaxing only the most promising loses the target
    on torus-6-holes level 7); up to ``rebalance_rounds`` rounds, each from the mesh kept,
    while one improves. The stats gain ``rebalanced``: the collapse-and-split pairs
    made in the mesh kept.
    """
    o = ctx.options
    stats = dict(cand.stats, rebalanced=0)
    ctx.log.start()
    gap0 = ctx.gap(cand.mesh)
    best = ctx.policy.key(cand.rr, ctx.floor)
    keep = cand._replace(stats=stats)
    quick = replace(options, lloyd=min(options.lloyd, o.rebalance_quick), iterations=min(options.iterations,
                                                                                          o.rebalance_quick))
    total = tried = full = 0
    for _round in range(o.rebalance_rounds):
        start, picks = keep.mesh, []
        for ratio in o.rebalance_ratios:
            r = rebalance_boundary(start.vertices, start.faces, surface_projector(ctx.tree),
                                   boundary_projector(ctx.tree), ratio)
            if r.collapsed + r.grown == 0:
                continue
            moved = _rebalanced_mesh(start, r)
            # two ratios often move the same vertices: the same mesh is relaxed and judged once
            if any(np.array_equal(moved.faces, m.faces) and np.array_equal(moved.vertices, m.vertices)
                   for _key, _i, m, _pairs in picks):
                continue
            rough = relax_dual(ctx.tree, moved, quick)[0]
            tried += 1
            picks.append((ctx.policy.key(radius_ratio(rough.vertices, rough.faces), ctx.floor), -len(picks), moved,
                          r.collapsed + r.grown))
        found = False
        for _key, _i, moved, pairs in sorted(picks, key=lambda c: c[:2], reverse=True):  # the most promising first
            relaxed, more = relax_dual(ctx.tree, moved, options)
            full += 1
            more["lloyd"] = options.lloyd > 0
            rr = radius_ratio(relaxed.vertices, relaxed.faces)
            key = ctx.policy.key(rr, ctx.floor)
            if ctx.policy.keeps_rebalanced(key, best, ctx.gap(relaxed), gap0, o.rebalance_gap):
                best, found = key, True
                total += pairs
                keep = Candidate(relaxed, rr, dict(more, rebalanced=total))
                break
        if not found:
            break
    ctx.log.add("improve", name, keep.mesh, keep.rr, kept=False,
                note=f"{tried} quick and {full} full relaxations of rebalanced meshes", rebalanced=total)
    return keep


def _relaxations(ctx: _Context, mesh: DualMesh) -> Candidate:
    """The relaxed mesh :func:`improve` goes on with.

    The relaxation with Lloyd rounds where it meets the target. Otherwise the rescue
    candidates, each only where a cheap measure says it can pay (the records say which ran):
    the direct quality step on it; on an open mesh, the boundary rebalanced then the direct
    step, only where the direct step alone misses the target; then the same from the
    smoothing-only relaxation, only where no candidate meets the target yet (the Lloyd rounds
    cover the input better than smoothing alone, and the coverage step follows).
    :meth:`QualityPolicy.choose` picks among them.
    """
    o = ctx.options
    relaxed = _relax(ctx, mesh, o.relax, "relax")
    if ctx.policy.meets(relaxed.rr):
        ctx.log.records[-1] = replace(ctx.log.records[-1], kept=True, note="meets the target")
        return relaxed._replace(stats=dict(relaxed.stats, rebalanced=0, optimized=0))
    candidates: list[Candidate] = []

    def gap(c: Candidate) -> float:
        return ctx.gap(c.mesh)

    is_open = bool(boundary_loops(mesh.faces, mesh.vertices.shape[0]).n_loops)
    if not ctx.promised:
        direct = _direct_step(ctx, relaxed._replace(stats=dict(relaxed.stats, rebalanced=0)))
        note = (f"skipped: {mesh.vertices.shape[0]} vertices, below the promised "
                f"{promised_size(ctx.tree, o)} (the target is not promised there)")
        for step in ("relax (smoothing only)",) + (("rebalance",) if is_open else ()):
            ctx.log.add("improve", step, ran=False, kept=False, note=note)
        chosen = ctx.policy.choose([direct], gap, ctx.floor)
        ctx.log.add("improve", "select", chosen.mesh, chosen.rr, note="below the promised size: the direct step")
        return chosen
    for options, tag in ((o.relax, ""), (o.smoothing_only, " (smoothing only)")):
        if options is not o.relax:
            if any(ctx.policy.meets(c.rr) for c in candidates):
                for step in ("relax", "direct") + (("rebalance",) if is_open else ()):
                    ctx.log.add("improve", step + tag, ran=False, kept=False,
                                note="skipped: a candidate meets the target (the coverage step follows)")
                continue
            relaxed = _relax(ctx, mesh, options, "relax" + tag)
        direct = _direct_step(ctx, relaxed._replace(stats=dict(relaxed.stats, rebalanced=0)), "direct" + tag)
        candidates.append(direct)
        if not is_open:
            continue
        if not o.rebalance_always and (ctx.policy.meets(direct.rr) or any(ctx.policy.meets(c.rr) for c in candidates)):
            ctx.log.add("improve", "rebalance" + tag, ran=False, kept=False,
                        note="skipped: a candidate meets the target")
            continue
        moved = _rebalance_step(ctx, relaxed, options, "rebalance" + tag)
        if moved.stats["rebalanced"]:
            candidates.append(_direct_step(ctx, moved, "direct after rebalance" + tag))
    chosen = ctx.policy.choose(candidates, gap, ctx.floor)
    ctx.log.add("improve", "select", chosen.mesh, chosen.rr,
                note=f"of {len(candidates)} candidates, " + ("the one meeting the target closest to the input"
                                                             if ctx.policy.meets(chosen.rr) else "the best"))
    return chosen


def _grow(mask: np.ndarray, faces: np.ndarray, rings: int) -> np.ndarray:
    """The vertices within ``rings`` one-rings of ``mask`` ((p,) bool), (p,) bool."""
    out = np.asarray(mask, dtype=bool).copy()
    for _ in range(int(rings)):
        out[faces[any_of_three(out[faces])].ravel()] = True
    return out


def _cover_step(ctx: _Context, cand: Candidate) -> Candidate:
    """A mesh that meets the target with the input's farthest points covered better.

    ``cover_rounds`` rounds of :func:`~fiedler.core.dual.optimize.improve_cover` (the corners
    nearest the farthest input vertices move towards them, spending at most ``cover_spend`` of
    the mean radius ratio above the target, no triangle below ``cover_floor`` that was not),
    then :func:`~fiedler.core.dual.optimize.optimize_quality` on the vertices moved and their
    neighbours (the input no less covered than after the move). Kept where
    :meth:`QualityPolicy.keeps_cover`; the stats gain ``covered``, the coverage moves kept.
    """
    o = ctx.options
    stats = dict(cand.stats, covered=0)
    if not ctx.policy.meets(cand.rr) or o.cover_rounds <= 0:
        ctx.log.add("improve", "cover", ran=False, kept=False,
                    note="skipped: " + ("the mesh misses the target" if o.cover_rounds > 0 else "no rounds"))
        return cand._replace(stats=stats)
    ctx.log.start()
    mesh = cand.mesh
    on_bnd = ctx.boundary_mask(mesh)
    # the points well inside the largest gap cannot reach it in these few moves (the result is checked on all)
    near = ProximityIndex(mesh.vertices, mesh.faces, k=o.mesh_k).distances(ctx.watch)
    watch = ctx.watch[near > o.cover_band * near.max()]
    curve, ref = boundary_projector(ctx.tree), tree_normals(ctx.tree)[mesh.patch_ids]
    x, f, moves, flips = mesh.vertices, mesh.faces, 0, 0
    target = ctx.policy.target
    for _round in range(o.cover_rounds):
        now = radius_ratio(x, f)
        c = improve_cover(x, f, ctx.project, curve, on_bnd, watch,
                          target=(target[0] + o.cover_spend * (float(now.mean()) - target[0]), o.cover_floor),
                          screen=o.cover_screen, directions=o.cover_directions)
        if not c.moves:
            break
        active = _grow(rows_differ(c.vertices, x), f, 1)
        q = optimize_quality(c.vertices, c.faces, ctx.project, curve, on_bnd, guard_points=watch, vertex_normals=ref,
                             sweeps=o.cover_sweeps, active=active, screen=o.optimize_screen,
                             tail=o.optimize_tail)
        if not ctx.policy.meets(radius_ratio(q.vertices, q.faces)):
            break
        x, f, moves, flips = q.vertices, q.faces, moves + c.moves + q.moves, flips + q.flips
    if not moves:
        ctx.log.add("improve", "cover", mesh, cand.rr, kept=False, note="no move pays")
        return cand._replace(stats=stats)
    moved = _moved(mesh, x, f)
    rr = radius_ratio(x, f)
    if not ctx.policy.keeps_cover(rr, ctx.gap(moved), ctx.gap(mesh)):
        ctx.log.add("improve", "cover", moved, rr, kept=False, note="the input is not closer", moves=moves)
        return cand._replace(stats=stats)
    stats.update(covered=moves, flips=stats.get("flips", 0) + flips, **ctx.distances(x))
    ctx.log.add("improve", "cover", moved, rr, moves=moves, flips=flips)
    return Candidate(moved, rr, stats)


def improve(tree: FiedlerTree, mesh, relax: bool = True, in_patches: bool = True,
            options: UniformOptions = DEFAULT_OPTIONS, log: _Log | None = None) -> tuple[DualMesh, dict]:
    """Stage 4: the in-patch clean-up, the relaxation and its rescue candidates, the coverage step.

    :func:`~fiedler.core.dual.cleanup.clean_dual` (skipped with ``in_patches`` False: after
    collapses the vertices no longer stand for an antichain), then with ``relax`` the
    relaxation on the input (:func:`_relaxations`: where it misses the target, the direct
    quality step, the boundary rebalancing and the smoothing-only relaxation as candidates),
    then the coverage step (:func:`_cover_step`). The vertex count, Euler characteristic and
    boundary loops stay. The relaxed mesh is kept only if no triangle is below
    ``min(0.5, the clean-up's worst)``.

    Returns
    -------
    mesh : DualMesh
    stats : dict
        As :func:`finish_uniform`'s.
    """
    log = log if log is not None else _Log()
    log.start()
    log.tell(0.0, "cleaning the dual mesh")
    if in_patches:
        out, stats = clean_dual(tree, mesh)
        log.add("improve", "clean", out, flips=stats.get("flips", 0), moved=stats.get("moved", 0))
    else:
        out, stats = mesh, {"flips": 0, "moved": 0, "repaired": 0}
        log.add("improve", "clean", out, ran=False, note="skipped: the vertices no longer stand for patches")
    if not (relax and out.report.ok and out.faces.shape[0]):
        return out, stats
    # the relaxation must not leave a triangle worse than min(0.5, the clean-up's worst)
    floor = min(0.5, float(radius_ratio(out.vertices, out.faces).min())) - 1e-12
    ctx = _context(tree, options, floor, log, out.vertices.shape[0])
    log.tell(0.1, "relaxing the dual mesh on the input")
    chosen = _relaxations(ctx, out)
    log.tell(0.8, "covering the input better")
    chosen = _cover_step(ctx, chosen)
    stats = dict(stats)
    for key, value in chosen.stats.items():
        stats[key if key.startswith("distance") else f"relax_{key}"] = value
    stats["relax_kept"] = bool(chosen.rr.min() >= floor)
    if stats["relax_kept"]:
        out = chosen.mesh
    else:
        stats.update(ctx.distances(out.vertices))
        log.add("improve", "fallback", out, kept=True, note="the relaxed mesh had a triangle below the clean-up's "
                "worst: the cleaned mesh is kept")
    log.tell(1.0, "dual mesh ready")
    return out, stats


def finish_uniform(tree: FiedlerTree, mesh, relax: bool = True, in_patches: bool | None = None,
                   options: UniformOptions = DEFAULT_OPTIONS, progress: Progress | None = None,
                   records: list | None = None) -> tuple:
    """Stage 4 (:func:`improve`) on a mesh of stage 3: the clean-up of a uniform mesh.

    Parameters
    ----------
    tree : FiedlerTree
    mesh : DualMesh or MeshResult
        Without closed-ball violations (else returned unchanged).
    relax : bool
        Run the relaxation on the input surface after the in-patch clean-up.
    in_patches : bool, optional
        False skips the in-patch clean-up. Default: False for a :func:`uniform_mesh` result
        whose ``details.collapsed`` > 0.
    options : UniformOptions
    progress : callable, optional
        ``progress(fraction, message)``.
    records : list, optional
        The step records (:class:`StepRecord`) are appended to it.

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
    log = _Log(progress)
    out, stats = improve(tree, mesh, relax, in_patches, options, log)
    if records is not None:
        records.extend(log.records)
    return out, stats


def _pipeline(tree: FiedlerTree, level: int, repair: bool, clean: bool, alpha: float, relax: bool,
              options: UniformOptions, progress: Progress | None) -> MeshResult:
    level = int(level)
    log = _Log(progress, (0.0, 0.15))
    log.tell(0.0, f"choosing the patches of level {level}")
    choice = choose_antichain(tree, level, repair, options, log)
    mesh = embed(tree, choice.topology, alpha, log)
    fields = dict(choice.fields)
    if choice.topology.report.ok:
        mesh, more = fit_size(tree, choice, mesh, alpha, options, log)
        fields.update(more)
    log.tell(1.0, "dual mesh of the patches ready")
    stats = None
    if clean and mesh.report.ok:
        log.span = (0.15, 1.0)
        mesh, stats = improve(tree, mesh, relax, not fields.get("collapsed"), options, log)
    return MeshResult.from_dual(mesh, kind="uniform", target=2 ** level,
                                details=UniformRepair(clean_stats=stats, steps=tuple(log.records), **fields))


def raw_dual(tree: FiedlerTree, level: int, alpha: float = 0.0, repair: bool = True,
             options: UniformOptions = DEFAULT_OPTIONS) -> MeshResult:
    """The cheap part of :func:`uniform_mesh` (stages 1-3, no improvement): a level's dual to show at once.

    Its patches chosen (violations repaired), embedded and fitted to the size; typically a
    few tenths of a second where :func:`uniform_mesh` takes seconds. ``details.steps`` holds
    the three stages' records.
    """
    return _pipeline(tree, level, repair, False, alpha, False, options, None)


def uniform_mesh(tree: FiedlerTree, level: int, repair: bool = True, clean: bool = True, alpha: float = 0.0,
                 max_rounds: int = 8, relax: bool = True, options: UniformOptions | None = None,
                 progress: Progress | None = None) -> MeshResult:
    """Dual mesh of a level, with its closed-ball violations repaired at (nearly) the level's size.

    The four stages: :func:`choose_antichain`, :func:`embed`, :func:`fit_size`, then with
    ``clean`` (on a mesh without violations) :func:`improve`. Where no repair removes the
    level's violations, the plain level mesh is returned with its violations counted and
    ``details.failed`` set (``details.summary()`` says so).

    Parameters
    ----------
    tree : FiedlerTree
    level : int
    repair : bool
        False gives the plain level mesh, violations and all.
    clean : bool
        Run stage 4 (the in-patch clean-up, then with ``relax`` the relaxation on the input
        and the quality and coverage steps).
    alpha : float
        Dual vertex positions, 0 (centroids) .. 1 (quadric points).
    max_rounds : int
        Repair rounds tried (``options.max_rounds``).
    relax : bool
        With ``clean``: relax the mesh on the input surface, for radius ratios of about 0.95
        and the input covered as a CVT remesher covers it.
    options : UniformOptions, optional
    progress : callable, optional
        ``progress(fraction, message)``, fraction 0 .. 1, called as the stages go.

    Returns
    -------
    MeshResult
        ``kind="uniform"``, ``target = 2 ** level``; ``details`` is the :class:`UniformRepair`
        (``details.steps``: every step's :class:`StepRecord`).
    """
    o = options if options is not None else DEFAULT_OPTIONS
    if int(max_rounds) != o.max_rounds:
        o = replace(o, max_rounds=int(max_rounds))
    return _pipeline(tree, level, repair, clean, alpha, relax, o, progress)
