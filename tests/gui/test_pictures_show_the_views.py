"""Issue 21, item 14 (the rest): F12 saves what is seen of the views, and the alignment says
how far the second mesh moved in words. Real key events (F12, Ctrl+Shift+O) on the window."""

from __future__ import annotations

import pytest
from pytestqt.exceptions import TimeoutError as QtTimeoutError
from qtpy import QtCore, QtGui, QtWidgets

from .conftest import ui_state, wait_idle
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


def test_opening_an_open_surface_does_not_call_it_a_repair(qtbot, window, monkeypatch, tmp_path):
    """File > Open (Ctrl+O) on an open rectangle with a duplicated vertex: the boundary loop is
    found, not "repaired"; the merge is a repair."""
    import numpy as np

    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import rectangle

    from .test_comparison import choose_file

    v, f = rectangle(1.0, 0.6, 8, 6)
    v = np.vstack([v, v[:1]])  # a copy of vertex 0, used by the first triangle: merged on load
    f = f.copy()
    f[0, list(f[0]).index(0)] = len(v) - 1
    path = tmp_path / "sheet.ply"
    save_mesh(str(path), v, f)
    messages: list[str] = []
    window.statusBar().messageChanged.connect(messages.append)
    choose_file(monkeypatch, path)
    window.levels_spin.setValue(2)
    wait_idle(qtbot, window)  # the key press goes to the active window, as a user's does
    jobs: list[str] = []
    window.jobFinished.connect(jobs.append)
    qtbot.keyClick(window, QtCore.Qt.Key.Key_O, QtCore.Qt.KeyboardModifier.ControlModifier)
    try:
        qtbot.waitUntil(lambda: "Opening the mesh" in jobs, timeout=60000)
    except QtTimeoutError:
        pytest.fail(f"Ctrl+O opened nothing: jobs {jobs}, status {messages}, {ui_state(window)}", pytrace=False)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    loaded = [m for m in messages if m.startswith("Loaded sheet.ply")]
    assert loaded, messages
    assert "(open surface: 1 boundary loop)" in loaded[0] and "repaired: open surface" not in loaded[0]
    assert "; repaired: merged" in loaded[0], loaded[0]
