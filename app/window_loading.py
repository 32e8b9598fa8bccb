"""Opening meshes and tree files: dialogs, recent files, drops, the mesh made current.

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides, widgets and job starter).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from qtpy import QtGui, QtWidgets

from fiedler.app import memory, workers
from fiedler.app.sides import Side
from fiedler.app.window_layout import (
    APP_NAME,
    MAX_VIEWER_LEVELS,
    MESH_FILTER,
    TREE_FILTER,
)
from fiedler.resources import sample_mesh_path
from fiedler.widgets.model.scene import LevelScene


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


class LoadingMixin:
    """Opening meshes and tree files: dialogs, recent files, drops, the mesh made current."""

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
            seconds = scene.stats(0)["build_seconds"]
            built = f"built in {seconds:.1f} s" if seconds is not None else "build time not stored"
            side.status = f"Loaded tree: {scene.max_level} levels ({built})"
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
