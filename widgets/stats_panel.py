"""The statistics table (one column per tree shown) and the picked-patch box."""

from __future__ import annotations

import math

from qtpy import QtCore, QtWidgets

ROWS = (
    ("input", "Input V / F", "Vertices and triangles of the loaded mesh."),
    ("level", "Level", "Level shown (0 = the whole surface)."),
    ("patches", "Patches", "Patches covering the surface at this level (at most 2^level)."),
    ("dual", "Dual V / F", "Vertices (one per patch) and triangles of the dual mesh of this level."),
    ("rr_mean", "Radius ratio mean", "Mean of 2 r_in / r_circ over the dual triangles (1 = equilateral)."),
    ("rr_min", "Radius ratio min", "Worst dual triangle."),
    ("rr_good", "Good triangles", "Share of dual triangles with radius ratio >= 0.5."),
    ("build", "Build time", "Wall time of the tree build."),
)


def _fmt(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return format(value, fmt)


class StatsPanel(QtWidgets.QWidget):
    """A small table of numbers, one column per tree ("Original", "Noisy")."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.grid = QtWidgets.QGridLayout(self)
        self.grid.setContentsMargins(4, 4, 4, 4)
        self.grid.setHorizontalSpacing(12)
        self.grid.setVerticalSpacing(3)
        self.headers: list[QtWidgets.QLabel] = []
        self.cells: dict[tuple[str, int], QtWidgets.QLabel] = {}
        self.names: dict[str, QtWidgets.QLabel] = {}
        for row, (key, text, tip) in enumerate(ROWS, start=1):
            name = QtWidgets.QLabel(text)
            name.setToolTip(tip)
            self.grid.addWidget(name, row, 0)
            self.names[key] = name
        for column in range(2):
            header = QtWidgets.QLabel(("Original", "Noisy")[column])
            header.setStyleSheet("font-weight: 600;")
            self.grid.addWidget(header, 0, column + 1, alignment=QtCore.Qt.AlignmentFlag.AlignRight)
            self.headers.append(header)
            for row, (key, _text, tip) in enumerate(ROWS, start=1):
                cell = QtWidgets.QLabel("–")
                cell.setToolTip(tip)
                cell.setAlignment(QtCore.Qt.AlignmentFlag.AlignRight)
                cell.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
                self.grid.addWidget(cell, row, column + 1)
                self.cells[(key, column)] = cell
        self.set_columns(1)

    def set_columns(self, n: int) -> None:
        """Show one column (a single tree) or two (original and noisy)."""
        for column in range(2):
            visible = column < n
            self.headers[column].setVisible(visible)
            for key, *_ in ROWS:
                self.cells[(key, column)].setVisible(visible)

    def set_mesh_kind(self, adaptive: bool) -> None:
        """Name the mesh rows after what is drawn: the adaptive preview, or the level's dual."""
        self.names["dual"].setText("Adaptive V / F" if adaptive else "Dual V / F")

    def text(self, key: str, column: int = 0) -> str:
        return self.cells[(key, column)].text()

    def set_stats(self, column: int, stats: dict | None, dual: dict | None = None) -> None:
        """Fill a column from :meth:`LevelScene.stats` and :meth:`DualResult.summary`."""
        stats = stats or {}
        dual = dual or {}
        cell = self.cells
        if stats:
            cell[("input", column)].setText(f"{stats['input_V']:,} / {stats['input_F']:,}")
            built = stats.get("built")
            cell[("level", column)].setText(f"{stats['level']} of {stats['levels']}" + (
                f" ({built} built)" if built is not None and built < stats["levels"] else ""))
            cell[("patches", column)].setText(f"{stats['patches']:,}")
            build = stats.get("build_seconds")
            cell[("build", column)].setText(_fmt(build, ".1f") + " s" if build else "–")
        else:
            for key in ("input", "level", "patches", "build"):
                cell[(key, column)].setText("–")
        if dual:
            cell[("dual", column)].setText(f"{dual['dual_V']:,} / {dual['dual_F']:,}")
            cell[("rr_mean", column)].setText(_fmt(dual["rr_mean"], ".3f"))
            cell[("rr_min", column)].setText(_fmt(dual["rr_min"], ".3f"))
            cell[("rr_good", column)].setText(_fmt(dual["rr_good"], ".1f") + " %")
        else:
            for key in ("dual", "rr_mean", "rr_min", "rr_good"):
                cell[(key, column)].setText("–")


class PatchInfo(QtWidgets.QLabel):
    """What a click on the surface found: the patch's id, level, area, eigenvalue and feature measure."""

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWordWrap(True)
        self.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        self.setToolTip("Click a patch in the 3D view to see its numbers.")
        self.clear_info()

    def clear_info(self) -> None:
        self.info: dict | None = None
        self.setText("<i>Click a patch in the view.</i>")

    def show_info(self, info: dict, which: str = "") -> None:
        self.info = dict(info)
        head = f"{which}: " if which else ""
        rows = [
            f"<b>{head}patch {info['id']}</b> (level {info['level']})",
            f"area {info['area']:.4g}",
            f"Fiedler eigenvalue {_fmt(info['eigenvalue'], '.4g')}",
            f"feature ||d|| {_fmt(info['feature'], '.3g')}" + (
                "" if info.get("split") else " (deepest level built so far)" if info.get("split") is None
                else " (not split)"),
        ]
        self.setText("<br>".join(rows))
