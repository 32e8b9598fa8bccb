"""What one side of the viewer holds (the loaded mesh, or the noisy copy / second mesh), GUI-free.

A :class:`SideState` is document state only: the mesh, its tree scenes, the dual meshes made
for it, the adaptive preview, its last word and build time. The application's ``Side``
(in the application package, ``sides``) adds the view it is drawn in and the handles of its running jobs.
Tested without Qt.
"""

from __future__ import annotations

import numpy as np

from fiedler.widgets.model.scene import DualResult, LevelScene

#: (level, alpha) of a dual mesh.
DualKey = tuple[int, float]


class SideState:
    """One mesh with its tree, level by level."""

    def __init__(self, key: str) -> None:
        self.key = key
        self.vertices: np.ndarray | None = None
        self.faces: np.ndarray | None = None
        self.source = ""
        #: What the view's title adds after the mesh's size ("tree of 12 levels").
        self.what = ""
        self.scene: LevelScene | None = None
        #: The newest scene of a running build, not drawn yet: installing a scene redraws the whole
        #: refined mesh, so while the view shows a level the build has passed, newer scenes wait
        #: here until a level needs them (or the build ends) instead of blocking the GUI thread.
        self.pending: LevelScene | None = None
        self.levels_requested = 0
        #: Improved and raw dual meshes made for this tree, and the levels whose dual failed.
        self.duals: dict[DualKey, DualResult] = {}
        self.raw_duals: dict[DualKey, DualResult] = {}
        self.dual_failed: set[DualKey] = set()
        self.fiedler_failed: set[tuple[int, int]] = set()
        self.adaptive = None
        #: Wall time of the last build of this side (None for a tree read from a file).
        self.build_seconds: float | None = None
        #: The last word about this side's tree (shown in the Tree box when it is the one shown).
        self.status = ""

    @property
    def newest(self) -> LevelScene | None:
        """The newest scene (pending, else the one drawn)."""
        return self.pending if self.pending is not None else self.scene

    @property
    def levels_built(self) -> int:
        """Deepest level built so far (drawn or pending)."""
        newest = self.newest
        return newest.max_level if newest is not None else 0

    def dual_key(self, level: int, alpha: float) -> DualKey | None:
        """The key of the dual mesh shown at ``level`` (clamped to the levels built)."""
        return None if self.scene is None else (self.scene.clamp(level), float(alpha))

    def shown_dual(self, level: int, alpha: float) -> DualResult | None:
        """The improved dual of ``level``, else its raw dual, else None."""
        key = self.dual_key(level, alpha)
        if key is None:
            return None
        improved = self.duals.get(key)
        return improved if improved is not None else self.raw_duals.get(key)

    def forget(self) -> None:
        """Drop the mesh, the tree and everything computed from them."""
        self.vertices = self.faces = None
        self.scene = self.pending = None
        self.duals = {}
        self.raw_duals = {}
        self.dual_failed = set()
        self.fiedler_failed = set()
        self.adaptive = None
        self.status = ""
        self.what = ""
        self.build_seconds = None

    def set_scene(self, scene: LevelScene) -> None:
        """Show ``scene``; the duals made for another tree are dropped."""
        if self.scene is None or scene.tree is not self.scene.tree:
            self.duals = {}
            self.raw_duals = {}
            self.dual_failed = set()
        self.scene = scene
