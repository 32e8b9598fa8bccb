"""Helper processes that take their share of the solves of every level.

The Fiedler vectors of one level are independent per patch, and the dense LAPACK
calls that dominate the deep levels hold Python's GIL, so threads cannot share
them out; other processes can. :class:`SolvePool` starts one helper per usable CPU
but one (``FIEDLER_WORKERS=N`` chooses ``N``, 0 for none), each a
:class:`SolveWorker`: ``python -m fiedler.core.tree.worker``, which imports the solver and then answers
requests read from its standard input: a length-prefixed pickle of the name of a
whitelisted core function and its keyword arguments (numpy arrays), answered by
the pickled result on standard output.

Nothing depends on the helper being there: when it cannot be started, or dies,
the caller does the same computation itself, with the same inputs, so the
results are bit for bit the same either way.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

_HEADER = struct.Struct("<Q")
#: Processes (the build and its helpers) that a level's parts can keep busy.
MAX_PROCESSES = 16
_READY = "ready"


class WorkerFailed(RuntimeError):
    """The helper process died or answered with an error; do the work locally."""


def _functions() -> dict[str, Callable[..., Any]]:
    from fiedler.core.tree.patches import patch_fiedler_parts, piece_fiedler_parts

    return {"patch_fiedler_parts": patch_fiedler_parts, "piece_fiedler_parts": piece_fiedler_parts}


def _warm_up() -> None:
    """Run the dense and sparse solvers once on a small sphere (first calls pay for lazy set-up)."""
    from fiedler.core.mesh.shapes import icosphere
    from fiedler.core.tree.patches import patch_fiedler

    v, f = icosphere(3)
    c = v[f].mean(axis=1)
    patch_fiedler(v, f, 2 + (c[:, 0] > 0).astype(np.int64))
    patch_fiedler(v, f, 8 + ((c[:, 0] > 0) * 4 + (c[:, 1] > 0) * 2 + (c[:, 2] > 0)).astype(np.int64))


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _write(stream, obj: object) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)))
    stream.write(data)
    stream.flush()


def _read(stream) -> object:
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError("the helper process closed its pipe")
    (size,) = _HEADER.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        raise EOFError("the helper process closed its pipe")
    return pickle.loads(data)


class _Pending:
    """The answer to one request, read by a thread while the caller works."""

    def __init__(self, worker: SolveWorker) -> None:
        self._worker = worker
        self._value: object = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        try:
            status, value = self._worker._receive()
            if status != "ok":
                raise WorkerFailed(str(value))
            self._value = value
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            self._error = exc

    def result(self) -> object:
        """Wait for the answer; raises :class:`WorkerFailed` if there is none."""
        self._thread.join()
        if self._error is not None:
            self._worker.close()
            raise WorkerFailed(str(self._error)) from self._error
        return self._value


class SolveWorker:
    """One helper process; start it with :meth:`start`, stop it with :meth:`close`.

    Requests are answered one at a time, in order.
    """

    def __init__(self, process: subprocess.Popen) -> None:
        self._process = process
        #: Vertices already sent under each token (see :func:`fiedler.core.tree.patches.level_fiedler`).
        self.vertices_sent: dict[str, int] = {}
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._settled = threading.Event()
        threading.Thread(target=self._wait_ready, daemon=True).start()

    def _wait_ready(self) -> None:
        try:
            with self._lock:
                if _read(self._process.stdout) == _READY:
                    self._ready.set()
        except (OSError, ValueError, EOFError, pickle.PickleError):
            pass
        finally:
            self._settled.set()

    @classmethod
    def start(cls) -> SolveWorker | None:
        """Start a helper, or return None where processes are unavailable, disabled or useless.

        ``FIEDLER_WORKERS=0`` in the environment disables helpers; so does a single CPU.
        """
        if helper_count() == 0:
            return None
        return cls._spawn()

    @classmethod
    def _spawn(cls) -> SolveWorker | None:
        env = dict(os.environ)
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env[var] = "1"
        try:
            process = subprocess.Popen([sys.executable, "-m", "fiedler.core.tree.worker"], stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env)
        except OSError:
            return None
        return cls(process)

    @property
    def alive(self) -> bool:
        """Whether the process is still running."""
        return self._process.poll() is None

    @property
    def ready(self) -> bool:
        """Whether the process has started and can take a request without a wait."""
        return self._ready.is_set() and self.alive

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Wait until the process is ready (or ``timeout`` seconds); returns :attr:`ready`."""
        self._settled.wait(timeout)
        return self.ready

    def submit(self, name: str, **kwargs: object) -> _Pending:
        """Send one request; the returned object's ``result()`` waits for the answer.

        Raises :class:`WorkerFailed` when the request cannot be sent, or when the
        process is not ready yet (still importing): the caller does the work itself
        rather than wait.
        """
        if not self._ready.is_set():
            raise WorkerFailed("the helper process is not ready")
        try:
            _write(self._process.stdin, (name, kwargs))
        except (OSError, ValueError, EOFError, pickle.PickleError) as exc:
            self.close()
            raise WorkerFailed(str(exc)) from exc
        return _Pending(self)

    def _receive(self) -> tuple[str, object]:
        with self._lock:
            answer = _read(self._process.stdout)
        return answer  # type: ignore[return-value]

    def close(self) -> None:
        """Stop the process (idempotent).

        It holds nothing worth an orderly exit, so it is killed: its interpreter's
        shutdown would cost the caller tens of milliseconds.
        """
        process = self._process
        if process.poll() is None:
            process.kill()
            process.wait()
        for stream in (process.stdin, process.stdout):
            try:
                stream.close()
            except OSError:
                pass

    def __enter__(self) -> SolveWorker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def helper_count() -> int:
    """Helper processes a build starts: ``FIEDLER_WORKERS`` if set (0 for none), else usable CPUs - 1.

    At most ``MAX_PROCESSES - 1``: a level never has more parts than ``MAX_PROCESSES``.
    A value that is not an integer is ignored.
    """
    value = os.environ.get("FIEDLER_WORKERS", "").strip()
    try:
        wanted = int(value) if value else usable_cpus() - 1
    except ValueError:
        wanted = usable_cpus() - 1
    return min(max(0, wanted), MAX_PROCESSES - 1)


class SolvePool:
    """The helper processes of one build (possibly none); stop them with :meth:`close`.

    Parameters
    ----------
    workers : list of SolveWorker
    """

    def __init__(self, workers: list[SolveWorker]) -> None:
        self.workers = list(workers)

    @classmethod
    def start(cls, n: int | None = None) -> SolvePool | None:
        """Start ``n`` helpers (default :func:`helper_count`); None when there are none to start."""
        n = helper_count() if n is None else max(0, int(n))
        workers = [w for w in (SolveWorker._spawn() for _ in range(n)) if w is not None]
        return cls(workers) if workers else None

    @property
    def alive(self) -> bool:
        """Whether any helper is still running."""
        return any(w.alive for w in self.workers)

    def wait_ready(self, timeout: float | None = None) -> bool:
        """Wait until every helper is ready (or ``timeout`` seconds each); whether all are."""
        return all([w.wait_ready(timeout) for w in self.workers])

    def close(self) -> None:
        """Stop every helper (idempotent)."""
        for w in self.workers:
            w.close()

    def __enter__(self) -> SolvePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def serve() -> None:
    """The helper's loop: answer requests until standard input closes."""
    requests = sys.stdin.buffer
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    # Anything printed by accident must not corrupt the answers.
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    functions = _functions()
    _warm_up()
    _write(answers, _READY)
    while True:
        try:
            name, kwargs = _read(requests)
        except EOFError:
            return
        try:
            _write(answers, ("ok", functions[name](**kwargs)))
        except Exception as exc:  # noqa: BLE001 - reported to the caller, who redoes the work
            _write(answers, ("error", f"{type(exc).__name__}: {exc}"))


if __name__ == "__main__":
    serve()
