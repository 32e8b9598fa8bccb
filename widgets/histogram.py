"""A radius-ratio histogram painted with QPainter (no plotting library needed)."""

from __future__ import annotations

import numpy as np
from qtpy import QtCore, QtGui, QtWidgets

SERIES_COLORS = ("#3b6ec8", "#d66038")


class Histogram(QtWidgets.QWidget):
    """Histogram of one or two series of values in [lo, hi], drawn side by side per bin."""

    def __init__(self, bins: int = 20, lo: float = 0.0, hi: float = 1.0, threshold: float | None = 0.5,
                 parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.bins = int(bins)
        self.lo, self.hi = float(lo), float(hi)
        self.threshold = threshold
        self.counts: list[np.ndarray] = []
        self.names: list[str] = []
        self.setMinimumSize(220, 130)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Expanding, QtWidgets.QSizePolicy.Policy.Preferred)
        self.setToolTip("Radius ratio of the dual triangles of this level: the more mass on the right, "
                        "the better; the dashed line marks 0.5 (good above).")

    def set_series(self, series: list[tuple[str, np.ndarray]]) -> None:
        """Replace the data: a list of (name, (n,) float64 values)."""
        self.names = [name for name, _ in series]
        edges = np.linspace(self.lo, self.hi, self.bins + 1)
        self.counts = [np.histogram(np.clip(np.asarray(v, float), self.lo, self.hi), bins=edges)[0]
                       for _, v in series]
        self.update()

    def fractions(self) -> list[np.ndarray]:
        """(bins,) float64 share of values per bin, per series."""
        return [c / max(int(c.sum()), 1) for c in self.counts]

    def paintEvent(self, _event) -> None:  # noqa: N802 (Qt name)
        painter = QtGui.QPainter(self)
        painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        rect = self.rect().adjusted(34, 8, -8, -22)
        painter.fillRect(self.rect(), self.palette().base())
        painter.setPen(QtGui.QPen(QtGui.QColor("#888")))
        painter.drawLine(rect.bottomLeft(), rect.bottomRight())
        painter.drawLine(rect.bottomLeft(), rect.topLeft())
        font = painter.font()
        font.setPointSizeF(max(font.pointSizeF() * 0.85, 6.0))
        painter.setFont(font)
        for t in (0.0, 0.5, 1.0):
            x = rect.left() + t * rect.width()
            painter.drawText(QtCore.QRectF(x - 20, rect.bottom() + 3, 40, 16),
                             QtCore.Qt.AlignmentFlag.AlignHCenter, f"{self.lo + t * (self.hi - self.lo):g}")
        fractions = self.fractions()
        if not fractions or all(c.sum() == 0 for c in self.counts):
            painter.drawText(rect, QtCore.Qt.AlignmentFlag.AlignCenter, "no dual mesh yet")
            painter.end()
            return
        top = max(float(f.max()) for f in fractions) or 1.0
        painter.drawText(QtCore.QRectF(0, rect.top() - 2, 32, 14), QtCore.Qt.AlignmentFlag.AlignRight,
                         f"{100 * top:.0f}%")
        width = rect.width() / self.bins
        n = len(fractions)
        for s, f in enumerate(fractions):
            color = QtGui.QColor(SERIES_COLORS[s % len(SERIES_COLORS)])
            painter.setPen(QtCore.Qt.PenStyle.NoPen)
            painter.setBrush(color)
            for b, value in enumerate(f):
                h = rect.height() * value / top
                x = rect.left() + b * width + s * width / n
                painter.drawRect(QtCore.QRectF(x + 0.5, rect.bottom() - h, width / n - 1.0, h))
        if self.threshold is not None:
            x = rect.left() + (self.threshold - self.lo) / (self.hi - self.lo) * rect.width()
            pen = QtGui.QPen(QtGui.QColor("#444"))
            pen.setStyle(QtCore.Qt.PenStyle.DashLine)
            painter.setPen(pen)
            painter.drawLine(QtCore.QPointF(x, rect.top()), QtCore.QPointF(x, rect.bottom()))
        if n > 1:
            for s, name in enumerate(self.names):
                painter.setPen(QtGui.QColor(SERIES_COLORS[s % len(SERIES_COLORS)]))
                painter.drawText(QtCore.QPointF(rect.left() + 6, rect.top() + 12 + 13 * s), name)
        painter.end()
