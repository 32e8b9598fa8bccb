"""The "Compare with mesh…" job without Qt: load, build to A's levels, compare; progress and cancel."""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import shared_mesh_path
from processes import helper_pids

from fiedler.app import compare_jobs
from fiedler.core.analysis.noise import add_noise
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.tree.builder import build_tree
from fiedler.widgets.model.comparison import build_comparison

LEVELS = 3


@pytest.fixture(scope="module")
def spot():
    mesh = load_mesh(str(shared_mesh_path("real", "spot.obj")))
    return mesh.vertices, mesh.faces


@pytest.fixture(scope="module")
def tree_a(spot):
    return build_tree(*spot, LEVELS, seed=0)


@pytest.fixture(scope="module")
def noisy_file(spot, tmp_path_factory):
    path = tmp_path_factory.mktemp("job") / "noisy.ply"
    save_mesh(str(path), add_noise(*spot, 0.3, seed=1), spot[1])
    return str(path)


def drive(gen):
    steps = []
    while True:
        try:
            steps.append(next(gen))
        except StopIteration as stop:
            return steps, stop.value


def test_job_builds_b_like_a_and_compares(tree_a, noisy_file):
    steps, out = drive(compare_jobs.compare_job(tree_a, path=noisy_file, name_a="spot"))
    assert isinstance(out, compare_jobs.CompareOutput)
    assert out.scene.tree.levels == tree_a.levels == LEVELS  # the same number of levels as A
    assert out.scene.tree.seed == tree_a.seed
    fractions = [s.fraction for s in steps]
    assert fractions == sorted(fractions) and 0.0 <= fractions[0] and fractions[-1] <= 1.0
    assert [s.stage for s in steps][0] == "load" and {"build", "compare"} <= {s.stage for s in steps}
    snapshots = [s.build.scene for s in steps if s.build is not None and s.build.scene is not None]
    assert len(snapshots) >= LEVELS - 1  # B's finished levels can be shown during the build
    # the same numbers as comparing the two trees directly (and so as `fiedler compare`)
    reference = build_comparison(tree_a, out.scene.tree, LEVELS)
    assert out.comparison.rows == reference.rows
    assert out.comparison.name_b == noisy_file and out.source == noisy_file
    assert not out.alignment.needed  # the noisy copy sits on spot


def test_job_takes_arrays_and_aligns_a_moved_copy(tree_a, spot):
    v, f = spot
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = 3.0 * v @ turn.T + 5.0
    _, out = drive(compare_jobs.compare_job(tree_a, vertices=moved, faces=f, source="moved spot", levels=2))
    assert out.alignment.needed and out.alignment.scale == pytest.approx(1 / 3)
    assert out.comparison.levels == [1, 2]
    # the trees are intrinsic: a moved, scaled copy splits the same way
    assert out.comparison.row(2)["matched"] == pytest.approx(1.0, abs=1e-6)


def test_comparison_job_of_two_built_trees(tree_a):
    steps, comp = drive(compare_jobs.comparison_job(tree_a, tree_a, 2))
    assert comp.row(2)["direct"] == pytest.approx(1.0) and steps


def test_cancel_closes_the_build_and_its_helper(spot, monkeypatch):
    monkeypatch.delenv("FIEDLER_WORKERS", raising=False)
    tree = build_tree(*spot, 1)
    v, f = spot
    before = set(helper_pids())  # helpers of other tests in this process are not this job's
    job = compare_jobs.CompareJob(tree, vertices=v, faces=f, source="copy", levels=8)
    gen = job.run()
    for step in gen:
        if step.build is not None and step.build.level >= 1:
            break
    running = set(helper_pids()) - before
    job.close()
    assert not (set(helper_pids()) - before) and (running or len(os.sched_getaffinity(0)) < 2)
    with pytest.raises(StopIteration):
        next(job._gen)  # closed: nothing more comes


def test_job_needs_a_second_mesh(tree_a):
    with pytest.raises(ValueError):
        drive(compare_jobs.compare_job(tree_a))
