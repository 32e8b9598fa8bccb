"""The viewer's long jobs, run on worker threads.

Every job takes plain arrays (or an immutable tree) and returns plain arrays or
read-only objects; none touches Qt widgets or VTK. The window starts them with
``superqt.utils.create_worker`` and applies their results on the GUI thread.
Generators (:func:`build_job`) yield between steps, which is where a Cancel is honoured.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fiedler.core.analysis import noise
from fiedler.core.formats import loading as mesh_io
from fiedler.core.tree import builder, treefile
from fiedler.core.tree.tree import FiedlerTree
from fiedler.widgets.model.scene import (
    DualResult,
    LevelScene,
    compute_dual,
    dual_result,
    raw_dual,
    vertex_normals,
)

#: The generator used to build trees; tests may replace it (same contract as
#: ``fiedler.core.tree.builder.iter_build``). None means the core builder.
ITER_BUILD: Callable | None = None

#: Extensions of tree files; every other file is opened as a mesh.
TREE_SUFFIXES = (".ftree", ".npz")


def iter_build_function() -> Callable:
    """The tree builder generator in use."""
    return ITER_BUILD if ITER_BUILD is not None else builder.iter_build


@dataclass(frozen=True)
class BuildStep:
    """What a build worker yields: the progress, and a scene after every finished level."""

    level: int
    nodes_done: int
    nodes_total: int
    fraction: float
    scene: LevelScene | None = None


def build_job(vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0,
              source: str = "", resume: FiedlerTree | None = None) -> Generator[BuildStep, None, LevelScene]:
    """Build a tree, yielding progress and per-level scenes; returns the final scene.
    ``resume``: a finished tree of this mesh to continue (``iter_build``'s ``resume``)."""
    more = {} if resume is None else {"resume": resume}
    gen = iter_build_function()(vertices, faces, levels, seed=seed, source=source, **more)
    try:
        while True:
            try:
                step = next(gen)
            except StopIteration as stop:
                tree = stop.value
                break
            scene = None
            if step.tree is not None:
                scene = LevelScene(step.tree, built_levels=int(step.level) + 1, final=False)
            yield BuildStep(int(step.level), int(step.nodes_done), int(step.nodes_total),
                            float(step.fraction), scene)
    finally:
        gen.close()
    return prepared(LevelScene(tree, final=True))


#: Meshes of at least this many triangles are built in a process of their own
#: (:mod:`fiedler.app.build_process`): the core build holds the GIL for up to a second at a
#: time (orderings, sparse assembly), which on a thread of the viewer froze the window. Smaller
#: ones build in a fraction of a second, less than the child process takes to start.
PROCESS_MIN_FACES = 20_000


class BuildJob:
    """A build that can be stopped from the GUI thread, on a worker thread or in a child process.

    superqt's generator worker stops iterating a generator when it is aborted (Cancel) but
    does not close it, so the builder's ``finally`` (which kills its helper process) would
    wait for the garbage collector. The window runs :meth:`run` in the worker and calls
    :meth:`close` when the worker's ``finished`` arrives: the builder's generator is closed
    and its helper process is killed and reaped at once. A build in a child process
    (:data:`PROCESS_MIN_FACES`, or ``in_process=True``) is also stopped at once by
    :meth:`cancel`, instead of at the end of the step it is in.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0,
                 source: str = "", in_process: bool | None = None, resume: FiedlerTree | None = None) -> None:
        if in_process is None:  # a test's stand-in builder (ITER_BUILD) runs where the test put it
            in_process = ITER_BUILD is None and np.asarray(faces).shape[0] >= PROCESS_MIN_FACES
        self.process = None
        if in_process:
            from fiedler.app.build_process import ProcessBuild

            self.process = ProcessBuild(vertices, faces, levels, seed=seed, source=source, resume=resume)
            self._gen = self.process.run()
        else:
            self._gen = build_job(vertices, faces, levels, seed=seed, source=source, resume=resume)

    def run(self) -> Generator[BuildStep | None, None, LevelScene]:
        """The generator the worker drives (progress steps; returns the final scene). After
        :meth:`cancel` a child process's build yields one None, so that the worker sees its abort."""
        return (yield from self._gen)

    def cancel(self) -> None:
        """Stop a build in a child process now (the worker must have been asked to quit too)."""
        if self.process is not None:
            self.process.kill()

    def close(self) -> None:
        """Close the build (and its helper); call only when the worker has stopped."""
        self._gen.close()
        if self.process is not None:
            self.process.close()


@dataclass(frozen=True)
class LoadedInput:
    """A mesh read from a file: arrays and the loader's repair messages."""

    path: str
    vertices: np.ndarray
    faces: np.ndarray
    repairs: tuple[str, ...] = ()
    #: (nv, 3) float32 smooth-shading normals, made here so the GUI thread only draws the mesh.
    normals: np.ndarray | None = None


def load_mesh_job(path: str) -> LoadedInput:
    """Read a mesh with :func:`fiedler.core.formats.loading.load_mesh` (raises MeshError)."""
    mesh = mesh_io.load_mesh(path)
    vertices, faces = np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)
    return LoadedInput(str(path), vertices, faces, tuple(mesh.repairs), vertex_normals(vertices, faces))


def prepared(scene: LevelScene) -> LevelScene:
    """The scene with its detail magnitudes and pick triangles made (here, on the worker: on igea
    they take 1.7 s and 1 s, which a first pick or the detail colours would otherwise wait for on
    the GUI thread)."""
    try:
        scene.feature()
    except Exception:  # noqa: BLE001 (a tree without them says so when they are shown)
        pass
    scene.pick_triangles()  # the first click does not wait for them either
    return scene


def load_tree_job(path: str) -> LevelScene:
    """Read a tree file (raises TreeFileError) and prepare its scene."""
    return prepared(LevelScene(treefile.load_tree(path), final=True))


class DualProgress:
    """How far a dual mesh's improvement is: written by the worker, read by the GUI thread's timer.

    ``fraction`` stays None while the core reports no progress (the bar then only says it is busy).
    """

    def __init__(self) -> None:
        self.fraction: float | None = None
        self.message = ""

    def __call__(self, fraction: float, message: str = "") -> None:
        """The core's ``progress(fraction, message)`` (:mod:`fiedler.core.dual.uniform`)."""
        self.fraction = min(max(float(fraction), 0.0), 1.0)
        self.message = str(message)


def raw_dual_job(scene: LevelScene, level: int, alpha: float = 0.0) -> DualResult:
    """The raw dual of one level (milliseconds): on screen while the improved one is made."""
    return raw_dual(scene.tree, level, alpha)


def dual_job(scene: LevelScene, level: int, alpha: float = 0.0, progress: DualProgress | None = None) -> DualResult:
    """The improved dual mesh of one level (what ``fiedler remesh`` writes)."""
    return compute_dual(scene.tree, level, alpha, progress=progress)


def fiedler_job(scene: LevelScene, level: int) -> np.ndarray:
    """Fiedler vectors of the patches split at ``level``, (nf,) float64 (see :func:`patch_fiedler_values`)."""
    return scene.compute_fiedler_values(level)


def noise_job(vertices: np.ndarray, faces: np.ndarray, amount: float, region: str, seed: int) -> np.ndarray:
    """Noisy copy of the vertices (:func:`fiedler.core.analysis.noise.add_noise`)."""
    return np.asarray(noise.add_noise(vertices, faces, amount, region=region, seed=seed), dtype=np.float64)


@dataclass(frozen=True)
class AdaptiveOutput:
    """An adaptive mesh: the dual of a mixed-level antichain."""

    mesh: DualResult
    face_patch: np.ndarray
    by: str
    target: int


def adaptive_job(scene: LevelScene, n_vertices: int, by: str) -> AdaptiveOutput:
    """Feature- or quadric-driven adaptive mesh (:func:`fiedler.core.analysis.adaptive.adaptive_mesh`)."""
    from fiedler.app.export import manifold_adaptive_mesh

    mesh, note = manifold_adaptive_mesh(scene.tree, int(n_vertices), by=by)  # never a non-manifold mesh
    shown = replace(dual_result(mesh, level=-1), note=note)
    return AdaptiveOutput(shown, np.asarray(mesh.details.face_patch), by, int(n_vertices))


def export_job(func: Callable, *args) -> str:
    """Run an export function off the GUI thread; returns the written path."""
    return str(func(*args))


def file_kind(path: str | Path) -> str:
    """"tree" for tree files, "mesh" for mesh files (by extension)."""
    return "tree" if Path(path).suffix.lower() in TREE_SUFFIXES else "mesh"
