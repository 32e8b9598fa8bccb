"""Reusable Qt and pyvista widgets of Fiedler Tree Studio.

Importing this package makes QtPy use PySide6, the binding the project declares, so that an
installed PyQt5 or PyQt6 is never picked (the application imports it first for the same reason).
The GUI-free viewer model is :mod:`fiedler.widgets.model`.
"""

import os
import sys

QT_API = "pyside6"

_qtpy = sys.modules.get("qtpy")
if _qtpy is not None and _qtpy.API != QT_API:
    raise ImportError(f"fiedler.widgets needs PySide6, but QtPy was already imported with {_qtpy.API_NAME}")
os.environ["QT_API"] = QT_API
os.environ["FORCE_QT_API"] = "1"  # fail if PySide6 is missing rather than fall back to another binding
