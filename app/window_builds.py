"""Building trees on workers (or a child process), and installing their scenes level by level.

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides, widgets and job starter).
"""

from __future__ import annotations

import time

import numpy as np

from fiedler.app import workers
from fiedler.app.sides import Side
from fiedler.app.window_layout import (
    FOLLOW_LEVELS,
    MAX_VIEWER_LEVELS,
)
from fiedler.core.tree.builder import DEFAULT_CUT
from fiedler.widgets.model.scene import LevelScene


class BuildMixin:
    """Building trees on workers (or a child process), and installing their scenes level by level."""

    # ================================================================== building
    def start_build(self, key: str = "original") -> None:
        """Build the tree of a side's mesh in the background (the current one is cancelled)."""
        side = self.sides[key]
        if side.vertices is None:
            return
        self._cancel(side, detach=True)
        if key == "original" and side.scene is None:
            self._follow_build = True
        levels = self.model.levels
        if levels > MAX_VIEWER_LEVELS:
            self._levels_changed(levels)
            return
        side.levels_requested = levels
        what = "Building the tree" if key == "original" else "Building the noisy tree"
        # A deeper build of the same mesh: the finished tree stays on screen (every level of it
        # can be explored) until the new build passes its depth, and the build continues from
        # it when the core can (exact cut, same mesh: bit for bit the tree built at once).
        kept = side.scene.max_level if side.scene is not None and side.scene.final \
            and side.scene.max_level < levels else 0
        resume = self._continuable(side) if kept else None
        how = f"continuing from level {kept}" if resume is not None else "starting again at level 0"
        status = what if not kept else (f"{what} deeper ({kept} → {levels} levels, {how}); the {kept} levels "
                                        "built stay on screen until it passes them")
        started = time.monotonic()
        self.model.update(build_started=started, build_step="", building=True, build_progress=0.0,
                          build_status=status)
        if kept:
            self.statusBar().showMessage(status[:1].upper() + status[1:] + ".", 10000)
        side.build_seconds = None

        def step(update: workers.BuildStep | None) -> None:
            if update is None or side.build_worker is not worker:  # None: a killed build's last word
                return
            self.model.build_step = f"level {update.level + 1} of {levels} · {update.nodes_done} / " \
                                    f"{update.nodes_total} nodes"
            self.model.build_progress = update.fraction
            if update.scene is not None and update.scene.max_level <= kept:
                return  # shallower than the tree kept on screen
            if update.scene is not None:
                following = self._follow_build and key == "original" and update.scene.max_level <= FOLLOW_LEVELS
                if side.scene is None or following or self.level > side.scene.max_level:
                    side.pending = None
                    self._apply_scene(side, update.scene, reset_camera=side.scene is None)
                else:
                    side.pending = update.scene
                    self._update_slider_range()

        def done(scene: LevelScene) -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            side.build_job = None
            side.pending = None
            # The wall time the progress counter showed (from model.build_started; the statistics'
            # "Build time" too), not the tree's own solve times, which leave out loading, the
            # helper and the scenes.
            side.build_seconds = time.monotonic() - started
            self._apply_scene(side, scene, reset_camera=side.scene is None)
            side.status = f"{'Noisy tree' if key == 'noisy' else 'Tree'}: {scene.max_level} levels built in " \
                          f"{side.build_seconds:.1f} s" + (f" (levels {kept + 1}–{scene.max_level}, continued from "
                                                           f"the {kept} built)" if resume is not None else "")
            self._build_ended(side.status, done=True)
            self.statusBar().showMessage(side.status, 8000)
            self._update_slider_range()
            self.buildFinished.emit(key, "done")
            self._update_enabled()
            self._after_build(key)

        def stopped() -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            side.build_job = None
            if side.pending is not None:
                scene, side.pending = side.pending, None
                self._apply_scene(side, scene, reset_camera=False)
            built = side.scene.max_level if side.scene is not None else 0
            side.status = f"Build cancelled; levels 0–{built} can be explored."
            self._build_ended(side.status)
            self.statusBar().showMessage(side.status, 8000)
            self._update_slider_range()
            self.buildFinished.emit(key, "cancelled")
            self._update_enabled()

        def failed(_error: Exception) -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            side.build_job = None
            side.status = "Build failed."
            self._build_ended(side.status)
            self._update_slider_range()
            self.buildFinished.emit(key, "failed")
            self._update_enabled()

        job = workers.BuildJob(side.vertices, side.faces, levels, 0, side.source, resume=resume)
        # A cancelled build's helper process is killed now, not at exit. A closure, not the bound
        # method: Qt keeps only a weak reference to a bound method's object, and nothing else
        # holds the job once its generator has ended (release_worker lets the closure go).
        worker = None

        def attach(started) -> None:
            nonlocal worker
            worker = side.build_worker = started

        self._start(job.run, what=what, yielded=step, returned=done, aborted=stopped, errored=failed,
                    finished=lambda: job.close(), attach=attach)
        side.build_job = job
        self._update_slider_range()
        self._update_enabled()

    @staticmethod
    def _continuable(side: Side):
        """The finished tree on a side that a deeper build can continue (built by the viewer,
        seed 0, exact cut, of the side's mesh, with the core's builder, not a test's stand-in),
        or None."""
        scene = getattr(side.scene, "base", side.scene)
        tree = getattr(scene, "tree", None)
        if tree is None or workers.ITER_BUILD is not None or tree.cut != "exact" or DEFAULT_CUT != "exact" \
                or int(tree.seed) != 0 \
                or tree.n_input_vertices != len(side.vertices) or not np.array_equal(tree.input_faces, side.faces) \
                or not np.array_equal(tree.input_vertices, side.vertices):
            return None
        return tree

    def _build_ended(self, status: str, done: bool = False) -> None:
        """The Tree box's last word: the bar is full after a completed build, empty otherwise."""
        building = any(side.building for side in self.sides.values())
        self.model.update(building=building, build_progress=1.0 if done else None, build_status=status)
        if not building:
            self.model.update(build_started=None, build_step="")

    def _cancel(self, side: Side, detach: bool = False) -> None:
        """Ask a side's build to stop; ``detach`` also drops its later results (it is being replaced)."""
        worker = side.build_worker
        if worker is not None:
            worker.quit()
            if side.build_job is not None:
                side.build_job.cancel()  # a build in its own process stops now, not after its step
            side.build_job = None
            if detach:
                self._detached.add(worker)
                side.build_worker = None
                side.status = "Build stopped."
                self._build_ended(side.status)
                self._update_slider_range()

    def cancel_builds(self, detach: bool = False) -> None:
        """Ask every running build to stop at its next step (the Cancel button)."""
        for side in self.sides.values():
            self._cancel(side, detach=detach)

    def _after_build(self, key: str) -> None:
        noisy = self.sides["noisy"]
        if key == "original" and self._comparing and noisy.vertices is not None and noisy.scene is None \
                and not noisy.building:
            self.start_build("noisy")

    def _apply_scene(self, side: Side, scene: LevelScene, reset_camera: bool) -> None:
        """Draw a new scene on a side: one render (the level it follows is set first, without
        drawing the old scene at it)."""
        side.pending = None
        side.set_scene(scene)
        if self._follow_build and side.key == "original":
            self._update_slider_range()  # the new scene's levels can be chosen
            self._following = True
            self._installing = side  # _on_level leaves this side to set_scene below
            try:
                self.model.level = min(scene.max_level, FOLLOW_LEVELS)
            finally:
                self._following = False
                self._installing = None
        if side.adaptive is not None:  # the preview's own dual mode ("alone") ends with it
            side.adaptive = None
            side.view.renderer.dual_mode = self.model.dual_mode
        # The renderer draws the model's colour mode, lines, dual mode, shading, wireframe and
        # highlight already (SceneRenderer.follow): the scene only comes with its level.
        side.view.set_scene(scene, level=self.level, reset_camera=reset_camera)
        self._update_slider_range()
        if self.slider.value() != self.level:
            self._following = True
            try:
                self.slider.set_value(self.level)
            finally:
                self._following = False
        self._refresh_stats()
        self._schedule_duals()
        self._update_enabled()
        self.sceneChanged.emit(side.key)

    def _shown_sides(self) -> list[Side]:
        sides = [self.sides["original"]]
        if self._comparing:
            sides.append(self.sides["noisy"])
        return [s for s in sides if s.scene is not None]

    def _update_slider_range(self) -> None:
        """The level range (model.levels_available / levels_requested) from the sides shown."""
        sides = self._shown_sides()
        available = max((s.levels_built for s in sides), default=0)
        requested = max([s.levels_requested for s in self.sides.values() if s.building] + [available])
        self.model.update(levels_available=available, levels_requested=requested)

    def _show_level_range(self) -> None:
        self._following = True
        try:
            self.slider.set_range(self.model.levels_available, self.model.levels_requested)
        finally:
            self._following = False
