"""Small stand-ins for core modules that may not exist yet (used by the GUI tests only).

``iter_build`` mimics the contract of ``fiedler.core.tree.builder.iter_build``: it yields
progress objects (level, nodes_done, nodes_total, fraction, tree) and returns the final
FiedlerTree; patches are split at the median of their principal axis (no refinement).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from fiedler.core.tree.tree import FiedlerTree, SplitKind, StopReason


@dataclass
class Progress:
    level: int
    nodes_done: int
    nodes_total: int
    fraction: float
    tree: FiedlerTree | None = None


def _tree(vertices, faces, labels, levels, seconds, seed, source) -> FiedlerTree:
    n_nodes = 1 << (levels + 1)
    v = vertices
    area = 0.5 * np.linalg.norm(np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]), axis=1)
    node_area = np.zeros(n_nodes)
    lab = labels.copy()
    for level in range(levels, -1, -1):
        shift = np.maximum(np.frexp(lab.astype(float))[1] - 1 - level, 0)
        at = lab >> shift
        sums = np.bincount(at, weights=area, minlength=n_nodes)
        lo, hi = 1 << level, 1 << (level + 1)
        node_area[lo:hi] = sums[lo:hi]
    split = np.zeros(n_nodes, bool)
    exists = node_area > 0
    half = np.arange(1, n_nodes // 2)
    split[half] = exists[2 * half] | exists[2 * half + 1]
    kind = np.where(split, SplitKind.FIEDLER, SplitKind.NONE).astype(np.int8)
    reason = np.where(exists & ~split, StopReason.MAX_LEVEL, StopReason.NONE).astype(np.int8)
    eig = np.where(exists, 1.0 / np.maximum(node_area, 1e-12), np.nan)
    return FiedlerTree(
        vertices=vertices, faces=faces, labels=labels, input_faces=faces, levels=levels,
        node_area=node_area, node_eigenvalue=eig, node_nodal_length=np.zeros(n_nodes),
        node_split=split, node_split_kind=kind, node_reason=reason,
        level_seconds=np.asarray(seconds, dtype=float), seed=seed, source=source,
        n_input_vertices=vertices.shape[0],
    )


def iter_build(vertices, faces, levels, seed=0, source="", delay=0.0):
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    centroids = vertices[faces].mean(axis=1)
    labels = np.ones(faces.shape[0], dtype=np.int64)
    seconds = []
    for level in range(levels):
        start = time.perf_counter()
        nodes = np.unique(labels)
        nodes = nodes[(np.frexp(nodes.astype(float))[1] - 1) == level]
        for done, node in enumerate(nodes):
            idx = np.flatnonzero(labels == node)
            if idx.size >= 4:
                c = centroids[idx] - centroids[idx].mean(axis=0)
                axis = np.linalg.svd(c, full_matrices=False)[2][0]
                proj = c @ axis
                order = np.argsort(proj, kind="stable")
                labels[idx[order[: idx.size // 2]]] = 2 * node
                labels[idx[order[idx.size // 2:]]] = 2 * node + 1
            if delay:
                time.sleep(delay)
            yield Progress(level, done + 1, nodes.size, (level + (done + 1) / nodes.size) / levels)
        seconds.append(time.perf_counter() - start)
        snap = _tree(vertices, faces, labels, level + 1, seconds, seed, source)
        yield Progress(level, nodes.size, nodes.size, (level + 1) / levels, tree=snap)
    return _tree(vertices, faces, labels, levels, seconds, seed, source)


def build_tree(vertices, faces, levels, seed=0, progress=None, source=""):
    gen = iter_build(vertices, faces, levels, seed=seed, source=source)
    while True:
        try:
            p = next(gen)
        except StopIteration as stop:
            return stop.value
        if progress is not None:
            progress(p)
