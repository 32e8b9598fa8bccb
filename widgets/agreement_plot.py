"""Agreement and dual-mesh quality over the levels of a comparison, painted with QPainter.

Four series in [0, 1] against the level: the matched and the direct area agreement of the
two trees (``fiedler compare``'s numbers) and the mean radius ratio of each side's dual
mesh. The current level is marked; a click on the plot asks for that level
(:attr:`AgreementPlot.levelClicked`).
"""

from __future__ import annotations

import math

from qtpy import QtCore, QtGui, QtWidgets

#: (key in a Comparison.table() row, legend, colour, dashed)
SERIES = (
    ("matched", "matched", "#1f1f24", False),
    ("direct", "direct", "#1f1f24", True),
    ("rr_mean_a", "quality A", "#3b6ec8", False),
    ("rr_mean_b", "quality B", "#d66038", False),
)


def _finite(value) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


class AgreementPlot(QtWidgets.QWidget):
    """Lines over the levels of a :meth:`fiedler.widgets.model.comparison.Comparison.table`.

    Signals
    -------
    levelClicked(int)
        The level nearest to a mouse click.
    """

    levelClicked = QtCore.Signal(int)
    MARGINS = (34, 22, 10, 20)  # left, top, right, bottom

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.rows: list[dict] = []
        self.level: int | None = None
        self.setMinimumSize(220, 140)
        self.setSizePolicy(QtWidgets.QSizePolicy.Policy.Expanding, QtWidgets.QSizePolicy.Policy.Preferred)
        self.setMouseTracking(True)
        self.setToolTip("Agreement of the two trees per level (matched: after pairing the patches one to one; "
                        "direct: same labels) and the mean radius ratio of each side's dual mesh. "
                        "Click a level to show it.")

    # ------------------------------------------------------------------ data
    def set_rows(self, rows: list[dict]) -> None:
        """Replace the data (rows with ``level`` and the keys of :data:`SERIES`); [] clears."""
        self.rows = sorted((dict(r) for r in rows), key=lambda r: r["level"])
        self.update()

    def set_level(self, level: int | None) -> None:
        """Mark ``level`` (None: no marker)."""
        self.level = None if level is None else int(level)
        self.update()

    def levels(self) -> list[int]:
        return [int(r["level"]) for r in self.rows]

    def values(self, key: str) -> list[float | None]:
        """The series ``key`` level by level (None where it has no value)."""
        return [float(r[key]) if _finite(r.get(key)) else None for r in self.rows]

    # ------------------------------------------------------------------ geometry
    def plot_rect(self) -> QtCore.QRectF:
        left, top, right, bottom = self.MARGINS
        return QtCore.QRectF(self.rect()).adjusted(left, top, -right, -bottom)

    def level_x(self, level: int) -> float:
        """Widget x coordinate of ``level``."""
        rect = self.plot_rect()
        levels = self.levels()
        if not levels:
            return rect.center().x()
        lo, hi = levels[0], levels[-1]
        t = 0.5 if hi == lo else (int(level) - lo) / (hi - lo)
        return rect.left() + t * rect.width()

    def value_y(self, value: float) -> float:
        rect = self.plot_rect()
        return rect.bottom() - max(0.0, min(1.0, float(value))) * rect.height()

    def level_at(self, x: float) -> int | None:
        """The level nearest to widget x coordinate ``x`` (None without data)."""
        levels = self.levels()
        if not levels:
            return None
        return min(levels, key=lambda j: abs(self.level_x(j) - x))

    # ------------------------------------------------------------------ events
    def mousePressEvent(self, event: QtGui.QMouseEvent) -> None:  # noqa: N802 (Qt name)
        level = self.level_at(event.position().x())
        if level is not None and event.button() == QtCore.Qt.MouseButton.LeftButton:
            self.levelClicked.emit(level)
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event: QtGui.QMouseEvent) -> None:  # noqa: N802
        level = self.level_at(event.position().x())
        if level is not None:
            row = next(r for r in self.rows if r["level"] == level)
            parts = [f"level {level}"]
            for key, name, *_ in SERIES:
                value = row.get(key)
                parts.append(f"{name} {value:.3f}" if _finite(value) else f"{name} –")
            QtWidgets.QToolTip.showText(event.globalPosition().toPoint(), ", ".join(parts), self)
        super().mouseMoveEvent(event)

    def paintEvent(self, _event) -> None:  # noqa: N802
        painter = QtGui.QPainter(self)
        painter.setRenderHint(QtGui.QPainter.RenderHint.Antialiasing)
        painter.fillRect(self.rect(), self.palette().base())
        rect = self.plot_rect()
        font = painter.font()
        font.setPointSizeF(max(font.pointSizeF() * 0.85, 6.0))
        painter.setFont(font)
        grid = QtGui.QPen(QtGui.QColor("#d8d8d8"))
        axis = QtGui.QPen(QtGui.QColor("#888"))
        for t in (0.0, 0.5, 1.0):
            y = self.value_y(t)
            painter.setPen(grid if t else axis)
            painter.drawLine(QtCore.QPointF(rect.left(), y), QtCore.QPointF(rect.right(), y))
            painter.setPen(axis)
            painter.drawText(QtCore.QRectF(0, y - 7, rect.left() - 4, 14), QtCore.Qt.AlignmentFlag.AlignRight,
                             f"{t:g}")
        painter.drawLine(rect.bottomLeft(), rect.topLeft())
        levels = self.levels()
        if not levels:
            painter.drawText(rect, QtCore.Qt.AlignmentFlag.AlignCenter, "no comparison yet")
            painter.end()
            return
        step = max(1, math.ceil(len(levels) / 8))
        for j in levels[::step] + ([levels[-1]] if (len(levels) - 1) % step else []):
            x = self.level_x(j)
            painter.drawText(QtCore.QRectF(x - 14, rect.bottom() + 3, 28, 14),
                             QtCore.Qt.AlignmentFlag.AlignHCenter, str(j))
        if self.level is not None and levels[0] <= self.level <= levels[-1]:
            pen = QtGui.QPen(QtGui.QColor("#999"))
            pen.setStyle(QtCore.Qt.PenStyle.DotLine)
            painter.setPen(pen)
            x = self.level_x(self.level)
            painter.drawLine(QtCore.QPointF(x, rect.top()), QtCore.QPointF(x, rect.bottom()))
        legend_x = rect.left() + 4
        for key, name, color, dashed in SERIES:
            pen = QtGui.QPen(QtGui.QColor(color), 2.0)
            if dashed:
                pen.setStyle(QtCore.Qt.PenStyle.DashLine)
            painter.setPen(pen)
            points = [(self.level_x(j), self.value_y(v)) for j, v in zip(levels, self.values(key), strict=True)
                      if v is not None]
            for (x0, y0), (x1, y1) in zip(points, points[1:], strict=False):
                painter.drawLine(QtCore.QPointF(x0, y0), QtCore.QPointF(x1, y1))
            painter.setBrush(QtGui.QColor(color))
            for x, y in points:
                painter.drawEllipse(QtCore.QPointF(x, y), 2.2, 2.2)
            painter.setBrush(QtCore.Qt.BrushStyle.NoBrush)
            # legend: a short line and the name, along the top
            y = 10.0
            painter.drawLine(QtCore.QPointF(legend_x, y), QtCore.QPointF(legend_x + 14, y))
            painter.setPen(QtGui.QColor("#333"))
            width = painter.fontMetrics().horizontalAdvance(name)
            painter.drawText(QtCore.QPointF(legend_x + 17, y + 4), name)
            legend_x += 17 + width + 10
        painter.end()
