"""The Fiedler vectors of all the patches of one level, from their triangles.

Each patch gets its own copy of its vertices (free boundary on its border), the
cotangent Laplacian and lumped mass of its triangles, and its Fiedler vector
from :func:`fiedler.core.tree.eigen.edge_fiedler`. :func:`level_fiedler` splits a
level's patches in two halves of similar size and gives the second to a helper
process (:mod:`fiedler.core.tree.worker`) when there is one; each half is a problem
of its own, with its own seeds, so the answer is the same with or without the
helper.

Near-zero values: where a cut would pass within ``NEAR_ZERO`` of an edge's length
from a vertex, that vertex's value is pushed away from zero, keeping its sign, by
a seeded random factor (section 3.1 of the paper), so cuts leave no slivers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.operators import stiffness_triplets
from fiedler.core.tree.eigen import edge_fiedler
from fiedler.core.tree.worker import SolveWorker, WorkerFailed

NEAR_ZERO = 0.05
#: Levels whose patches have at least this many triangles in all are solved as two halves.
SPLIT_MIN_FACES = 8000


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


def patch_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                  cotangents: tuple[np.ndarray, np.ndarray] | None = None, seed: int = 0,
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
    seed : int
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
    nv = len(V)
    key, rows = unique_ints(np.asarray(labels, dtype=np.int64)[:, None] * nv + F, return_inverse=True)
    rows = rows.reshape(-1, 3)
    block_label = key // nv
    starts = np.flatnonzero(np.r_[True, block_label[1:] != block_label[:-1]])
    ptr = np.r_[starts, len(key)]
    er, ec, ew, corner_mass = stiffness_triplets(V, F, corner_rows=rows, cotangents=cotangents)
    mass = np.bincount(rows.ravel(), weights=np.repeat(corner_mass, 3), minlength=len(key))
    mass = np.maximum(mass, 1e-12 * max(float(mass.max(initial=0.0)), 1e-300))
    sol = edge_fiedler(er, ec, ew, mass, ptr, V[key % nv], seed=seed)
    values = sol.vectors
    if push_seed is not None:
        values = _push_from_zero(values, rows, np.random.default_rng(list(push_seed)))
    return PatchSolution(labels=block_label[starts], eigenvalues=sol.eigenvalues, ok=sol.ok,
                         corner_values=values[rows])


def level_fiedler(vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray,
                  cotangents: tuple[np.ndarray, np.ndarray] | None = None, seed: int = 0, push: bool = True,
                  worker: SolveWorker | None = None, vertex_token: str = "") -> PatchSolution:
    """:func:`patch_fiedler` of a level's patches, in two halves.

    The halves are the patches below and from the label that best halves the
    triangles; the first is solved with seeds derived from
    ``(seed, 0)``, the second from ``(seed, 1)``. With a ready ``worker``, the
    second half is solved there while this process solves the first.

    Parameters
    ----------
    vertices, faces, labels, cotangents
        As in :func:`patch_fiedler`; ``faces`` sorted by label or not.
    seed : int
        Seed of the level.
    push : bool
        Push near-zero values away from zero (the builder does; a viewer showing the
        functions does not need to).
    worker : SolveWorker, optional
        The helper process.
    vertex_token : str
        Names the growing vertex array of one build: the helper keeps its copy and
        is sent only the vertices added since the last request with the same token.

    Returns
    -------
    PatchSolution
        Patches in increasing label order, corner values in the order of ``faces``.
    """
    labels = np.asarray(labels, dtype=np.int64)
    F = np.asarray(faces, dtype=np.int64)
    m = len(F)
    present, index, counts = unique_ints(labels, return_inverse=True, return_counts=True)
    seeds = [_seeds(seed, 0, push), _seeds(seed, 1, push)]
    if m < SPLIT_MIN_FACES or len(present) < 2:
        return patch_fiedler(vertices, F, labels, cotangents, seed=seeds[0][0], push_seed=seeds[0][1])
    # The patch boundary closest to half the triangles.
    split = 1 + int(np.argmin(np.abs(np.cumsum(counts)[:-1] - m / 2)))
    upper = index >= split
    lower = ~upper
    part = {"faces": F[upper], "labels": labels[upper], "seed": seeds[1][0], "push_seed": seeds[1][1],
            "cotangents": _rows(cotangents, upper)}
    pending = None
    if worker is not None and worker.ready:
        try:
            start = worker.vertices_sent.get(vertex_token, 0) if vertex_token else 0
            pending = worker.submit("patch_fiedler_tail", token=vertex_token, start=start,
                                    tail=np.asarray(vertices)[start:], **part)
            if vertex_token:
                worker.vertices_sent = {vertex_token: len(vertices)}
        except WorkerFailed:
            pending = None
    first = patch_fiedler(vertices, F[lower], labels[lower], _rows(cotangents, lower), seed=seeds[0][0],
                          push_seed=seeds[0][1])
    second = None
    if pending is not None:
        try:
            second = pending.result()
        except WorkerFailed:
            second = None
    if not isinstance(second, PatchSolution):
        second = patch_fiedler(vertices, **part)
    corner_values = np.empty((m, 3))
    corner_values[lower] = first.corner_values
    corner_values[upper] = second.corner_values
    return PatchSolution(labels=np.concatenate([first.labels, second.labels]),
                         eigenvalues=np.concatenate([first.eigenvalues, second.eigenvalues]),
                         ok=np.concatenate([first.ok, second.ok]), corner_values=corner_values)


_HELPER_VERTICES: dict[str, np.ndarray] = {}


def patch_fiedler_tail(token: str, start: int, tail: np.ndarray, **kwargs: object) -> PatchSolution:
    """:func:`patch_fiedler` in the helper process, on vertices it keeps between requests.

    The vertices are those of the previous request with the same ``token`` (the
    first ``start`` of them) followed by ``tail``; without a token, ``tail`` alone.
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
    return patch_fiedler(vertices, **kwargs)


def _rows(cotangents: tuple[np.ndarray, np.ndarray] | None, mask: np.ndarray):
    return None if cotangents is None else (cotangents[0][mask], cotangents[1][mask])


def _seeds(seed: int, half: int, push: bool) -> tuple[int, tuple[int, ...] | None]:
    return int(seed) * 2 + half, ((int(seed), half) if push else None)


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
