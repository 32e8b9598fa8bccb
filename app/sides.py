"""A side of the window: its document state (:class:`fiedler.widgets.model.side.SideState`),
the view it is drawn in, and the handles of its running jobs."""

from __future__ import annotations

from fiedler.widgets.model.side import DualKey, SideState


class Side(SideState):
    """One mesh with its tree and its view (the original, or the noisy copy / second mesh)."""

    def __init__(self, key: str, view) -> None:
        super().__init__(key)
        self.view = view
        # Jobs (superqt workers) running for this side; None when idle.
        self.build_worker = None
        self.build_job = None
        self.dual_worker = None
        self.dual_pending: DualKey | None = None
        self.dual_running: tuple[int, DualKey] | None = None  # id of the scene and level it improves
        self.dual_progress = None  # workers.DualProgress of the running improvement
        self.raw_worker = None
        self.raw_pending: DualKey | None = None
        self.raw_running: tuple[int, DualKey] | None = None
        self.fiedler_worker = None

    @property
    def building(self) -> bool:
        return self.build_worker is not None

    def forget(self) -> None:
        super().forget()
        self.dual_pending = None
        self.raw_pending = None
        self.dual_running = None
        self.raw_running = None
