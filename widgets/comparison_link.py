"""Two 3D views of a comparison tied together: a patch picked in either is outlined in both.

The window shows the two sides' :class:`~fiedler.widgets.model.comparison.MatchedScene` in
its two :class:`~fiedler.widgets.mesh_view.MeshView` (the matched colours come from the
scenes), links their cameras as for the noisy copy, and hands them to a
:class:`ComparisonLink`, which listens to both views' ``facePicked``: the picked patch's
partner on the other side is outlined there, and follows level changes
(:meth:`ComparisonLink.set_level`). Nothing is read back from widgets.
"""

from __future__ import annotations

import numpy as np
from qtpy import QtCore

from fiedler.widgets.model.comparison import Comparison, MatchedScene


class ComparisonLink(QtCore.QObject):
    """Partner outlines between the two views of a comparison.

    Parameters
    ----------
    view_a, view_b : MeshView
        Views showing ``scene_a`` and ``scene_b`` (MatchedScene of sides "a" and "b").
    listen : bool
        Follow the views' ``facePicked`` (default); False when the owner calls :meth:`pick`.

    Signals
    -------
    partnerPicked(str, int, int, int)
        After a pick: the side picked ("a" or "b"), the level, the patch's label and its
        partner's label on the other side (0: no well-matched partner).
    """

    partnerPicked = QtCore.Signal(str, int, int, int)

    def __init__(self, view_a, view_b, scene_a: MatchedScene, scene_b: MatchedScene, level: int = 0,
                 listen: bool = True, parent: QtCore.QObject | None = None) -> None:
        super().__init__(parent)
        self.views = {"a": view_a, "b": view_b}
        self.scenes = {"a": scene_a, "b": scene_b}
        self.level = int(level)
        self.picked: tuple[str, int] | None = None  # (side, refined triangle)
        self._slots = {"a": lambda face: self.pick("a", face), "b": lambda face: self.pick("b", face)}
        self._listening = bool(listen)
        if self._listening:  # else the owner calls pick() (e.g. from a viewer model's picked event)
            for side, view in self.views.items():
                view.facePicked.connect(self._slots[side])

    @property
    def comparison(self) -> Comparison:
        return self.scenes["a"].comparison

    @staticmethod
    def other(side: str) -> str:
        return "b" if side == "a" else "a"

    def pick(self, side: str, face: int) -> int:
        """Outline the patch of ``face`` on ``side`` and its partner on the other; returns the partner label."""
        scene = self.scenes[side]
        if face < 0 or face >= np.asarray(scene.faces).shape[0]:
            return 0
        self.picked = (side, int(face))
        return self._draw()

    def set_level(self, level: int) -> None:
        """The level shown changed: outline the partners of this level."""
        self.level = int(level)
        if self.picked is not None:
            self._draw()

    def partner_label(self) -> int:
        """Label of the partner of the picked patch at the current level (0: none)."""
        if self.picked is None:
            return 0
        side, face = self.picked
        scene = self.scenes[side]
        label = int(scene.labels(self.level)[face])
        return self.comparison.partner(side, label, scene.clamp(self.level))

    def _draw(self) -> int:
        side, face = self.picked
        other = self.other(side)
        scene = self.scenes[side]
        level = scene.clamp(self.level)
        label = int(scene.labels(level)[face])
        partner_face = scene.partner_face(face, level, self.scenes[other])
        self.views[side].renderer.set_picked_face(face)
        self.views[other].renderer.set_picked_face(partner_face)
        for view in self.views.values():
            view.render()
        partner = self.comparison.partner(side, label, level)
        self.partnerPicked.emit(side, level, label, partner)
        return partner

    def close(self) -> None:
        """Stop listening to the views and clear the outlines."""
        for side, view in self.views.items():
            if self._listening:
                try:
                    view.facePicked.disconnect(self._slots[side])
                except (RuntimeError, TypeError):  # already disconnected or the view is gone
                    pass
            view.renderer.set_picked_face(None)
        self.picked = None
