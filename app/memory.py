"""Giving memory back: finished workers let go of their jobs, freed heap goes back to the OS.

The viewer holds one or two trees at a time (a refined mesh, its per-level arrays, its VTK
actors); opening another mesh or closing a comparison must leave the process about as
large as before the old tree was opened. Two things stand in the way, and this module
removes both: finished superqt workers whose slots keep their scenes alive from C++, and
glibc's habit of keeping freed heap in the process.
"""

from __future__ import annotations

import ctypes
import gc

from qtpy import QtCore


def release_worker(worker) -> None:
    """Let go of everything a finished superqt worker still holds (GUI thread, after ``finished``).

    A worker's slots are closures that capture the worker itself and the scenes or trees it
    worked on; Qt holds those slots from C++, where Python's garbage collector cannot see the
    cycle, so without this every finished job would keep its tree, its scene and its result
    alive until the window closes. Every signal but superqt's own ``_finished`` (which takes
    the worker out of superqt's running set) is disconnected, and the function, arguments
    and generator are dropped.

    Parameters
    ----------
    worker : superqt.utils.WorkerBase
        A worker whose ``finished`` signal has been delivered.
    """
    signals = getattr(worker, "signals", None)
    if signals is not None:
        meta = signals.metaObject()
        for index in range(QtCore.QObject.staticMetaObject.methodCount(), meta.methodCount()):
            method = meta.method(index)
            if method.methodType() != QtCore.QMetaMethod.MethodType.Signal:
                continue
            name = bytes(method.name().data()).decode()
            if name != "_finished" and signals.isSignalConnected(method):
                getattr(signals, name).disconnect()
    for attr, empty in (("_func", None), ("_args", ()), ("_kwargs", {}), ("_gen", None)):
        if attr in vars(worker):
            setattr(worker, attr, empty)


def _malloc_trim():
    """glibc's ``malloc_trim`` from the symbols already loaded in the process, or None elsewhere
    (macOS, Windows, musl)."""
    try:
        trim = getattr(ctypes.CDLL(None), "malloc_trim", None)
    except (OSError, TypeError):  # no dlopen(NULL) on this platform
        return None
    if trim is not None:
        trim.argtypes = [ctypes.c_size_t]
        trim.restype = ctypes.c_int
    return trim


_TRIM = _malloc_trim()


def freeze_long_lived() -> None:
    """Exempt what is alive now (modules, classes, Qt and VTK wrappers) from later collections.

    A full collection walks every tracked object: with Qt, VTK and pyvista loaded that is
    about 240,000 objects and 100-120 ms of the GUI thread (and any thread that triggers one
    holds the GIL that long). What exists when the window is made lives as long as the
    process, so it is collected once here and frozen (:func:`gc.freeze`); later collections,
    automatic ones and :func:`give_memory_back`'s, only walk what the window made since.
    Reference counting still frees frozen objects; only cycles among them are kept.
    """
    gc.collect()
    gc.freeze()


def give_memory_back() -> None:
    """Collect the garbage, then hand the freed heap back to the operating system.

    glibc keeps freed blocks of its arenas for reuse, so the resident size of a process that
    dropped a large tree does not go down until ``malloc_trim(0)``; it is called only where
    the C library has it (glibc).
    """
    gc.collect()
    if _TRIM is not None:
        _TRIM(0)
