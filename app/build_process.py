"""A viewer build in a process of its own, so that the build's GIL never reaches the GUI thread.

The core build (:func:`fiedler.core.tree.builder.iter_build`) does its share of the Fiedler
solves and the cuts in the process that runs it, and some of that work (METIS orderings,
sparse matrix assembly) holds the GIL for up to a second at a time. Run on a thread of the
viewer, it froze the window that long. Here it runs in ``python -m fiedler.app.build_process``;
the viewer's worker thread only waits on a pipe (which releases the GIL) and unpickles what
arrives: a :class:`~fiedler.app.workers.BuildStep` per step, with the
:class:`~fiedler.widgets.model.scene.LevelScene` of every finished level made in the build
process too, then the final scene.

Protocol: the request (a pickled dict of the build's arguments) on the child's standard
input; each answer a length-prefixed pickle on the child's standard output: ``("step",
BuildStep)``, then ``("done", LevelScene)`` or ``("error", exception)``. The child's own
standard output is sent to its standard error, so that nothing printed can break the pipe's
framing. Killing the child (Cancel, a new mesh) ends the build at once; its helper processes
see their pipe close and exit.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import subprocess
import sys
from collections.abc import Generator

import numpy as np

_HEADER = struct.Struct("<Q")


def _write(stream, message: object) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)))
    stream.write(data)
    stream.flush()


def _read_exactly(stream, n: int) -> bytes:
    chunks, left = [], n
    while left:
        chunk = stream.read(left)
        if not chunk:
            raise EOFError("the build process closed its pipe")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _read(stream) -> object:
    (size,) = _HEADER.unpack(_read_exactly(stream, _HEADER.size))
    return pickle.loads(_read_exactly(stream, size))


class ProcessBuild:
    """One build in a child process, read step by step.

    Parameters
    ----------
    vertices : (nv, 3) float64
    faces : (nf, 3) int64
    levels : int
    seed : int
    source : str
    resume : FiedlerTree, optional
        A finished tree of this mesh to continue (sent to the child with the mesh).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0,
                 source: str = "", resume=None) -> None:
        self._request = {"vertices": np.ascontiguousarray(vertices, dtype=np.float64),
                         "faces": np.ascontiguousarray(faces, dtype=np.int64),
                         "levels": int(levels), "seed": int(seed), "source": str(source), "resume": resume}
        self.process: subprocess.Popen | None = None
        self.killed = False

    def run(self) -> Generator:
        """Start the child and yield its steps (:class:`~fiedler.app.workers.BuildStep`); returns the
        final scene (raises the build's error)."""
        if self.killed:  # cancelled before it started
            yield None
            return None
        self.process = subprocess.Popen([sys.executable, "-m", "fiedler.app.build_process"], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, bufsize=0)
        request, self._request = self._request, None  # the arrays are the child's now
        try:
            _write(self.process.stdin, request)
            self.process.stdin.close()
            del request
            while True:
                try:
                    kind, value = _read(self.process.stdout)
                except (EOFError, OSError, pickle.UnpicklingError) as error:
                    if self.killed:  # stopped on purpose: one last (empty) step lets the worker see its abort
                        yield None
                        return None
                    raise RuntimeError(f"the build process ended unexpectedly ({error})") from None
                if kind == "step":
                    yield value
                elif kind == "done":
                    return value
                else:
                    raise value
        finally:
            self.close()

    def kill(self) -> None:
        """Stop the build now (any thread): the child is terminated, the reader sees its pipe close."""
        self.killed = True
        process = self.process
        if process is not None and process.poll() is None:
            try:
                process.terminate()
            except OSError:
                pass

    def close(self) -> None:
        """Terminate the child if it still runs and reap it."""
        process = self.process
        if process is None:
            return
        if process.poll() is None:
            self.kill()
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for stream in (process.stdin, process.stdout):
            if stream is not None and not stream.closed:
                stream.close()


def _serve() -> None:
    """The child: read the request, build, send every step and the final scene."""
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to standard error, not into the pipe
    # Terminated (Cancel): leave through SystemExit so the builder's finally stops its helpers.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    from fiedler.app.workers import build_job

    request = _read(sys.stdin.buffer)
    try:
        gen = build_job(request.pop("vertices"), request.pop("faces"), **request)
        while True:
            try:
                step = next(gen)
            except StopIteration as stop:
                _write(out, ("done", stop.value))
                break
            _write(out, ("step", step))
    except Exception as error:  # noqa: BLE001 (sent to the viewer, which shows it)
        try:
            pickle.dumps(error)
        except Exception:  # noqa: BLE001
            error = RuntimeError(f"{type(error).__name__}: {error}")
        _write(out, ("error", error))
    out.close()


if __name__ == "__main__":
    _serve()
