"""The Fiedler Tree Studio desktop application and command line."""

import fiedler.widgets  # noqa: F401  (selects PySide6 for QtPy before anything imports it)
