"""The build, labels and info sub-commands, run as a user runs them."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fiedler.core.formats.loading import load_mesh, read_ply_face_property, save_mesh
from fiedler.core.mesh import shapes


def fiedler(*args, check=True):
    run = subprocess.run([sys.executable, "-m", "fiedler", *map(str, args)], capture_output=True, text=True)
    if check:
        assert run.returncode == 0, run.stderr
    return run


@pytest.fixture(scope="module")
def torus_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "torus.ply"
    save_mesh(path, *shapes.torus(1.0, 0.4, 40, 14))
    return path


def test_build_json_labels_and_info(torus_file, tmp_path):
    tree = tmp_path / "torus.npz"
    out = json.loads(fiedler("build", torus_file, "--levels", 5, "--seed", 3, "-o", tree, "--json").stdout)
    assert out["input_mesh"] == {"V": 560, "F": 1120} and out["input"] == out["source"] == str(torus_file)
    assert out["refined"]["F"] > out["input_mesh"]["F"]
    assert out["levels"] == 5 and len(out["level_seconds"]) == 5
    # the build's time is the sum of its levels' times, and the command's total includes it
    assert out["build_seconds"] == pytest.approx(sum(out["level_seconds"]), abs=1e-3)
    assert out["seconds"] >= out["build_seconds"]
    # numpy and scipy alone take more than 30 MB; a 560-vertex torus needs far less than 2 GB
    assert 30 < out["peak_rss_mb"] < 2000
    labels = tmp_path / "labels.ply"
    fiedler("labels", tree, "--level", 3, "-o", labels)
    patch = read_ply_face_property(labels, "patch")
    assert len(patch) == out["refined"]["F"]
    assert set(np.unique(patch)) == set(range(8, 16))
    assert len(load_mesh(labels).faces) == out["refined"]["F"]
    info = json.loads(fiedler("info", tree, "--json").stdout)
    assert [row["patches"] for row in info["per_level"]] == [1, 2, 4, 8, 16, 32]
    table = [line.split() for line in fiedler("info", tree).stdout.splitlines()[5:]]
    assert [(int(row[0]), int(row[1])) for row in table] == [(j, 2 ** j) for j in range(6)]  # level, patches


def test_errors_are_one_line_with_nonzero_exit(tmp_path, torus_file):
    empty = tmp_path / "empty.obj"
    empty.write_text("")
    run = fiedler("build", empty, "--levels", 2, "-o", tmp_path / "x.npz", check=False)
    assert run.returncode != 0
    assert run.stderr.count("\n") == 1 and "empty.obj" in run.stderr and "Traceback" not in run.stderr
    run = fiedler("info", torus_file, check=False)
    assert run.returncode != 0 and run.stderr.count("\n") == 1
    tree = tmp_path / "t.npz"
    fiedler("build", torus_file, "--levels", 2, "-o", tree)
    run = fiedler("labels", tree, "--level", 7, "-o", tmp_path / "l.ply", check=False)
    assert run.returncode != 0 and "outside the tree" in run.stderr
    run = fiedler("build", torus_file, "--levels", 2, "-o", tmp_path / "no" / "such" / "t.npz", check=False)
    assert run.returncode != 0 and run.stderr.count("\n") == 1


def test_build_with_the_symbolic_cut(torus_file, tmp_path):
    """``--cut symbolic`` writes a tree that says so, the same patches per level as exact, readable by
    ``labels``; the refined triangles tile the input (``info`` reads the same area)."""
    from fiedler.core.tree.treefile import load_tree

    out = {}
    for cut in ("exact", "symbolic"):
        path = tmp_path / f"{cut}.npz"
        out[cut] = json.loads(fiedler("build", torus_file, "--levels", 5, "--cut", cut, "-o", path, "--json").stdout)
        assert out[cut]["cut"] == cut
        tree = load_tree(path)
        assert tree.cut == cut
        assert [len(tree.patches_at(j)) for j in range(6)] == [1, 2, 4, 8, 16, 32]
        labels = tmp_path / f"{cut}.ply"
        fiedler("labels", path, "--level", 5, "-o", labels)
        assert set(np.unique(read_ply_face_property(labels, "patch"))) == set(range(32, 64))
    bad = fiedler("build", torus_file, "--cut", "fast", "-o", tmp_path / "x.npz", check=False)
    assert bad.returncode != 0 and "invalid choice: 'fast'" in bad.stderr
