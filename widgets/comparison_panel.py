"""The comparison box of the statistics dock: the current level's agreement and the plot over levels.

It shows a :class:`fiedler.widgets.model.comparison.Comparison` and the level on screen; it
reads nothing back from other widgets. Numbers are ``fiedler compare``'s (matched and direct
area agreement, mean of both directions) and each side's dual-mesh quality
(``fiedler compare``'s level mesh).
"""

from __future__ import annotations

import math
from pathlib import Path

from qtpy import QtCore, QtWidgets

from fiedler.widgets.agreement_plot import AgreementPlot
from fiedler.widgets.model.comparison import MATCH_THRESHOLD

ROWS = (
    ("patches", "Patches A / B", "Patches of each tree at this level."),
    ("matched", "Matched agreement", "Share of the area where paired patches overlap, after pairing each patch of "
                                     "one tree with at most one of the other (Hungarian method); mean of both "
                                     "directions, as `fiedler compare` reports it."),
    ("direct", "Direct agreement", "Share of the area with the same patch label in both trees (no pairing): low "
                                   "when siblings of similar area swapped their order."),
    ("paired", "Well-matched patches", f"Patches of B whose partner overlaps them by at least "
                                       f"{MATCH_THRESHOLD:.0%} of their union (coloured alike; the rest grey)."),
    ("quality", "Raw dual radius ratio A / B", "Mean radius ratio of each tree's raw dual (one vertex per patch "
                                               "centre, before repair and improvement), as `fiedler compare` "
                                               "reports it; the statistics above show the improved mesh drawn."),
)


def _pct(value) -> str:
    if value is None or not math.isfinite(float(value)):
        return "–"
    return f"{100.0 * float(value):.1f} %"


def _num(value, fmt: str = ".3f") -> str:
    if value is None or not math.isfinite(float(value)):
        return "–"
    return format(float(value), fmt)


class ComparisonPanel(QtWidgets.QWidget):
    """Agreement of the two trees at the level shown, and over all levels.

    Signals
    -------
    levelClicked(int)
        A level chosen on the plot.
    """

    levelClicked = QtCore.Signal(int)

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.comparison = None
        self.level = 0
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        self.title = QtWidgets.QLabel()
        self.title.setWordWrap(True)
        self.title.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
        layout.addWidget(self.title)
        grid = QtWidgets.QGridLayout()
        grid.setHorizontalSpacing(12)
        grid.setVerticalSpacing(3)
        self.cells: dict[str, QtWidgets.QLabel] = {}
        for row, (key, text, tip) in enumerate(ROWS):
            name = QtWidgets.QLabel(text)
            name.setToolTip(tip)
            cell = QtWidgets.QLabel("–")
            cell.setToolTip(tip)
            cell.setAlignment(QtCore.Qt.AlignmentFlag.AlignRight)
            cell.setTextInteractionFlags(QtCore.Qt.TextInteractionFlag.TextSelectableByMouse)
            grid.addWidget(name, row, 0)
            grid.addWidget(cell, row, 1)
            self.cells[key] = cell
        layout.addLayout(grid)
        self.plot = AgreementPlot()
        self.plot.levelClicked.connect(self.levelClicked)
        layout.addWidget(self.plot, 1)
        self.set_comparison(None)

    def text(self, key: str) -> str:
        return self.cells[key].text()

    def set_comparison(self, comparison, note: str = "") -> None:
        """Show a comparison (None clears); ``note`` is a line under the names (e.g. the alignment)."""
        self.comparison = comparison
        if comparison is None:
            self.title.setText("<i>No comparison: File &gt; Compare with mesh… or the noisy copy.</i>")
            self.plot.set_rows([])
        else:
            names = f"<b>A</b> {Path(comparison.name_a).name or 'first'} · <b>B</b> " \
                    f"{Path(comparison.name_b).name or 'second'}"
            self.title.setText(names + (f"<br><small>{note}</small>" if note else ""))
            self.plot.set_rows(comparison.table())
        self.set_level(self.level)

    def set_level(self, level: int) -> None:
        """Show the numbers of ``level``."""
        self.level = int(level)
        self.plot.set_level(self.level)
        row = None
        if self.comparison is not None:
            row = next((r for r in self.comparison.table() if r["level"] == self.level), None)
        if row is None:
            for cell in self.cells.values():
                cell.setText("–")
            if self.comparison is not None and self.level == 0:
                self.cells["patches"].setText("1 / 1")
            return
        self.cells["patches"].setText(f"{row['patches_a']:,} / {row['patches_b']:,}")
        self.cells["matched"].setText(_pct(row["matched"]))
        self.cells["direct"].setText(_pct(row["direct"]))
        paired = row.get("well_matched_b")
        self.cells["paired"].setText("–" if paired is None else f"{paired:,} of {row['patches_b']:,}")
        self.cells["quality"].setText(f"{_num(row['rr_mean_a'])} / {_num(row['rr_mean_b'])}")
