"""The adaptive-mesh preview and every export of the File menu.

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides, widgets and job starter).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from qtpy import QtWidgets

from fiedler.app import export, workers
from fiedler.app.window_layout import (
    TREE_FILTER,
)
from fiedler.core.errors import FiedlerError
from fiedler.widgets.side_by_side import save_side_by_side


class ExportMixin:
    """The adaptive-mesh preview and every export of the File menu."""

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
        if self._shows_both():
            stem += f"-vs-{Path(self.sides['noisy'].source).stem or 'b'}"
        return f"{stem}-L{self.level}-{self.mode}{extra}.png"

    def _shows_both(self) -> bool:
        """Whether both views are on screen with a tree each (a comparison)."""
        return self._comparing and all(self.sides[key].scene is not None for key in ("original", "noisy"))

    def view_captions(self) -> list[str]:
        """What each view shown is, written on its picture: "A · bunny.ply · level 6"."""
        keys = ("original", "noisy") if self._shows_both() else ("original",)
        return [f"{self.side_name(key)} · {Path(self.sides[key].source).name or self.side_name(key)} · "
                f"level {self.level}" for key in keys]

    def save_views(self, path: str) -> None:
        """The picture of what is seen of the views: both side by side, each named (A / B or
        Original / Noisy, file, level), while comparing; else the one view as drawn.

        Raises
        ------
        FiedlerError
            The picture cannot be made or written.
        """
        if self._shows_both():
            save_side_by_side([self.view_a.plotter, self.view_b.plotter], path, self.view_captions())
        else:
            self.sides["original"].view.screenshot(path)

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
                self.save_views(path)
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
