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
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from fiedler.core.errors import FiedlerError

#: Levels of the tree built from a mesh input when ``--levels`` is not given.
DEFAULT_LEVELS = 10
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

    ``part(lo, hi, label)`` gives a callback for the builder's :class:`Progress` steps that
    maps the build's own fraction into ``[lo, hi]`` of the bar.
    """

    width = 30

    def __init__(self, enabled: bool) -> None:
        try:
            tty = sys.stderr.isatty()
        except (AttributeError, ValueError):
            tty = False
        self.enabled = bool(enabled and tty)
        self.start = time.perf_counter()
        self.shown = False
        self._last = -1.0

    @classmethod
    def for_args(cls, args: argparse.Namespace) -> ProgressBar:
        return cls(not getattr(args, "quiet", False))

    def update(self, fraction: float, label: str = "") -> None:
        if not self.enabled:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        now = time.perf_counter()
        if fraction < 1.0 and fraction - self._last < 0.002 and now - getattr(self, "_at", 0.0) < 0.2:
            return
        self._last, self._at = fraction, now
        filled = int(round(self.width * fraction))
        text = (f"\r[{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:5.1f}%  "
                f"{now - self.start:6.1f} s  {label}")
        sys.stderr.write(text[:100].ljust(100))
        sys.stderr.flush()
        self.shown = True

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
            sys.stderr.write("\r" + " " * 100 + "\r")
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


def print_json(data: dict) -> None:
    """The one JSON format of the command line: one object, one line, no NaN (null instead)."""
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
