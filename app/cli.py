"""The ``fiedler`` command line: one sub-command per task, errors as one line on stderr.

Each group of sub-commands lives in its own module (``cmd_*.py`` beside this one) that
defines ``register(subparsers)``; every sub-command sets ``func(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from fiedler.core.errors import FiedlerError

COMMAND_MODULES = (
    "fiedler.app.cmd_tree",
    "fiedler.app.cmd_mesh",
    "fiedler.app.cmd_analysis",
    "fiedler.app.cmd_render",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command that is installed."""
    parser = argparse.ArgumentParser(
        prog="fiedler",
        description="Multiscale surface analysis with the Fiedler tree.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FiedlerError as error:
        print(f"fiedler {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fiedler {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"fiedler {args.command}: error: out of memory", file=sys.stderr)
        return 2
    except OSError as error:
        where = f"{error.filename}: " if getattr(error, "filename", None) else ""
        print(f"fiedler {args.command}: error: {where}{error.strerror or error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
