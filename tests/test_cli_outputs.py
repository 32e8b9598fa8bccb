"""What the ``fiedler`` command gives back (issue 22): a progress bar that fits the terminal and covers
remesh, ``--json`` with a schema and the same keys for the same things, usage errors naming the command,
and ``fiedler labels`` with RGB and a per-input-triangle CSV; all through the installed command."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from meshcheck import binary_ply_elements, triangle_areas
from terminal import run_on_a_terminal

from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh import shapes
from fiedler.widgets.model.colors import node_colors

FIEDLER = Path(sys.executable).with_name("fiedler")
README = Path(__file__).resolve().parents[1] / "README.md"


def fiedler(*args, check=True):
    run = subprocess.run([str(FIEDLER), *map(str, args)], capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, OMP_NUM_THREADS="1"))
    if check:
        assert run.returncode == 0, run.stderr
    return run


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A small torus, its 5-level tree file, and a folder for outputs."""
    folder = tmp_path_factory.mktemp("outputs")
    mesh = folder / "ring.ply"
    save_mesh(mesh, *shapes.torus(1.0, 0.4, 40, 14))
    tree = folder / "ring.npz"
    fiedler("build", mesh, "--levels", 5, "-o", tree)
    return mesh, tree, folder


def _on_a_terminal(argv, columns: int) -> str:
    """What a terminal of ``columns`` columns shows on stderr while ``argv`` runs (exit code checked)."""
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    env["OMP_NUM_THREADS"] = "1"
    code, text = run_on_a_terminal([FIEDLER, *argv], columns, env=env)
    assert code == 0
    return text


@pytest.mark.parametrize("columns", [50, 80])
def test_progress_bar_fits_the_terminal_and_covers_remesh(files, columns):
    mesh, _, folder = files
    text = _on_a_terminal(["remesh", mesh, "--level", 5, "--levels", 5, "-o", folder / f"r{columns}.ply"], columns)
    assert "\n" not in text.replace("\r\n", "\n").strip("\n"), "the bar never scrolls a new line"
    frames = [frame for frame in text.split("\r") if frame.strip()]
    assert frames and all(len(frame) < columns for frame in frames), max(map(len, frames))
    shown = " ".join(frames)
    labels = ("tree of ring.ply", "meshing level 5", "improving the triangles")
    assert all(label[:columns - 40] in shown for label in labels), shown  # narrow terminals cut the labels
    percents = [float(p) for p in re.findall(r"(\d+\.\d)%", shown)]
    assert percents == sorted(percents) and percents[-1] >= 90.0


def test_every_json_has_the_schema_and_its_command(files):
    mesh, tree, folder = files
    runs = {
        "build": ["build", mesh, "--levels", 3, "-o", folder / "j.npz"],
        "info": ["info", tree],
        "labels": ["labels", tree, "--level", 2, "-o", folder / "j-labels.ply"],
        "quality": ["quality", mesh],
        "decimate": ["decimate", tree, "--vertices", 12, "-o", folder / "j-dec.ply"],
        "adaptive": ["adaptive", tree, "--vertices", 12, "-o", folder / "j-ad.ply"],
        "noise": ["noise", mesh, "--amount", 0.1, "-o", folder / "j-noise.ply"],
        "wavelets": ["wavelets", tree, "-o", folder / "j-w.npz"],
    }
    results = {}
    for command, argv in runs.items():
        run = fiedler(*argv, "--json")
        assert run.stdout.count("\n") == 1
        results[command] = result = json.loads(run.stdout)
        assert list(result)[:2] == ["schema", "command"] and result["schema"] == 1 and result["command"] == command
        assert result["input"] == str(argv[1]), command  # "input" is always the file the command read
    # the same things under the same keys
    built, info, labels = results["build"], results["info"], results["labels"]
    assert built["source"] == str(mesh) and info["source"] == labels["source"] == str(mesh)
    assert built["input_mesh"] == info["input_mesh"] == labels["input_mesh"] == {"V": 560, "F": 1120}
    assert info["refined"] == labels["refined"]
    for command in ("decimate", "adaptive"):
        assert results[command]["target"] == 12 and results[command]["V"] >= 4
        assert {"F", "rr_mean", "rr_min", "rr_good_pct", "euler", "output"} <= set(results[command])
    assert results["quality"]["V"] == results["noise"]["V"] == 560
    assert results["quality"]["F"] == results["noise"]["F"] == 1120


def test_every_json_key_is_documented_in_the_readme(files):
    """The README's --json table names every top-level key the commands print."""
    mesh, tree, folder = files
    text = README.read_text()
    table = text[text.index("<!-- json-keys -->"):text.index("<!-- /json-keys -->")]
    documented = set(re.findall(r"`([a-z_A-Z]+)`", table))
    exact = [fiedler("build", mesh, "--levels", 2, "-o", folder / "d.npz", "--json"), fiedler("info", tree, "--json"),
             fiedler("labels", tree, "--level", 1, "-o", folder / "d.ply", "--csv", folder / "d.csv", "--json"),
             fiedler("quality", mesh, "--json"), fiedler("noise", mesh, "--amount", 0.1, "-o", folder / "n.ply",
                                                      "--json"),
             fiedler("adaptive", tree, "--vertices", 24, "-o", folder / "a.ply", "--json"),
             fiedler("wavelets", tree, "--level", 2, "-o", folder / "w.npz", "--json")]
    for run in exact:
        result = json.loads(run.stdout)
        missing = set(result) - documented
        assert not missing, (result["command"], missing)
    # remesh and decimate add the clean-up's stage records to the documented keys
    core = {"schema", "command", "input", "output", "V", "F", "rr_mean", "rr_min", "rr_good_pct", "euler", "manifold",
            "closed_ball", "seconds", "load_seconds", "repairs", "alpha"}
    assert core <= documented
    for run in (fiedler("decimate", tree, "--vertices", 8, "-o", folder / "e.ply", "--json"),
                fiedler("remesh", tree, "--level", 3, "-o", folder / "f.ply", "--json")):
        assert core <= set(json.loads(run.stdout))


#: A whole command line of every command (tokens MESH, TREE and OUT are replaced by files).
VALID = {
    "build": ["MESH", "-o", "OUT.npz"], "labels": ["TREE", "--level", "1", "-o", "OUT.ply"], "info": ["TREE"],
    "remesh": ["TREE", "--level", "2", "-o", "OUT.ply"], "decimate": ["TREE", "--vertices", "8", "-o", "OUT.ply"],
    "quality": ["MESH"], "adaptive": ["TREE", "--vertices", "8", "-o", "OUT.ply"],
    "wavelets": ["TREE", "-o", "OUT.npz"],
    "noise": ["MESH", "--amount", "0.1", "-o", "OUT.ply"], "compare": ["MESH", "MESH"],
    "render": ["TREE", "-o", "OUT.png"],
}


@pytest.mark.parametrize("command", sorted(VALID))
@pytest.mark.parametrize("where", ["after", "before"])
def test_an_unknown_option_names_the_command(command, where, files):
    mesh, tree, folder = files
    names = {"MESH": mesh, "TREE": tree}
    argv = [str(names.get(t, folder / t.replace("OUT", "never") if t.startswith("OUT") else t)) for t in VALID[command]]
    argv = argv + ["--no-such-option"] if where == "after" else ["--no-such-option", *argv]
    run = fiedler(command, *argv, check=False)
    assert run.returncode == 2
    assert run.stderr.startswith(f"fiedler {command}: error: ") and run.stderr.count("\n") == 1, run.stderr
    assert "--no-such-option" in run.stderr and "Traceback" not in run.stderr
    assert not list(folder.glob("never*")), "nothing is written after a usage error"


def test_labels_writes_rgb_and_a_row_per_input_triangle(files):
    mesh, tree, folder = files
    ply, table = folder / "labels.ply", folder / "labels.csv"
    fiedler("labels", tree, "--level", 3, "-o", ply, "--csv", table)
    faces = binary_ply_elements(ply.read_bytes())["face"]
    patch = faces["patch"].astype(np.int64)
    rgb = np.stack([faces["red"], faces["green"], faces["blue"]], axis=1)
    assert set(np.unique(patch)) == set(range(8, 16))
    np.testing.assert_array_equal(rgb, node_colors(32)[patch])  # the viewer's patch colours
    assert len({tuple(c) for c in rgb}) == 8
    # one row per input triangle: the patch holding most of its area, computed here from the tree file's
    # refined triangles, their input triangle (face_origin) and Heron-free cross-product areas
    with np.load(tree) as data:
        origin, vertices, refined = data["face_origin"], data["vertices"], data["faces"]
        n_input = len(data["input_faces"])
    areas = triangle_areas(vertices, refined)
    best: dict[int, dict[int, float]] = {}
    for o, k, a in zip(origin.tolist(), patch.tolist(), areas.tolist(), strict=True):
        best.setdefault(o, {}).setdefault(k, 0.0)
        best[o][k] += a
    expected = [min(best[o], key=lambda k: (-best[o][k], k)) for o in range(n_input)]
    with table.open() as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["input_face", "patch"]
    assert [int(r[0]) for r in rows[1:]] == list(range(n_input))
    assert [int(r[1]) for r in rows[1:]] == expected


def test_labels_csv_must_be_a_csv(files):
    _, tree, folder = files
    run = fiedler("labels", tree, "--level", 1, "-o", folder / "x.ply", "--csv", folder / "x.txt", check=False)
    assert run.returncode == 2 and "x.txt" in run.stderr and run.stderr.startswith("fiedler labels: error:")
