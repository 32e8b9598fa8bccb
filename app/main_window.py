"""The Fiedler Tree Studio main window.

The window holds up to two "sides" (the loaded mesh and, for the noise comparison, a
noisy copy), each a :class:`Side` with its mesh, its tree scene and its 3D view. Every
long job (loading, building, dual meshes, noise, adaptive meshing, exports) runs in a
superqt worker; results are applied here, on the GUI thread.
"""

from __future__ import annotations

import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from qtpy import QtCore, QtGui, QtWidgets
from superqt.utils import create_worker

from fiedler.app import export, memory, window_layout, workers
from fiedler.app.compare_controller import CompareController
from fiedler.app.dual_jobs import DualJobs
from fiedler.app.settings import Settings
from fiedler.app.sides import Side
from fiedler.app.window_layout import (  # noqa: F401 (the window's limits, named here too)
    MAX_LEVELS_ACCEPTED,
    MAX_VIEWER_LEVELS,
    PANEL_MAX_WIDTH,
    PANEL_MIN_WIDTH,
    PANEL_SHARE,
)
from fiedler.core.errors import FiedlerError
from fiedler.resources import sample_mesh_path
from fiedler.widgets.model.scene import COLOR_LABELS, COLOR_MODES, LevelScene
from fiedler.widgets.model.viewer import DUAL_MODES, ViewerModel

APP_NAME = "Fiedler Tree Studio"
PAPER_CITATION = ("M. Berger, L. G. Nonato, V. Pascucci, C. T. Silva: <i>Fiedler Trees for Multiscale Surface "
                  "Analysis</i>. Computers &amp; Graphics 34(3), 2010 (Shape Modeling International 2010).")
MESH_FILTER = "Meshes (*.obj *.off *.ply *.stl);;All files (*)"
TREE_FILTER = "Fiedler trees (*.npz)"
DEFAULT_LEVELS = 8
#: Below this window width both panels share one column (as tabs), so the 3D view keeps most of it.
COMPACT_WIDTH = 1200
PLAY_INTERVAL_MS = 900
DUAL_CACHE = 24
#: While a tree builds, the view follows the newest level up to this one (a readable picture).
FOLLOW_LEVELS = 6
#: The previous / next level keys, which step the level wherever the focus is.
LEVEL_KEYS = (QtCore.Qt.Key.Key_BracketLeft, QtCore.Qt.Key.Key_BracketRight)


def load_message(name: str, lines) -> str:
    """The status line after a load: what the loader repaired, apart from what it only found
    (an open surface, several components), which is not a repair."""
    found = [line for line in lines if line.startswith("open surface") or line.endswith("connected components")]
    repaired = [line for line in lines if line not in found]
    text = f"Loaded {name}" + (f" ({'; '.join(found)})" if found else "")
    return text + (f"; repaired: {'; '.join(repaired)}" if repaired else "")


def sample_input() -> str:
    """Path of the bundled sample mesh."""
    return str(sample_mesh_path())


class MainWindow(QtWidgets.QMainWindow):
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
        self._dual_timer = QtCore.QTimer(self, singleShot=True, interval=120)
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

    # ================================================================== loading
    def _ask_open_mesh(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open mesh", self.settings.last_folder(), MESH_FILTER)
        if path:
            self.open_path(path)

    def _ask_open_tree(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self, "Open tree", self.settings.last_folder(), TREE_FILTER)
        if path:
            self.open_tree(path)

    def open_path(self, path: str, on_error=None) -> None:
        """Open a mesh or a tree file, by extension; ``on_error(exception)`` runs if it fails.

        The file whose finished tree is on screen (as deep as the Levels box asks) is kept: the
        build is deterministic, so building it again would give the same tree."""
        side = self.sides["original"]
        if side.scene is not None and side.scene.final and not side.building and side.source \
                and Path(side.source).resolve() == Path(path).resolve() and side.scene.max_level >= self.model.levels:
            self._remember(str(path))
            self.statusBar().showMessage(f"{Path(path).name} is already open with its {side.scene.max_level}-level "
                                         "tree; kept (the build is deterministic).", 8000)
            self.jobFinished.emit("Opening the mesh")
            return
        if workers.file_kind(path) == "tree":
            self.open_tree(path, on_error=on_error)
        else:
            self.open_mesh(path, on_error=on_error)

    def open_mesh(self, path: str, build: bool = True, on_error=None) -> None:
        """Load a mesh in the background; on success it replaces the current one and its tree is built."""
        self.statusBar().showMessage(f"Loading {path} …")

        def loaded(result: workers.LoadedInput) -> None:
            self._remember(result.path)
            self.set_mesh(result.vertices, result.faces, result.path, build=build, normals=result.normals)
            if result.repairs:
                self.statusBar().showMessage(load_message(Path(result.path).name, result.repairs), 10000)

        self._start(workers.load_mesh_job, str(path), what="Opening the mesh", returned=loaded, errored=on_error)

    def open_tree(self, path: str, on_error=None) -> None:
        """Load a tree file in the background and show it."""
        def loaded(scene: LevelScene) -> None:
            self._remember(str(path))
            self._close_comparison()
            self.cancel_builds(detach=True)
            side = self.sides["original"]
            side.vertices = np.asarray(scene.tree.input_vertices)
            side.faces = np.asarray(scene.tree.input_faces)
            side.source = str(path)
            side.levels_requested = scene.max_level
            self.model.levels = scene.max_level  # the Levels box says what this tree has
            side.adaptive = None
            side.duals = {}
            self.patch_info.clear_info()
            self._show_source(side, f"tree of {scene.max_level} levels")
            self._apply_scene(side, scene, reset_camera=True)
            side.status = f"Loaded tree: {scene.max_level} levels (built in {scene.stats(0)['build_seconds']:.1f} s)"
            self._build_ended(side.status, done=True)
            memory.give_memory_back()  # the tree this one replaced

        self._start(workers.load_tree_job, str(path), what="Opening the tree", returned=loaded, errored=on_error)

    def open_sample(self) -> None:
        """Open the bundled sample mesh and build its tree."""
        self.open_mesh(sample_input())

    def set_mesh(self, vertices: np.ndarray, faces: np.ndarray, source: str, build: bool = True,
                 normals: np.ndarray | None = None) -> None:
        """Make (vertices, faces) the current mesh (GUI thread).

        Parameters
        ----------
        vertices : (nv, 3) float
        faces : (nf, 3) int
        source : str
            The file (or a name) the mesh came from.
        build : bool
            Start building its tree.
        normals : (nv, 3) float32, optional
            Its smooth-shading normals, when a worker made them (else computed here).
        """
        self._close_comparison()
        self.cancel_builds(detach=True)
        side = self.sides["original"]
        side.forget()
        side.view.renderer.clear()
        side.vertices = np.asarray(vertices, dtype=np.float64)
        side.faces = np.asarray(faces, dtype=np.int64)
        side.source = str(source)
        side.view.show_mesh(side.vertices, side.faces, normals)  # on screen now; level 0 follows when built
        # The old tree, its scene and its actors are gone (the render released their buffers): so
        # is their memory.
        memory.give_memory_back()
        self.patch_info.clear_info()
        self._show_source(side)
        self._refresh_stats()
        self._update_enabled()
        if build:
            self.start_build("original")

    def _title_view(self, side: Side, what: str | None = None) -> str:
        """The view's title: the file, its size (and ``what`` it is, kept for later calls)."""
        source = side.source
        name = Path(source).name if os.sep in source or "." in source else source
        if what is not None:
            side.what = what
        extra = f", {side.what}" if getattr(side, "what", "") else ""
        side.view.set_title(f"{name} · {side.vertices.shape[0]:,} vertices, {side.faces.shape[0]:,} "
                            f"triangles{extra}")
        return name

    def _show_source(self, side: Side, what: str = "") -> None:
        """Window title, view title and status bar name the file just opened (mesh or tree)."""
        name = self._title_view(side, what)
        self.setWindowTitle(f"{name} – {APP_NAME}")
        self.statusBar().showMessage(f"Opened {name}. Drag to rotate, scroll to zoom, click a patch.", 8000)

    def _levels_changed(self, levels: int) -> None:
        """Deeper than the viewer builds: say why and refuse (Build greyed) instead of stopping silently."""
        too_deep = levels > MAX_VIEWER_LEVELS
        if too_deep:
            self.levels_note.setText(f"At most {MAX_VIEWER_LEVELS} levels in the viewer: level {levels} would have "
                                     f"up to {2 ** levels:,} patches of a few triangles and need several GB. "
                                     f"Use `fiedler build --levels {levels}` on the command line.")
        else:
            self.settings.set_levels(levels)
        self.levels_note.setVisible(too_deep)
        self._update_enabled()

    def _remember(self, path: str) -> None:
        self.settings.add_recent(path)
        self.settings.set_last_folder(str(Path(path).parent))
        self._rebuild_recent_menu()

    def _rebuild_recent_menu(self) -> None:
        self.recent_menu.clear()
        recent = self.settings.recent()
        for path in recent:
            action = self.recent_menu.addAction(Path(path).name, lambda p=path: self.open_path(p))
            action.setToolTip(path)
        self.recent_menu.setEnabled(bool(recent))

    def dragEnterEvent(self, event: QtGui.QDragEnterEvent) -> None:  # noqa: N802
        if event.mimeData().hasUrls() and any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event: QtGui.QDropEvent) -> None:  # noqa: N802
        for url in event.mimeData().urls():
            if url.isLocalFile():
                self.open_path(url.toLocalFile())
                event.acceptProposedAction()
                return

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
        self.model.update(building=True, build_progress=0.0, build_status=what)
        started = time.monotonic()
        side.build_seconds = None

        def step(update: workers.BuildStep | None) -> None:
            if update is None or side.build_worker is not worker:  # None: a killed build's last word
                return
            self.progress.set_step(f"level {update.level + 1} of {levels} · {update.nodes_done} / "
                                   f"{update.nodes_total} nodes")
            self.model.build_progress = update.fraction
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
            # The wall time the progress counter showed (the statistics' "Build time" too), not
            # the tree's own solve times, which leave out loading, the helper and the scenes.
            side.build_seconds = time.monotonic() - started
            self._apply_scene(side, scene, reset_camera=side.scene is None)
            side.status = f"{'Noisy tree' if key == 'noisy' else 'Tree'}: {scene.max_level} levels built in " \
                          f"{side.build_seconds:.1f} s"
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

        job = workers.BuildJob(side.vertices, side.faces, levels, 0, side.source)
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

    def _build_ended(self, status: str, done: bool = False) -> None:
        """The Tree box's last word: the bar is full after a completed build, empty otherwise."""
        building = any(side.building for side in self.sides.values())
        self.model.update(building=building, build_progress=1.0 if done else None, build_status=status)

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
        side.adaptive = None
        model = self.model
        side.view.renderer.highlight_newest = model.playing
        side.view.renderer.mode = model.color_mode
        side.view.renderer.show_lines = model.show_lines
        side.view.renderer.dual_mode = model.dual_mode
        side.view.renderer.shading = model.shading
        side.view.renderer.show_wireframe = model.show_wireframe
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

    # ================================================================== exploring
    def set_level(self, level: int) -> None:
        """Show ``level`` in every view (colours and lines updated in place)."""
        self.model.level = level

    def _on_level(self, level: int) -> None:
        if self.slider.value() != level:
            following = self._following
            self._following = True
            try:
                self.slider.set_value(level)  # clamps to the levels built
            finally:
                self._following = following
            if self.slider.value() != level:
                self.model.level = self.slider.value()
                return
        if not self._following:
            self._follow_build = False
        installing = self._installing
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

    def _on_color_mode(self, mode: str) -> None:
        for side in self.sides.values():
            if side.scene is not None:
                side.view.renderer.set_mode(mode)  # colours and bar only
                side.view.render()
            else:
                side.view.renderer.mode = mode
        self._schedule_duals()

    def set_lines_visible(self, visible: bool) -> None:
        self.model.show_lines = visible

    def _on_show_lines(self, visible: bool) -> None:
        for side in self.sides.values():
            side.view.renderer.set_lines_visible(visible)
            side.view.render()

    def set_dual_mode(self, mode: str) -> None:
        self.model.dual_mode = mode

    def _on_dual_mode(self, mode: str) -> None:
        for side in self.sides.values():
            if side.adaptive is not None:
                self._end_adaptive_preview(side)
            side.view.renderer.set_dual_mode(mode)
            side.view.render()
        self._schedule_duals()

    def alpha(self) -> float:
        return self.model.alpha

    def view_from(self, preset: str) -> None:
        """Camera preset "front", "side" or "top" in every view shown (linked cameras follow)."""
        for side in self._shown_sides():
            side.view.renderer.view_from(preset)
            side.view.plotter.camera.zoom(1.25)
            side.view.render()

    def _on_shading(self, shading: str) -> None:
        for side in self.sides.values():
            side.view.renderer.set_shading(shading)
            side.view.render()

    def _on_axes(self, visible: bool) -> None:
        for side in self.sides.values():
            side.view.set_axes_visible(visible)

    def _on_wireframe(self, visible: bool) -> None:
        for side in self.sides.values():
            side.view.renderer.set_wireframe_visible(visible)
            side.view.render()

    def reset_camera(self) -> None:
        for side in self._shown_sides():
            side.view.renderer.default_camera()
            side.view.plotter.camera.zoom(1.25)
            side.view.render()

    # ---------------------------------------------------------------- duals
    def _schedule_duals(self) -> None:
        self._dual_timer.start()

    def current_dual(self, key: str = "original"):
        """The improved dual mesh of a side's current level, or None while it is computed."""
        return self.duals.current_dual(key)

    def shown_dual(self, key: str = "original"):
        """The dual mesh drawn for a side's current level (improved, else raw), or None."""
        return self.duals.shown_dual(key)

    # ---------------------------------------------------------------- stats, picking
    def _refresh_stats(self) -> None:
        sides = self._shown_sides()
        self.stats.set_columns(2 if self._comparing else 1)
        self.stats.set_mesh_kind(self.sides["original"].adaptive is not None)
        series = []
        for column, key in enumerate(("original", "noisy")):
            side = self.sides[key]
            if side.scene is None or (key == "noisy" and not self._comparing):
                self.stats.set_stats(column, None)
                continue
            shown = side.adaptive.mesh if side.adaptive is not None else self.shown_dual(key)
            stats = side.scene.stats(self.level)
            if side.build_seconds is not None:
                stats["build_seconds"] = side.build_seconds
            if side.building:  # "level 2 of 4 (2 built)", as the slider says
                stats.update(levels=side.levels_requested, built=side.levels_built)
            self.stats.set_stats(column, stats, shown.summary() if shown else None)
            if shown is not None:
                series.append((self.side_name(key), shown.quality))
        if not sides:
            original = self.sides["original"]
            self.stats.set_stats(0, None if original.vertices is None else {
                "input_V": original.vertices.shape[0], "input_F": original.faces.shape[0], "level": 0, "levels": 0,
                "patches": 1, "build_seconds": None})
        self.histogram.set_series(series)
        notes = []
        for key in ("original", "noisy"):
            side = self.sides[key]
            if side.scene is None or (key == "noisy" and not self._comparing):
                continue
            shown = side.adaptive.mesh if side.adaptive is not None else self.shown_dual(key)
            if shown is not None and shown.note:
                notes.append((f"{self.side_name(key)}: " if self._comparing else "") + shown.note)
        self.dual_note.setText("\n".join(notes))
        self.dual_note.setVisible(bool(notes))

    def _face_picked(self, key: str, face: int) -> None:
        side = self.sides[key]
        if side.scene is None or face < 0 or face >= side.scene.faces.shape[0]:
            return
        self.model.picked = None  # a second click on the same triangle shows it again
        self.model.picked = (key, face)

    def _show_picked(self, picked, announce: bool = True) -> None:
        if picked is None:
            self.patch_info.clear_info()
            return
        key, face = picked
        side = self.sides[key]
        if side.scene is None:
            return
        # The newest tree of a running build knows which patches are split (the drawn one may be older).
        newest = side.pending if side.pending is not None else side.scene
        info = newest.patch_info(face, self.level)
        if not newest.final and info["level"] >= newest.max_level:
            info["split"] = None  # not known yet: its level is the deepest built so far
        self.patch_info.show_info(info, self.side_name(key) if key == "noisy" or self.compare.alignment else "")
        side.view.renderer.set_picked_face(face)
        side.view.render()
        if announce:
            self.statusBar().showMessage(f"Patch {info['id']} at level {info['level']}: area {info['area']:.4g}",
                                         5000)

    def side_name(self, key: str) -> str:
        """What a side is called on screen: A / B for a comparison with another mesh, else
        Original / Noisy."""
        compare = getattr(self, "compare", None)
        if compare is not None and (compare.alignment is not None or compare.comparing_mesh):
            return "A" if key == "original" else "B"
        return "Original" if key == "original" else "Noisy"

    # ---------------------------------------------------------------- teaching mode
    def set_playing(self, playing: bool) -> None:
        self.model.playing = playing

    def _on_playing(self, playing: bool) -> None:
        self.play_button.setText("■ Stop" if playing else "▶ Play")
        for side in self.sides.values():
            if side.scene is not None:
                side.view.renderer.set_highlight_newest(playing)
                side.view.render()
            else:
                side.view.renderer.highlight_newest = playing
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

    # ================================================================== noise comparison
    @property
    def _comparing(self) -> bool:
        return self.model.comparing

    def start_comparison(self, amount: float | None = None, region: str | None = None,
                         seed: int | None = None) -> None:
        """Make a noisy copy of the mesh, build its tree and show both with linked cameras."""
        original = self.sides["original"]
        if original.vertices is None:
            return
        amount = float(self.model.noise_amount if amount is None else amount)
        region = str(self.model.noise_region if region is None else region)
        seed = int(self.model.noise_seed if seed is None else seed)
        noisy = self.sides["noisy"]
        self._cancel(noisy, detach=True)
        noisy.scene = None
        noisy.pending = None
        noisy.duals = {}
        noisy.view.clear()

        def made(vertices: np.ndarray) -> None:
            noisy.vertices = vertices
            noisy.faces = original.faces
            noisy.source = f"{original.source} + noise {amount:g} ({region}, seed {seed})"
            self.view_b.set_title(f"Noisy copy · amount {amount:g}, region {region}, seed {seed}")
            self.view_a.set_title("Original · " + Path(original.source).name)
            self.view_b.show()  # sets model.comparing (eventFilter)
            self.view_a.link_camera(self.view_b)
            self.stats.set_columns(2)
            if not original.building:
                self.start_build("noisy")

        self._start(workers.noise_job, original.vertices, original.faces, amount, region, seed,
                    what="Adding noise", returned=made)

    def close_comparison(self) -> None:
        """Hide the second view and forget its mesh and tree; their memory goes back to the system."""
        self._close_comparison()
        memory.give_memory_back()

    def _close_comparison(self) -> None:
        noisy = self.sides["noisy"]
        self._cancel(noisy, detach=True)
        if self._comparing:
            self.view_a.unlink_cameras()
            self.view_b.hide()
        self.view_b.clear()
        noisy.forget()
        original = self.sides["original"]
        if original.vertices is not None:
            self._title_view(original)
        if not original.building:
            self._build_ended(original.status or "No build running")
        self.stats.set_columns(1)
        self._update_slider_range()
        self._refresh_stats()
        self._update_enabled()

    # ================================================================== adaptive
    def preview_adaptive(self, n_vertices: int | None = None, by: str | None = None) -> None:
        side = self.sides["original"]
        if side.scene is None:
            return
        n = int(self.model.adaptive_target if n_vertices is None else n_vertices)
        by = str(self.model.adaptive_by if by is None else by)
        scene = side.scene

        def done(output: workers.AdaptiveOutput) -> None:
            if side.scene is not scene:
                return
            mesh = output.mesh
            side.adaptive = output
            side.view.renderer.set_dual(replace(mesh, level=side.view.renderer.level))
            side.view.renderer.set_dual_mode("alone")
            side.view.render()
            self._refresh_stats()
            self.statusBar().showMessage(f"Adaptive mesh: {mesh.vertices.shape[0]:,} vertices, "
                                         f"{mesh.faces.shape[0]:,} triangles (by {output.by}); move the level "
                                         "slider to go back.", 10000)
            self._update_enabled()

        self._start(workers.adaptive_job, scene, n, by, what="Adaptive meshing", returned=done)

    # ================================================================== export
    EXPORT_FILTERS = {
        "dual": "PLY (*.ply);;OBJ (*.obj);;OFF (*.off);;STL (*.stl)",
        "adaptive": "PLY (*.ply);;OBJ (*.obj);;OFF (*.off);;STL (*.stl)",
        "labels": "PLY with a face property (*.ply);;CSV (*.csv)",
        "wavelets": "NumPy archive (*.npz);;CSV (*.csv)",
        "screenshot": "PNG image (*.png)",
        "tree": TREE_FILTER,
    }

    def screenshot_name(self, stem: str) -> str:
        """A screenshot's default file name says what it shows (adaptive preview, or level,
        colour mode and dual mesh)."""
        side = self.sides["original"]
        if side.adaptive is not None:
            return f"{stem}-adaptive-{side.adaptive.by}-{side.adaptive.mesh.vertices.shape[0]}v.png"
        dual = side.view.renderer.effective_dual_mode
        extra = "" if dual == "hidden" else f"-dual-{dual}"
        return f"{stem}-L{self.level}-{self.mode}{extra}.png"

    def _ask_export(self, kind: str) -> None:
        stem = Path(self.sides["original"].source).stem or "fiedler"
        default = {"dual": f"{stem}-dual-L{self.level}.ply", "adaptive": f"{stem}-adaptive.ply",
                   "labels": f"{stem}-labels-L{self.level}.ply", "wavelets": f"{stem}-wavelets.npz",
                   "screenshot": self.screenshot_name(stem), "tree": f"{stem}-tree.npz"}[kind]
        folder = self.settings.save_folder()
        path, chosen = QtWidgets.QFileDialog.getSaveFileName(self, "Export", str(Path(folder) / default),
                                                             self.EXPORT_FILTERS[kind])
        if not path:
            return
        if not Path(path).suffix:
            path += chosen[chosen.rfind("*.") + 1: chosen.rfind(")")]
        self.settings.set_save_folder(str(Path(path).parent))
        self.export(kind, path)

    def export(self, kind: str, path: str) -> None:
        """Write one kind of output ("dual", "adaptive", "labels", "wavelets", "screenshot", "tree")."""
        side = self.sides["original"]
        if kind == "screenshot":
            try:
                side.view.screenshot(path)
            except FiedlerError as error:
                self._show_error("Export", error)
                return
            self.statusBar().showMessage(f"Saved {path}", 5000)
            self.jobFinished.emit("Export")
            return
        if side.scene is None:
            self._show_error("Export", FiedlerError("there is no tree to export yet"))
            return
        scene = side.scene
        if kind == "dual":
            dual = self.current_dual()
            if dual is None:  # not shown (or not ready): the export job makes the same mesh
                args = (export.export_dual, path, scene.tree, scene.clamp(self.level), self.alpha())
            else:
                args = (export.export_mesh, path, dual.vertices, dual.faces)
        elif kind == "adaptive":
            if side.adaptive is None:
                self._show_error("Export", FiedlerError("preview an adaptive mesh first"))
                return
            args = (export.export_mesh, path, side.adaptive.mesh.vertices, side.adaptive.mesh.faces)
        elif kind == "labels":
            args = (export.export_labels, path, scene, self.level)
        elif kind == "wavelets":
            args = (export.export_wavelets, path, scene)
        elif kind == "tree":
            args = (export.export_tree, path, scene)
        else:
            raise ValueError(f"unknown export kind {kind!r}")
        self._start(workers.export_job, *args, what="Export",
                    returned=lambda p: self.statusBar().showMessage(f"Saved {p}", 5000))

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

    def shortcut_table(self) -> list[tuple[str, str]]:
        """(keys, what) for every action with a shortcut, in menu order, plus the view's mouse."""
        rows = []
        for menu_action in self.menuBar().actions():
            stack = [menu_action.menu()]
            while stack:
                menu = stack.pop(0)
                for action in menu.actions():
                    if action.menu() is not None:
                        stack.append(action.menu())
                    elif not action.shortcut().isEmpty():
                        keys = action.shortcut().toString(QtGui.QKeySequence.SequenceFormat.NativeText)
                        rows.append((keys, action.text().replace("&", "").rstrip("…")))
        rows += [("Left drag", "Rotate"), ("Scroll / right drag", "Zoom"), ("Middle or Shift+drag", "Pan"),
                 ("Click", "Pick a patch"), ("← → / Home End", "Level (slider focused)")]
        return rows

    def _show_shortcuts(self) -> None:
        text = "<table>" + "".join(f"<tr><td><b>{keys}</b>&nbsp;&nbsp;</td><td>{what}</td></tr>"
                                   for keys, what in self.shortcut_table()) + "</table>"
        QtWidgets.QMessageBox.information(self, "Keyboard shortcuts", text)

    def about_text(self) -> str:
        from fiedler.app.cli import version

        return (f"<p><b>{APP_NAME}</b> {version()}</p>"
                "<p>Multiscale analysis of triangle meshes with the Fiedler tree.</p>"
                f"<p>{PAPER_CITATION}</p>")

    def _show_about(self) -> None:
        QtWidgets.QMessageBox.about(self, f"About {APP_NAME}", self.about_text())

    def _show_help(self) -> None:
        text = "<p>The <b>Fiedler tree</b> cuts the surface in two along the zero set of its Fiedler vector " \
               "(the smoothest non-constant vibration mode), then each half again, level after level.</p><ul>"
        for key, tip in COLOR_MODES.items():
            text += f"<li><b>{COLOR_LABELS[key]}</b>: {tip}</li>"
        text += "</ul><p>Black lines are the nodal lines (patch boundaries). Use [ and ] or the slider to change " \
                "level, and Play to watch the cuts happen one level at a time.</p>"
        QtWidgets.QMessageBox.information(self, "What am I looking at?", text)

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
            self._fit_panels()

    def _fit_panels(self) -> None:
        """Side panels give way on a small window: one tabbed column below COMPACT_WIDTH, each
        panel at most PANEL_SHARE of the width, so the 3D view keeps most of the window."""
        width = self.width()
        compact = width < COMPACT_WIDTH
        docks = (self.controls_dock, self.stats_dock)
        if any(d.isFloating() for d in docks):
            return
        if compact != getattr(self, "_compact", None):
            self._compact = compact
            if compact:
                self.tabifyDockWidget(self.controls_dock, self.stats_dock)
                self.controls_dock.raise_()
            else:
                self.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, self.stats_dock)
        share = int(min(max(PANEL_SHARE * width, PANEL_MIN_WIDTH), PANEL_MAX_WIDTH))
        shown = [d for d in docks if d.isVisible()]
        if shown:
            self.resizeDocks(shown, [share] * len(shown), QtCore.Qt.Orientation.Horizontal)

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:  # noqa: N802
        self.shutdown()
        super().closeEvent(event)
