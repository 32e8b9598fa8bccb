"""Comparing two inputs in the window (issue 15): File > Compare with mesh…, drops on the
right half of the view, matched colours, partner outlines, agreement per level, exports.

The comparison uses the window's second side (the one the noisy copy uses) and its
machinery: linked cameras, the level slider, colour modes, duals and statistics work as for
the noisy copy. What is new lives here, so that the window only creates a
:class:`CompareController` and hands it its menus, its statistics column and its drops:

* the second mesh loads and builds on a worker (:class:`fiedler.app.compare_jobs.CompareJob`)
  with the window's progress bar and Cancel, to as many levels as the first tree;
* both sides are shown as :class:`~fiedler.widgets.model.comparison.MatchedScene` (B in its
  partner's colours, grey where unmatched; B moved for viewing when it sits elsewhere, which
  the status bar says);
* a noisy copy, once its tree is built, is compared the same way;
* :class:`~fiedler.widgets.comparison_link.ComparisonLink` outlines partners,
  :class:`~fiedler.widgets.comparison_panel.ComparisonPanel` shows the numbers;
* exports: the table (CSV or JSON) and one side-by-side PNG.
"""

from __future__ import annotations

import time
from pathlib import Path

from qtpy import QtCore, QtGui, QtWidgets

from fiedler.app import compare_jobs, workers
from fiedler.core.errors import FiedlerError
from fiedler.widgets.comparison_link import ComparisonLink
from fiedler.widgets.comparison_panel import ComparisonPanel
from fiedler.widgets.model.comparison import MatchedScene
from fiedler.widgets.side_by_side import save_side_by_side

MESH_FILTER = "Meshes (*.obj *.off *.ply *.stl);;All files (*)"
TABLE_FILTER = "Table (*.csv);;JSON (*.json)"
PICTURE_FILTER = "PNG image (*.png)"


def _base(scene):
    """The plain scene under a MatchedScene (or the scene itself)."""
    return scene.base if isinstance(scene, MatchedScene) else scene


class CompareController(QtCore.QObject):
    """The window's comparison of two inputs.

    Signals
    -------
    comparisonReady()
        A comparison is on screen (matched colours, numbers, plot).
    comparisonCleared()
    """

    comparisonReady = QtCore.Signal()
    comparisonCleared = QtCore.Signal()

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        #: The comparison's state (``comparison``, ``alignment``, ``mesh_b``) is the model's.
        self.model = window.model
        self.link: ComparisonLink | None = None
        self.worker = None
        self._job: compare_jobs.CompareJob | None = None
        self._noisy_worker = None
        self.panel = ComparisonPanel()
        self.panel.levelClicked.connect(self._level_clicked)
        self.compare_action = QtGui.QAction("Compare with &mesh…", self)
        self.compare_action.setShortcut(QtGui.QKeySequence("Ctrl+Shift+O"))
        self.compare_action.setToolTip("Open a second meshing or scan of this surface, build its tree and show "
                                       "both side by side with matched patch colours and their agreement.")
        self.compare_action.triggered.connect(self.ask_compare)
        self.export_table_action = QtGui.QAction("Comparison &table…", self)
        self.export_table_action.triggered.connect(self.ask_export_table)
        self.export_picture_action = QtGui.QAction("Side-by-side &picture…", self)
        self.export_picture_action.triggered.connect(self.ask_export_picture)
        window.buildFinished.connect(self._build_finished)
        window.sceneChanged.connect(self._scene_changed)
        window.model.events.level.connect(self.set_level)
        window.model.events.picked.connect(self._picked)
        window.model.events.comparison.connect(self._comparison_changed)
        # The second view hidden (Close comparison, a new mesh or tree): forget the comparison
        # and its trees at once, so their memory goes back.
        window.model.events.comparing.connect(lambda on: None if on else self.clear())
        self.update_enabled()

    @property
    def comparison(self):
        """The :class:`~fiedler.widgets.model.comparison.Comparison` shown (``model.comparison``), or None."""
        return self.model.comparison

    @property
    def alignment(self):
        """How B is placed for viewing (``model.alignment``), None for a noisy copy."""
        return self.model.alignment

    @property
    def mesh_b(self) -> str | None:
        """The second mesh compared (``model.mesh_b``)."""
        return self.model.mesh_b

    @classmethod
    def install(cls, window) -> CompareController:
        """A controller hooked into ``window``: its File and Export menus, its statistics column
        (the comparison box below the dual-mesh note), drops on the right half of the view."""
        controller = cls(window)
        controller.add_actions(window.file_menu, window.export_menu, before=window.open_tree_action)
        column = window.dual_note.parentWidget().layout()
        column.insertWidget(column.indexOf(window.dual_note) + 1, controller.panel)
        window.installEventFilter(controller)
        return controller

    def eventFilter(self, watched, event) -> bool:  # noqa: N802 (Qt name)
        """Drops on the right half of the view while a mesh is open compare instead of opening."""
        if watched is self.window and event.type() == QtCore.QEvent.Type.Drop and self.drop(event):
            return True
        return super().eventFilter(watched, event)

    # ------------------------------------------------------------------ window hooks
    def add_actions(self, file_menu: QtWidgets.QMenu, export_menu: QtWidgets.QMenu,
                    before: QtGui.QAction | None = None) -> None:
        """Put "Compare with mesh…" in the File menu (before ``before``) and the exports in Export."""
        if before is not None:
            file_menu.insertAction(before, self.compare_action)
        else:
            file_menu.addAction(self.compare_action)
        export_menu.addSeparator()
        export_menu.addAction(self.export_table_action)
        export_menu.addAction(self.export_picture_action)

    def drop_target(self, position: QtCore.QPointF) -> bool:
        """Whether a drop at window ``position`` means "compare with": a mesh is open and the
        drop lands on the right half of the 3D view."""
        window = self.window
        if window.sides["original"].scene is None:
            return False
        central = window.centralWidget()
        local = central.mapFrom(window, position.toPoint())
        return central.rect().contains(local) and local.x() >= central.width() / 2

    def drop(self, event: QtGui.QDropEvent) -> bool:
        """Handle a drop that :meth:`drop_target` claims; returns whether it was taken."""
        if not self.drop_target(event.position()):
            return False
        for url in event.mimeData().urls():
            if url.isLocalFile() and workers.file_kind(url.toLocalFile()) == "mesh":
                self.compare_with(url.toLocalFile())
                event.acceptProposedAction()
                return True
        return False

    # ------------------------------------------------------------------ starting
    def ask_compare(self) -> None:
        path, _ = QtWidgets.QFileDialog.getOpenFileName(self.window, "Compare with mesh",
                                                        self.window.settings.last_folder(), MESH_FILTER)
        if path:
            self.compare_with(path)

    def compare_with(self, path: str) -> None:
        """Load ``path``, build its tree like the first one and show the comparison."""
        window = self.window
        original = window.sides["original"]
        scene_a = original.scene
        if scene_a is None or not scene_a.final:
            window.statusBar().showMessage("Build the first tree before comparing with another mesh.", 8000)
            return
        window.close_comparison()
        self.clear()
        side = window.sides["noisy"]
        tree_a = _base(scene_a).tree
        levels = int(tree_a.levels)
        job = compare_jobs.CompareJob(tree_a, path=str(path), name_a=original.source)
        name = Path(path).name
        window.model.update(build_started=time.monotonic(), building=True, build_progress=0.0,
                            build_status=f"Comparing with {name}")
        side.levels_requested = levels
        side.source = str(path)
        window.view_b.set_title(f"B · {name} (building…)")
        window.view_a.set_title("A · " + Path(original.source).name)
        window.model.mesh_b = str(path)
        self._set_headers(("A", "B"))  # already while B builds: B is not a noisy copy
        window.view_b.show()
        window.view_a.link_camera(window.view_b)
        window.stats.set_columns(2)

        def step(update: compare_jobs.CompareStep) -> None:
            if side.build_worker is not worker:
                return
            build = update.build
            if build is not None:
                window.model.build_step = (f"B level {build.level + 1} of {levels} · {build.nodes_done} / "
                                           f"{build.nodes_total} nodes")
            else:
                window.model.build_step = update.message
            window.model.build_progress = update.fraction
            if build is not None and build.scene is not None:
                window.apply_scene(side, build.scene, reset_camera=False)

        def done(out: compare_jobs.CompareOutput) -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            self.worker = self._job = None
            side.vertices, side.faces, side.source = out.vertices, out.faces, out.source
            side.status = f"Compared with {name}: {levels} levels each"
            window.build_ended(side.status, done=True)
            window.statusBar().showMessage(f"Compared with {name}; {out.alignment.describe()}.", 15000)
            self._show(out.comparison, out.scene, out.alignment)
            window.update_slider_range()
            window.buildFinished.emit("noisy", "done")
            window.update_enabled()
            self.update_enabled()

        def stopped() -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            self.worker = self._job = None
            side.status = f"Comparison with {name} cancelled."
            window.build_ended(side.status)
            window.statusBar().showMessage(side.status, 8000)
            window.update_slider_range()
            window.buildFinished.emit("noisy", "cancelled")
            window.update_enabled()

        def failed(_error: Exception) -> None:
            if side.build_worker is not worker:
                return
            side.build_worker = None
            self.worker = self._job = None
            side.status = f"Comparison with {name} failed."
            window.build_ended(side.status)
            window.close_comparison()
            self.clear()
            window.buildFinished.emit("noisy", "failed")

        # A cancelled build's helper is stopped at once. A closure, not the bound method: Qt keeps
        # only a weak reference to a bound method's object, and the job may be gone by then.
        worker = None

        def attach(started) -> None:
            nonlocal worker
            worker = side.build_worker = self.worker = started
            self._job = job

        window.start_job(job.run, what="Comparing with a mesh", yielded=step, returned=done,
                      aborted=stopped, errored=failed, finished=lambda: job.close(), attach=attach)
        window.update_slider_range()
        window.update_enabled()
        self.update_enabled()

    def _build_finished(self, key: str, outcome: str) -> None:
        """A noisy copy's tree is built: compare it with the original the same way."""
        self.update_enabled()
        window = self.window
        side, original = window.sides["noisy"], window.sides["original"]
        if key != "noisy" or outcome != "done" or self.comparison is not None or side.scene is None \
                or original.scene is None or isinstance(side.scene, MatchedScene):
            return
        tree_a, tree_b = _base(original.scene).tree, _base(side.scene).tree
        scene_b = side.scene

        def done(comparison) -> None:
            self._noisy_worker = None
            if window.sides["noisy"].scene is scene_b and window.model.comparing:
                window.statusBar().showMessage("Noisy copy compared with the original (matched colours, "
                                               "agreement in the statistics).", 8000)
                self._show(comparison, scene_b, None)

        window.start_job(compare_jobs.comparison_job, tree_a, tree_b, None, original.source, side.source,
                      what="Comparing the trees", returned=done,
                      attach=lambda worker: setattr(self, "_noisy_worker", worker))

    # ------------------------------------------------------------------ showing
    def _show(self, comparison, scene_b, alignment) -> None:
        window = self.window
        original, side = window.sides["original"], window.sides["noisy"]
        self.model.update(alignment=alignment, comparison=comparison)  # the panel reads the alignment
        transform = alignment.matrix if alignment is not None and alignment.needed else None
        shown_a = MatchedScene(_base(original.scene), comparison, "a")
        shown_b = MatchedScene(_base(scene_b), comparison, "b", transform=transform)
        window.apply_scene(original, shown_a, reset_camera=False)
        window.apply_scene(side, shown_b, reset_camera=transform is not None)
        if self.link is not None:
            self.link.close()
        # Picks come from the viewer model (model.picked), not from the views directly.
        self.link = ComparisonLink(window.view_a, window.view_b, shown_a, shown_b, level=window.level, listen=False)
        self.link.partnerPicked.connect(self._partner_picked)
        name = Path(side.source).name or side.source
        window.view_b.set_title(f"B · {name}" + (" (aligned for viewing)" if transform is not None else ""))
        self._set_headers(("A", "B") if alignment is not None else ("Original", "Noisy"))
        self.panel.set_level(window.level)
        self.update_enabled()
        self.comparisonReady.emit()

    def _comparison_changed(self, comparison) -> None:
        """``model.comparison``: the panel shows it, with how B is placed; the exports follow it."""
        alignment = self.model.alignment
        note = alignment.describe() if alignment is not None else "noisy copy of A"
        self.panel.set_comparison(comparison, note=note[:1].upper() + note[1:] if comparison is not None else "")
        self.update_enabled()

    def _partner_picked(self, side: str, level: int, label: int, partner: int) -> None:
        """Say in the status bar which patch a pick paired, and how well."""
        other = "A" if side == "b" else "B"
        if partner == 0:
            text = (f"Patch {label} of {side.upper()} at level {level} has no partner in {other} overlapping it by "
                    f"{self.comparison.threshold:.0%} of their union (grey).")
        else:
            m = self.comparison.match(level)
            iou = m.iou_of_b(label if side == "b" else partner)
            text = (f"Patch {label} of {side.upper()} at level {level} ↔ patch {partner} of {other} "
                    f"(overlap {iou:.0%} of their union), outlined in both views.")
        self.window.statusBar().showMessage(text, 8000)

    def _level_clicked(self, level: int) -> None:
        self.window.model.level = int(level)

    def _picked(self, picked) -> None:
        """``model.picked`` changed: outline the partner of the picked patch on the other side."""
        if picked is None or self.link is None:
            return
        key, face = picked
        side = "a" if key == "original" else "b"
        self.link.pick(side, int(face))
        if self.alignment is not None:  # a second mesh, not a noisy copy: name the sides A and B
            scene = self.window.sides[key].scene
            self.window.patch_info.show_info(scene.patch_info(int(face), self.window.level), side.upper())

    def set_level(self, level: int) -> None:
        """The level shown changed (``model.level``)."""
        self.panel.set_level(int(level))
        if self.link is not None:
            self.link.set_level(int(level))

    def _scene_changed(self, key: str) -> None:
        """A side got a tree that is not the compared one (a new mesh, a rebuild): drop the comparison."""
        self.update_enabled()
        if self.comparison is None:
            return
        scene = self.window.sides[key].scene
        if not isinstance(scene, MatchedScene) or scene.comparison is not self.comparison:
            self.clear()

    @property
    def comparing_mesh(self) -> bool:
        """Whether the second side is another mesh (A / B), not a noisy copy."""
        return self.model.comparing_mesh

    def clear(self) -> None:
        """Forget the comparison (the window's close_comparison, or a new tree on a side)."""
        if self.mesh_b is not None and not self.window.model.comparing:
            self.model.mesh_b = None
            self._set_headers(("Original", "Noisy"))
        if self.comparison is None and self.link is None:
            return
        if self.link is not None:
            self.link.close()
            self.link = None
        self.model.update(comparison=None, alignment=None)
        original = self.window.sides["original"]
        if isinstance(original.scene, MatchedScene):
            self.window.apply_scene(original, original.scene.base, reset_camera=False)
        self._set_headers(("Original", "Noisy"))
        self.update_enabled()
        self.comparisonCleared.emit()

    def _set_headers(self, names: tuple[str, str]) -> None:
        """Name the statistics columns after what is compared (a second mesh is not "noisy")."""
        for header, name in zip(self.window.stats.headers, names, strict=False):
            header.setText(name)

    def update_enabled(self) -> None:
        original = self.window.sides["original"] if hasattr(self.window, "sides") else None
        self.compare_action.setEnabled(original is not None and original.scene is not None
                                       and _base(original.scene).final)
        self.export_table_action.setEnabled(self.comparison is not None)
        self.export_picture_action.setEnabled(self.comparison is not None)

    # ------------------------------------------------------------------ exports
    def _ask_path(self, default: str, filters: str) -> str | None:
        window = self.window
        folder = window.settings.save_folder()
        path, chosen = QtWidgets.QFileDialog.getSaveFileName(window, "Export", str(Path(folder) / default), filters)
        if not path:
            return None
        if not Path(path).suffix:
            path += chosen[chosen.rfind("*.") + 1: chosen.rfind(")")]
        window.settings.set_save_folder(str(Path(path).parent))
        return path

    def _stem(self) -> str:
        a = Path(self.window.sides["original"].source).stem or "a"
        b = Path(self.window.sides["noisy"].source).stem or "b"
        return f"{a}-vs-{b}"

    def ask_export_table(self) -> None:
        path = self._ask_path(f"{self._stem()}.csv", TABLE_FILTER)
        if path:
            self.export_table(path)

    def ask_export_picture(self) -> None:
        path = self._ask_path(f"{self._stem()}-L{self.window.level}.png", PICTURE_FILTER)
        if path:
            self.export_picture(path)

    def export_table(self, path: str) -> None:
        """Write the comparison table (``.csv``, or JSON for ``.json``) on a worker, atomically."""
        window = self.window
        if self.comparison is None:
            window.show_error("Export", FiedlerError("there is no comparison to export"))
            return
        if Path(path).suffix.lower() not in (".csv", ".json"):
            window.show_error("Export", FiedlerError(f"{path}: the comparison table is saved as .csv or .json"))
            return
        window.start_job(workers.export_job, self.comparison.save, path, what="Export",
                      returned=lambda p: window.statusBar().showMessage(f"Saved {p}", 5000))

    def export_picture(self, path: str) -> None:
        """Write both views, side by side, as one PNG (GUI thread: it renders)."""
        window = self.window
        if self.comparison is None:
            window.show_error("Export", FiedlerError("there is no comparison to export"))
            return
        try:
            save_side_by_side([window.view_a.plotter, window.view_b.plotter], path, window.view_captions())
        except FiedlerError as error:
            window.show_error("Export", error)
            return
        window.statusBar().showMessage(f"Saved {path}", 5000)
        window.jobFinished.emit("Export")
