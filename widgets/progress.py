"""Build progress: a bar, "level 3 of 8 · 120 / 256 nodes · 2.1 s", and a Cancel button."""

from __future__ import annotations

import time

from qtpy import QtCore, QtWidgets


class BuildProgress(QtWidgets.QWidget):
    """Progress of a tree build.

    Signals
    -------
    cancelRequested()
    """

    cancelRequested = QtCore.Signal()

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        layout = QtWidgets.QGridLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.bar = QtWidgets.QProgressBar()
        self.bar.setRange(0, 1000)
        self.bar.setTextVisible(True)
        self.bar.setFormat("%p %")
        self.cancel = QtWidgets.QPushButton("Cancel")
        self.cancel.setToolTip("Stop the build after the current step; the levels already built stay.")
        self.cancel.setEnabled(False)
        self.text = QtWidgets.QLabel("No build running")
        self.text.setStyleSheet("color: #555;")
        self.text.setWordWrap(True)
        # Always two lines high: a message that wraps does not push the panels below it around.
        lines = self.text.fontMetrics().lineSpacing()
        self.text.setFixedHeight(2 * lines + 4)
        self.text.setAlignment(QtCore.Qt.AlignmentFlag.AlignLeft | QtCore.Qt.AlignmentFlag.AlignTop)
        layout.addWidget(self.bar, 0, 0)
        layout.addWidget(self.cancel, 0, 1)
        layout.addWidget(self.text, 1, 0, 1, 2)
        self.cancel.clicked.connect(self.cancelRequested)
        self._start = 0.0
        self._what = ""
        self._timer = QtCore.QTimer(self)
        self._timer.setInterval(250)
        self._timer.timeout.connect(self._tick)
        self._last = ""
        self._status = "No build running"
        self._fraction: float | None = None  # the bar's next value, shown at the next tick

    # ---------------------------------------------------------------- bound to the viewer model
    def set_started(self, started: float | None) -> None:
        """``model.build_started``: the ``time.monotonic()`` the elapsed time counts from."""
        if started is not None:
            self._start = float(started)

    def set_running(self, running: bool) -> None:
        """``model.building``: Cancel enabled and the elapsed time (from ``model.build_started``)
        ticking while a build runs."""
        self.cancel.setEnabled(running)
        if running and not self._timer.isActive():
            self._last = "starting"
            self._timer.start()
        elif not running:
            self._timer.stop()
            if self._fraction is not None:  # the last value the model holds, not shown yet
                self.bar.setValue(int(round(1000 * self._fraction)))
                self._fraction = None
            self.text.setText(self._status)
            self.text.setToolTip(self._status)

    def set_fraction(self, fraction: float | None) -> None:
        """``model.build_progress``: the bar (empty for None).

        While a build runs the bar moves at the next tick (4 times a second) instead of at
        once: ``QProgressBar.setValue`` repaints synchronously, and a repaint of a window that
        holds OpenGL views is a composition of the whole window (15-40 ms with software
        OpenGL), which a build's hundreds of steps would each cost the GUI thread.
        """
        if fraction is None:
            self._fraction = None
            self.bar.reset()
        elif self._timer.isActive():
            self._fraction = float(fraction)
        else:
            self._fraction = None
            self.bar.setValue(int(round(1000 * fraction)))

    def set_status(self, text: str) -> None:
        """``model.build_status``: what is being built (while running) or the last word."""
        self._status = text
        if self._timer.isActive():
            self._what = text
            self._tick()
        else:
            self.text.setText(text)
            self.text.setToolTip(text)

    def set_step(self, text: str) -> None:
        """``model.build_step``: the current step of the running build ("level 3 of 8 · 12 / 16 nodes"), shown at the
        next tick (each new text repaints the window: see :meth:`set_fraction`)."""
        self._last = text or "starting"
        if text and not self._timer.isActive():
            self._tick()

    # ---------------------------------------------------------------- direct use
    def start(self, what: str) -> None:
        self._start = time.monotonic()
        self._what = what
        self._last = "starting"
        self.bar.setValue(0)
        self.cancel.setEnabled(True)
        self._timer.start()
        self._tick()

    def elapsed(self) -> float:
        return time.monotonic() - self._start

    def update_progress(self, level: int, levels: int, nodes_done: int, nodes_total: int, fraction: float) -> None:
        self.bar.setValue(int(round(1000 * min(max(fraction, 0.0), 1.0))))
        self._last = f"level {level + 1} of {levels} · {nodes_done} / {nodes_total} nodes"
        self._tick()

    def _tick(self) -> None:
        if self._fraction is not None:
            self.bar.setValue(int(round(1000 * self._fraction)))
            self._fraction = None
        self.text.setText(f"{self._what}: {self._last} · {self.elapsed():.1f} s")

    def finish(self, message: str, done: bool = False) -> None:
        """The build ended: the bar is full when it completed (``done``), empty otherwise."""
        self._timer.stop()
        self.cancel.setEnabled(False)
        if done:
            self.bar.setValue(self.bar.maximum())
        else:
            self.bar.reset()
        self.text.setText(message)
        self.text.setToolTip(message)

    @property
    def running(self) -> bool:
        return self._timer.isActive()
