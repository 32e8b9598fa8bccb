"""Atomic file writes: nothing the user made is ever half-written.

A write goes to ``.<name>.<hex>.tmp`` beside the target and is renamed into place. A process
killed in between (``kill -9``, power loss) leaves that temporary file behind; the next
write of the same target removes such leftovers once they are older than
:data:`STALE_SECONDS` (a younger one may belong to a write still under way).
"""

from __future__ import annotations

import os
import re
import secrets
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from fiedler.core.errors import ExportError

#: Age after which a temporary file of a target is taken for the leftover of a killed write.
STALE_SECONDS = 15 * 60


def remove_stale_temporaries(target: str | os.PathLike, older_than: float = STALE_SECONDS) -> list[Path]:
    """Remove ``.<name>.<8 hex>.tmp`` files of ``target`` older than ``older_than`` seconds.

    Returns the files removed. Only names this module makes are touched, only regular files,
    and errors (a file removed meanwhile, no permission) are ignored.
    """
    target = Path(target)
    pattern = re.compile(rf"\.{re.escape(target.name)}\.[0-9a-f]{{8}}\.tmp")
    removed = []
    now = time.time()
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        if not pattern.fullmatch(entry.name):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
            if entry.is_file(follow_symlinks=False) and now - info.st_mtime > older_than:
                os.remove(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            pass
    return removed


def write_atomically(target: str | os.PathLike, write: Callable[[BinaryIO], object], shown: str | None = None) -> None:
    """Write a file through a temporary file in the same folder, renamed into place.

    Parameters
    ----------
    target : path-like
        The file to write.
    write : callable
        Called with the open binary stream; writes the whole content.
    shown : str, optional
        Name used in error messages (``target`` by default).

    Raises
    ------
    ExportError
        The folder is missing or not writable, or the write failed; the
        temporary file is removed and ``target`` is left as it was.
    """
    target = Path(target)
    shown = str(target) if shown is None else shown
    folder = target.parent
    if not folder.is_dir():
        raise ExportError(shown, f"the folder {str(folder)!r} does not exist")
    if target.is_dir():
        raise ExportError(shown, "is a folder")
    remove_stale_temporaries(target)
    temp = folder / f".{target.name}.{secrets.token_hex(4)}.tmp"
    try:
        # os.open with mode 0o666 lets the umask decide the final permissions
        handle = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    except PermissionError:
        raise ExportError(shown, f"cannot write in the folder {str(folder)!r} (permission denied)") from None
    except OSError as error:
        raise ExportError(shown, f"cannot create the file ({error.strerror or error})") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            write(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temp, target)
    except BaseException as error:
        try:
            os.remove(temp)
        except OSError:
            pass
        if isinstance(error, PermissionError):
            raise ExportError(shown, "cannot write the file (permission denied)") from None
        if isinstance(error, OSError):
            raise ExportError(shown, f"cannot write the file ({error.strerror or error})") from None
        raise
