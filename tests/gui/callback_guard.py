"""Fail a test when a Python exception is raised inside a Qt slot or a VTK callback.

Such exceptions never reach the test: Qt and VTK catch them at the C++ boundary, print
them and carry on (that is how the picking bug of issue 11 hid). They arrive by two roads:

- ``sys.excepthook``: PySide6 calls it for an exception in a slot or a virtual method,
  and VTK's Python command (an observer added with ``AddObserver``) calls it through
  ``PyErr_Print``;
- a ``UserWarning`` "Encountered issue in callback": pyvista wraps the observers added
  with ``plotter.iren.add_observer`` (and its own key and mouse callbacks) in
  ``pyvista.core.utilities.misc.try_callback``, which turns the exception into a warning
  under ``simplefilter("always")``, so even ``filterwarnings = error`` does not stop it.

The fixture listens on both for the whole test (setup, call and teardown) and fails it
at teardown with every traceback it saw. pytest-qt's own capture (on by default) covers
the first road too; the fixture also checks that nobody turned that capture off.
"""

from __future__ import annotations

import sys
import traceback
import warnings

import pytest

PYVISTA_CALLBACK = "Encountered issue in callback"


@pytest.fixture(autouse=True)
def callback_guard(request):
    """Record exceptions swallowed by Qt or VTK during the test and fail it at teardown."""
    if request.config.getini("qt_no_exception_capture") and request.node.get_closest_marker(
            "callback_guard_self_test") is None:
        pytest.fail("pytest-qt's exception capture is off (qt_no_exception_capture): turn it back on")
    seen: list[str] = []
    previous_hook = sys.excepthook
    previous_show = warnings.showwarning

    def hook(etype, value, tb):
        seen.append("".join(traceback.format_exception(etype, value, tb)).rstrip())
        previous_hook(etype, value, tb)

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, UserWarning) and str(message).startswith(PYVISTA_CALLBACK):
            seen.append(f"{filename}:{lineno}: {message}")
        previous_show(message, category, filename, lineno, file, line)

    sys.excepthook = hook
    warnings.showwarning = show
    try:
        yield seen
    finally:
        # Let queued Qt events (and their callbacks) run inside the guard.
        try:
            from qtpy import QtWidgets

            app = QtWidgets.QApplication.instance()
            if app is not None:
                app.processEvents()
        except ImportError:  # pragma: no cover
            pass
        sys.excepthook = previous_hook
        warnings.showwarning = previous_show
    if seen:
        pytest.fail("exception raised inside a Qt or VTK callback:\n\n" + "\n\n".join(seen), pytrace=False)
