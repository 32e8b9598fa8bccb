"""The Fiedler vectors of all the patches of one level, from their triangles.

Each patch gets its own copy of its vertices (free boundary on its border), the
cotangent Laplacian and lumped mass of its triangles, and its Fiedler vector
from :func:`fiedler.core.tree.eigen.edge_fiedler`. :func:`level_fiedler` groups a
big level's patches into parts of similar size (:func:`level_parts`: up to
``MAX_PARTS``, fixed by the level alone) and shares them out between this process
and the helper processes (:mod:`fiedler.core.tree.worker`) there are; each part is
a problem of its own, with its own seeds, so the answer is the same for any number
of helpers, none included.

Near-zero values: where a cut would pass within ``NEAR_ZERO`` of an edge's length
from a vertex, that vertex's value is pushed away from zero, keeping its sign, by
a seeded random factor (section 3.1 of the paper), so cuts leave no slivers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.operators import piece_triplets, stiffness_triplets
from fiedler.core.tree.eigen import edge_fiedler
from fiedler.core.tree.worker import MAX_PROCESSES, SolvePool, SolveWorker, WorkerFailed

NEAR_ZERO = 0.05
#: Levels whose patches have at least this many triangles in all are solved in parts ...
SPLIT_MIN_FACES = 8000
#: ... of about this many triangles each ...
PART_FACES = 4000
#: ... and at most this many (so up to this many processes find work).
MAX_PARTS = MAX_PROCESSES


@dataclass(frozen=True)
class PatchSolution:
    """Fiedler vectors of a set of patches, per triangle corner.

    Attributes
    ----------
    labels : (b,) int64
        The patches, increasing.
    eigenvalues : (b,) float64
        Fiedler eigenvalue of every patch (NaN where the solve failed).
    ok : (b,) bool
        Whether the patch's vector is usable.
    corner_values : (m, 3) float64
        The Fiedler vector of each triangle's patch at its corners (largest absolute
        value 1 per patch; 0 on patches that are not ok).
    """

    labels: np.ndarray
    eigenvalues: np.ndarray
    ok: np.ndarray
    corner_values: np.ndarray



def _patch_rows(F: np.ndarray, labels: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row per (patch, vertex) of the patches' triangles.

    Returns the sorted keys ``label * nv + vertex`` ((r,) int64), each triangle corner's row
    ((m, 3) int64) and the row ranges of the patches in key order ((p + 1,) int64).
    """
    key, rows = unique_ints(np.asarray(labels, dtype=np.int64)[:, None] * nv + F, return_inverse=True)
    block_label = key // nv
    starts = np.flatnonzero(np.r_[True, block_label[1:] != block_label[:-1]])
    return key, rows.reshape(-1, 3), np.r_[starts, len(key)]

def patch_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                  cotangents: tuple[np.ndarray, np.ndarray] | None = None, seed: int | tuple[int, ...] = 0,
                  push_seed: tuple[int, ...] | None = None) -> PatchSolution:
    """Fiedler vector of every patch, each on its own triangles.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        The triangles of the patches (every triangle of each patch).
    labels : (m,) int64
        Patch of every triangle.
    cotangents : ((m, 3) float64, (m,) float64), optional
        :func:`fiedler.core.mesh.operators.corner_cotangents` of ``faces``, when known.
    seed : int or tuple of int
        Seed of the solver's random start vector.
    push_seed : tuple of int, optional
        When given, near-zero values are pushed away from zero with a generator
        seeded by it (see the module notes).

    Returns
    -------
    PatchSolution
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    key, rows, ptr = _patch_rows(F, labels, len(V))
    er, ec, ew, corner_mass = stiffness_triplets(V, F, corner_rows=rows, cotangents=cotangents)
    mass = np.bincount(rows.ravel(), weights=np.repeat(corner_mass, 3), minlength=len(key))
    return _solved(V, key, rows, ptr, er, ec, ew, mass, seed, push_seed)


def piece_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, cotangents: np.ndarray,
                  fraction: np.ndarray, corner_mass: np.ndarray, seed: int | tuple[int, ...] = 0,
                  push_seed: tuple[int, ...] | None = None, sliver: float = 0.0) -> PatchSolution:
    """Fiedler vector of every patch made of pieces of input triangles (the symbolic cut).

    A patch's problem is posed on the input's hat functions restricted to its pieces
    (:func:`fiedler.core.mesh.operators.piece_triplets`): one row per (patch, input
    vertex) of its pieces' triangles, however many times the patch was cut.

    Parameters
    ----------
    vertices : (n, 3) float64
        Vertices whose first rows are the input's (the refined mesh's are).
    faces : (c, 3) int64
        The input triangle of every cell (the pieces of one patch in one input triangle).
    labels : (c,) int64
        Patch of every cell.
    cotangents : (c, 3) float64
        Corner cotangents of each cell's input triangle.
    fraction : (c,) float64
        Area of the cell over its triangle's.
    corner_mass : (c, 3) float64
        Integral of each corner's hat over the cell.
    seed, push_seed
        As in :func:`patch_fiedler`.
    sliver : float
        0 (the builder's choice): every row is solved, sliver rows too (their mass floored at
        1e-12 of the largest). Above 0: rows with less than this fraction of their hat's mass
        are dropped instead (kept to measure the choice; see the module notes).

    Returns
    -------
    PatchSolution
        ``corner_values`` are the patch's values at the corners of each cell's triangle.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    key, rows, ptr = _patch_rows(F, labels, len(V))
    er, ec, ew, corner_mass = piece_triplets(rows, cotangents, fraction, corner_mass)
    mass = np.bincount(rows.ravel(), weights=corner_mass, minlength=len(key))
    if sliver > 0:
        return _without_slivers(V, key, rows, ptr, er, ec, ew, mass, fraction, corner_mass,
                                sliver, seed, push_seed)
    # Sliver rows (a hat whose support in the patch is a thin corner) are kept, their mass floored.
    return _solved(V, key, rows, ptr, er, ec, ew, mass, seed, push_seed)


def _solved(V, key, rows, ptr, er, ec, ew, mass, seed, push_seed) -> PatchSolution:
    """Every patch's Fiedler vector from its stiffness triplets and lumped mass (floored at 1e-12
    of the largest, so no row is singular), pushed from zero where asked, at the triangles' corners."""
    nv = len(V)
    mass = np.maximum(mass, 1e-12 * max(float(mass.max(initial=0.0)), 1e-300))
    sol = edge_fiedler(er, ec, ew, mass, ptr, V[key % nv], seed=seed)
    values = sol.vectors
    if push_seed is not None:
        values = _push_from_zero(values, rows, np.random.default_rng(list(push_seed)))
    return PatchSolution(labels=key[ptr[:-1]] // nv, eigenvalues=sol.eigenvalues, ok=sol.ok,
                         corner_values=values[rows])


def _without_slivers(V, key, rows, ptr, er, ec, ew, mass, fraction, corner_mass, sliver,
                     seed, push_seed) -> PatchSolution:
    """:func:`piece_fiedler` with the sliver rows dropped (measured against keeping them:
    benchmarks/RESULTS.md): a row whose mass is below ``sliver`` times the mass its hat would
    have on its cells' whole triangles is left out of the solve and given the weighted mean of
    its kept neighbours (its row of ``L f = 0``)."""
    nv = len(V)
    full_fraction = np.where(fraction > 0, corner_mass.reshape(-1, 3).sum(axis=1) / fraction, 0.0)
    full = np.bincount(rows.ravel(), weights=np.repeat(full_fraction / 3.0, 3), minlength=len(key))
    drop = mass < sliver * full
    kept = np.flatnonzero(~drop)
    new = np.full(len(key), -1, dtype=np.int64)
    new[kept] = np.arange(len(kept))
    e = ~drop[er] & ~drop[ec]
    block = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))
    kptr = np.r_[0, np.cumsum(np.bincount(block[kept], minlength=len(ptr) - 1))]
    sol = edge_fiedler(new[er[e]], new[ec[e]], ew[e], mass[kept], kptr, V[key[kept] % nv], seed=seed)
    values = np.zeros(len(key))
    values[kept] = sol.vectors
    # dropped rows: weighted mean of their kept neighbours
    a = np.concatenate([er, ec])
    b = np.concatenate([ec, er])
    w = np.concatenate([ew, ew])
    use = drop[a] & ~drop[b]
    num = np.bincount(a[use], weights=w[use] * values[b[use]], minlength=len(key))
    den = np.bincount(a[use], weights=w[use], minlength=len(key))
    values[drop] = np.where(den[drop] != 0, num[drop] / np.where(den[drop] != 0, den[drop], 1.0), 0.0)
    if push_seed is not None:
        values = _push_from_zero(values, rows, np.random.default_rng(list(push_seed)))
    return PatchSolution(labels=key[ptr[:-1]] // nv, eigenvalues=sol.eigenvalues, ok=sol.ok,
                         corner_values=values[rows])


def level_parts(counts: np.ndarray) -> np.ndarray:
    """How a level's patches are grouped into the parts solved on their own.

    The parts depend on the level alone (never on the processes at hand), so the
    tree is the same for any number of helpers: about one part per ``PART_FACES``
    triangles, at most ``MAX_PARTS``, none below ``SPLIT_MIN_FACES`` triangles in all,
    each ending at the patch boundary closest to its share of the triangles.

    Parameters
    ----------
    counts : (b,) int64
        Triangles of every patch, in increasing label order.

    Returns
    -------
    (p + 1,) int64
        Patch offsets of the parts: part ``i`` holds patches ``bounds[i]:bounds[i+1]``.
    """
    counts = np.asarray(counts, dtype=np.int64)
    m = int(counts.sum())
    n_parts = min(MAX_PARTS, len(counts), max(1, m // PART_FACES)) if m >= SPLIT_MIN_FACES else 1
    if n_parts < 2:
        return np.array([0, len(counts)], dtype=np.int64)
    inner = np.cumsum(counts)[:-1]
    target = np.arange(1, n_parts) * (m / n_parts)
    right = np.minimum(np.searchsorted(inner, target), len(inner) - 1)
    left = np.maximum(right - 1, 0)
    best = np.where(np.abs(inner[left] - target) <= np.abs(inner[right] - target), left, right)
    return np.unique(np.concatenate([[0], best + 1, [len(counts)]])).astype(np.int64)


def level_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                  cotangents: tuple[np.ndarray, np.ndarray] | None = None, seed: int = 0, push: bool = True,
                  worker: SolveWorker | SolvePool | None = None, vertex_token: str = "",
                  rows: np.ndarray | None = None) -> PatchSolution:
    """:func:`patch_fiedler` of a level's patches, in parts (:func:`level_parts`).

    Part ``i`` is solved with seeds derived from ``(seed, i)``. With ready helper
    processes, the parts are shared out between them and this process (largest
    first, to the least loaded), and all are solved at once.

    Parameters
    ----------
    vertices, faces, labels, cotangents
        As in :func:`patch_fiedler`; ``faces`` sorted by label or not.
    seed : int
        Seed of the level.
    push : bool
        Push near-zero values away from zero (the builder does; a viewer showing the
        functions does not need to).
    worker : SolveWorker or SolvePool, optional
        The helper process(es).
    vertex_token : str
        Names the growing vertex array of one build: each helper keeps its copy and
        is sent only the vertices added since its last request with the same token.
    rows : (k,) int64, optional
        Solve only these triangles of ``faces``, ``labels`` and ``cotangents``, as if they had
        been passed alone (the same answer), without a copy of them all.

    Returns
    -------
    PatchSolution
        Patches in increasing label order, corner values in the order of ``faces`` (of ``rows``).
    """
    labels = np.asarray(labels, dtype=np.int64)
    F = np.asarray(faces, dtype=np.int64)

    def part(sub: np.ndarray | None) -> dict:
        pick = rows if sub is None else (sub if rows is None else rows[sub])
        if pick is None:
            return {"faces": F, "labels": labels, "cotangents": cotangents}
        return {"faces": F[pick], "labels": labels[pick], "cotangents": _rows(cotangents, pick)}

    return _solve_in_parts(vertices, labels if rows is None else labels[rows], part, patch_fiedler,
                           "patch_fiedler_parts", seed, push, worker, vertex_token)


def level_piece_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, cotangents: np.ndarray,
                        fraction: np.ndarray, corner_mass: np.ndarray, seed: int = 0, push: bool = True,
                        worker: SolveWorker | SolvePool | None = None, vertex_token: str = "") -> PatchSolution:
    """:func:`piece_fiedler` of a level's cells, in parts (:func:`level_parts`, counting cells).

    Parameters as in :func:`piece_fiedler` and :func:`level_fiedler`.
    """
    labels = np.asarray(labels, dtype=np.int64)
    F = np.asarray(faces, dtype=np.int64)

    def part(rows: np.ndarray | None) -> dict:
        if rows is None:
            return {"faces": F, "labels": labels, "cotangents": cotangents, "fraction": fraction,
                    "corner_mass": corner_mass}
        return {"faces": F[rows], "labels": labels[rows], "cotangents": cotangents[rows],
                "fraction": fraction[rows], "corner_mass": corner_mass[rows]}

    return _solve_in_parts(vertices, labels, part, piece_fiedler, "piece_fiedler_parts", seed, push, worker,
                           vertex_token)


def _solve_in_parts(vertices: np.ndarray, labels: np.ndarray, part: Callable[[np.ndarray | None], dict],
                    local: Callable[..., PatchSolution], remote: str, seed: int, push: bool,
                    worker: SolveWorker | SolvePool | None, vertex_token: str) -> PatchSolution:
    """Solve a level in the parts of :func:`level_parts`, here and in the helpers (``remote`` names
    their function); ``part(rows)`` is the keyword arguments of ``local`` for those rows (all: None)."""
    _, index, counts = unique_ints(labels, return_inverse=True, return_counts=True)
    bounds = level_parts(counts)
    if len(bounds) <= 2:
        solver_seed, push_seed = _seeds(seed, 0, push)
        return local(vertices, seed=solver_seed, push_seed=push_seed, **part(None))
    part_of_face = np.searchsorted(bounds, index, side="right") - 1
    by_part = np.argsort(part_of_face.astype(np.int16), kind="stable")  # radix sort: fewer than 2**15 parts
    face_ptr = np.searchsorted(part_of_face[by_part], np.arange(len(bounds)))
    members = [by_part[face_ptr[i]:face_ptr[i + 1]] for i in range(len(bounds) - 1)]

    def arguments(i: int) -> dict:
        # Made when the part is sent or solved, never all at once (a copy of the level's triangles).
        solver_seed, push_seed = _seeds(seed, i, push)
        return {**part(members[i]), "seed": solver_seed, "push_seed": push_seed}

    helpers = [w for w in _workers(worker) if w.ready]
    loads = [len(rows) for rows in members]
    share = _share_out(loads, 1 + len(helpers))
    pending = {}
    for h, w in enumerate(helpers):
        mine = share[h + 1]
        if not mine:
            continue
        try:
            start = w.vertices_sent.get(vertex_token, 0) if vertex_token else 0
            pending[h] = (mine, w.submit(remote, token=vertex_token, start=start,
                                         tail=np.asarray(vertices)[start:], parts=[arguments(i) for i in mine]))
            if vertex_token:
                w.vertices_sent = {vertex_token: len(vertices)}
        except WorkerFailed:
            share[0].extend(mine)
    corner_values = np.empty((len(labels), 3))
    solved: dict[int, PatchSolution] = {}

    def take(i: int, solution: PatchSolution) -> None:
        # Each part's corner values go to their rows at once; the rest of the answer is small.
        corner_values[members[i]] = solution.corner_values
        solved[i] = replace(solution, corner_values=corner_values[:0])

    for i in share[0]:
        take(i, local(vertices, **arguments(i)))
    for mine, answer in pending.values():
        try:
            result = answer.result()
        except WorkerFailed:
            result = None
        if isinstance(result, list) and len(result) == len(mine) and all(isinstance(r, PatchSolution)
                                                                         for r in result):
            for i, r in zip(mine, result, strict=True):
                take(i, r)
    for i in range(len(members)):
        if i not in solved:  # its helper failed: the same computation here
            take(i, local(vertices, **arguments(i)))
    ordered = [solved[i] for i in range(len(members))]
    return PatchSolution(labels=np.concatenate([s.labels for s in ordered]),
                         eigenvalues=np.concatenate([s.eigenvalues for s in ordered]),
                         ok=np.concatenate([s.ok for s in ordered]), corner_values=corner_values)


def _workers(worker: SolveWorker | SolvePool | None) -> list[SolveWorker]:
    if worker is None:
        return []
    return list(worker.workers) if isinstance(worker, SolvePool) else [worker]


def _share_out(loads: list[int], n_processes: int) -> list[list[int]]:
    """Parts per process, largest part first to the least loaded (this process, 0, on ties)."""
    share: list[list[int]] = [[] for _ in range(n_processes)]
    total = [0] * n_processes
    for i in sorted(range(len(loads)), key=lambda j: (-loads[j], j)):
        p = min(range(n_processes), key=lambda q: (total[q], q))
        share[p].append(i)
        total[p] += loads[i]
    return share


_HELPER_VERTICES: dict[str, np.ndarray] = {}


def _held_vertices(token: str, start: int, tail: np.ndarray) -> np.ndarray:
    """The vertices of a request in the helper process, from those it keeps between requests.

    They are those of the previous request with the same ``token`` (the first
    ``start`` of them) followed by ``tail``; without a token, ``tail`` alone.
    """
    held = _HELPER_VERTICES.get(token) if token else None
    if start == 0:
        vertices = np.asarray(tail)
    elif held is not None and len(held) == start:
        vertices = np.concatenate([held, tail])
    else:
        raise RuntimeError(f"the helper holds {0 if held is None else len(held)} vertices, not {start}")
    _HELPER_VERTICES.clear()
    if token:
        _HELPER_VERTICES[token] = vertices
    return vertices


def patch_fiedler_parts(token: str, start: int, tail: np.ndarray, parts: list[dict]) -> list[PatchSolution]:
    """:func:`patch_fiedler` of several parts of a level in a helper process, in order."""
    vertices = _held_vertices(token, start, tail)
    return [patch_fiedler(vertices, **part) for part in parts]


def piece_fiedler_parts(token: str, start: int, tail: np.ndarray, parts: list[dict]) -> list[PatchSolution]:
    """:func:`piece_fiedler` of several parts of a level in a helper process, in order."""
    vertices = _held_vertices(token, start, tail)
    return [piece_fiedler(vertices, **part) for part in parts]


def _rows(cotangents: tuple[np.ndarray, np.ndarray] | None, mask: np.ndarray):
    return None if cotangents is None else (cotangents[0][mask], cotangents[1][mask])


def _seeds(seed: int, part: int, push: bool) -> tuple[tuple[int, int], tuple[int, int] | None]:
    return (int(seed), part), ((int(seed), part) if push else None)


def _push_from_zero(values: np.ndarray, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Move values away from zero where a cut would pass too close to a vertex.

    Parameters
    ----------
    values : (n,) float64
        Fiedler values per (patch, vertex) row.
    rows : (m, 3) int64
        Row of every corner of the patches' triangles.
    rng : numpy.random.Generator
        Source of the random factors (seeded by the caller).

    Returns
    -------
    (n,) float64
        Values with no zero, and with every crossed edge cut at least
        ``NEAR_ZERO`` of its length away from both ends.
    """
    values = values.copy()
    zero = values == 0
    if zero.any():
        values[zero] = rng.choice([-1.0, 1.0], size=int(zero.sum())) * 1e-12
    for _ in range(3):
        a = rows.ravel()
        b = rows[:, [1, 2, 0]].ravel()
        fa, fb = values[a], values[b]
        crossing = (fa > 0) != (fb > 0)
        t = np.abs(fa) / (np.abs(fa) + np.abs(fb))
        close = crossing & (t < NEAR_ZERO)
        if not close.any():
            break
        need = np.zeros(len(values))
        np.maximum.at(need, a[close], np.abs(fb[close]) * NEAR_ZERO / (1.0 - NEAR_ZERO))
        grow = np.flatnonzero(need > 0)
        factor = rng.uniform(1.0, 1.5, size=grow.size)
        values[grow] = np.sign(values[grow]) * np.maximum(np.abs(values[grow]), need[grow] * factor)
    return values


@dataclass(frozen=True)
class SplitVectors:
    """The Fiedler vectors that split the patches of one level (:func:`split_vectors`).

    Attributes
    ----------
    faces : (m,) int64
        The refined triangles of the patches split at the level.
    corner_values : (m, 3) float64
        Each triangle's values at its corners, scaled to a largest absolute value of 1 per
        patch and signed so that the child ``2k`` is on the negative side.
    ok : (m,) bool
        Whether the triangle's patch was solved.
    """

    faces: np.ndarray
    corner_values: np.ndarray
    ok: np.ndarray


def split_vectors(tree, level: int, seed: int) -> SplitVectors:
    """Solve again, on its own refined triangles (free boundary, no near-zero push), every patch
    of ``tree`` that is split at ``level``, as the builder solved it (seed ``level_seed(seed, level)``).
    """
    from fiedler.core.tree.tree import level_seed

    here, below = tree.labels_at(level), tree.labels_at(level + 1)
    act = np.flatnonzero(below != here) if level < tree.levels else np.zeros(0, dtype=np.int64)
    if act.size == 0:
        return SplitVectors(act, np.zeros((0, 3)), np.zeros(0, dtype=bool))
    F = np.asarray(tree.faces, dtype=np.int64)[act]
    solution = level_fiedler(np.asarray(tree.vertices, dtype=np.float64), F, here[act],
                             seed=level_seed(seed, level), push=False)
    block = np.searchsorted(solution.labels, here[act])
    corners = solution.corner_values
    even = (below[act] & 1) == 0
    lean = np.bincount(block, weights=np.where(even, 1.0, -1.0) * corners.mean(axis=1),
                       minlength=solution.labels.size)
    return SplitVectors(act, corners * np.where(lean[block] > 0, -1.0, 1.0)[:, None], solution.ok[block])
