"""The dual meshes and Fiedler vectors a window shows, made on workers.

Progressive (issue 24): a level not seen before gets its raw dual at once (a quick worker,
milliseconds) and its improved dual on another worker, with "Improving the dual mesh…" and a
bar in the status line (the model's ``dual_status`` / ``dual_progress``); the improved mesh
replaces the raw one when ready. Every job's slots and handle are set before it starts
(``MainWindow._start``), so a job that ends at once is never lost.
"""

from __future__ import annotations

from qtpy import QtCore

from fiedler.app import workers
from fiedler.app.sides import Side

DUAL_CACHE = 24


class DualJobs(QtCore.QObject):
    """The window's dual-mesh and Fiedler-vector jobs (one of each kind per side at a time)."""

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        self._dual_poll = QtCore.QTimer(self, interval=250)  # the improvement's progress, 4 times a second
        self._dual_poll.timeout.connect(self.update_dual_status)

    def stop(self) -> None:
        self._dual_poll.stop()

    def request_fiedler(self) -> None:
        """Recompute the Fiedler vectors of the current level's patches (colour mode "fiedler")."""
        if self.window.mode != "fiedler":
            return
        for side in self.window._shown_sides():
            scene = side.scene
            level = scene.clamp(self.window.level)
            key = (id(scene.tree), level)
            if scene.fiedler_values(level) is not None or side.fiedler_worker is not None \
                    or key in side.fiedler_failed:
                continue

            def done(values, side=side, scene=scene, level=level) -> None:
                scene.set_fiedler_values(level, values)
                if side.scene is scene and scene.clamp(self.window.level) == level and self.window.mode == "fiedler":
                    side.view.renderer.update(lines=False, outline=False)
                    side.view.render()
                    self.window.fiedlerReady.emit(side.key)

            def failed(_error, side=side, key=key) -> None:
                side.fiedler_failed.add(key)

            def finished(side=side) -> None:
                side.fiedler_worker = None
                if not self.window._closing:
                    self.request_fiedler()  # the level may have moved meanwhile

            self.window._start(workers.fiedler_job, scene, level, what="Computing Fiedler vectors",
                        returned=done, errored=failed, finished=finished,
                        attach=lambda worker, side=side: setattr(side, "fiedler_worker", worker))

    def dual_needed(self) -> bool:
        """The dual mesh is computed only while it is drawn (a dual mode, or the quality colours):
        at the deep levels its repair and clean-up take seconds of a worker that shares the GIL."""
        return self.window.model.dual_mode != "hidden" or self.window.model.color_mode == "quality"

    def request(self) -> None:
        self.request_fiedler()
        if not self.dual_needed():
            return
        key = (self.window.level, self.window.alpha())
        for side in self.window._shown_sides():
            if side.adaptive is not None:
                continue
            level_key = (side.scene.clamp(key[0]), key[1])
            cached = side.duals.get(level_key)
            failed = level_key in side.dual_failed
            note = f"The dual mesh of level {level_key[0]} could not be made (see the status bar)." if failed else ""
            if side.view.renderer.dual_wait_note != note:
                side.view.renderer.dual_wait_note = note
                side.view.renderer.update(colors=False, lines=False, outline=False)
                side.view.render()
            if failed:
                continue
            if cached is not None:
                self.show_dual(side, cached)
                continue
            # Progressive: the raw dual at once (milliseconds), the improved one when it is ready.
            raw = side.raw_duals.get(level_key)
            if raw is not None:
                if side.view.renderer.dual is not raw:
                    self.show_dual(side, raw)
            elif side.raw_worker is not None:
                side.raw_pending = None if side.raw_running == (id(side.scene), level_key) else level_key
            else:
                self.start_raw_dual(side, level_key)
            if side.dual_worker is not None:
                side.dual_pending = None if side.dual_running == (id(side.scene), level_key) else level_key
            else:
                self.start_dual(side, level_key)

    def start_jobs(self) -> None:
        """Start the current level's raw and improved dual jobs where none is running, showing nothing.

        Called as a level is chosen by a key, a click or a play step, before its frame is drawn,
        so the jobs do not wait for it; :meth:`request` (once the frame is drawn) shows what is
        ready and leaves the jobs running for this level alone.
        """
        if not self.dual_needed():
            return
        for side in self.window._shown_sides():
            if side.adaptive is not None or side.scene is None or side.pending is not None:
                continue  # (a pending deeper scene is installed first, then its jobs start)
            level_key = self.current_key(side)
            if level_key in side.duals or level_key in side.dual_failed:
                continue
            if level_key not in side.raw_duals and side.raw_worker is None:
                self.start_raw_dual(side, level_key)
            if side.dual_worker is None:
                self.start_dual(side, level_key)

    def current_key(self, side: Side) -> tuple[int, float] | None:
        return None if side.scene is None else (side.scene.clamp(self.window.level), self.window.alpha())

    def start_raw_dual(self, side: Side, key: tuple[int, float]) -> None:
        scene = side.scene

        def done(result) -> None:
            if side.scene is scene:
                side.raw_duals[key] = result
                while len(side.raw_duals) > DUAL_CACHE:
                    side.raw_duals.pop(next(iter(side.raw_duals)))
                if key == self.current_key(side) and side.adaptive is None and key not in side.duals:
                    self.show_dual(side, result)

        def finished() -> None:
            side.raw_worker = side.raw_running = None
            pending, side.raw_pending = side.raw_pending, None
            if pending is not None and side.scene is not None and not self.window._closing \
                    and pending not in side.raw_duals and pending not in side.duals:
                self.start_raw_dual(side, pending)

        def attach(worker) -> None:
            side.raw_worker = worker
            side.raw_running = (id(scene), key)

        self.window._start(workers.raw_dual_job, scene, key[0], key[1], what="Computing the raw dual mesh",
                    returned=done, errored=lambda _error: True, finished=finished, attach=attach)

    def start_dual(self, side: Side, key: tuple[int, float]) -> None:
        scene = side.scene
        progress = workers.DualProgress()

        def done(result) -> None:
            if side.scene is scene:
                side.duals[key] = result
                while len(side.duals) > DUAL_CACHE:
                    side.duals.pop(next(iter(side.duals)))
                if key == self.current_key(side) and side.adaptive is None:
                    self.show_dual(side, result)

        def finished(_what=None) -> None:
            side.dual_worker = side.dual_running = None
            side.dual_progress = None
            self.update_dual_status()
            pending, side.dual_pending = side.dual_pending, None
            if pending is not None and side.scene is not None and not self.window._closing:
                if pending in side.dual_failed:
                    return
                if pending in side.duals:
                    self.request()
                else:
                    self.start_dual(side, pending)

        def failed(_error: Exception) -> None:
            if side.scene is scene:
                side.dual_failed.add(key)  # shown once, not at every slider step
                self.window._schedule_duals()  # the views say so

        def attach(worker) -> None:
            side.dual_worker = worker
            side.dual_running = (id(scene), key)
            side.dual_progress = progress

        self.window._start(workers.dual_job, scene, key[0], key[1], progress, what="Computing the dual mesh",
                    returned=done, errored=failed, finished=finished, attach=attach)
        self.update_dual_status()

    def update_dual_status(self) -> None:
        """The status line says which dual meshes are being improved, with the fraction done."""
        running = [(key, side) for key, side in self.window.sides.items() if side.dual_worker is not None]
        if not running or self.window._closing:
            self.window.model.update(dual_status="", dual_progress=None)
            self._dual_poll.stop()
            return
        alignment = self.window.model.alignment
        names = " and ".join(("the noisy copy's" if key == "noisy" and alignment is None
                              else "B's" if key == "noisy" else "the") for key, _side in running)
        self.window.model.dual_status = f"Improving {names} dual mesh…"
        fractions = [side.dual_progress.fraction for _key, side in running if side.dual_progress is not None]
        known = [f for f in fractions if f is not None]
        self.window.model.dual_progress = min(known) if known and len(known) == len(running) else None
        if not self._dual_poll.isActive():
            self._dual_poll.start()

    def show_dual(self, side: Side, result) -> None:
        side.view.renderer.set_dual(result)
        side.view.render()
        self.window._refresh_stats()
        if not result.raw:  # the improved mesh (the raw one only stands in for it)
            self.window.dualReady.emit(side.key)

    def current_dual(self, key: str = "original"):
        """The improved dual mesh of a side's current level, or None while it is computed."""
        side = self.window.sides[key]
        if side.scene is None:
            return None
        return side.duals.get((side.scene.clamp(self.window.level), self.window.alpha()))

    def shown_dual(self, key: str = "original"):
        """The dual mesh drawn for a side's current level: the improved one, else the raw one
        while it is improved, else None."""
        side = self.window.sides[key]
        if side.scene is None:
            return None
        level_key = (side.scene.clamp(self.window.level), self.window.alpha())
        return side.duals.get(level_key) or side.raw_duals.get(level_key)
