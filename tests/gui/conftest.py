"""Fixtures of the GUI tests: a main window on temporary settings, and leak checks.

After every test: no superqt worker or pooled thread is still running, every
pyvista plotter (QtInteractor or off-screen) was closed, and no window is left open
(napari's and pyvistaqt's conftest habits). Run under Xvfb::

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m pytest tests/gui -q
"""

from __future__ import annotations

import gc
import importlib.util
import os
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent


def _standin():
    spec = importlib.util.spec_from_file_location("fiedler_gui_standin", HERE / "standin.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _load(name: str, file: str):
    spec = importlib.util.spec_from_file_location(name, HERE / file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


#: Any exception inside a Qt slot or a VTK observer fails the test (tests/gui/callback_guard.py).
callback_guard = _load("fiedler_gui_callback_guard", "callback_guard.py").callback_guard


@pytest.fixture(scope="session")
def standin():
    """Stand-in builder of tests/gui/standin.py (slow on purpose with ``delay=``)."""
    return _standin()


def pytest_collection_modifyitems(config, items):
    """Without a display, skip the tests that need a QApplication (Qt would abort the run)."""
    if os.environ.get("DISPLAY"):
        return
    skip = pytest.mark.skip(reason="no display: run the GUI tests under xvfb-run")
    for item in items:
        if HERE in Path(str(item.fspath)).resolve().parents and "qtbot" in item.fixturenames:
            item.add_marker(skip)


@pytest.fixture
def need_display():
    if not os.environ.get("DISPLAY"):
        pytest.skip("no display: run the GUI tests under xvfb-run")


@pytest.fixture(autouse=True)
def no_leaks():
    """Fail a test that leaves workers running or plotters open."""
    yield
    import pyvista.plotting.plotter as pv_plotter

    try:
        from qtpy import QtCore, QtWidgets
        from superqt.utils._qthreading import WorkerBase
    except ImportError:  # pragma: no cover
        return
    app = QtWidgets.QApplication.instance()
    pool = QtCore.QThreadPool.globalInstance()
    pool.waitForDone(10000)
    if app is not None:
        app.processEvents()
    assert pool.activeThreadCount() == 0, "a worker thread is still running after the test"
    assert not WorkerBase._worker_set, f"workers left running: {WorkerBase._worker_set}"
    gc.collect()
    open_plotters = [p for p in pv_plotter._ALL_PLOTTERS.values() if not getattr(p, "_closed", True)]
    assert not open_plotters, f"plotters left open: {open_plotters}"


@pytest.fixture
def settings(tmp_path):
    """Viewer settings in a temporary INI file (never the user's)."""
    from fiedler.app.settings import Settings

    return Settings(tmp_path / "viewer.ini")


@pytest.fixture
def small_mesh():
    """A small closed surface: (642, 3) float64 vertices, (1280, 3) int64 faces."""
    from fiedler.core.mesh.shapes import ellipsoid

    return ellipsoid(1.0, 0.7, 0.5, 3)


#: What a worker may raise and the window report as a failure of the user's input or files; any
#: other exception in a worker is a bug and fails the test (its dialog would show a type name).
EXPECTED_WORKER_ERRORS: tuple[type[BaseException], ...] = (OSError,)


@pytest.fixture
def window(need_display, qtbot, settings, monkeypatch, request):
    """A shown main window; closed (workers stopped, interactors closed) at the end.

    An exception raised in one of its workers fails the test, unless it is a
    :class:`~fiedler.core.errors.FiedlerError` or an ``OSError`` (bad input, a file that
    cannot be read or written) or the test is marked ``worker_error`` (it makes one on purpose)."""
    from qtpy import QtWidgets

    from fiedler.app import main_window
    from fiedler.app.main_window import MainWindow
    from fiedler.core.errors import FiedlerError

    worker_errors: list[BaseException] = []
    make_worker = main_window.create_worker

    def recording(func, *args, **kwargs):
        worker = make_worker(func, *args, **kwargs)
        worker.errored.connect(worker_errors.append)
        return worker

    monkeypatch.setattr(main_window, "create_worker", recording)
    dialogs: list[tuple[str, str]] = []

    def record(_parent, title, text, *args, **kwargs):
        dialogs.append((title, text))
        return QtWidgets.QMessageBox.StandardButton.Ok

    monkeypatch.setattr(QtWidgets.QMessageBox, "warning", record)
    monkeypatch.setattr(QtWidgets.QMessageBox, "critical", record)
    monkeypatch.setattr(QtWidgets.QMessageBox, "information", record)
    win = MainWindow(settings)
    win.dialogs = dialogs
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    # Xvfb has no window manager: activate the window, as a click on it would, so that key
    # presses and menu shortcuts reach it the way they reach a user's window.
    win.activateWindow()
    qtbot.waitActive(win)
    yield win
    close_popups(qtbot)  # else it outlives the window and takes the next test's key presses
    win.close()
    unexpected = [e for e in worker_errors if not isinstance(e, (FiedlerError, *EXPECTED_WORKER_ERRORS))]
    if unexpected and request.node.get_closest_marker("worker_error") is None:
        pytest.fail("a worker raised " + "; ".join(f"{type(e).__name__}: {e}" for e in unexpected), pytrace=False)


def wait_build(qtbot, window, key="original", timeout=60000, start=None):
    """Start (optional callable) and wait until a side's build ends; returns the outcome."""
    outcome = []

    def check(side, result):
        return side == key

    with qtbot.waitSignal(window.buildFinished, timeout=timeout, check_params_cb=check) as blocker:
        if start is not None:
            start()
    outcome = blocker.args[1]
    qtbot.waitUntil(lambda: not window.busy(), timeout=timeout)
    return outcome


@pytest.fixture
def built(qtbot, window, small_mesh):
    """The window with a 5-level tree of the small ellipsoid."""
    window.levels_spin.setValue(5)
    result = wait_build(qtbot, window, start=lambda: window.set_mesh(*small_mesh, "ellipsoid"))
    assert result == "done"
    return window


def face_rgb(view) -> np.ndarray:
    return np.asarray(view.renderer.surface.cell_data["rgb"]).copy()


def qt_point(view, point):
    """The Qt widget position (on ``view.plotter.interactor``) where world ``point`` is drawn.

    Projected with ``vtkCoordinate`` (world -> display), then VTK's bottom-up display y is
    flipped to Qt's top-down widget y, the way ``QVTKRenderWindowInteractor`` flips it back.
    """
    from qtpy import QtCore
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    coordinate = vtkCoordinate()
    coordinate.SetCoordinateSystemToWorld()
    coordinate.SetValue(*map(float, point))
    x, y = coordinate.GetComputedDoubleDisplayValue(view.plotter.renderer)
    height = view.plotter.render_window.GetSize()[1]
    ratio = view.plotter.interactor.devicePixelRatioF()
    return QtCore.QPoint(round(x / ratio), round((height - 1 - y) / ratio))


def front_face(view, scene) -> int:
    """The refined triangle nearest the camera among those facing it (what a click on its
    centroid must hit on a convex surface), computed from the geometry alone."""
    camera = view.plotter.renderer.GetActiveCamera()
    eye = np.asarray(camera.GetPosition())
    v, f = np.asarray(scene.vertices), np.asarray(scene.faces)
    centroids = v[f].mean(axis=1)
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    to_eye = eye - centroids
    facing = np.einsum("ij,ij->i", normals, to_eye) > 0
    distance = np.where(facing, np.linalg.norm(to_eye, axis=1), np.inf)
    return int(np.argmin(distance))


def click(qtbot, widget, pos, button=None) -> None:
    """A real mouse click (press, then release) at ``pos`` of ``widget``."""
    from qtpy import QtCore

    button = QtCore.Qt.MouseButton.LeftButton if button is None else button
    qtbot.mouseClick(widget, button, QtCore.Qt.KeyboardModifier.NoModifier, pos)


def click_front_face(qtbot, view, scene) -> int:
    """Click, with the real mouse path, the centroid of :func:`front_face`; returns that triangle."""
    widget = view.plotter.interactor
    qtbot.waitExposed(widget)
    view.render()
    face = front_face(view, scene)
    centroid = np.asarray(scene.vertices)[np.asarray(scene.faces)[face]].mean(axis=0)
    click(qtbot, widget, qt_point(view, centroid))
    return face


# ------------------------------------------------------------------ menus, clicked once
def menu_of(window, title: str):
    """The menu-bar menu called ``title`` (without its "&")."""
    for action in window.menuBar().actions():
        if action.text().replace("&", "") == title:
            return action.menu()
    raise AssertionError(f"no {title} menu")


def menu_item(menu, text: str):
    for action in menu.actions():
        if action.text().replace("&", "").rstrip("…") == text:
            return action
    raise AssertionError(f"no '{text}' in {[a.text() for a in menu.actions()]}")


def ui_state(window) -> str:
    """What a lost click may have met: open popup, active window, focus, jobs."""
    from qtpy import QtWidgets

    app = QtWidgets.QApplication.instance()
    popup = app.activePopupWidget()
    return (f"popup={type(popup).__name__ if popup else None} {getattr(popup, 'title', lambda: '')()!r}, "
            f"active window={type(app.activeWindow()).__name__ if app.activeWindow() else None}, "
            f"focus={type(app.focusWidget()).__name__ if app.focusWidget() else None}, "
            f"busy={window.busy()}")


def close_popups(qtbot) -> None:
    """Close a menu the last action left open, as a person would: Escape, a real key event on it.

    A stand-in file dialog returns inside the menu's click, where a real modal dialog would
    have closed the menu first."""
    from qtpy import QtCore, QtWidgets

    app = QtWidgets.QApplication.instance()
    for _ in range(5):
        popup = app.activePopupWidget()
        if popup is None:
            break
        qtbot.keyClick(popup, QtCore.Qt.Key.Key_Escape)
        app.processEvents()


def wait_idle(qtbot, window, timeout: int = 60000) -> None:
    """Wait until no popup is open, the window is the active one and its jobs have ended (an
    improved dual mesh takes seconds on a loaded machine), and the events already queued have
    run: a click then lands on what the test sees. Fails with the state it met."""
    from pytestqt.exceptions import TimeoutError as QtTimeoutError
    from qtpy import QtWidgets

    app = QtWidgets.QApplication.instance()
    window.activateWindow()
    close_popups(qtbot)
    try:
        qtbot.waitUntil(lambda: app.activePopupWidget() is None and app.activeWindow() is window
                        and not window.busy(), timeout=timeout)
    except QtTimeoutError:
        pytest.fail(f"the window never became idle: {ui_state(window)}", pytrace=False)
    app.processEvents()


def open_menu_with_click(qtbot, window, widget, pos, menu) -> None:
    """One click on ``widget`` at ``pos`` must open ``menu``; a lost click fails at once, with the
    state the click met."""
    from pytestqt.exceptions import TimeoutError as QtTimeoutError
    from qtpy import QtCore

    before = ui_state(window)
    qtbot.mouseClick(widget, QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.KeyboardModifier.NoModifier, pos)
    try:
        qtbot.waitUntil(menu.isVisible, timeout=3000)
    except QtTimeoutError:
        pytest.fail(f"the click on {type(widget).__name__} at {pos} did not open {menu.title()!r}: "
                    f"before it {before}; after it {ui_state(window)}", pytrace=False)


def click_menu_item(qtbot, window, path: list[str], before=None) -> None:
    """Mouse clicks on the menu bar, then down the menus (submenus open on a click too), each
    made once the window is idle and no popup is open."""
    from qtpy import QtCore

    wait_idle(qtbot, window)
    bar = window.menuBar()
    menu = menu_of(window, path[0])
    open_menu_with_click(qtbot, window, bar, bar.actionGeometry(menu.menuAction()).center(), menu)
    for text in path[1:-1]:
        action = menu_item(menu, text)
        parent, menu = menu, action.menu()
        open_menu_with_click(qtbot, window, parent, parent.actionGeometry(action).center(), menu)
    if before is not None:
        before()
    action = menu_item(menu, path[-1])
    assert action.isEnabled(), path
    qtbot.mouseClick(menu, QtCore.Qt.MouseButton.LeftButton, QtCore.Qt.KeyboardModifier.NoModifier,
                     menu.actionGeometry(action).center())
