"""The original beside a noisy copy of it (linked cameras, its own tree).

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides, widgets and job starter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiedler.app import memory, workers


class NoiseMixin:
    """The original beside a noisy copy of it (linked cameras, its own tree)."""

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
