"""The build's helper processes seen from a test: pids of this process's children running
``python -m fiedler.core.tree.worker`` (read from /proc), and whether a pid is still alive."""

from __future__ import annotations

import os


def helper_pids() -> list[int]:
    """Pids of this process's live build helpers."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                ppid = int(stat.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as cmd:
                argv = cmd.read().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == os.getpid() and b"fiedler.core.tree.worker" in argv:
            pids.append(int(entry))
    return pids


def alive(pid: int) -> bool:
    """Whether process ``pid`` still exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
