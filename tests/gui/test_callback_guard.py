"""The suite-wide guard (tests/gui/callback_guard.py) really fails a test whose Qt slot or VTK
observer raises, on each road such an exception takes; pytest-qt's capture is turned off in
the inner run so that only the guard is tested."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
pytestmark = pytest.mark.gui

INNER_TESTS = '''
import pytest
from qtpy import QtCore

pytestmark = pytest.mark.callback_guard_self_test


def test_vtk_observer_raises():
    from vtkmodules.vtkCommonCore import vtkObject

    def observer(_obj, _event):
        raise RuntimeError("observer failed")

    obj = vtkObject()
    obj.AddObserver("ModifiedEvent", observer)
    obj.Modified()


def test_pyvista_observer_raises_on_a_click(qtbot):
    from pyvistaqt import QtInteractor

    plotter = QtInteractor()
    try:
        # The bug of issue 11: the style passed to the observer has no GetEventPosition.
        plotter.iren.add_observer("LeftButtonReleaseEvent", lambda style, _e: style.GetEventPosition())
        widget = plotter.interactor
        widget.resize(200, 200)
        widget.show()
        qtbot.waitExposed(widget)
        qtbot.mouseClick(widget, QtCore.Qt.MouseButton.LeftButton, pos=QtCore.QPoint(100, 100))
    finally:
        plotter.close()


def test_qt_slot_raises(qtbot):
    def slot():
        raise RuntimeError("slot failed")

    QtCore.QTimer.singleShot(0, slot)
    qtbot.wait(50)


def test_quiet_callbacks_pass(qtbot):
    from vtkmodules.vtkCommonCore import vtkObject

    calls = []
    obj = vtkObject()
    obj.AddObserver("ModifiedEvent", lambda *_: calls.append(1))
    obj.Modified()
    QtCore.QTimer.singleShot(0, lambda: calls.append(2))
    qtbot.waitUntil(lambda: len(calls) == 2)
'''


def test_guard_fails_tests_whose_callbacks_raise(tmp_path, need_display):
    (tmp_path / "pytest.ini").write_text(textwrap.dedent("""\
        [pytest]
        qt_no_exception_capture = 1
        markers = callback_guard_self_test: inner test of the callback guard
        """))
    (tmp_path / "conftest.py").write_text(textwrap.dedent(f"""\
        import importlib.util
        spec = importlib.util.spec_from_file_location("guard", {str(HERE / "callback_guard.py")!r})
        guard = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(guard)
        callback_guard = guard.callback_guard
        """))
    (tmp_path / "test_inner.py").write_text(INNER_TESTS)
    env = dict(os.environ, QT_API="pyside6")
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider", "-p", "no:dash",
                          str(tmp_path)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    out = run.stdout + run.stderr
    outcome = {}
    for line in out.splitlines():
        for word in ("PASSED", "FAILED", "ERROR"):
            if line.startswith(word + " "):
                name = line.split("::")[-1].split(" ")[0]
                outcome.setdefault(name, set()).add(word)
    assert outcome.get("test_vtk_observer_raises", set()) & {"FAILED", "ERROR"}, out
    assert outcome.get("test_pyvista_observer_raises_on_a_click", set()) & {"FAILED", "ERROR"}, out
    assert outcome.get("test_qt_slot_raises", set()) & {"FAILED", "ERROR"}, out
    assert outcome.get("test_quiet_callbacks_pass") == {"PASSED"}, out
    assert "GetEventPosition" in out and "observer failed" in out and "slot failed" in out


def test_pytest_qt_capture_is_on(request):
    assert not request.config.getini("qt_no_exception_capture")
