"""What every ``fiedler`` sub-command shares: option types, defaults, progress, JSON, guards.

This module is imported when the parser is built, so it imports nothing heavy (no numpy,
no scipy): ``fiedler --help`` must stay fast. Conventions of the command line:

- exit code 0 on success, 2 for a usage error (the command line itself is wrong: unknown
  option, a value out of its range, options that contradict each other, an output that is
  one of the inputs), 1 for an error while running (a bad file, out of memory, ...);
- errors are one line on stderr, ``fiedler COMMAND: error: ...``, naming the file;
- ``--json`` prints one JSON object on one line on stdout (no NaN: missing values are null);
- a progress bar on stderr for the long commands, only when stderr is a terminal, and
  never with ``-q/--quiet``;
- ``--levels`` defaults to :data:`DEFAULT_LEVELS` everywhere it appears (deeper only where
  ``--level`` or ``--vertices`` asks for more).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from fiedler import DEFAULT_LEVELS  # levels built from a mesh input without --levels: the API's default too
from fiedler.core.errors import FiedlerError

#: Seeds are 0 <= seed < 2**63 (stored as int64 in tree files).
SEED_LIMIT = 2**63
#: Deepest tree the builder makes (``fiedler.core.tree.builder.MAX_LEVELS``; a test keeps them equal).
MAX_LEVELS = 20
TREE_SUFFIX = ".npz"

LEVELS_HELP = (f"levels of the tree built from a mesh input (default {DEFAULT_LEVELS}, or deeper when "
               "--level/--vertices needs more; ignored for a tree file)")


class UsageError(FiedlerError):
    """The command line is wrong (exit code 2), found after parsing (e.g. output = input)."""


# ------------------------------------------------------------------ option types
def _integer(text: str) -> int:
    try:
        return int(text, 10)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def seed_type(text: str) -> int:
    """``--seed``: an integer 0 <= seed < 2**63."""
    value = _integer(text)
    if not 0 <= value < SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"{text} is outside 0 .. 2**63 - 1")
    return value


def levels_type(text: str) -> int:
    """``--levels``: 0 .. MAX_LEVELS."""
    value = _integer(text)
    if not 0 <= value <= MAX_LEVELS:
        raise argparse.ArgumentTypeError(f"{text} is outside 0 .. {MAX_LEVELS}")
    return value


def at_least(low: int) -> Callable[[str], int]:
    """An integer option type refusing values below ``low``."""

    def check(text: str) -> int:
        value = _integer(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, not {value}")
        return value

    check.__name__ = f"integer >= {low}"
    return check


def real_between(low: float, high: float | None = None) -> Callable[[str], float]:
    """A finite float option type within ``[low, high]``."""

    def check(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or value < low or (high is not None and value > high):
            span = f"between {low:g} and {high:g}" if high is not None else f"at least {low:g}"
            raise argparse.ArgumentTypeError(f"must be {span}, not {text}")
        return value

    check.__name__ = "number"
    return check


def add_seed(parser: argparse.ArgumentParser, what: str = "seed of the tree build for a mesh input") -> None:
    parser.add_argument("--seed", type=seed_type, default=0, metavar="S", help=f"{what} (0 <= S < 2**63, default 0)")


def add_levels(parser: argparse.ArgumentParser, required: bool = False) -> None:
    parser.add_argument("--levels", type=levels_type, default=None, metavar="N", help=LEVELS_HELP)


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object on one line")


def tree_levels(args: argparse.Namespace, needed: int = 0) -> int:
    """Levels to build for a mesh input: ``--levels``, else the default (deeper if ``needed``)."""
    if getattr(args, "levels", None) is not None:
        return int(args.levels)
    return min(MAX_LEVELS, max(DEFAULT_LEVELS, int(needed)))


def is_tree_file(path: str) -> bool:
    return Path(path).suffix.lower() == TREE_SUFFIX


# ------------------------------------------------------------------ guards
def check_outputs(outputs: list[str | None], inputs: list[str | None],
                  suffixes: dict[str, tuple[str, ...]] | None = None) -> None:
    """Before any work: refuse an output that is one of the inputs, or of the wrong kind.

    Links are resolved (and hard links found with ``samefile``), so no spelling of an
    input path can make a command overwrite it.
    """
    for out in outputs:
        if out is None:
            continue
        if str(out).endswith(("/", os.sep)):
            raise UsageError(f"{out}: the output names a folder (it ends with '/'), not a file")
        resolved = Path(out).expanduser().resolve()
        for src in inputs:
            if src is None:
                continue
            same = resolved == Path(src).expanduser().resolve()
            if not same:
                try:
                    same = os.path.samefile(out, src)
                except OSError:
                    same = False
            if same:
                raise UsageError(f"{out}: the output is the input {src}; refusing to overwrite it")
        if suffixes and out in suffixes:
            allowed = suffixes[out]
            if resolved.suffix.lower() not in allowed:
                raise UsageError(f"{out}: the output must be a {' or '.join(allowed)} file")
        folder = resolved.parent
        if not folder.is_dir():
            raise FiedlerError(f"{out}: folder {folder} does not exist")
        if resolved.is_dir():
            raise FiedlerError(f"{out}: is a folder")


def _input_of(args: argparse.Namespace) -> str | None:
    for name in ("input", "mesh", "mesh_a", "tree"):
        value = getattr(args, name, None)
        if isinstance(value, str):
            return value
    return None


def check_possible(args: argparse.Namespace) -> None:
    """Before any work: refuse a ``--level`` or ``--vertices`` no tree can have (usage errors, exit 2).

    No tree is deeper than :data:`MAX_LEVELS`; a tree built from a mesh with ``--levels N`` has
    no level below ``N`` and at most ``2 ** N`` leaves. (A tree file's own depth is known only
    once it is read: a level beyond it is an error while running.)
    """
    level = getattr(args, "level", None)
    vertices = getattr(args, "vertices", None)
    levels = getattr(args, "levels", None)
    source = _input_of(args)
    from_mesh = source is not None and not is_tree_file(source) and args.command != "build"
    asked = level if isinstance(level, list) else [level]  # remesh takes several levels: 6,8,10
    for one in asked:
        if not isinstance(one, int) or isinstance(one, bool):
            continue
        if one > MAX_LEVELS:
            raise UsageError(f"--level {one}: no tree has more than {MAX_LEVELS} levels")
        if from_mesh and levels is not None and one > levels:
            raise UsageError(f"--level {one} is deeper than the --levels {levels} of the tree to build")
    if isinstance(vertices, int) and not isinstance(vertices, bool):
        if vertices > 2 ** MAX_LEVELS:
            raise UsageError(f"--vertices {vertices}: no tree has more than 2^{MAX_LEVELS} leaf patches")
        if from_mesh and levels is not None and vertices > 2 ** levels:
            raise UsageError(f"--vertices {vertices} is more than the 2^{levels} = {2 ** levels} leaf patches "
                             f"a tree of --levels {levels} can have")


# ------------------------------------------------------------------ steps (for error messages)
_STEPS: list[tuple[str, str]] = []


@contextlib.contextmanager
def step(what: str, path: str | None = None) -> Iterator[None]:
    """Name the step under way (and its file) for the one-line message of a failure in it."""
    _STEPS.append((what, "" if path is None else str(path)))
    try:
        yield
    except BaseException as error:
        # the innermost step the error passed through, kept for the message in cli.main
        if getattr(error, "fiedler_step", None) is None:
            try:
                error.fiedler_step = _STEPS[-1]
            except (AttributeError, TypeError):
                pass
        raise
    finally:
        _STEPS.pop()


def current_step(error: BaseException | None = None) -> tuple[str, str] | None:
    """The step ``error`` was raised in (or the step under way)."""
    failed = getattr(error, "fiedler_step", None)
    if failed is not None:
        return failed
    return _STEPS[-1] if _STEPS else None


def reset_steps() -> None:
    _STEPS.clear()


@contextlib.contextmanager
def c_output_captured() -> Iterator[None]:
    """Keep what C libraries print (SuperLU's ``malloc fails ...``) away from the user.

    File descriptors 1 and 2 are pointed at a temporary file for the duration; Python's
    ``sys.stdout``/``sys.stderr`` keep writing to the real ones. The captured text is
    dropped (shown with ``FIEDLER_DEBUG=1``).
    """
    streams = {}
    for fd, name in ((1, "stdout"), (2, "stderr")):
        stream = getattr(sys, name)
        try:
            if stream.fileno() == fd:
                streams[fd] = name
        except (AttributeError, OSError, ValueError):
            pass
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = {fd: os.dup(fd) for fd in (1, 2)}
        sink = tempfile.TemporaryFile()
    except OSError:
        yield
        return
    originals = {name: getattr(sys, name) for name in streams.values()}
    replaced = {}
    try:
        for fd, name in streams.items():
            old = originals[name]
            replaced[name] = open(saved[fd], "w", encoding=getattr(old, "encoding", None) or "utf-8",
                                  errors=getattr(old, "errors", None) or "strict", buffering=1, closefd=False)
            setattr(sys, name, replaced[name])
        for fd in (1, 2):
            os.dup2(sink.fileno(), fd)
        yield
    finally:
        for stream in replaced.values():
            with contextlib.suppress(Exception):
                stream.flush()
        for fd in (1, 2):
            os.dup2(saved[fd], fd)
            os.close(saved[fd])
        for name, old in originals.items():
            setattr(sys, name, old)
        if os.environ.get("FIEDLER_DEBUG"):
            sink.seek(0)
            sys.stderr.write(sink.read().decode("utf-8", "replace"))
        sink.close()


# ------------------------------------------------------------------ progress
class ProgressBar:
    """One progress bar on stderr for a whole command, only on a terminal and without ``-q``.

    The line is as wide as the terminal (:func:`shutil.get_terminal_size`, less one column so
    the cursor never wraps), so every update rewrites it in place. ``part(lo, hi, label)``
    gives a callback for the builder's :class:`Progress` steps that maps the build's own
    fraction into ``[lo, hi]`` of the bar; :meth:`working` keeps the clock running through a
    long step that reports no progress of its own (meshing, clean-up).
    """

    def __init__(self, enabled: bool) -> None:
        try:
            tty = sys.stderr.isatty()
        except (AttributeError, ValueError):
            tty = False
        self.enabled = bool(enabled and tty)
        self.start = time.perf_counter()
        self.shown = False
        self._last = -1.0
        self._at = 0.0
        self._fraction = 0.0
        self._label = ""
        self._lock = threading.Lock()

    @classmethod
    def for_args(cls, args: argparse.Namespace) -> ProgressBar:
        return cls(not getattr(args, "quiet", False))

    @staticmethod
    def columns() -> int:
        """Characters that fit on one line of the terminal, less one (80 - 1 when it cannot tell).

        The terminal is stderr's (where the bar goes; stdout may be a pipe or a file), else
        :func:`shutil.get_terminal_size`'s answer (``COLUMNS``, stdout's terminal, 80).
        """
        width = 0
        if not os.environ.get("COLUMNS"):
            with contextlib.suppress(AttributeError, ValueError, OSError):
                width = os.get_terminal_size(sys.stderr.fileno()).columns
        if width <= 0:
            width = shutil.get_terminal_size(fallback=(80, 24)).columns
        return max(20, width - 1)

    def line(self, fraction: float, label: str, now: float) -> str:
        """The bar's text for ``fraction`` done, exactly :meth:`columns` characters wide."""
        columns = self.columns()
        tail = f" {100 * fraction:5.1f}% {now - self.start:6.1f} s"
        width = max(5, min(30, (columns - len(tail)) // 3))  # the rest of the line for the label
        filled = int(round(width * fraction))
        text = f"[{'#' * filled}{'.' * (width - filled)}]{tail}  {label}"
        return text[:columns].ljust(columns)

    def _draw(self, fraction: float, label: str, now: float) -> None:
        with self._lock:
            sys.stderr.write("\r" + self.line(fraction, label, now))
            sys.stderr.flush()
            self.shown = True

    def update(self, fraction: float, label: str = "") -> None:
        if not self.enabled:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        now = time.perf_counter()
        if (fraction < 1.0 and label == self._label and fraction - self._last < 0.002
                and now - self._at < 0.2):
            return
        self._last, self._at, self._fraction, self._label = fraction, now, fraction, label
        self._draw(fraction, label, now)

    @contextlib.contextmanager
    def working(self, fraction: float, label: str, until: float | None = None) -> Iterator[None]:
        """Show ``label`` at ``fraction`` for a step without progress reports of its own.

        The clock on the bar keeps running (redrawn twice a second from a helper thread), and
        the bar creeps towards ``until`` (if given) so the step is seen to be alive.
        """
        self.update(fraction, label)
        if not self.enabled:
            yield
            return
        stop = threading.Event()
        began = time.perf_counter()

        def tick() -> None:
            while not stop.wait(0.5):
                shown = fraction
                if until is not None:  # halfway in 10 s, three quarters in 20 s, ...
                    shown = fraction + (until - fraction) * (1.0 - 0.5 ** ((time.perf_counter() - began) / 10.0))
                self._draw(shown, label, time.perf_counter())

        thread = threading.Thread(target=tick, name="fiedler-progress", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()
            if until is not None:
                self.update(until, label)

    def part(self, lo: float, hi: float, label: str) -> Callable[[object], None]:
        def report(step) -> None:
            inner = float(getattr(step, "fraction", 0.0))
            extra = ""
            if hasattr(step, "level"):
                extra = f" level {step.level + 1}, {step.nodes_done}/{step.nodes_total} nodes"
            self.update(lo + (hi - lo) * inner, label + extra)

        return report

    def finish(self) -> None:
        if self.enabled and self.shown:
            with self._lock:
                sys.stderr.write("\r" + " " * self.columns() + "\r")
                sys.stderr.flush()
                self.shown = False


def say(args: argparse.Namespace, text: str) -> None:
    """A note on stderr, unless ``--quiet`` or ``--json``."""
    if not getattr(args, "quiet", False) and not getattr(args, "json", False):
        print(text, file=sys.stderr)


# ------------------------------------------------------------------ JSON
def _clean(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    kind = type(value).__module__
    if kind == "numpy":
        if hasattr(value, "tolist"):
            return _clean(value.tolist())
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


#: Version of the ``--json`` outputs (the ``"schema"`` key): raised when a key changes meaning or goes.
JSON_SCHEMA = 1
#: The sub-command being run (set by :func:`fiedler.app.cli.main`), named in its ``--json`` output.
_COMMAND: list[str] = []


def set_command(name: str | None) -> None:
    """Name the sub-command under way (``None`` when none is), for :func:`print_json`."""
    _COMMAND[:] = [] if name is None else [name]


def print_json(data: dict) -> None:
    """The one JSON format of the command line: one object, one line, no NaN (null instead).

    Within a sub-command the object starts with ``"schema"`` (:data:`JSON_SCHEMA`) and
    ``"command"``; the keys are documented in the README ("Command line", ``--json``).
    """
    if _COMMAND:
        data = {"schema": JSON_SCHEMA, "command": _COMMAND[0], **data}
    print(json.dumps(_clean(data), allow_nan=False))


# ------------------------------------------------------------------ shared loading
def load_tree_or_mesh(path: str, levels: int, seed: int = 0, bar: ProgressBar | None = None,
                      lo: float = 0.0, hi: float = 1.0, worker=None):
    """A tree from a tree file, or built from a mesh file to ``levels`` levels.

    Returns the tree and the loader's repair messages (empty for a tree file).
    """
    if is_tree_file(path):
        from fiedler.core.tree.treefile import load_tree

        with step("reading the tree file", path):
            return load_tree(path), []
    from fiedler.core.formats.loading import load_mesh

    with step("reading the mesh", path):
        mesh = load_mesh(path)
    return build(mesh.vertices, mesh.faces, levels, seed, path, bar, lo, hi, worker), list(mesh.repairs)


def build(vertices, faces, levels: int, seed: int, source: str, bar: ProgressBar | None = None,
          lo: float = 0.0, hi: float = 1.0, worker=None, cut: str | None = None):
    """``build_tree`` with its step named, its progress on the bar and C prints kept away
    (``cut``: the builder's, its default when None)."""
    from fiedler.core.tree.builder import build_tree

    report = None if bar is None or not bar.enabled else bar.part(lo, hi, f"tree of {Path(str(source)).name}")
    with step(f"building the tree ({levels} levels)", source), c_output_captured():
        options = {} if cut is None else {"cut": cut}
        return build_tree(vertices, faces, levels, seed=seed, progress=report, source=str(source), worker=worker,
                          **options)
