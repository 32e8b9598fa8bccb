"""Help texts: keyboard shortcuts, What am I looking at?, About.

A part of :class:`fiedler.app.main_window.MainWindow` (a mixin: its methods use the window's
model, sides, widgets and job starter).
"""

from __future__ import annotations

from qtpy import QtGui, QtWidgets

from fiedler.app.window_layout import (
    APP_NAME,
    PAPER_CITATION,
)
from fiedler.widgets.model.scene import COLOR_LABELS, COLOR_MODES


class HelpMixin:
    """Help texts: keyboard shortcuts, What am I looking at?, About."""

    def shortcut_table(self) -> list[tuple[str, str]]:
        """(keys, what) for every action with a shortcut, in menu order, plus the view's mouse."""
        rows = []
        for menu_action in self.menuBar().actions():
            stack = [menu_action.menu()]
            while stack:
                menu = stack.pop(0)
                for action in menu.actions():
                    if action.menu() is not None:
                        stack.append(action.menu())
                    elif not action.shortcut().isEmpty():
                        keys = action.shortcut().toString(QtGui.QKeySequence.SequenceFormat.NativeText)
                        rows.append((keys, action.text().replace("&", "").rstrip("…")))
        rows += [("Left drag", "Rotate"), ("Scroll / right drag", "Zoom"), ("Middle or Shift+drag", "Pan"),
                 ("Click", "Pick a patch"), ("← → / Home End", "Level (slider focused)")]
        return rows

    def _show_shortcuts(self) -> None:
        text = "<table>" + "".join(f"<tr><td><b>{keys}</b>&nbsp;&nbsp;</td><td>{what}</td></tr>"
                                   for keys, what in self.shortcut_table()) + "</table>"
        QtWidgets.QMessageBox.information(self, "Keyboard shortcuts", text)

    def about_text(self) -> str:
        from fiedler.app.cli import version

        return (f"<p><b>{APP_NAME}</b> {version()}</p>"
                "<p>Multiscale analysis of triangle meshes with the Fiedler tree.</p>"
                f"<p>{PAPER_CITATION}</p>")

    def _show_about(self) -> None:
        QtWidgets.QMessageBox.about(self, f"About {APP_NAME}", self.about_text())

    def _show_help(self) -> None:
        text = "<p>The <b>Fiedler tree</b> cuts the surface in two along the zero set of its Fiedler vector " \
               "(the smoothest non-constant vibration mode), then each half again, level after level.</p><ul>"
        for key, tip in COLOR_MODES.items():
            text += f"<li><b>{COLOR_LABELS[key]}</b>: {tip}</li>"
        text += "</ul><p>Black lines are the nodal lines (patch boundaries). Use [ and ] or the slider to change " \
                "level, and Play to watch the cuts happen one level at a time.</p>"
        QtWidgets.QMessageBox.information(self, "What am I looking at?", text)
