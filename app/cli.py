"""The ``fiedler`` command line: one sub-command per task, errors as one line on stderr.

Each group of sub-commands lives in its own module (``cmd_*.py`` beside this one) that
defines ``register(subparsers)``; every sub-command sets ``func(args) -> int``. Building
the parser imports none of numpy, scipy or the core (``fiedler --help`` is fast): the
command functions import what they need. Conventions (exit codes, ``--json``,
``-q``, ``--levels``) are in :mod:`fiedler.app.cmd_common`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
from collections.abc import Sequence

from fiedler.app import cmd_analysis, cmd_mesh, cmd_render, cmd_tree
from fiedler.app.cmd_common import UsageError, check_possible, current_step, reset_steps, set_command
from fiedler.core.errors import FiedlerError

COMMAND_MODULES = (cmd_tree, cmd_mesh, cmd_analysis, cmd_render)
DISTRIBUTION = "fiedler-tree-studio"

EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
#: The optional package's top module -> the extra that installs it (pyproject.toml), for the error
#: of a command run without it (``fiedler render`` on a core-only install).
EXTRAS = {"pyvista": "render", "vtkmodules": "render", "vtk": "render", "open3d": "open3d", "PySide6": "viewer",
          "qtpy": "viewer", "pyvistaqt": "viewer", "superqt": "viewer"}


class Terminated(BaseException):
    """SIGTERM arrived: the command stops like on Ctrl+C (temporary files removed, helpers stopped)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


class StdoutLost(OSError):
    """Writing to stdout failed (a full device, a closed file)."""


class _GuardedStdout:
    """``sys.stdout`` whose failed writes raise :class:`StdoutLost`, so they are told apart from
    the commands' own file errors."""

    def __init__(self, stream) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            raise
        except OSError as error:
            raise StdoutLost(error.errno, error.strerror) from None

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            raise
        except OSError as error:
            raise StdoutLost(error.errno, error.strerror) from None

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def _wrote_output(args: argparse.Namespace, since: float) -> bool:
    """Whether the command's ``-o`` file was written by this run."""
    output = getattr(args, "output", None)
    try:
        return bool(output) and os.path.isfile(output) and os.stat(output).st_mtime >= since - 1.0
    except OSError:
        return False


def _stdout_lost(command: str, args: argparse.Namespace, code: int, error: OSError) -> int:
    """stdout could not take the result (a full device, a closed file): say so on stderr.

    A command whose result is a file it wrote (``-o``) did its work: exit code unchanged, a note.
    A command whose result is what it prints (``info``, ``quality``) failed: exit 1.
    """
    with contextlib.suppress(OSError, ValueError, AttributeError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit's flush must not fail again
    output = getattr(args, "output", None)
    why = error.strerror or str(error)
    if code == EXIT_OK and output:
        print(f"fiedler {command}: note: stdout: the summary could not be written ({why}); "
              f"{output} was written", file=sys.stderr)
        return code
    _say_error(command, f"stdout: the result could not be written ({why})")
    return EXIT_RUNTIME


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``fiedler build: error: ...``) with exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def version() -> str:
    """The installed version of the distribution (``importlib.metadata``)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as _version

    try:
        return _version(DISTRIBUTION)
    except PackageNotFoundError:
        from fiedler import __version__

        return f"{__version__} (not installed)"


class _Version(argparse.Action):
    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"fiedler {version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = _Parser(
        prog="fiedler",
        description="Multiscale surface analysis with the Fiedler tree.",
        epilog="Exit codes: 0 success, 1 error while running (bad file, out of memory), 2 usage error. "
               "Errors are one line on stderr naming the file. -q/--quiet silences the progress bar "
               "(shown on a terminal only); --json prints one JSON object.",
    )
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true", help="no progress bar and no notes on stderr")
    for module in COMMAND_MODULES:
        module.register(sub, [common])
    return parser


def _command_parser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of one sub-command."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]
    return parser


def _say_error(command: str, text: str) -> None:
    print(f"fiedler {command}: error: {' '.join(str(text).split())}", file=sys.stderr)


def _where(error: BaseException) -> str:
    step = current_step(error)
    if step is None:
        return ""
    what, path = step
    return f"{path}: " if path else ""


def _while(error: BaseException) -> str:
    step = current_step(error)
    return f" while {step[0]}" if step else ""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code (0, 1 runtime error, 2 usage error)."""
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # reported by the sub-command's parser, so the message names the command
            _command_parser(parser, args.command).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as stop:
        return int(stop.code or 0) if not isinstance(stop.code, str) else EXIT_USAGE
    reset_steps()
    command = args.command
    set_command(command)
    with contextlib.suppress(AttributeError, ValueError):
        sys.stdout.reconfigure(errors="backslashreplace")  # a non-ASCII path on an ASCII-only stdout
    real_stdout = sys.stdout
    if sys.stdout is not None:
        sys.stdout = _GuardedStdout(sys.stdout)
    previous = None
    with contextlib.suppress(ValueError):  # only the main thread may set handlers
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    started = time.time()
    try:
        check_possible(args)
        code = int(args.func(args) or 0)
        sys.stdout.flush()
        return code
    except Terminated:
        print(f"fiedler {command}: terminated", file=sys.stderr)
        return EXIT_TERMINATED
    except UsageError as error:
        _say_error(command, f"{error} (see 'fiedler {command} --help')")
        return EXIT_USAGE
    except FiedlerError as error:
        text = str(error)
        step = current_step(error)
        if step and step[1] and step[1] not in text:  # every error names its file
            text = f"{step[1]}: {text}"
        _say_error(command, text)
        return EXIT_RUNTIME
    except BrokenPipeError:
        # the reader of stdout went away (``fiedler info t.npz | head``): stop quietly
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_RUNTIME
    except KeyboardInterrupt:
        print(f"fiedler {command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except MemoryError as error:
        _say_error(command, f"{_where(error)}out of memory{_while(error)}")
        return EXIT_RUNTIME
    except OSError as error:
        if isinstance(error, StdoutLost):
            return _stdout_lost(command, args, EXIT_OK if _wrote_output(args, started) else EXIT_RUNTIME, error)
        where = f"{error.filename}: " if getattr(error, "filename", None) else _where(error)
        _say_error(command, f"{where}{error.strerror or error}{_while(error)}")
        return EXIT_RUNTIME
    except ModuleNotFoundError as error:
        extra = EXTRAS.get((error.name or "").split(".")[0])
        if extra is None:
            raise
        _say_error(command, f"needs {error.name.split('.')[0]}, which is not installed "
                            f"(pip install 'fiedler-tree-studio[{extra}]')")
        return EXIT_RUNTIME
    except Exception as error:  # noqa: BLE001 - the promise is one line, never a traceback
        text = str(error)
        if "MALLOC" in text.upper() or "out of memory" in text.lower():
            _say_error(command, f"{_where(error)}out of memory{_while(error)}")
            return EXIT_RUNTIME
        if os.environ.get("FIEDLER_DEBUG"):
            raise
        first = text.splitlines()[0][:200] if text else ""
        _say_error(command, f"{_where(error)}failed{_while(error)}: {type(error).__name__}"
                            f"{': ' + first if first else ''} (FIEDLER_DEBUG=1 shows the traceback)")
        return EXIT_RUNTIME
    finally:
        reset_steps()
        set_command(None)
        if isinstance(sys.stdout, _GuardedStdout):
            sys.stdout = real_stdout
        if previous is not None:
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
