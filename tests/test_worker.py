"""The helper processes that take their share of a level's solves: same results with any number of them
(none included), or when one fails."""

import gc
import os

import numpy as np
import pytest

from fiedler.core.errors import BuildCancelled
from fiedler.core.mesh import shapes
from fiedler.core.mesh.operators import corner_cotangents
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.patches import (
    MAX_PARTS,
    PART_FACES,
    SPLIT_MIN_FACES,
    PatchSolution,
    level_fiedler,
    level_parts,
    patch_fiedler,
)
from fiedler.core.tree.worker import SolvePool, SolveWorker, WorkerFailed


def _problem():
    """A sphere cut in eight patches by octant: enough triangles to be solved in several parts."""
    v, f = shapes.icosphere(5)
    c = v[f].mean(axis=1)
    labels = 8 + (c[:, 0] > 0) * 4 + (c[:, 1] > 0) * 2 + (c[:, 2] > 0)
    assert len(f) >= SPLIT_MIN_FACES
    return v, f, labels.astype(np.int64)


def _same(a: PatchSolution, b: PatchSolution) -> bool:
    return (np.array_equal(a.labels, b.labels) and np.array_equal(a.corner_values, b.corner_values)
            and np.array_equal(a.eigenvalues, b.eigenvalues, equal_nan=True) and np.array_equal(a.ok, b.ok))


def _started_helper() -> SolveWorker:
    """A ready helper (skips where the machine gives one CPU: there no helper is right)."""
    from fiedler.core.tree.worker import usable_cpus

    if usable_cpus() < 2:  # the one case where no helper is right: it would only compete
        pytest.skip("this machine gives the process one CPU; the build uses no helper there")
    with pytest.MonkeyPatch.context() as patch:
        patch.delenv("FIEDLER_WORKERS", raising=False)  # the tests are about the helper itself
        w = SolveWorker.start()
    assert w is not None, f"no helper process started on a machine with {usable_cpus()} CPUs"
    assert w.wait_ready(60), "the helper process did not start"  # until then its start-up thread holds it
    return w


@pytest.fixture
def worker():
    w = _started_helper()
    yield w
    w.close()


def test_parts_with_and_without_the_helper_are_bit_identical(worker):
    v, f, labels = _problem()
    assert len(level_parts(np.bincount(labels)[8:])) - 1 == len(f) // PART_FACES  # 5 parts of 8 octants
    local = level_fiedler(v, f, labels, seed=5)
    helped = level_fiedler(v, f, labels, seed=5, worker=worker, vertex_token="t")
    assert worker.ready
    assert _same(local, helped)
    assert local.ok.all() and np.array_equal(local.labels, np.arange(8, 16))
    # Each octant is a quarter-sphere-like disc: the same answer as solving it alone.
    for i, k in enumerate(local.labels):
        alone = patch_fiedler(v, f[labels == k], labels[labels == k])
        assert np.isclose(local.eigenvalues[i], alone.eigenvalues[0], rtol=1e-6)
    # The helper keeps the vertices; the next request sends only the new ones.
    grown = np.concatenate([v, v[:10] * 1.01])
    assert worker.vertices_sent == {"t": len(v)}
    again = level_fiedler(grown, f, labels, seed=5, worker=worker, vertex_token="t")
    assert worker.vertices_sent == {"t": len(grown)} and _same(local, again)


def test_a_dead_helper_is_replaced_by_local_work(worker):
    v, f, labels = _problem()
    local = level_fiedler(v, f, labels, seed=2)
    worker._process.kill()
    worker._process.wait()
    assert not worker.ready
    assert _same(local, level_fiedler(v, f, labels, seed=2, worker=worker))


def test_a_helper_that_dies_mid_request_fails_cleanly(worker):
    v, f, labels = _problem()
    pending = worker.submit("patch_fiedler_parts", token="", start=0, tail=v, parts=[{"faces": f, "labels": labels}])
    worker._process.kill()
    with pytest.raises(WorkerFailed):
        pending.result()
    assert not worker.alive


def test_bad_requests_are_answered_with_an_error(worker):
    with pytest.raises(WorkerFailed, match="KeyError"):
        worker.submit("no such function").result()
    w2 = SolveWorker.start()
    assert w2.wait_ready(60)
    with pytest.raises(WorkerFailed, match="holds 0 vertices"):
        w2.submit("patch_fiedler_parts", token="x", start=5, tail=np.zeros((0, 3)), parts=[]).result()
    w2.close()


@pytest.mark.parametrize("n", [1, 2, 3])
def test_tree_is_bit_identical_for_any_number_of_helpers(monkeypatch, n):
    """FIEDLER_WORKERS=N for N = 0..3 gives the same tree, each helper taking part."""
    v, f = shapes.torus(1.0, 0.4, 200, 88)  # 35,200 triangles: 8 parts at the big levels
    assert len(level_parts(np.full(16, len(f) // 16))) - 1 == min(MAX_PARTS, len(f) // PART_FACES) == 8
    monkeypatch.setenv("FIEDLER_WORKERS", "0")
    assert SolvePool.start() is None
    serial = build_tree(v, f, 6, seed=1)
    monkeypatch.setenv("FIEDLER_WORKERS", str(n))
    pool = SolvePool.start()
    assert pool is not None and len(pool.workers) == n and pool.wait_ready(60)
    used = []
    submit = SolveWorker.submit
    monkeypatch.setattr(SolveWorker, "submit", lambda self, *a, **k: used.append(self) or submit(self, *a, **k))
    helped = build_tree(v, f, 6, seed=1, worker=pool)
    assert {id(w) for w in used} == {id(w) for w in pool.workers}, "a helper took no part"
    assert not pool.alive  # the build closes its helpers
    for name in ("labels", "vertices", "faces"):
        assert np.array_equal(getattr(helped, name), getattr(serial, name)), name
    assert np.array_equal(helped.node_eigenvalue, serial.node_eigenvalue, equal_nan=True)


def test_symbolic_tree_is_bit_identical_with_helpers(monkeypatch):
    """The symbolic cut's parts (cells of input triangles) too: FIEDLER_WORKERS=0 and 2 give one tree."""
    v, f = shapes.torus(1.0, 0.4, 200, 88)
    monkeypatch.setenv("FIEDLER_WORKERS", "0")
    serial = build_tree(v, f, 5, seed=2, cut="symbolic")
    monkeypatch.setenv("FIEDLER_WORKERS", "2")
    pool = SolvePool.start()
    assert pool is not None and pool.wait_ready(60)
    used = []
    submit = SolveWorker.submit
    monkeypatch.setattr(SolveWorker, "submit", lambda self, *a, **k: used.append(a[0]) or submit(self, *a, **k))
    helped = build_tree(v, f, 5, seed=2, worker=pool, cut="symbolic")
    assert used and set(used) == {"piece_fiedler_parts"}
    for name in ("labels", "vertices", "faces", "face_origin", "node_area"):
        assert np.array_equal(getattr(helped, name), getattr(serial, name)), name
    assert np.array_equal(helped.node_eigenvalue, serial.node_eigenvalue, equal_nan=True)


def test_parts_depend_on_the_level_alone():
    """Part bounds fall on patch boundaries near equal shares, never below SPLIT_MIN_FACES in all."""
    counts = np.array([3000, 500, 4500, 2000, 6000, 1000, 3000])
    bounds = level_parts(counts)
    assert bounds[0] == 0 and bounds[-1] == len(counts) and np.all(np.diff(bounds) > 0)
    assert len(bounds) - 1 == 5  # 20,000 triangles in parts of about 4,000
    assert np.array_equal(level_parts(np.array([SPLIT_MIN_FACES - 1])), [0, 1])
    assert np.array_equal(level_parts(np.full(10, (SPLIT_MIN_FACES - 1) // 10)), [0, 10])
    assert len(level_parts(np.full(1000, 1000))) - 1 == MAX_PARTS


def test_cotangents_given_or_not_give_the_same_answer():
    v, f, labels = _problem()
    cot = corner_cotangents(v, f)
    assert _same(level_fiedler(v, f, labels, cot), level_fiedler(v, f, labels))


def test_a_helper_dropped_without_close_is_stopped():
    w = _started_helper()
    process = w._process
    del w
    gc.collect()
    assert process.poll() is not None


def test_a_build_whose_helper_dies_half_way_gives_the_same_tree(monkeypatch, worker):
    v, f = shapes.torus(1.0, 0.4, 100, 44)
    submit = worker.submit
    calls = []

    def submit_then_die(*a, **k):
        pending = submit(*a, **k)
        calls.append(1)
        if len(calls) == 2:
            worker._process.kill()
        return pending

    monkeypatch.setattr(worker, "submit", submit_then_die)
    broken = build_tree(v, f, 7, seed=4, worker=worker)
    assert len(calls) == 2 and not worker.alive
    monkeypatch.setenv("FIEDLER_WORKERS", "0")
    local = build_tree(v, f, 7, seed=4)
    assert np.array_equal(broken.labels, local.labels)
    assert np.array_equal(broken.vertices, local.vertices)
    assert np.array_equal(broken.faces, local.faces)


def test_a_cancelled_build_stops_its_helper(worker):
    v, f = shapes.torus(1.0, 0.4, 100, 44)
    steps = []
    with pytest.raises(BuildCancelled):
        build_tree(v, f, 7, worker=worker, progress=steps.append, cancel=lambda: len(steps) > 4)
    assert not worker.alive


def test_no_helper_on_a_single_cpu(monkeypatch):
    monkeypatch.delenv("FIEDLER_WORKERS", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    assert SolveWorker.start() is None and SolvePool.start() is None


def test_one_helper_per_cpu_but_one_by_default(monkeypatch):
    from fiedler.core.tree.worker import helper_count

    monkeypatch.delenv("FIEDLER_WORKERS", raising=False)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(16)), raising=False)
    assert helper_count() == 15
    monkeypatch.setenv("FIEDLER_WORKERS", "3")
    assert helper_count() == 3
    monkeypatch.setenv("FIEDLER_WORKERS", "1000")  # a level has at most MAX_PARTS parts to share out
    assert helper_count() == MAX_PARTS - 1
    monkeypatch.setenv("FIEDLER_WORKERS", "-2")
    assert helper_count() == 0
