"""Issue 21, item 14 (the rest): F12 saves what is seen of the views, and the alignment says
how far the second mesh moved in words. Real key events (F12, Ctrl+Shift+O) on the window."""

from __future__ import annotations

import pytest
from qtpy import QtCore, QtGui, QtWidgets

from .test_comparison import compare_by_shortcut, files, opened  # noqa: F401 (fixtures)

pytestmark = pytest.mark.gui


def press_f12(qtbot, window, monkeypatch, folder) -> QtGui.QImage:
    asked = []

    def save_dialog(_parent, _title, default, _filters):
        asked.append(QtCore.QFileInfo(default).fileName())
        return str(folder / asked[-1]), "PNG image (*.png)"

    monkeypatch.setattr(QtWidgets.QFileDialog, "getSaveFileName", save_dialog)
    with qtbot.waitSignal(window.jobFinished, timeout=10000, check_params_cb=lambda w: w == "Export"):
        qtbot.keyClick(window, QtCore.Qt.Key.Key_F12)
    assert not window.dialogs, window.dialogs
    return asked[-1], QtGui.QImage(str(folder / asked[-1]))


def dark_columns(image: QtGui.QImage, x0: int, x1: int) -> int:
    """How many columns of the top caption band (rows 6-30) between x0 and x1 hold a dark (text) pixel."""
    count = 0
    for x in range(x0, x1):
        if any(QtGui.QColor(image.pixel(x, y)).lightness() < 80 for y in range(6, 30)):
            count += 1
    return count


def test_f12_while_comparing_saves_both_views_named_and_the_alignment_says_how_far(qtbot, opened, files,  # noqa: F811
                                                                                     monkeypatch, tmp_path):
    from fiedler.widgets.side_by_side import GAP

    window, controller = opened
    compare_by_shortcut(qtbot, window, controller, monkeypatch, files["c"])
    message = window.statusBar().currentMessage()
    assert "aligned for viewing" in message
    assert "sizes" not in message and "times the first mesh's radius" in message
    window.slider.slider.setFocus()
    qtbot.keyClick(window.slider.slider, QtCore.Qt.Key.Key_Left)
    level = window.level
    name, image = press_f12(qtbot, window, monkeypatch, tmp_path)
    assert name == f"a-vs-c-L{level}-patches.png"
    wa, ha = window.view_a.plotter.render_window.GetSize()
    wb, hb = window.view_b.plotter.render_window.GetSize()
    assert (image.width(), image.height()) == (wa + wb + GAP, max(ha, hb))  # both views, not the left one
    # each half carries its caption ("A · a.ply · level 3", "B · c.ply · level 3") at its top left
    assert window.view_captions() == [f"A · a.ply · level {level}", f"B · c.ply · level {level}"]
    assert dark_columns(image, 8, 150) > 40
    assert dark_columns(image, wa + GAP + 8, wa + GAP + 150) > 40


def test_f12_on_one_view_saves_that_view(qtbot, built, monkeypatch, tmp_path):
    name, image = press_f12(qtbot, built, monkeypatch, tmp_path)
    assert (image.width(), image.height()) == tuple(built.view_a.plotter.render_window.GetSize())
    assert "-vs-" not in name
