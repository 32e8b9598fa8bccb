"""The viewer promises of the README, through real Qt input: File > Open (mouse clicks on the menu bar
and the menu, Ctrl+O), recent files, drag and drop onto the window, the ``[`` ``]``
shortcuts (key presses), ``FIEDLER_SETTINGS`` (the file really holds the settings) and
``FIEDLER_MULTI_SAMPLES`` (the render window really gets the samples).
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from qtpy import QtCore, QtGui, QtWidgets

from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh.shapes import ellipsoid

from .conftest import click_menu_item, menu_item, menu_of, wait_build

pytestmark = pytest.mark.gui
LEFT = QtCore.Qt.MouseButton.LeftButton
NONE = QtCore.Qt.KeyboardModifier.NoModifier


@pytest.fixture
def mesh_files(tmp_path):
    paths = []
    for k, axes in enumerate([(1.0, 0.7, 0.5), (1.2, 0.6, 0.6)]):
        path = tmp_path / f"shape{k}.ply"
        save_mesh(path, *ellipsoid(*axes, subdivisions=2))
        paths.append(path)
    return paths


_menu = menu_of
_item = menu_item
_click_menu_item = click_menu_item


@pytest.fixture
def file_dialog(monkeypatch):
    """The file dialog answers with ``file_dialog.answer``; the titles it was opened with are kept.

    (Qt's own dialog under Xvfb does not take a typed absolute path reliably, so the dialog
    itself is the one thing stood in for; the menu is clicked with the mouse.)
    """
    class Dialog:
        answer = ""
        titles: list = []

    def ask(parent, caption="", folder="", filter="", *args, **kwargs):
        Dialog.titles.append(caption)
        assert "*.ply" in filter and "*.obj" in filter, filter
        return Dialog.answer, filter

    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName", staticmethod(ask))
    return Dialog


def test_file_open_from_the_menu_loads_and_builds(qtbot, window, mesh_files, file_dialog):
    window.levels_spin.setValue(3)
    file_dialog.answer = str(mesh_files[0])
    with qtbot.waitSignal(window.buildFinished, timeout=60000):
        _click_menu_item(qtbot, window, ["File", "Open mesh"])
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert file_dialog.titles == ["Open mesh"]
    side = window.sides["original"]
    assert Path(side.source).resolve() == mesh_files[0].resolve()
    assert side.scene is not None and side.scene.max_level == 3
    assert len(side.vertices) == 162  # the ellipsoid of 10 * 4**2 + 2 vertices that was written
    # Ctrl+O (the standard Open key) asks the same question; cancelling it changes nothing
    file_dialog.answer = ""
    qtbot.keyClick(window, QtCore.Qt.Key.Key_O, QtCore.Qt.KeyboardModifier.ControlModifier)
    assert file_dialog.titles == ["Open mesh", "Open mesh"] and not window.busy()
    assert Path(side.source).resolve() == mesh_files[0].resolve()


def test_recent_files_are_listed_remembered_and_reopen(qtbot, window, mesh_files, settings):
    window.levels_spin.setValue(2)
    for path in mesh_files:
        wait_build(qtbot, window, start=lambda p=path: window.open_path(str(p)))
    recent = [a.toolTip() for a in window.recent_menu.actions()]
    assert recent == [str(p.resolve()) for p in reversed(mesh_files)]  # newest first
    # in the settings file, so a new window (the next session) lists them too
    settings.qsettings.sync()
    from fiedler.app.settings import Settings

    assert Settings(settings.qsettings.fileName()).recent() == recent
    # a click on the older one in File > Open recent opens it again
    with qtbot.waitSignal(window.buildFinished, timeout=60000):
        _click_menu_item(qtbot, window, ["File", "Open recent", mesh_files[0].name])
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    assert Path(window.sides["original"].source).resolve() == mesh_files[0].resolve()
    assert [a.toolTip() for a in window.recent_menu.actions()] == [str(p.resolve()) for p in mesh_files]


def _drag_event(kind, window, mime):
    point = QtCore.QPointF(window.rect().center())
    if kind is QtGui.QDropEvent:
        return QtGui.QDropEvent(point, QtCore.Qt.DropAction.CopyAction, mime, LEFT, NONE)
    with warnings.catch_warnings():  # PySide6 marks the QPoint constructor, Qt 6's only one, deprecated
        warnings.simplefilter("ignore", DeprecationWarning)
        return QtGui.QDragEnterEvent(window.rect().center(), QtCore.Qt.DropAction.CopyAction, mime, LEFT, NONE)


def test_drag_enter_accepts_files_only_and_a_drop_opens_the_file(qtbot, window, mesh_files):
    text = QtCore.QMimeData()
    text.setText("not a file")
    event = _drag_event(QtGui.QDragEnterEvent, window, text)
    event.ignore()
    QtWidgets.QApplication.sendEvent(window, event)
    assert not event.isAccepted()
    remote = QtCore.QMimeData()
    remote.setUrls([QtCore.QUrl("https://example.org/bunny.obj")])
    event = _drag_event(QtGui.QDragEnterEvent, window, remote)
    event.ignore()
    QtWidgets.QApplication.sendEvent(window, event)
    assert not event.isAccepted()
    local = QtCore.QMimeData()
    local.setUrls([QtCore.QUrl.fromLocalFile(str(mesh_files[1]))])
    event = _drag_event(QtGui.QDragEnterEvent, window, local)
    event.ignore()
    QtWidgets.QApplication.sendEvent(window, event)
    assert event.isAccepted()
    window.levels_spin.setValue(2)
    drop = _drag_event(QtGui.QDropEvent, window, local)
    wait_build(qtbot, window, start=lambda: QtWidgets.QApplication.sendEvent(window, drop))
    assert Path(window.sides["original"].source).resolve() == mesh_files[1].resolve()


def test_bracket_keys_step_through_the_levels(qtbot, built):
    top = built.sides["original"].scene.max_level
    built.slider.set_value(2)
    for key, expected in [("]", 3), ("]", 4), ("[", 3), ("[", 2), ("[", 1), ("[", 0), ("[", 0)]:
        qtbot.keyClick(built, key)
        assert built.level == expected, key
    built.slider.set_value(top)
    qtbot.keyClick(built, "]")
    assert built.level == top  # no level past the deepest
    # application-wide: also while the colour box (or any other control) has the focus
    built.slider.set_value(1)
    focus = QtWidgets.QApplication.focusWidget() or built
    qtbot.keyClick(focus, "]")
    assert built.level == 2


def test_fiedler_settings_file_is_read_and_written(qtbot, need_display, tmp_path, monkeypatch):
    from fiedler.app.main_window import MainWindow
    from fiedler.app.settings import APPLICATION, ORGANIZATION

    user_file = Path(QtCore.QSettings(ORGANIZATION, APPLICATION).fileName())
    before = user_file.stat().st_mtime_ns if user_file.exists() else None
    ini = tmp_path / "session.ini"
    ini.write_text("[build]\nlevels=3\n[view]\ncolor_mode=quality\n")
    monkeypatch.setenv("FIEDLER_SETTINGS", str(ini))
    win = MainWindow()  # no settings given: FIEDLER_SETTINGS decides where they live
    qtbot.addWidget(win)
    try:
        assert win.levels_spin.value() == 3 and win.mode == "quality"  # read from the file
        win.levels_spin.setValue(5)
        win.set_color_mode("details")
        win.settings.qsettings.sync()
    finally:
        win.close()
    written = QtCore.QSettings(str(ini), QtCore.QSettings.Format.IniFormat)
    assert int(written.value("build/levels")) == 5 and written.value("view/color_mode") == "details"
    after = user_file.stat().st_mtime_ns if user_file.exists() else None
    assert after == before, f"the user's settings {user_file} were touched"


PROBE = """
import sys
from qtpy import QtWidgets
app = QtWidgets.QApplication(sys.argv)
from fiedler.widgets.mesh_view import MeshView
view = MeshView()
view.show()
app.processEvents()
print(view.plotter.render_window.GetMultiSamples())
view.close()
"""


@pytest.mark.parametrize("value,expected", [(None, 0), ("4", 4)])
def test_fiedler_multi_samples_reaches_the_render_window(need_display, value, expected):
    env = dict(os.environ)
    env.pop("FIEDLER_MULTI_SAMPLES", None)
    if value is not None:
        env["FIEDLER_MULTI_SAMPLES"] = value
    run = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[-1] == str(expected)  # off by default, N when asked
