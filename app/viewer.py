"""``fiedler-viewer [MESH]``: start the desktop viewer.

Without a file it opens the bundled sample and builds its tree, so something shows at once.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from fiedler.core.errors import FiedlerError

# Qt is imported inside the functions: `fiedler-viewer --help` and argument errors answer
# without loading it.


def install_excepthook(window) -> None:
    """Show an unexpected error of a GUI-thread slot in a dialog (traceback on stderr) and keep going."""
    from qtpy import QtWidgets

    def hook(kind, error, tb) -> None:
        if issubclass(kind, KeyboardInterrupt):
            QtWidgets.QApplication.quit()
            return
        traceback.print_exception(kind, error, tb)
        text = str(error) if isinstance(error, FiedlerError) else f"{kind.__name__}: {error}"
        QtWidgets.QMessageBox.warning(window, "Fiedler Tree Studio: unexpected error", text)

    sys.excepthook = hook


def make_window(argv: Sequence[str] | None = None):
    """Parse the command line, make the application and the shown main window, and open the
    file named (or the sample); returns the window. :func:`main` then runs the event loop."""
    parser = argparse.ArgumentParser(prog="fiedler-viewer", description="Explore the Fiedler tree of a mesh.")
    parser.add_argument("mesh", nargs="?", help="a mesh (.obj .off .ply .stl) or a tree file (.npz)")
    parser.add_argument("--levels", type=int, help="levels of the tree to build")
    args = parser.parse_args(argv)

    from qtpy import QtWidgets

    from fiedler.app.main_window import APP_NAME, MainWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    app.setApplicationName(APP_NAME)
    window = MainWindow()
    if args.levels:
        window.model.levels = args.levels
    window.show()
    if args.mesh:
        # A file that fails at start-up leaves no current mesh: show the sample instead.
        window.open_path(args.mesh, on_error=lambda _error: window.open_sample())
    else:
        window.open_sample()
    return window


def main(argv: Sequence[str] | None = None) -> int:
    """Run the viewer; returns the exit code of the Qt event loop."""
    window = make_window(argv)
    install_excepthook(window)
    from qtpy import QtWidgets

    return int(QtWidgets.QApplication.instance().exec())


if __name__ == "__main__":
    sys.exit(main())
