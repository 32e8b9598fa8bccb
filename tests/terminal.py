"""Running a command with its stderr on a pseudo-terminal, to see what a person's terminal shows."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import termios


def run_on_a_terminal(command: list[str], columns: int | None = None, cwd=None, env: dict | None = None,
                      timeout: float = 600) -> tuple[int, str]:
    """Run ``command`` with stderr on a pseudo-terminal (``columns`` wide if given).

    Returns the exit code and everything the terminal received, decoded.
    """
    master, slave = pty.openpty()
    if columns is not None:
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    process = subprocess.Popen([str(c) for c in command], stdout=subprocess.DEVNULL, stderr=slave,
                               stdin=subprocess.DEVNULL, cwd=cwd, env=env)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return process.wait(timeout=timeout), b"".join(chunks).decode("utf-8", "replace")
