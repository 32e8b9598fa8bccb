"""Build the Fiedler tree of a surface, one whole level at a time (paper, section 3.1).

Every level solves the Fiedler vectors of all its patches together, in parts shared
out between this process and the helper processes there are
(:mod:`fiedler.core.tree.patches`, :mod:`fiedler.core.tree.worker`; the tree is the
same for any number of them, none included), cuts all of them
along their zero sets in one vectorised pass (:mod:`fiedler.core.tree.cut`) and
relabels the triangles: the child of larger area of node ``k`` is ``2k``, the
other ``2k + 1``.

Details that keep the tree well defined:

- Near-zero values are pushed away from zero by a seeded random factor
  (section 3.1; :mod:`fiedler.core.tree.patches`), so cuts leave no slivers.
- Fragments: when a cut leaves a child in several pieces, the pieces other than
  its largest are given to the sibling they touch, so children stay connected.
- Disconnected patches (a mesh of several components, or a fragment that touches
  no sibling) are split by grouping their components in two of similar area.
- Patches finer than the input (under 1/16 of the input triangles they touch) are not split:
  cutting them only subdivides flat triangles, exponentially in the levels. Nor are patches
  with fewer than ``MIN_FACES`` triangles; at most
  ``MAX_LEVELS`` levels are built (per-node arrays have ``2 ** (levels + 1)`` entries).

Two cuts (``cut=``):

- ``"exact"`` (the paper's method): every level is solved on the refined mesh, whose
  vertices and triangles grow with every cut (6-9x the input by the deep levels).
- ``"symbolic"``: every level is solved on the *input's* hat functions restricted to
  the patch (:func:`fiedler.core.tree.patches.piece_fiedler`): a patch is a set of
  cells, the part of one input triangle it covers, and its problem has one row per
  (patch, input vertex) however often the surface was cut. The cut is still exact:
  the zero set of the linear interpolant inside every input triangle, made on the
  refined mesh by the same :func:`~fiedler.core.tree.cut.cut_mesh`, with the value
  at every refined vertex taken from its barycentric coordinates in its input
  triangle (kept exactly, as weights of input vertices, through every cut), so the
  refined mesh only records where the pieces are and is never solved on.

The build is a generator (:func:`iter_build`) that yields a :class:`Progress`
after every step and a snapshot of the tree after every level; closing it cancels
the build between two steps. :func:`build_tree` drives it to the end.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from fiedler.core.errors import BuildCancelled, FiedlerError
from fiedler.core.formats.loading import MIN_EXTENT
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import face_areas, unit_scale
from fiedler.core.mesh.operators import corner_cotangents
from fiedler.core.mesh.topology import face_components, face_pairs
from fiedler.core.tree.cut import cut_mesh
from fiedler.core.tree.patches import SPLIT_MIN_FACES, PatchSolution, level_fiedler, level_piece_fiedler
from fiedler.core.tree.tree import FiedlerTree, SplitKind, StopReason, level_seed
from fiedler.core.tree.treefile import check_seed
from fiedler.core.tree.worker import SolvePool, SolveWorker

__all__ = ["MIN_FACES", "MAX_LEVELS", "CUTS", "DEFAULT_CUT", "Progress", "build_tree", "iter_build"]

MIN_FACES = 2
MAX_LEVELS = 20
#: The ways to cut a patch (see the module notes).
CUTS = ("exact", "symbolic")
#: The cut of builds that name none (``FIEDLER_CUT=symbolic`` in the environment selects the other,
#: to run everything downstream on symbolic trees).
DEFAULT_CUT = os.environ.get("FIEDLER_CUT", "exact")
#: The symbolic cut solves patches with fewer input vertices than this on their refined
#: triangles, as the exact cut does: below the input's resolution the input's hat functions
#: cannot follow the patch (benchmarks/RESULTS.md, "tree-cuts").
SYMBOLIC_MIN_ROWS = int(os.environ.get("FIEDLER_SYMBOLIC_MIN_ROWS", "64"))
_FINE_SEED = 1 << 40


@dataclass(frozen=True)
class Progress:
    """One step of a build.

    Attributes
    ----------
    level : int
        The level being split (its children are at ``level + 1``).
    nodes_done : int
        Nodes of this level handled so far.
    nodes_total : int
        Nodes of this level to handle.
    fraction : float
        Estimated fraction of the whole build done, in [0, 1].
    stage : str
        ``"solve"``, ``"cut"`` or ``"level done"``.
    elapsed : float
        Seconds since the build started.
    tree : FiedlerTree or None
        After each finished level: the tree of the levels done so far (when the
        build was asked for snapshots).
    """

    level: int
    nodes_done: int
    nodes_total: int
    fraction: float
    stage: str
    elapsed: float
    tree: FiedlerTree | None = None


def build_tree(vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0,
               progress: Callable[[Progress], object] | None = None,
               cancel: Callable[[], bool] | None = None, source: str = "",
               worker: SolveWorker | SolvePool | None = None, cut: str = DEFAULT_CUT) -> FiedlerTree:
    """Build the Fiedler tree of a mesh to ``levels`` levels.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        A manifold triangle mesh (open boundaries and several components are fine).
    levels : int
        Number of levels below the root, 0 to ``MAX_LEVELS``.
    seed : int
        Seed of the near-zero perturbation; the same input and seed give the same tree.
    progress : callable, optional
        Called with every :class:`Progress`.
    cancel : callable, optional
        Polled between steps; when it returns True the build raises :class:`BuildCancelled`.
    source : str
        Name of the input, stored in the tree.
    worker : SolvePool or SolveWorker, optional
        Helper processes started ahead (say, before the mesh was read), used and then
        closed; by default :meth:`SolvePool.start` starts them when the mesh is large
        enough to gain.
    cut : str
        ``"exact"`` or ``"symbolic"`` (module notes): which problem every patch is solved on.

    Returns
    -------
    FiedlerTree
    """
    gen = iter_build(vertices, faces, levels, seed=seed, source=source, snapshots=False, worker=worker, cut=cut)
    try:
        while True:
            step = next(gen)
            if progress is not None:
                progress(step)
            if cancel is not None and cancel():
                gen.close()
                raise BuildCancelled()
    except StopIteration as stop:
        return stop.value


def iter_build(vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0,
               source: str = "", snapshots: bool = True,
               worker: SolveWorker | SolvePool | None = None, cut: str = DEFAULT_CUT,
               resume: FiedlerTree | None = None) -> Generator[Progress, None, FiedlerTree]:
    """Generator form of :func:`build_tree`: yields progress, returns the tree.

    With ``snapshots`` (the default) the progress of every finished level carries the
    tree of the levels done so far (a copy of the refined mesh each time).

    ``resume``, a finished tree of this mesh, seed and (exact) cut with at most ``levels``
    levels, is continued from its last level instead of starting at the root: the build is
    deterministic, so the result is the tree built to ``levels`` at once, bit for bit
    (its level times apart).
    """
    V = np.ascontiguousarray(vertices, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    try:
        seed = check_seed(seed)  # 0 <= seed < 2**63, before any work (tree files store it as int64)
        _check_input(V, F, levels)
        if cut not in CUTS:
            raise FiedlerError(f"the cut must be one of {', '.join(CUTS)}, not {cut!r}")
        # The problem L f = lambda M f is scale-invariant, floating point is not: at 1e-80 the squared
        # cross products of the cotangents underflow (the factorisation was singular below 1e-90) and
        # the solver's guards are absolute (at 1e-60 the tree never split). The build works on the
        # input times a power of two that brings it to unit size (exact; 1.0 for sensible sizes, whose
        # trees are bit for bit what they were), and the tree comes back in the input's units.
        scale = unit_scale(V)
        start = time.perf_counter()
        # Thousands of tiny LAPACK calls: a multi-threaded BLAS only spins and, on a busy
        # machine, slows them by an order of magnitude. Limited during each step only.
        blas = ThreadpoolController()
        state = _State(V * scale if scale != 1.0 else V, F, levels, seed, source, cut)
        state.scale = scale
        # Helper processes take their share of every big level's solves (same results without).
        if worker is None and levels >= 2 and len(F) >= SPLIT_MIN_FACES // 4:
            worker = SolvePool.start()
        state.worker = worker
        first = state.continue_from(resume) if resume is not None else 0
        total_work = float(sum(2.0 ** (0.35 * j) for j in range(levels))) or 1.0
        done_work = float(sum(2.0 ** (0.35 * j) for j in range(first)))
        for level in range(first, levels):
            t0 = time.perf_counter()
            candidates = state.candidates(level)
            n_total = len(candidates)
            yield Progress(level, 0, n_total, done_work / total_work, "solve", time.perf_counter() - start)
            with blas.limit(limits=1, user_api="blas"):
                plan = state.solve(level, candidates)
            yield Progress(level, plan.n_solved, n_total, (done_work + 0.6 * 2.0 ** (0.35 * level)) / total_work,
                           "cut", time.perf_counter() - start)
            state.cut(level, plan)
            del plan  # its (m, 3) corner values would stay alive through the next level's solve
            state.level_seconds[level] = time.perf_counter() - t0
            done_work += 2.0 ** (0.35 * level)
            yield Progress(level, n_total, n_total, done_work / total_work, "level done",
                           time.perf_counter() - start, tree=state.snapshot(level + 1) if snapshots else None)
        return state.snapshot(levels)
    finally:
        if worker is not None:
            worker.close()


def _check_input(V: np.ndarray, F: np.ndarray, levels: int) -> None:
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise FiedlerError("the mesh must have (n, 3) vertices and (m, 3) triangles")
    if len(F) == 0:
        raise FiedlerError("the mesh has no triangles")
    if not np.isfinite(V).all():
        raise FiedlerError("the mesh has non-finite vertex coordinates")
    if F.min() < 0 or F.max() >= len(V):
        raise FiedlerError("a triangle refers to a vertex that does not exist")
    if not 0 <= int(levels) <= MAX_LEVELS:
        raise FiedlerError(f"the number of levels must be between 0 and {MAX_LEVELS}, not {levels}")
    extent = float(np.ptp(V, axis=0).max()) if len(V) else 0.0
    if extent < MIN_EXTENT:
        raise FiedlerError(f"the mesh spans only {extent:.3g}; meshes smaller than {MIN_EXTENT:.0e} are refused "
                           "(areas and eigenvalues would underflow or overflow): scale it to a sensible unit")


#: A patch covering less than this fraction of the input triangles it touches is not split.
FINER_THAN_INPUT = 1.0 / 16.0


def _finer_than_input(slot: np.ndarray, origin: np.ndarray, area: np.ndarray, input_area: np.ndarray,
                      n_slots: int) -> np.ndarray:
    """Per patch of a level (``slot`` = label - first label): whether it is finer than the input there.

    A patch whose area is under :data:`FINER_THAN_INPUT` of the area of the input triangles it
    touches is a sliver of a few flat triangles (a piece of one, or the corners around an input
    vertex): its Fiedler vector knows nothing more of the surface, and cutting it only
    subdivides flat triangles, exponentially in the levels (a 4-triangle mesh asked for 20
    levels refined to 17M triangles). It stays a leaf
    (:attr:`~fiedler.core.tree.tree.StopReason.FINER_THAN_INPUT`). Every patch that is split
    covers at least 1/16 of the input triangles it touches, which bounds a level's patches by
    the input's resolution instead of 2^level.

    Parameters
    ----------
    slot : (k,) int64
        Patch of each triangle of the level, 0 .. n_slots - 1.
    origin : (k,) int64
        Input triangle each of them lies in.
    area : (k,) float64
        Their areas.
    input_area : (n_input_faces,) float64
        Areas of the input triangles.
    """
    n_input = len(input_area)
    touched = unique_ints(slot * n_input + origin)
    covered = np.bincount(touched // n_input, weights=input_area[touched % n_input], minlength=n_slots)
    own = np.bincount(slot, weights=area, minlength=n_slots)
    return (own > 0) & (own < FINER_THAN_INPUT * covered)


def _in_input_units(tree: FiedlerTree, scale: float) -> FiedlerTree:
    """``tree``, built on the input times ``scale``, in the input's units (exact: ``scale`` is a power of two)."""
    if scale == 1.0:
        return tree
    return dataclasses.replace(tree, vertices=tree.vertices / scale, node_area=tree.node_area / (scale * scale),
                               node_nodal_length=tree.node_nodal_length / scale,
                               node_eigenvalue=tree.node_eigenvalue * (scale * scale))


@dataclass
class _Plan:
    """What one level does to each candidate patch."""

    fiedler: np.ndarray  # labels cut by their Fiedler vector
    components: np.ndarray  # labels split by grouping components
    corner_values: np.ndarray | None  # (nf, 3) values on triangles of `fiedler` patches (None once cut)
    n_solved: int


class _State:
    """The mutable mesh, labels and node arrays of a build in progress."""

    def __init__(self, V: np.ndarray, F: np.ndarray, levels: int, seed: int, source: str,
                 cut: str = DEFAULT_CUT) -> None:
        self.V = V
        self.symbolic = cut == "symbolic"
        self.F = F
        self.input_faces = F.copy()
        self.n_input_vertices = len(V)
        self.levels = int(levels)
        self.seed = int(seed)
        self.source = source
        self.worker: SolveWorker | SolvePool | None = None
        self.scale = 1.0  # self.V is the input times this power of two (see iter_build)
        self.token = f"{id(self):x}-{time.perf_counter_ns():x}"
        self.labels = np.ones(len(F), dtype=np.int64)
        self.origin = np.arange(len(F), dtype=np.int64)
        n = 1 << (self.levels + 1)
        self.area = np.zeros(n)
        self.eigenvalue = np.full(n, np.nan)
        self.nodal_length = np.zeros(n)
        self.split = np.zeros(n, dtype=bool)
        self.split_kind = np.zeros(n, dtype=np.int8)
        self.reason = np.zeros(n, dtype=np.int8)
        self.level_seconds = np.zeros(self.levels)
        self.face_cot, self.face_area = corner_cotangents(V, F)
        if self.symbolic:
            # Every refined vertex as weights of at most three input vertices (padding: the
            # sentinel n, weight 0); solved on the input triangles' own cotangents and areas.
            self.input_V = V
            self.input_cot, self.input_area = self.face_cot, self.face_area.copy()
            n_in = len(V)
            self.rep_ids = np.full((n_in, 3), n_in, dtype=np.int64)
            self.rep_ids[:, 0] = np.arange(n_in)
            self.rep_w = np.zeros((n_in, 3))
            self.rep_w[:, 0] = 1.0
        self.area[1] = self.face_area.sum()
        self.input_area = self.face_area.copy()
        self.reason[1] = StopReason.MAX_LEVEL if self.levels == 0 else StopReason.NONE
        self.pairs = face_pairs(F, len(V))
        self.component = face_components(F, len(V), self.labels, self.pairs)

    def continue_from(self, tree: FiedlerTree) -> int:
        """Take over ``tree``, a finished tree of this input, seed and exact cut: its refined
        mesh, labels and node data, and what its last level did not keep (cotangents, patch
        components, triangle adjacency), recomputed as the next level needs them. Returns its
        number of levels.

        Raises
        ------
        FiedlerError
            A symbolic-cut tree (its vertex weights are not stored), another seed or mesh, or
            a tree deeper than the build.
        """
        k = int(tree.levels)
        if self.symbolic or tree.cut != "exact":
            raise FiedlerError("only a tree of the exact cut can be continued (the symbolic cut's vertex weights "
                               "are not stored in a tree)")
        if k > self.levels:
            raise FiedlerError(f"the tree to continue has {k} levels, more than the {self.levels} asked")
        if int(tree.seed) != self.seed:
            raise FiedlerError(f"the tree to continue was built with seed {tree.seed}, not {self.seed}")
        s = self.scale
        if tree.n_input_vertices != self.n_input_vertices or not np.array_equal(tree.input_faces, self.input_faces) \
                or not np.array_equal(np.asarray(tree.input_vertices) * s, self.V):
            raise FiedlerError("the tree to continue is not a tree of this mesh")
        self.V = np.ascontiguousarray(np.asarray(tree.vertices, dtype=np.float64) * s)
        self.F = np.ascontiguousarray(tree.faces, dtype=np.int64)
        self.labels = np.array(tree.labels, dtype=np.int64)
        self.origin = np.array(tree.face_origin, dtype=np.int64)
        n = 1 << (k + 1)
        self.area[:n] = np.asarray(tree.node_area) * (s * s)
        self.eigenvalue[:n] = np.asarray(tree.node_eigenvalue) / (s * s)
        self.nodal_length[:n] = np.asarray(tree.node_nodal_length) * s
        self.split[:n] = tree.node_split
        self.split_kind[:n] = tree.node_split_kind
        reason = np.array(tree.node_reason, dtype=np.int8)
        leaves = np.arange(n >> 1, n)
        reason[leaves[reason[leaves] == StopReason.MAX_LEVEL]] = StopReason.NONE  # they go on
        self.reason[:n] = reason
        self.level_seconds[:k] = tree.level_seconds
        self.face_cot, self.face_area = corner_cotangents(self.V, self.F)
        self.pairs = face_pairs(self.F, len(self.V))
        self.component = face_components(self.F, len(self.V), self.labels, self.pairs)
        return k

    # ----------------------------------------------------------------- levels
    def candidates(self, level: int) -> np.ndarray:
        """Labels of the patches at ``level`` that still have triangles."""
        lo = 1 << level
        live = self.labels[(self.labels >= lo) & (self.labels < 2 * lo)]
        return lo + np.flatnonzero(np.bincount(live - lo, minlength=lo)).astype(np.int64)

    def solve(self, level: int, candidates: np.ndarray) -> _Plan:
        """Classify the candidates and solve the Fiedler vectors of the connected ones."""
        labels = self.labels
        lo = 1 << level
        at_level = (labels >= lo) & (labels < 2 * lo)
        counts = np.bincount(labels[at_level] - lo, minlength=lo)
        few = candidates[counts[candidates - lo] < MIN_FACES]
        self.reason[few] = StopReason.TOO_FEW_TRIANGLES
        fine = _finer_than_input(labels[at_level] - lo, self.origin[at_level], self.face_area[at_level],
                                 self.input_area, lo)
        fine = candidates[fine[candidates - lo] & (counts[candidates - lo] >= MIN_FACES)]
        self.reason[fine] = StopReason.FINER_THAN_INPUT
        counts[fine - lo] = 0  # neither cut nor grouped: nothing is left to split meaningfully

        # Components per patch: a patch in several pieces is split by grouping them.
        comp = self.component
        comp_label = np.zeros(int(comp.max()) + 1, dtype=np.int64)
        comp_label[comp] = labels
        comp_label = comp_label[(comp_label >= lo) & (comp_label < 2 * lo)]
        n_comp = np.bincount(comp_label - lo, minlength=lo)
        multi = candidates[(n_comp[candidates - lo] > 1) & (counts[candidates - lo] >= MIN_FACES)]
        fiedler = candidates[(n_comp[candidates - lo] == 1) & (counts[candidates - lo] >= MIN_FACES)]

        if fiedler.size:
            is_fiedler = np.zeros(2 * lo, dtype=bool)
            is_fiedler[fiedler] = True
            act = np.flatnonzero(at_level & is_fiedler[np.minimum(labels, 2 * lo - 1)])
            if self.symbolic:
                sol = self._solve_pieces(level, act)
            else:
                sol = level_fiedler(self.V, self.F, labels, (self.face_cot, self.face_area),
                                    seed=level_seed(self.seed, level), worker=self.worker, vertex_token=self.token,
                                    rows=act)
            self.eigenvalue[sol.labels] = sol.eigenvalues
            bad = ~sol.ok
            if bad.any():
                self.reason[sol.labels[bad]] = StopReason.SOLVER_FAILED
                fiedler = np.setdiff1d(fiedler, sol.labels[bad])
            corner_values = np.zeros((len(self.F), 3))  # made after the solve, the deep levels' peak
            corner_values[act] = sol.corner_values
        else:
            corner_values = np.zeros((len(self.F), 3))
        return _Plan(fiedler, multi, corner_values, int(fiedler.size + multi.size))

    def _solve_pieces(self, level: int, act: np.ndarray) -> PatchSolution:
        """The symbolic solve of the refined triangles ``act``: one cell per (patch, input triangle).

        Patches with fewer than ``SYMBOLIC_MIN_ROWS`` input vertices are solved as the exact cut
        solves them, on their refined triangles (see the module notes).
        """
        labels = self.labels[act]
        origin = self.origin[act]
        n_in = len(self.input_faces)
        nv_in = len(self.input_V)
        cell_key, cell_of = unique_ints(labels * n_in + origin, return_inverse=True)
        cell_label = cell_key // n_in
        cell_tri = cell_key % n_in
        row_label = unique_ints((cell_label[:, None] * nv_in + self.input_faces[cell_tri]).ravel()) // nv_in
        patch, rows = unique_ints(row_label, return_counts=True)
        del row_label
        small = patch[rows < SYMBOLIC_MIN_ROWS]
        parts = []
        if small.size:
            fine = np.isin(labels, small)
            fa = act[fine]  # their cotangents are kept up to date by the cut, as the exact cut's
            exact = level_fiedler(self.V, self.F, self.labels, (self.face_cot, self.face_area),
                                  seed=level_seed(self.seed, level) + _FINE_SEED, worker=self.worker,
                                  vertex_token=self.token, rows=fa)
            del fa
            values = np.empty((len(act), 3))  # made after that solve, the last level's peak
            values[fine] = exact.corner_values
            parts.append(dataclasses.replace(exact, corner_values=values[:0]))
            del exact
            keep = ~np.isin(cell_label, small)
            coarse = np.flatnonzero(~fine)
        else:
            values = np.empty((len(act), 3))
            keep = np.ones(len(cell_key), dtype=bool)
            coarse = np.arange(len(act))
        if coarse.size:
            cells = np.flatnonzero(keep)
            renumber = np.cumsum(keep) - 1
            area = self.face_area[act[coarse]]
            of = renumber[cell_of[coarse]]
            nc = len(cells)
            cell_area = np.bincount(of, weights=area, minlength=nc)
            # Integral of each input corner's hat over a cell: over each of its refined triangles, the
            # triangle's area times the mean of the hat at its three vertices (the hat is linear there),
            # from the vertices' exact weights (no projection of a centroid).
            fc = self.F[act[coarse]]
            corners = self.input_faces[origin[coarse]]
            bary = [self._barycentric(fc[:, k], corners) for k in range(3)]  # also interpolate the values below
            hat = (bary[0] + bary[1] + bary[2]) * (area / 3.0)[:, None]
            corner_mass = np.stack([np.bincount(of, weights=hat[:, i], minlength=nc) for i in range(3)], axis=1)
            del hat
            tri = cell_tri[cells]
            fraction = cell_area / self.input_area[tri]
            sol = level_piece_fiedler(self.V, self.input_faces[tri], cell_label[cells], self.input_cot[tri], fraction,
                                      corner_mass, seed=level_seed(self.seed, level), worker=self.worker,
                                      vertex_token=self.token)
            cell_values = sol.corner_values[of]
            for k in range(3):
                b = bary[k]
                # the same sum for a vertex on an input edge from either side (the third term is 0)
                values[coarse, k] = (b[:, 0] * cell_values[:, 0] + b[:, 1] * cell_values[:, 1]
                                     + b[:, 2] * cell_values[:, 2])
            parts.append(sol)
        order = np.argsort(np.concatenate([p.labels for p in parts]), kind="stable")
        return PatchSolution(np.concatenate([p.labels for p in parts])[order],
                             np.concatenate([p.eigenvalues for p in parts])[order],
                             np.concatenate([p.ok for p in parts])[order], values)

    def _barycentric(self, v: np.ndarray, corners: np.ndarray) -> np.ndarray:
        """(m, 3) barycentric coordinates of the refined vertices ``v`` in the input triangles ``corners``."""
        ids, w = self.rep_ids[v], self.rep_w[v]
        out = np.empty((len(v), 3))
        for c in range(3):
            corner = corners[:, c]
            out[:, c] = ((ids[:, 0] == corner) * w[:, 0] + (ids[:, 1] == corner) * w[:, 1]
                         + (ids[:, 2] == corner) * w[:, 2])
        return out

    def _add_vertices(self, lo: np.ndarray, hi: np.ndarray, t: np.ndarray) -> None:
        """Weights of the new vertices ``(1 - t) lo + t hi``, from those of ``lo`` and ``hi``."""
        k = len(lo)
        if k == 0:
            return
        ids = np.concatenate([self.rep_ids[lo], self.rep_ids[hi]], axis=1)
        w = np.concatenate([(1.0 - t)[:, None] * self.rep_w[lo], t[:, None] * self.rep_w[hi]], axis=1)
        order = np.argsort(ids, axis=1, kind="stable")
        ids = np.take_along_axis(ids, order, axis=1)
        w = np.take_along_axis(w, order, axis=1)
        first = np.ones(ids.shape, dtype=bool)
        first[:, 1:] = ids[:, 1:] != ids[:, :-1]
        slot = np.cumsum(first, axis=1) - 1
        keep = slot < 3  # both ends lie in one input triangle: at most three vertices (the sentinel last)
        row = np.broadcast_to(np.arange(k)[:, None], ids.shape)
        new_ids = np.full((k, 3), len(self.input_V), dtype=np.int64)
        new_w = np.zeros((k, 3))
        head = first & keep
        new_ids[row[head], slot[head]] = ids[head]
        np.add.at(new_w, (row[keep], slot[keep]), w[keep])
        self.rep_ids = np.concatenate([self.rep_ids, new_ids])
        self.rep_w = np.concatenate([self.rep_w, new_w])

    def cut(self, level: int, plan: _Plan) -> None:
        """Cut the Fiedler patches, group the disconnected ones, relabel, record node data."""
        lo = 1 << level
        labels = self.labels
        is_f = np.zeros(2 * lo, dtype=bool)
        is_f[plan.fiedler] = True
        at_level = (labels >= lo) & (labels < 2 * lo)
        active = at_level & is_f[np.minimum(labels, 2 * lo - 1)]

        last = level + 1 == self.levels
        if last:  # cotangents not used again
            self.face_cot = np.zeros((0, 3))
        result = cut_mesh(self.V, self.F, labels, plan.corner_values, active, overwrite_values=True)
        plan.corner_values = None  # the cut's scratch: the last level's peak is ahead (pairs, components)
        self.V, self.F = result.vertices, result.faces
        parent = result.parent
        labels = labels[parent]
        self.origin = self.origin[parent]
        side = result.side
        # Triangles the cut left alone keep their cotangents and areas (after the last level, areas only).
        kept = parent[: result.n_kept]
        if self.symbolic and not last:
            self._add_vertices(result.new_lo, result.new_hi, result.new_t)
        if not last:  # the symbolic cut's too: its patches below SYMBOLIC_MIN_ROWS are solved on them
            new_cot, new_area = corner_cotangents(self.V, self.F[result.n_kept:])
            self.face_cot = np.concatenate([self.face_cot[kept], new_cot])
        else:
            new_area = face_areas(self.V, self.F[result.n_kept:])
        self.face_area = np.concatenate([self.face_area[kept], new_area])
        chord = np.bincount(self.labels[active], weights=result.chord_length[active], minlength=2 * lo)
        n_kept = result.n_kept
        del result, new_area, kept, active

        # Child order: the side of larger area becomes 2k.
        cut_faces = side != 0
        k = labels[cut_faces]
        pos_area = np.bincount(k, weights=np.where(side[cut_faces] > 0, self.face_area[cut_faces], 0.0),
                               minlength=2 * lo)
        neg_area = np.bincount(k, weights=np.where(side[cut_faces] < 0, self.face_area[cut_faces], 0.0),
                               minlength=2 * lo)
        first_is_pos = pos_area >= neg_area
        child = 2 * k + np.where((side[cut_faces] > 0) == first_is_pos[k], 0, 1)
        new_labels = labels.copy()
        new_labels[cut_faces] = child
        del k, child

        # A patch whose function kept one sign is not cut after all.
        empty = plan.fiedler[(pos_area[plan.fiedler] <= 0) | (neg_area[plan.fiedler] <= 0)]
        if empty.size:
            undo = np.isin(labels, empty) & cut_faces
            new_labels[undo] = labels[undo]
            self.reason[empty] = StopReason.NO_SIGN_CHANGE

        # Disconnected patches: group their components into two halves of similar area.
        if plan.components.size:
            grouped = _group_components(labels, self.component[parent], self.face_area, plan.components)
            mask = np.isin(labels, plan.components)
            new_labels[mask] = 2 * labels[mask] + grouped[mask]

        cut_ok = np.setdiff1d(plan.fiedler, empty)
        del labels, side, cut_faces
        self.component = None  # the pieces before the cut, replaced below
        self.pairs = _updated_pairs(self.pairs, parent, n_kept, self.F, len(self.V))
        del parent
        comp = face_components(self.F, len(self.V), new_labels, self.pairs)
        absorbed = _absorb_fragments(self.pairs, new_labels, self.face_area, cut_ok, comp)
        if absorbed is not new_labels and level + 1 < self.levels:  # the last level's are not used
            comp = face_components(self.F, len(self.V), absorbed, self.pairs)
        new_labels = _larger_first(absorbed, self.face_area, cut_ok)
        self.labels = new_labels
        self.component = comp

        split_nodes = np.concatenate([cut_ok, plan.components])
        self.split[split_nodes] = True
        self.split_kind[cut_ok] = SplitKind.FIEDLER
        self.split_kind[plan.components] = SplitKind.COMPONENTS
        self.nodal_length[cut_ok] = chord[cut_ok]
        child_area = np.bincount(new_labels, weights=self.face_area, minlength=4 * lo)
        children = np.concatenate([2 * split_nodes, 2 * split_nodes + 1])
        self.area[children] = child_area[children]
        if level + 1 == self.levels:
            self.reason[children] = StopReason.MAX_LEVEL

    def snapshot(self, done_levels: int) -> FiedlerTree:
        """The tree of the first ``done_levels`` levels (deeper arrays cut off)."""
        n = 1 << (done_levels + 1)
        reason = self.reason[:n].copy()
        lo = 1 << done_levels
        last = np.arange(lo, n)
        if done_levels < self.levels:
            exists = self.area[last] > 0
            reason[last[exists & (reason[last] == StopReason.NONE)]] = StopReason.MAX_LEVEL
        return _in_input_units(FiedlerTree(
            vertices=self.V, faces=self.F, labels=self.labels, input_faces=self.input_faces,
            levels=done_levels, node_area=self.area[:n], node_eigenvalue=self.eigenvalue[:n],
            node_nodal_length=self.nodal_length[:n], node_split=self.split[:n],
            node_split_kind=self.split_kind[:n], node_reason=reason,
            level_seconds=self.level_seconds[:done_levels], seed=self.seed, source=self.source,
            n_input_vertices=self.n_input_vertices, face_origin=self.origin,
            cut="symbolic" if self.symbolic else "exact",
        ), self.scale)


def _updated_pairs(pairs: tuple[np.ndarray, np.ndarray], parent: np.ndarray, n_kept: int, F: np.ndarray,
                   n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`~fiedler.core.mesh.topology.face_pairs` of a cut mesh, from the pairs before the cut.

    ``parent`` and ``n_kept`` are those of the cut (the first ``n_kept`` triangles of
    ``F`` are old ones left as they were, in order). Pairs of two such triangles
    carry over; the others are found among the new triangles and the old ones
    that had a cut neighbour. The same pairs as a fresh ``face_pairs``, in
    another order.
    """
    f1, f2 = pairs
    new_index = np.full(int(max(f1.max(initial=-1), f2.max(initial=-1), parent.max(initial=-1))) + 1, -1,
                        dtype=np.int64)
    new_index[parent[:n_kept]] = np.arange(n_kept)
    g1, g2 = new_index[f1], new_index[f2]
    del new_index
    both = (g1 >= 0) & (g2 >= 0)
    # Old triangles next to a cut one (their shared edge was not split).
    border = np.concatenate([g1[(g1 >= 0) & (g2 < 0)], g2[(g2 >= 0) & (g1 < 0)]])
    g1, g2 = g1[both], g2[both]
    del both
    local = np.concatenate([unique_ints(border), np.arange(n_kept, len(F))])
    del border
    h1, h2 = face_pairs(F[local], n)
    h1, h2 = local[h1], local[h2]
    fresh = (h1 >= n_kept) | (h2 >= n_kept)
    return np.concatenate([g1, h1[fresh]]), np.concatenate([g2, h2[fresh]])


def _group_components(labels: np.ndarray, comp: np.ndarray, area: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """0/1 per triangle: the group of its component, for patches in ``nodes``.

    The components of a patch are taken by decreasing area and each is given to the
    lighter group; the heavier group is 0 (it becomes child ``2k``).
    """
    out = np.zeros(len(labels), dtype=np.int64)
    mask = np.isin(labels, nodes)
    idx = np.flatnonzero(mask)
    pairs, inv = np.unique(np.stack([labels[idx], comp[idx]], 1), axis=0, return_inverse=True)
    inv = inv.ravel()
    comp_area = np.bincount(inv, weights=area[idx])
    group = np.zeros(len(pairs), dtype=np.int64)
    for node in np.unique(pairs[:, 0]):
        members = np.flatnonzero(pairs[:, 0] == node)
        members = members[np.lexsort((members, -comp_area[members]))]
        load = [0.0, 0.0]
        for mbr in members:
            g = 0 if load[0] <= load[1] else 1
            group[mbr] = g
            load[g] += comp_area[mbr]
        if load[1] > load[0]:
            group[members] = 1 - group[members]
    out[idx] = group[inv]
    return out


def _larger_first(labels: np.ndarray, area: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Swap the children of ``nodes`` where ``2k + 1`` ended up larger than ``2k``."""
    if nodes.size == 0:
        return labels
    child_area = np.bincount(labels, weights=area, minlength=2 * int(nodes.max()) + 2)
    swap = np.zeros(len(child_area) // 2 + 1, dtype=bool)
    swap[nodes] = child_area[2 * nodes + 1] > child_area[2 * nodes]
    flip = swap[np.minimum(labels >> 1, len(swap) - 1)] & (labels >= 2 * nodes.min())
    out = labels.copy()
    out[flip] = labels[flip] ^ 1
    return out


def _absorb_fragments(pairs: tuple[np.ndarray, np.ndarray], labels: np.ndarray, area: np.ndarray,
                      cut_nodes: np.ndarray, comp: np.ndarray) -> np.ndarray:
    """Give every piece of a freshly cut child, other than its largest, to its sibling.

    ``comp`` is the component of every triangle within its patch (for ``labels``).
    Only pieces that share an edge with the sibling move; the others stay (and the
    child is split by components at the next level).
    """
    if cut_nodes.size == 0:
        return labels
    n_comp = int(comp.max()) + 1
    is_cut = np.zeros(int(labels.max()) // 2 + 1, dtype=bool)
    is_cut[cut_nodes[cut_nodes < len(is_cut)]] = True
    is_child = is_cut[labels >> 1]
    comp_label = np.zeros(n_comp, dtype=np.int64)
    comp_label[comp] = labels
    comp_child = is_cut[comp_label >> 1]
    pieces = np.bincount(comp_label[comp_child], minlength=len(is_cut) * 2)
    if not (pieces > 1).any():
        return labels
    comp_area = np.bincount(comp, weights=area, minlength=n_comp)
    # The largest piece of every child label stays.
    cand = np.flatnonzero(comp_child)
    order = cand[np.lexsort((cand, -comp_area[cand], comp_label[cand]))]
    head = np.r_[True, comp_label[order][1:] != comp_label[order][:-1]]
    small = np.zeros(n_comp, dtype=bool)
    small[order[~head]] = True
    # A small piece moves if it touches its sibling across an edge.
    f1, f2 = pairs
    sibling = labels ^ 1
    touch = (labels[f2] == sibling[f1]) & small[comp[f1]] & is_child[f1]
    touch2 = (labels[f1] == sibling[f2]) & small[comp[f2]] & is_child[f2]
    movable = np.zeros(n_comp, dtype=bool)
    movable[comp[f1[touch]]] = True
    movable[comp[f2[touch2]]] = True
    move = movable[comp]
    out = labels.copy()
    out[move] = labels[move] ^ 1
    return out
