"""The build's processes seen from a test, read from /proc: pids of this process's children
(or all descendants) running ``python -m`` one of the build's modules, and whether a pid is alive."""

from __future__ import annotations

import os

#: The viewer's build process and the core build's helpers (``python -m <module>``).
BUILD_PROCESS = b"fiedler.app.build_process"
HELPER = b"fiedler.core.tree.worker"


def process_pids(*modules: bytes, descendants: bool = False) -> list[int]:
    """Pids of this process's children (all descendants with ``descendants``) running one of ``modules``."""
    children: dict[int, list[int]] = {}
    argv: dict[int, list[bytes]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                ppid = int(stat.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as cmd:
                argv[int(entry)] = cmd.read().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry))
    found, stack = [], list(children.get(os.getpid(), []))
    while stack:
        pid = stack.pop()
        if descendants:
            stack.extend(children.get(pid, []))
        if any(name in argv.get(pid, []) for name in modules):
            found.append(pid)
    return sorted(found)


def helper_pids() -> list[int]:
    """Pids of this process's live build helpers."""
    return process_pids(HELPER)


def alive(pid: int) -> bool:
    """Whether process ``pid`` still exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
