"""Conventions of the ``fiedler`` command line (issue 9): version, exit codes, progress, --json, --levels, speed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from terminal import run_on_a_terminal

from fiedler.app import cmd_common
from fiedler.app.cli import build_parser, main
from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh import shapes

COMMANDS = {"build", "labels", "info", "remesh", "decimate", "quality", "adaptive", "wavelets", "noise", "compare",
            "render"}
REPORTING = COMMANDS  # every command reports something, so every one has --json
WITH_LEVELS = {"remesh", "decimate", "adaptive", "wavelets", "compare", "render"}


def fiedler(*args, env=None, **kw):
    return subprocess.run([sys.executable, "-m", "fiedler", *map(str, args)], capture_output=True, text=True,
                          env=env, **kw)


@pytest.fixture(scope="module")
def ball(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli_conv") / "ball.off"
    save_mesh(path, *shapes.icosphere(2))
    return path


def _subparsers(parser):
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action.choices


def test_every_command_is_registered_and_none_is_skipped():
    assert set(_subparsers(build_parser())) == COMMANDS


def test_version_comes_from_the_installed_distribution():
    from importlib.metadata import version

    run = fiedler("--version")
    assert run.returncode == 0 and run.stdout.strip() == f"fiedler {version('fiedler-tree-studio')}"


def test_help_is_fast_and_imports_no_numerics():
    code = ("import sys, time; t = time.perf_counter(); from fiedler.app.cli import build_parser; build_parser(); "
            "print(time.perf_counter() - t); print(','.join(m for m in ('numpy', 'scipy', 'pyvista', 'vtkmodules') "
            "if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    seconds, heavy = run.stdout.splitlines()
    assert heavy == "" and float(seconds) < 0.3
    best = min(_timed([sys.executable, "-m", "fiedler", "--help"]) for _ in range(3))
    assert best < 0.3


def _timed(argv) -> float:
    start = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=True)
    return time.perf_counter() - start


def test_choices_copied_for_speed_match_the_core():
    from fiedler.app import cmd_analysis, cmd_render
    from fiedler.core.analysis.adaptive import METHODS
    from fiedler.core.analysis.noise import REGIONS
    from fiedler.core.tree.builder import MAX_LEVELS
    from fiedler.widgets.model.scene import COLOR_MODES

    assert cmd_analysis.METHODS == tuple(METHODS) and cmd_analysis.REGIONS == tuple(REGIONS)
    assert cmd_render.COLOR_MODES == tuple(COLOR_MODES) and cmd_common.MAX_LEVELS == MAX_LEVELS
    from fiedler.core.dual.relax import REMESH_MODES
    assert cmd_analysis.REMESH_MODES == tuple(REMESH_MODES)


def test_json_and_quiet_on_every_command_and_one_levels_default():
    commands = _subparsers(build_parser())
    for name in REPORTING:
        options = {o for a in commands[name]._actions for o in a.option_strings}
        assert {"--json", "-q", "--quiet"} <= options, name
    for name in WITH_LEVELS | {"build"}:
        text = commands[name].format_help()
        assert f"default {cmd_common.DEFAULT_LEVELS}" in " ".join(text.split()), name


@pytest.mark.parametrize("argv", [
    ["build"], ["frobnicate"], ["build", "x.obj", "-o", "t.npz", "--seed", "-5"],
    ["build", "x.obj", "-o", "t.npz", "--seed", str(2**64)], ["build", "x.obj", "-o", "t.npz", "--levels", "99"],
    ["remesh", "t.npz", "--level", "3", "--alpha", "2", "-o", "x.ply"],
    ["noise", "m.obj", "--amount", "nan", "-o", "x.obj"],
    ["compare", "a.obj", "--levels", "3"],
])
def test_usage_errors_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err


def test_runtime_errors_exit_1(tmp_path):
    run = fiedler("quality", tmp_path / "missing.obj")
    assert run.returncode == 1 and run.stderr.count("\n") == 1 and "missing.obj" in run.stderr


def test_json_is_one_line_one_object(ball, tmp_path):
    for argv in (["quality", ball, "--json"], ["noise", ball, "--amount", "0.1", "-o", tmp_path / "n.obj", "--json"]):
        run = fiedler(*argv)
        assert run.returncode == 0, run.stderr
        assert run.stdout.count("\n") == 1 and isinstance(json.loads(run.stdout), dict)


def _run_on_a_terminal(argv, cwd) -> tuple[int, str]:
    """Run with stderr on a pseudo-terminal; returns the exit code and what the terminal got."""
    return run_on_a_terminal([sys.executable, "-m", "fiedler", *argv], cwd=cwd, timeout=120)


def test_progress_bar_only_on_a_terminal_and_not_with_quiet(ball, tmp_path):
    code, text = _run_on_a_terminal(["build", ball, "--levels", 4, "-o", tmp_path / "t.npz"], tmp_path)
    assert code == 0 and "%" in text and "[" in text
    code, text = _run_on_a_terminal(["build", ball, "--levels", 4, "-o", tmp_path / "t.npz", "-q"], tmp_path)
    assert code == 0 and "%" not in text
    run = fiedler("build", ball, "--levels", 4, "-o", tmp_path / "t.npz")
    assert run.returncode == 0 and run.stderr == ""


def test_c_prints_are_kept_from_the_user(capfd):
    with cmd_common.c_output_captured():
        os.write(1, b"malloc fails for local dworkptr[]\n")
        os.write(2, b"SuperLU says no\n")
        print("python still prints", file=sys.stderr)
    out, err = capfd.readouterr()
    assert "malloc" not in out + err and "SuperLU" not in err and "python still prints" in err
