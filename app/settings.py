"""Remembered settings of the viewer (QSettings): window layout, last folder, recent files,
number of levels and colour mode.

Tests point it at a temporary INI file (``Settings(path=tmp / "viewer.ini")``) so they
never touch the user's settings; ``FIEDLER_SETTINGS`` does the same for a whole session.
"""

from __future__ import annotations

import os
from pathlib import Path

from qtpy import QtCore

ORGANIZATION = "FiedlerTreeStudio"
APPLICATION = "viewer"
MAX_RECENT = 8


class Settings:
    """Typed access to the viewer's QSettings."""

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        path = path if path is not None else os.environ.get("FIEDLER_SETTINGS")
        if path:
            self.qsettings = QtCore.QSettings(str(path), QtCore.QSettings.Format.IniFormat)
        else:
            self.qsettings = QtCore.QSettings(ORGANIZATION, APPLICATION)

    def _get(self, key: str, default, kind):
        value = self.qsettings.value(key, default)
        try:
            return kind(value)
        except (TypeError, ValueError):
            return default

    def levels(self, default: int) -> int:
        return max(1, min(16, self._get("build/levels", default, int)))

    def set_levels(self, levels: int) -> None:
        self.qsettings.setValue("build/levels", int(levels))

    def color_mode(self) -> str:
        return self._get("view/color_mode", "patches", str)

    def set_color_mode(self, mode: str) -> None:
        self.qsettings.setValue("view/color_mode", str(mode))

    def last_folder(self) -> str:
        folder = self._get("files/last_folder", "", str)
        return folder if folder and Path(folder).is_dir() else str(Path.home())

    def set_last_folder(self, folder: str) -> None:
        self.qsettings.setValue("files/last_folder", str(folder))

    def save_folder(self) -> str:
        """Where save dialogs start: the folder last saved to, else the folder last opened from
        unless it is inside the installed package (the sample's ``resources/``) or read-only,
        else the home folder."""
        import os

        import fiedler

        for key in ("files/save_folder", "files/last_folder"):
            folder = self._get(key, "", str)
            if not folder or not Path(folder).is_dir() or not os.access(folder, os.W_OK):
                continue
            package = Path(fiedler.__file__).resolve().parent
            if Path(folder).resolve() == package or package in Path(folder).resolve().parents:
                continue
            return folder
        return str(Path.home())

    def set_save_folder(self, folder: str) -> None:
        self.qsettings.setValue("files/save_folder", str(folder))

    def recent(self) -> list[str]:
        value = self.qsettings.value("files/recent", [])
        if isinstance(value, str):
            value = [value] if value else []
        return [str(v) for v in (value or [])][:MAX_RECENT]

    def add_recent(self, path: str) -> None:
        path = str(Path(path).resolve())
        recent = [p for p in self.recent() if p != path]
        self.qsettings.setValue("files/recent", [path] + recent[: MAX_RECENT - 1])

    def save_window(self, window) -> None:
        self.qsettings.setValue("window/geometry", window.saveGeometry())
        self.qsettings.setValue("window/state", window.saveState())
        self.qsettings.sync()

    def restore_window(self, window) -> None:
        geometry = self.qsettings.value("window/geometry")
        state = self.qsettings.value("window/state")
        if geometry is not None:
            window.restoreGeometry(geometry)
        if state is not None:
            window.restoreState(state)
