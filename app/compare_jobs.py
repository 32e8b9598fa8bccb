"""The long job of "File > Compare with mesh…": a second mesh, its tree, and the comparison.

Plain arrays and GUI-free objects in and out (no Qt, no VTK), like :mod:`fiedler.app.workers`:
the window runs :meth:`CompareJob.run` in a superqt generator worker, shows the progress it
yields (and B's levels as they are built, as for the noisy copy), and applies the returned
:class:`CompareOutput` on the GUI thread. Each ``yield`` is a point where Cancel is honoured;
:meth:`CompareJob.close` then closes the build (and stops its helper process) at once.

Steps, with their share of the progress bar: reading the second mesh (unless its arrays
are given, e.g. the generated noisy copy), its alignment for viewing, building its tree to
the same number of levels as the first with the main build's :func:`workers.build_job`
(0-80 %), and the comparison (:func:`fiedler.widgets.model.comparison.iter_comparison`,
80-100 %). A second mesh in another position or scale is compared where the alignment puts it
(labels are carried between the meshes by closest points); in place, the numbers are exactly
those of ``fiedler compare``.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from fiedler.app import workers
from fiedler.core.tree.tree import FiedlerTree
from fiedler.widgets.model.comparison import Comparison, ViewAlignment, iter_comparison, view_alignment
from fiedler.widgets.model.scene import LevelScene

#: Share of the progress bar taken by the tree build (the comparison has the rest).
BUILD_SHARE = 0.8


@dataclass(frozen=True)
class CompareStep:
    """What a comparison job yields.

    Attributes
    ----------
    stage : {"load", "build", "compare"}
    fraction : float
        Of the whole job, in [0, 1].
    message : str
        For the status bar or the progress label.
    build : workers.BuildStep or None
        During the build: the build's own step (level, nodes, and a scene after each level).
    """

    stage: str
    fraction: float
    message: str
    build: workers.BuildStep | None = None


@dataclass(frozen=True)
class CompareOutput:
    """The finished job: the second mesh, its tree scene, the comparison and the alignment."""

    source: str
    vertices: np.ndarray
    faces: np.ndarray
    repairs: tuple[str, ...]
    scene: LevelScene
    comparison: Comparison
    alignment: ViewAlignment


def compare_job(tree_a: FiedlerTree, path: str | None = None, vertices: np.ndarray | None = None,
                faces: np.ndarray | None = None, source: str = "", levels: int | None = None, seed: int | None = None,
                name_a: str = "") -> Generator[CompareStep, None, CompareOutput]:
    """Load (or take) mesh B, build its tree like A's, compare; yields :class:`CompareStep`.

    Parameters
    ----------
    tree_a : FiedlerTree
        The first tree (the one on screen).
    path : str, optional
        Mesh file of B; or give ``vertices`` (n, 3) float64 and ``faces`` (m, 3) int64.
    levels : int, optional
        Levels of B's tree; default A's number of levels.
    seed : int, optional
        Build seed of B; default A's.
    """
    levels = int(tree_a.levels if levels is None else levels)
    seed = int(tree_a.seed if seed is None else seed)
    repairs: tuple[str, ...] = ()
    if path is not None:
        yield CompareStep("load", 0.0, f"reading {path}")
        loaded = workers.load_mesh_job(str(path))
        vertices, faces, repairs = loaded.vertices, loaded.faces, loaded.repairs
        source = source or str(path)
    if vertices is None or faces is None:
        raise ValueError("compare_job needs a path or the vertices and faces of the second mesh")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    alignment = view_alignment(vertices, faces, tree_a.input_vertices, tree_a.input_faces)
    yield CompareStep("build", 0.0, f"building the tree of {source or 'the second mesh'}")
    build = workers.build_job(vertices, faces, levels, seed, source)
    try:
        while True:
            try:
                step = next(build)
            except StopIteration as stop:
                scene = stop.value
                break
            yield CompareStep("build", BUILD_SHARE * step.fraction,
                              f"second tree: level {step.level + 1} of {levels}", step)
    finally:
        build.close()
    comparing = iter_comparison(tree_a, scene.tree, levels, name_a=name_a, name_b=source,
                                transform_b=alignment.matrix if alignment.needed else None)
    try:
        while True:
            try:
                fraction, what = next(comparing)
            except StopIteration as stop:
                comparison = stop.value
                break
            yield CompareStep("compare", BUILD_SHARE + (1.0 - BUILD_SHARE) * fraction, what)
    finally:
        comparing.close()
    return CompareOutput(source, vertices, faces, tuple(repairs), scene, comparison, alignment)


def comparison_job(tree_a: FiedlerTree, tree_b: FiedlerTree, levels: int | None = None, name_a: str = "",
                   name_b: str = "") -> Generator[CompareStep, None, Comparison]:
    """Only the comparison of two trees already built (e.g. the noisy copy's); yields progress."""
    comparing = iter_comparison(tree_a, tree_b, levels, name_a=name_a, name_b=name_b)
    try:
        while True:
            try:
                fraction, what = next(comparing)
            except StopIteration as stop:
                return stop.value
            yield CompareStep("compare", fraction, what)
    finally:
        comparing.close()


class CompareJob:
    """A :func:`compare_job` that the GUI thread can close once its worker has stopped.

    superqt's generator worker stops iterating when aborted (Cancel) but does not close the
    generator, so the build's ``finally`` (which stops its helper process) would wait for the
    garbage collector; :meth:`close` runs it at once.
    """

    def __init__(self, tree_a: FiedlerTree, **kwargs) -> None:
        self._gen = compare_job(tree_a, **kwargs)

    def run(self) -> Generator[CompareStep, None, CompareOutput]:
        """The generator the worker drives."""
        return (yield from self._gen)

    def close(self) -> None:
        """Close the job (and the build's helper); call only when the worker has stopped."""
        self._gen.close()
