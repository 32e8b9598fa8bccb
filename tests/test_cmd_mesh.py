"""The remesh, decimate and quality sub-commands."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fiedler.app.cli import main
from fiedler.core.dual.complex import ClosedBallReport
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh import shapes
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.treefile import save_tree

KEYS = {"V", "F", "rr_mean", "rr_min", "rr_good_pct", "euler", "nonmanifold_edges", "seconds"}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mesh_cli")
    v, f = shapes.icosphere(3)
    mesh = folder / "sphere.off"
    save_mesh(mesh, v, f)
    tree = folder / "sphere.npz"
    save_tree(tree, build_tree(v, f, 7))
    return mesh, tree


def _run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_remesh_from_a_tree_file(files, tmp_path, capsys):
    _, tree = files
    out = tmp_path / "level6.ply"
    code, stdout, _ = _run(capsys, "remesh", tree, "--level", 6, "-o", out, "--json")
    assert code == 0
    result = json.loads(stdout)
    assert KEYS <= set(result)
    assert result["V"] == 64 and result["euler"] == 2 and result["nonmanifold_edges"] == 0
    assert result["closed_ball"]["ok"]
    written = load_mesh(out)
    assert len(written.vertices) == 64 and len(written.faces) == result["F"] == 124


def test_remesh_from_a_mesh_builds_the_tree(files, tmp_path, capsys):
    mesh, _ = files
    out = tmp_path / "level5.obj"
    code, stdout, _ = _run(capsys, "remesh", mesh, "--level", 5, "--alpha", 0.5, "-o", out)
    assert code == 0 and "32 vertices" in stdout
    assert len(load_mesh(out).vertices) == 32


def test_remesh_clean_reports_raw_and_cleaned(files, tmp_path, capsys):
    _, tree = files
    code, stdout, _ = _run(capsys, "remesh", tree, "--level", 7, "--clean", "-o", tmp_path / "c.off", "--json")
    result = json.loads(stdout)
    assert code == 0 and "raw" in result
    # the clean-up keeps one vertex per patch and only improves: flips and moves happened (a
    # level-7 mesh of a sphere is never already optimal) and the mean and worst triangle got better
    assert result["V"] == result["raw"]["V"] == 2 ** 7
    assert result["flips"] + result["moved"] > 0
    assert result["rr_mean"] > result["raw"]["rr_mean"]
    assert result["rr_min"] >= result["raw"]["rr_min"]
    assert result["euler"] == result["raw"]["euler"] == 2


def test_decimate(files, tmp_path, capsys):
    _, tree = files
    out = tmp_path / "dec.ply"
    code, stdout, _ = _run(capsys, "decimate", tree, "--vertices", 90, "-o", out, "--json")
    result = json.loads(stdout)
    assert code == 0 and KEYS <= set(result)
    assert result["V"] == 90 and result["euler"] == 2
    assert len(load_mesh(out).vertices) == 90


def test_quality(files, capsys):
    mesh, _ = files
    code, stdout, _ = _run(capsys, "quality", mesh, "--json")
    result = json.loads(stdout)
    v, f = shapes.icosphere(3)
    # reference computed another way: 2 r / R = 16 A^2 / (a b c (a + b + c)), A from Heron's formula
    a, b, c = (np.linalg.norm(v[f[:, i]] - v[f[:, (i + 1) % 3]], axis=1) for i in range(3))
    s = (a + b + c) / 2
    rr = 16 * s * (s - a) * (s - b) * (s - c) / (a * b * c * (a + b + c))
    assert code == 0 and KEYS <= set(result)
    assert (result["V"], result["F"], result["euler"]) == (642, 1280, 2)  # 10 * 4**3 + 2 vertices
    assert result["rr_mean"] == pytest.approx(rr.mean(), rel=1e-9)
    assert result["rr_min"] == pytest.approx(rr.min(), rel=1e-9)
    assert result["rr_good_pct"] == 100.0 * np.count_nonzero(rr >= 0.5) / len(rr)
    code, stdout, _ = _run(capsys, "quality", mesh)
    assert code == 0 and f"radius ratio mean {rr.mean():.3f}, min {rr.min():.3f}" in stdout


@pytest.mark.parametrize("args, message", [
    (("remesh", "{tree}", "--level", 12, "-o", "{tmp}/x.ply"), "deeper"),
    (("remesh", "{tree}", "--level", 3, "--alpha", 2, "-o", "{tmp}/x.ply"), "alpha"),
    (("remesh", "{tree}", "--level", 3, "-o", "{tmp}/x.xyz"), "x.xyz"),
    (("quality", "{tmp}/missing.obj"), "missing.obj"),
    (("decimate", "{tree}", "--vertices", 2, "-o", "{tmp}/x.ply"), "vertices"),
])
def test_errors_are_one_line(files, tmp_path, capsys, args, message):
    _, tree = files
    argv = [str(a).format(tree=tree, tmp=tmp_path) for a in args]
    code, stdout, stderr = _run(capsys, *argv)
    assert code != 0
    assert stderr.count("\n") == 1 and message in stderr and "Traceback" not in stderr


def test_runs_as_a_program(files, tmp_path):
    _, tree = files
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(tree), "--level", "4", "-o",
                          str(tmp_path / "p.ply"), "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["V"] == 16


def test_remesh_cleans_by_default_at_alpha_zero_only(files, tmp_path, capsys):
    _, tree = files
    code, stdout, _ = _run(capsys, "remesh", tree, "--level", 7, "-o", tmp_path / "d.off", "--json")
    result = json.loads(stdout)
    assert code == 0 and "raw" in result and result["moved"] > 0
    assert result["rr_min"] >= result["raw"]["rr_min"] and result["rr_mean"] > result["raw"]["rr_mean"]
    assert (result["V"], result["F"], result["euler"]) == (result["raw"]["V"], result["raw"]["F"], 2)
    code, stdout, _ = _run(capsys, "remesh", tree, "--level", 7, "--no-clean", "-o", tmp_path / "r.off", "--json")
    assert code == 0 and "raw" not in json.loads(stdout)
    code, stdout, _ = _run(capsys, "remesh", tree, "--level", 7, "--alpha", 0.5, "-o", tmp_path / "a.off", "--json")
    assert code == 0 and "raw" not in json.loads(stdout)


@pytest.fixture(scope="module")
def island_tree(tmp_path_factory):
    """A tree file whose last level has a violation: one triangle deep inside leaf 33 relabelled 32."""
    v, f = shapes.icosphere(4)
    tree = build_tree(v, f, 5)
    lab = np.array(tree.labels)
    in_b = lab == 33
    touches_other = np.zeros(len(tree.vertices), dtype=bool)
    touches_other[tree.faces[~in_b].ravel()] = True
    moved = np.flatnonzero(in_b & ~touches_other[tree.faces].any(axis=1))[0]
    lab[moved] = 32
    # keep the node areas those of the labels (a tree file whose areas disagree is refused)
    area = np.array(tree.node_area)
    a, b, c = tree.vertices[tree.faces[moved]]
    moved_area = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
    area[32] += moved_area
    area[33] -= moved_area
    path = tmp_path_factory.mktemp("island") / "island.npz"
    save_tree(path, dataclasses.replace(tree, labels=lab, node_area=area))
    return path


def test_remesh_repairs_sporadic_violations(island_tree, tmp_path, capsys):
    out = tmp_path / "repaired.ply"
    code, stdout, _ = _run(capsys, "remesh", island_tree, "--level", 5, "-o", out, "--json")
    result = json.loads(stdout)
    repair = result["closed_ball_repair"]
    assert code == 0 and repair["repaired"] and repair["enabled"]
    assert (repair["replaced_patches"], repair["merges"], repair["merged_nodes"]) == (2, 1, [16])
    level = repair["level_closed_ball"]
    assert not level["ok"] and level["non_disk_patches"] == 2 and level["closed_loops"] == 1
    assert repair["level_violations"] == sum(level[k] for k in ClosedBallReport.VIOLATIONS)
    assert "repaired: 2 patches merged into their parents" in repair["message"]
    assert result["closed_ball"]["ok"] and result["manifold"] and result["nonmanifold_edges"] == 0
    assert result["V"] == 2 ** 5 - 1 and result["euler"] == 2 and "raw" in result and "clean_skipped" not in result
    written = load_mesh(out)
    assert len(written.vertices) == 31 and mesh_quality(written.vertices, written.faces)["manifold"]
    code, stdout, _ = _run(capsys, "remesh", island_tree, "--level", 5, "-o", tmp_path / "r.off")
    assert code == 0 and "31 vertices" in stdout and "repaired: 2 patches merged into their parents" in stdout
    assert "closed-ball property holds" in stdout


@pytest.mark.parametrize("flag", ["--no-repair", "--strict-level"])
def test_remesh_without_repair_keeps_the_level_and_counts_its_violations(island_tree, tmp_path, capsys, flag):
    code, stdout, _ = _run(capsys, "remesh", island_tree, "--level", 5, flag, "-o", tmp_path / "s.off", "--json")
    result = json.loads(stdout)
    assert code == 0 and result["V"] == 32 and not result["closed_ball"]["ok"]
    assert result["closed_ball"]["non_disk_patches"] == 2 and "clean_skipped" in result
    assert not result["closed_ball_repair"]["repaired"] and not result["closed_ball_repair"]["enabled"]
    n = result["closed_ball_repair"]["level_violations"]
    code, stdout, _ = _run(capsys, "remesh", island_tree, "--level", 5, flag, "-o", tmp_path / "s.off")
    assert code == 0 and f"{n} closed-ball violations" in stdout and "repaired" not in stdout


def test_remesh_repair_without_clean_up(island_tree, tmp_path, capsys):
    code, stdout, _ = _run(capsys, "remesh", island_tree, "--level", 5, "--no-clean", "-o", tmp_path / "n.off",
                           "--json")
    result = json.loads(stdout)
    assert code == 0 and result["V"] == 31 and result["closed_ball"]["ok"] and "raw" not in result


def test_remesh_several_levels_in_parallel_processes(files, tmp_path):
    """``--level 4,5,6``: one file per level (-L<level> before the suffix), the same bytes as a level
    meshed alone (the processes change nothing), and per level the stage records and their seconds."""
    _, tree = files
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(tree), "--level", "4,5,6", "-o",
                          str(tmp_path / "m.ply"), "--json"], capture_output=True, text=True,
                         env={**os.environ, "FIEDLER_WORKERS": "2"})
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert report["processes"] == 3 and [r["level"] for r in report["levels"]] == [4, 5, 6]
    for r in report["levels"]:
        assert r["V"] == 2 ** r["level"] and r["euler"] == 2 and r["warnings"] == []
        assert r["output"] == str(tmp_path / f"m-L{r['level']}.ply")
        stages = [s["stage"] for s in r["steps"]]
        assert stages[0] == "choose" and "embed" in stages and stages[-1] == "improve"
        assert set(r["seconds_by_stage"]) == {"choose", "embed", "fit", "improve"}
        assert sum(s["seconds"] for s in r["steps"]) <= r["seconds"] + 1e-3
    alone = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(tree), "--level", "5", "-o",
                            str(tmp_path / "alone.ply")], capture_output=True, text=True)
    assert alone.returncode == 0, alone.stderr
    assert (tmp_path / "alone.ply").read_bytes() == (tmp_path / "m-L5.ply").read_bytes()


@pytest.fixture(scope="module")
def shallow_holed_tree(tmp_path_factory):
    """A sphere with 11 small holes (Euler -9) whose tree stops at level 6: at that deepest level
    some holes lie inside one patch, and no finer patches exist to repair from."""
    v, f = shapes.sphere_with_holes(11, 0.1, 4)
    path = tmp_path_factory.mktemp("shallow") / "holes.npz"
    save_tree(path, build_tree(v, f, 6))
    return path


def test_remesh_says_plainly_when_the_deepest_level_loses_the_topology(shallow_holed_tree, tmp_path):
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(shallow_holed_tree), "--level", "6",
                          "-o", str(tmp_path / "d.off"), "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    written = mesh_quality(*_read(tmp_path / "d.off"))
    if written["euler"] == -9 and written["manifold"]:  # the repair kept the topology: nothing to say
        assert result["warnings"] == [] and "warning" not in run.stderr
        return
    assert result["euler"] == written["euler"] != -9
    (line,) = [w for w in run.stderr.splitlines() if w.startswith("warning:")]
    assert "does not keep the input's topology" in line and "the input's -9" in line
    assert "deepest level" in line and "--levels" in line
    assert result["warnings"] and "deepest level" in result["warnings"][0]


def _read(path):
    mesh = load_mesh(path)
    return mesh.vertices, mesh.faces
