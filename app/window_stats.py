"""The statistics column and the picked patch: what the numbers say about the sides shown.

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides and widgets).
"""

from __future__ import annotations


class StatsMixin:
    """The statistics, histogram, dual note and picked-patch box, from the model and the sides."""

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
        self.patch_info.show_info(info, self.side_name(key) if key == "noisy" or self.model.alignment else "")
        side.view.renderer.set_picked_face(face)
        side.view.render()
        if announce:
            self.statusBar().showMessage(f"Patch {info['id']} at level {info['level']}: area {info['area']:.4g}",
                                         5000)

    def side_name(self, key: str) -> str:
        """What a side is called on screen: A / B for a comparison with another mesh, else
        Original / Noisy."""
        if self.model.alignment is not None or self.model.comparing_mesh:
            return "A" if key == "original" else "B"
        return "Original" if key == "original" else "Noisy"
