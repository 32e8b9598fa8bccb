"""The Fiedler Tree Studio main window: its layout bound to the viewer model.

The state the window shows lives in the GUI-free :class:`~fiedler.widgets.model.viewer.ViewerModel`
(level, colour and dual modes, shading, axes, the level range, the depth asked, noise and adaptive
parameters, build and dual progress) and in each side's
:class:`~fiedler.widgets.model.side.SideState` (mesh, scenes, duals, adaptive preview, status). This
module builds the layout (:mod:`fiedler.app.window_layout`), binds every widget to the model and
the renderers to the fields they draw, and starts jobs (every slot connected before the worker
starts). The window's work is split by concern: opening files (:mod:`~fiedler.app.window_loading`),
builds (:mod:`~fiedler.app.window_builds`), the noisy copy (:mod:`~fiedler.app.window_noise`),
exports and the adaptive preview (:mod:`~fiedler.app.window_exports`), statistics and picks
(:mod:`~fiedler.app.window_stats`), help (:mod:`~fiedler.app.window_help`), dual meshes and
Fiedler vectors (:mod:`~fiedler.app.dual_jobs`).
"""

from __future__ import annotations

import time

from qtpy import QtCore, QtGui, QtWidgets
from superqt.utils import create_worker

from fiedler.app import memory, window_layout
from fiedler.app.compare_controller import CompareController
from fiedler.app.dual_jobs import DualJobs
from fiedler.app.settings import Settings
from fiedler.app.sides import Side
from fiedler.app.window_builds import BuildMixin
from fiedler.app.window_exports import ExportMixin
from fiedler.app.window_help import HelpMixin
from fiedler.app.window_layout import (  # noqa: F401 (the window's limits and names, here too)
    APP_NAME,
    COMPACT_WIDTH,
    DEFAULT_LEVELS,
    FOLLOW_LEVELS,
    MAX_LEVELS_ACCEPTED,
    MAX_VIEWER_LEVELS,
    MESH_FILTER,
    PANEL_MAX_WIDTH,
    PANEL_MIN_WIDTH,
    PANEL_SHARE,
    PAPER_CITATION,
    PLAY_INTERVAL_MS,
    TREE_FILTER,
)
from fiedler.app.window_loading import LoadingMixin, load_message, sample_input  # noqa: F401
from fiedler.app.window_noise import NoiseMixin
from fiedler.app.window_stats import StatsMixin
from fiedler.core.errors import FiedlerError
from fiedler.widgets.model.scene import COLOR_MODES
from fiedler.widgets.model.viewer import DUAL_MODES, ViewerModel

#: While the level slider is dragged, a level's dual jobs start only after it rested this long.
DUAL_DRAG_DEBOUNCE_MS = 120

#: The previous / next level keys, which step the level wherever the focus is.
LEVEL_KEYS = (QtCore.Qt.Key.Key_BracketLeft, QtCore.Qt.Key.Key_BracketRight)


class MainWindow(LoadingMixin, BuildMixin, NoiseMixin, ExportMixin, StatsMixin, HelpMixin, QtWidgets.QMainWindow):
    """The viewer's main window.

    Parameters
    ----------
    settings : Settings, optional
        Where the window keeps its layout, folders and choices (tests pass a temporary one).
    """

    sceneChanged = QtCore.Signal(str)  #: a side got a new tree scene ("original" / "noisy")
    buildFinished = QtCore.Signal(str, str)  #: side, outcome ("done", "cancelled", "failed")
    dualReady = QtCore.Signal(str)  #: a side's dual mesh of the current level is shown
    fiedlerReady = QtCore.Signal(str)  #: a side's recomputed Fiedler vectors of the current level are shown
    jobFinished = QtCore.Signal(str)  #: a named background job ended (load, noise, adaptive, export)

    def __init__(self, settings: Settings | None = None, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        memory.freeze_long_lived()  # later collections skip the libraries' objects (100+ ms each)
        self.settings = settings if settings is not None else Settings()
        self.setWindowTitle(APP_NAME)
        self.setAcceptDrops(True)
        self._workers: set = set()
        #: Builds replaced before they ended (a new mesh, a closed comparison): their memory is
        #: given back when they stop.
        self._detached: set = set()
        self._closing = False
        mode = self.settings.color_mode()
        #: The viewer's state (GUI-free); widgets and renderers are bound to it below.
        self.model = ViewerModel(color_mode=mode if mode in COLOR_MODES else "patches",
                                 levels=min(self.settings.levels(DEFAULT_LEVELS), MAX_VIEWER_LEVELS))
        self._follow_build = True  # show each new level while building, until the user picks one
        self._following = False
        self._installing: Side | None = None  # the side whose new scene _apply_scene is drawing
        self._build_ui()
        self.sides: dict[str, Side] = {
            "original": Side("original", self.view_a),
            "noisy": Side("noisy", self.view_b),
        }
        self._dual_timer = QtCore.QTimer(self, singleShot=True, interval=DUAL_DRAG_DEBOUNCE_MS)
        self.duals = DualJobs(self)
        self._dual_timer.timeout.connect(self.duals.request)
        self._play_timer = QtCore.QTimer(self, interval=PLAY_INTERVAL_MS)
        self._play_timer.timeout.connect(self._play_step)
        self._bind_model()
        #: File > Compare with mesh…, drops on the right half, matched colours, agreement (issue 15).
        self.compare = CompareController.install(self)
        self._update_enabled()
        self.settings.restore_window(self)

    # ================================================================== the model
    @property
    def level(self) -> int:
        return self.model.level

    @level.setter
    def level(self, value: int) -> None:
        self.model.level = value

    @property
    def mode(self) -> str:
        return self.model.color_mode

    def _bind_model(self) -> None:
        """Widgets edit the model; the model's events update widgets and renderers. Each
        widget shows the model's value (signals blocked while it is set, so no loop)."""
        model, events = self.model, self.model.events
        # model -> renderers first: the window's own handlers below render what they drew
        for side in self.sides.values():
            side.view.renderer.follow(model)

        def show(widget, setter, value) -> None:
            blocked = widget.blockSignals(True)
            try:
                setter(value)
            finally:
                widget.blockSignals(blocked)

        # widget -> model
        self.color_combo.currentIndexChanged.connect(
            lambda i: setattr(model, "color_mode", self.color_combo.itemData(i)))
        self.dual_combo.currentIndexChanged.connect(lambda i: setattr(model, "dual_mode", self.dual_combo.itemData(i)))
        self.lines_check.toggled.connect(lambda on: setattr(model, "show_lines", on))
        self.alpha_slider.valueChanged.connect(lambda v: setattr(model, "alpha", v / 10.0))
        self.slider.levelChanged.connect(lambda level: setattr(model, "level", level))
        self.play_button.toggled.connect(lambda on: setattr(model, "playing", on))
        self.levels_spin.valueChanged.connect(lambda n: setattr(model, "levels", n))
        self.noise_amount.valueChanged.connect(lambda a: setattr(model, "noise_amount", a))
        self.noise_region.currentTextChanged.connect(lambda r: setattr(model, "noise_region", r))
        self.noise_seed.valueChanged.connect(lambda n: setattr(model, "noise_seed", n))
        self.adaptive_target.valueChanged.connect(lambda n: setattr(model, "adaptive_target", n))
        self.adaptive_by.currentIndexChanged.connect(
            lambda i: setattr(model, "adaptive_by", self.adaptive_by.itemData(i)))
        self.axes_action.toggled.connect(lambda on: setattr(model, "show_axes", on))
        # model -> widgets
        events.color_mode.connect(lambda m: show(self.color_combo, self.color_combo.setCurrentIndex,
                                                 list(COLOR_MODES).index(m)))
        events.color_mode.connect(lambda m: self.color_combo.setToolTip(COLOR_MODES[m]))
        events.color_mode.connect(self.settings.set_color_mode)
        events.dual_mode.connect(lambda m: show(self.dual_combo, self.dual_combo.setCurrentIndex,
                                                list(DUAL_MODES).index(m)))
        events.show_lines.connect(lambda on: show(self.lines_check, self.lines_check.setChecked, on))
        events.alpha.connect(lambda a: show(self.alpha_slider, self.alpha_slider.setValue, int(round(a * 10))))
        events.alpha.connect(lambda a: self.alpha_label.setText(f"α = {a:.1f}"))
        events.playing.connect(lambda on: show(self.play_button, self.play_button.setChecked, on))
        events.levels.connect(lambda n: show(self.levels_spin, self.levels_spin.setValue, n))
        events.levels.connect(self._levels_changed)
        events.noise_amount.connect(lambda a: show(self.noise_amount, self.noise_amount.setValue, a))
        events.noise_region.connect(lambda r: show(self.noise_region, self.noise_region.setCurrentText, r))
        events.noise_seed.connect(lambda n: show(self.noise_seed, self.noise_seed.setValue, n))
        events.adaptive_target.connect(lambda n: show(self.adaptive_target, self.adaptive_target.setValue, n))
        events.adaptive_by.connect(lambda b: show(self.adaptive_by, self.adaptive_by.setCurrentIndex,
                                                  self.adaptive_by.findData(b)))
        events.levels_available.connect(lambda _n: self._show_level_range())
        events.levels_requested.connect(lambda _n: self._show_level_range())
        events.show_axes.connect(lambda on: show(self.axes_action, self.axes_action.setChecked, on))
        events.show_axes.connect(self._on_axes)
        events.build_started.connect(self.progress.set_started)
        events.build_step.connect(self.progress.set_step)
        events.building.connect(self.progress.set_running)
        events.build_progress.connect(self.progress.set_fraction)
        events.build_status.connect(self.progress.set_status)
        events.picked.connect(self._show_picked)
        events.dual_status.connect(self._show_dual_status)
        events.dual_progress.connect(self._show_dual_progress)
        # model -> renderers and jobs
        events.level.connect(self._on_level)
        events.color_mode.connect(self._on_color_mode)
        events.dual_mode.connect(self._on_dual_mode)
        events.show_lines.connect(self._on_show_lines)
        events.alpha.connect(lambda _a: self._schedule_duals())
        events.playing.connect(self._on_playing)
        events.shading.connect(lambda m: show(self.flat_action, self.flat_action.setChecked, m == "flat"))
        events.shading.connect(self._on_shading)
        events.show_wireframe.connect(lambda on: show(self.wireframe_action, self.wireframe_action.setChecked, on))
        events.show_wireframe.connect(self._on_wireframe)
        events.comparing.connect(lambda _on: self._update_enabled())
        # Whoever shows or hides the second view (the noise comparison here, or a controller
        # comparing with another mesh) tells the model through this filter.
        self.view_b.installEventFilter(self)
        for box in self.findChildren(QtWidgets.QAbstractSpinBox):
            box.installEventFilter(self)
            box.findChild(QtWidgets.QLineEdit).installEventFilter(self)

    def _show_dual_status(self, text: str) -> None:
        self.dual_status.setText(text)
        self.dual_status.setVisible(bool(text))
        self.dual_bar.setVisible(bool(text))

    def _show_dual_progress(self, fraction: float | None) -> None:
        if fraction is None:
            self.dual_bar.setRange(0, 0)  # busy: the core says nothing of how far it is
        else:
            self.dual_bar.setRange(0, 1000)
            self.dual_bar.setValue(int(round(1000 * fraction)))

    def eventFilter(self, watched, event) -> bool:  # noqa: N802
        if event.type() == QtCore.QEvent.Type.ShortcutOverride and isinstance(event, QtGui.QKeyEvent) \
                and event.key() in LEVEL_KEYS and event.modifiers() == QtCore.Qt.KeyboardModifier.NoModifier:
            event.ignore()  # a spin box would take [ and ] as typing: they step the level anywhere
            return True
        if watched is getattr(self, "view_b", None) and not event.spontaneous() and \
                event.type() in (QtCore.QEvent.Type.Show, QtCore.QEvent.Type.Hide):
            self.model.comparing = event.type() == QtCore.QEvent.Type.Show
        return super().eventFilter(watched, event)

    # ================================================================== public API (the compare controller's)
    def start_job(self, func, *args, **slots):
        """Run ``func(*args)`` on a worker (see :meth:`_start` for the slots)."""
        return self._start(func, *args, **slots)

    def apply_scene(self, side: Side, scene, reset_camera: bool) -> None:
        """Draw a new scene on a side."""
        self._apply_scene(side, scene, reset_camera)

    def build_ended(self, status: str, done: bool = False) -> None:
        """The Tree box's last word (the bar full after a completed build)."""
        self._build_ended(status, done)

    def update_slider_range(self) -> None:
        self._update_slider_range()

    def update_enabled(self) -> None:
        self._update_enabled()

    def show_error(self, what: str, error: Exception) -> None:
        self._show_error(what, error)

    # ================================================================== UI
    def _build_ui(self) -> None:
        window_layout.build_ui(self)

    # ================================================================== workers
    def _start(self, func, *args, what: str, returned=None, yielded=None, aborted=None, errored=None,
               finished=None, attach=None):
        """Run ``func(*args)`` in a superqt worker; errors go to a dialog unless ``errored`` takes them.

        Every slot (``finished`` included) is connected before the worker starts: a quick job can
        end before ``start()`` returns, and a signal connected after that is never delivered.
        ``attach(worker)`` runs before the start, to keep the worker's handle where its slots look."""
        def failed(error: Exception) -> None:
            if errored is not None and errored(error) is True:  # True: handled, no dialog
                return
            self._show_error(what, error)

        worker = create_worker(func, *args, _start_thread=False, _connect={"errored": failed})
        if returned is not None:
            worker.returned.connect(returned)
        if yielded is not None:
            worker.yielded.connect(yielded)
        if aborted is not None and hasattr(worker, "aborted"):
            worker.aborted.connect(aborted)
        self._workers.add(worker)
        if finished is not None:
            worker.finished.connect(finished)
        worker.finished.connect(lambda: self._worker_done(worker, what))
        if attach is not None:
            attach(worker)
        worker.start()
        return worker

    def _worker_done(self, worker, what: str) -> None:
        self._workers.discard(worker)
        # Once every slot of ``finished`` has run: drop the worker's closures, arguments and
        # result (Qt holds them from C++, out of the garbage collector's sight).
        QtCore.QTimer.singleShot(0, lambda: self._release_worker(worker))
        if not self._closing:
            self.jobFinished.emit(what)

    def _release_worker(self, worker) -> None:
        memory.release_worker(worker)
        if worker in self._detached:  # a replaced build ended late: its tree has just been dropped
            self._detached.discard(worker)
            memory.give_memory_back()

    def busy(self) -> bool:
        """Whether any background job is still running."""
        return bool(self._workers)

    def _show_error(self, what: str, error: Exception) -> None:
        if self._closing:
            return
        if isinstance(error, FiedlerError):
            text = str(error)
        else:
            text = f"{type(error).__name__}: {error}"
        self.statusBar().showMessage(f"{what} failed: {text}", 10000)
        QtWidgets.QMessageBox.warning(self, f"{APP_NAME}: {what} failed", text)

    # ================================================================== exploring
    def set_level(self, level: int) -> None:
        """Show ``level`` in every view (colours and lines updated in place)."""
        self.model.level = level

    def _on_level(self, level: int) -> None:
        if level > self.model.levels_available:  # the model's level range: the levels built
            self.model.level = self.model.levels_available
            return
        if self.slider.value() != level:  # the slider shows the model's level
            following = self._following
            self._following = True
            try:
                self.slider.set_value(level)
            finally:
                self._following = following
        if not self._following:
            self._follow_build = False
        installing = self._installing
        if installing is None and not self.slider.slider.isSliderDown():
            self.duals.start_jobs()  # the dual jobs run while the level's frame is drawn
        for side in self._shown_sides():
            if side is installing:
                continue  # its new scene is drawn at this level next, in one render
            if side.adaptive is not None:
                self._end_adaptive_preview(side)
            if side.pending is not None and side.scene is not None and level > side.scene.max_level:
                self._apply_scene(side, side.pending, reset_camera=False)  # drawn at this level
                continue
            side.view.renderer.set_level(self.level)
            side.view.render()
        if self.model.picked is not None:
            self._show_picked(self.model.picked, announce=False)  # the outline follows: so do the numbers
        if installing is None:  # else _apply_scene refreshes them once the scene is drawn
            self._refresh_stats()
            self._schedule_duals()

    def _end_adaptive_preview(self, side: Side) -> None:
        side.adaptive = None
        side.view.renderer.dual_mode = self.model.dual_mode
        side.view.renderer.set_dual(None)
        self._refresh_stats()  # its figures go with it
        self._update_enabled()

    def set_color_mode(self, mode: str) -> None:
        self.model.color_mode = mode  # ValueError for an unknown mode

    def _on_color_mode(self, _mode: str) -> None:
        self._render_scenes()  # the renderers follow model.color_mode (colours and bar only)
        self._schedule_duals()

    def _render_scenes(self) -> None:
        """Render every view that holds a tree (after a model field its renderer follows changed)."""
        for side in self.sides.values():
            if side.scene is not None:
                side.view.render()

    def set_lines_visible(self, visible: bool) -> None:
        self.model.show_lines = visible

    def _on_show_lines(self, _visible: bool) -> None:
        self._render_scenes()

    def set_dual_mode(self, mode: str) -> None:
        self.model.dual_mode = mode

    def _on_dual_mode(self, mode: str) -> None:
        for side in self.sides.values():
            if side.adaptive is not None:
                self._end_adaptive_preview(side)
        self._render_scenes()
        self._schedule_duals()

    def alpha(self) -> float:
        return self.model.alpha

    def view_from(self, preset: str) -> None:
        """Camera preset "front", "side" or "top" in every view shown (linked cameras follow)."""
        for side in self._shown_sides():
            side.view.renderer.view_from(preset)
            side.view.plotter.camera.zoom(1.25)
            side.view.render()

    def _on_shading(self, _shading: str) -> None:
        for side in self.sides.values():  # the input mesh drawn while its tree builds is shaded too
            side.view.render()

    def _on_axes(self, visible: bool) -> None:
        for side in self.sides.values():
            side.view.set_axes_visible(visible)

    def _on_wireframe(self, _visible: bool) -> None:
        self._render_scenes()

    def reset_camera(self) -> None:
        for side in self._shown_sides():
            side.view.renderer.default_camera()
            side.view.plotter.camera.zoom(1.25)
            side.view.render()

    # ---------------------------------------------------------------- duals
    def _schedule_duals(self) -> None:
        # a drag of the slider changes the level many times a second: its dual jobs wait until it
        # rests; a key, a click or a play step gets them as soon as its frame is drawn
        self._dual_timer.start(DUAL_DRAG_DEBOUNCE_MS if self.slider.slider.isSliderDown() else 0)

    def current_dual(self, key: str = "original"):
        """The improved dual mesh of a side's current level, or None while it is computed."""
        return self.duals.current_dual(key)

    def shown_dual(self, key: str = "original"):
        """The dual mesh drawn for a side's current level (improved, else raw), or None."""
        return self.duals.shown_dual(key)

    # ---------------------------------------------------------------- teaching mode
    def set_playing(self, playing: bool) -> None:
        self.model.playing = playing

    def _on_playing(self, playing: bool) -> None:
        self.play_button.setText("■ Stop" if playing else "▶ Play")
        self._render_scenes()  # the renderers follow model.playing (newest cuts in yellow)
        if playing:
            if self.model.level >= self.model.levels_available:
                self.model.level = 0
            self._play_timer.start()
        else:
            self._play_timer.stop()

    def _play_step(self) -> None:
        if self.model.level >= self.model.levels_available:
            self.set_playing(False)
            return
        self.model.level += 1

    # ================================================================== misc
    def _update_enabled(self) -> None:
        side = self.sides["original"] if hasattr(self, "sides") else None
        has_mesh = side is not None and side.vertices is not None
        has_tree = side is not None and side.scene is not None
        self.build_button.setEnabled(has_mesh and self.model.levels <= MAX_VIEWER_LEVELS)
        self.save_tree_action.setEnabled(has_tree and side.scene.final)
        for key, action in self.export_actions.items():
            action.setEnabled(has_tree or key == "screenshot")
        self.compare_button.setEnabled(has_mesh)
        self.close_compare_button.setEnabled(self._comparing)
        self.adaptive_preview.setEnabled(has_tree)
        self.adaptive_export.setEnabled(side is not None and side.adaptive is not None)
        self.export_actions["adaptive"].setEnabled(side is not None and side.adaptive is not None)

    def shutdown(self) -> None:
        """Stop the workers, wait for them and close the 3D views."""
        if self._closing:
            return
        self._closing = True
        self._play_timer.stop()
        self._dual_timer.stop()
        self.duals.stop()
        for worker in list(self._workers):
            worker.quit()
        pool = QtCore.QThreadPool.globalInstance()
        deadline = time.monotonic() + 30
        while self._workers and time.monotonic() < deadline:
            pool.waitForDone(50)
            QtWidgets.QApplication.processEvents()
        self.settings.save_window(self)
        self.view_a.close_view()
        self.view_b.close_view()

    # ================================================================== layout
    def resizeEvent(self, event: QtGui.QResizeEvent) -> None:  # noqa: N802
        super().resizeEvent(event)
        if hasattr(self, "stats_dock"):
            window_layout.fit_panels(self)

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:  # noqa: N802
        self.shutdown()
        super().closeEvent(event)
