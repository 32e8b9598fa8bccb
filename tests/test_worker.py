"""The helper process that takes half of a level's solves: same results with it, without it, or when it fails."""

import numpy as np
import pytest
import scipy.sparse as sp

from fiedler.core import shapes
from fiedler.core.builder import build_tree
from fiedler.core.eigen import SPLIT_MIN_ROWS, BlockSolution, edge_fiedler, halved_fiedler
from fiedler.core.operators import laplacian
from fiedler.core.worker import SolveWorker, WorkerFailed


def _problem():
    """Blocks of mixed sizes (dense and sparse paths), at least SPLIT_MIN_ROWS rows in all."""
    parts = [shapes.rectangle(2.0, 1.0, 70, 35), shapes.icosphere(4), shapes.rectangle(1.0, 1.0, 5, 5),
             shapes.ellipsoid(2.0, 1.0, 0.8, 3), shapes.rectangle(3.0, 1.0, 12, 4)]
    rows, cols, weights, mass, points, ptr = [], [], [], [], [], [0]
    for v, f in parts:
        L, m = laplacian(v, f)
        upper = sp.triu(sp.coo_matrix(L), k=1)
        rows.append(upper.row + ptr[-1]), cols.append(upper.col + ptr[-1]), weights.append(-upper.data)
        mass.append(m), points.append(v), ptr.append(ptr[-1] + len(v))
    cat = np.concatenate
    args = (cat(rows).astype(np.int64), cat(cols).astype(np.int64), cat(weights), cat(mass), np.array(ptr),
            cat(points))
    assert len(args[3]) >= SPLIT_MIN_ROWS
    return args, parts


def _same(a: BlockSolution, b: BlockSolution) -> bool:
    return (np.array_equal(a.vectors, b.vectors) and np.array_equal(a.eigenvalues, b.eigenvalues, equal_nan=True)
            and np.array_equal(a.ok, b.ok))


@pytest.fixture
def worker():
    w = SolveWorker.start()
    if w is None:
        pytest.skip("helper processes are disabled here (FIEDLER_WORKERS=0)")
    assert w.wait_ready(60), "the helper process did not start"
    yield w
    w.close()


def test_halves_with_and_without_the_helper_are_bit_identical(worker):
    args, parts = _problem()
    local = halved_fiedler(*args, seed=5)
    helped = halved_fiedler(*args, seed=5, worker=worker)
    assert worker.ready
    assert _same(local, helped)
    assert local.ok.all()
    # Each block's answer is its own Fiedler pair.
    for i, (v, f) in enumerate(parts):
        L, m = laplacian(v, f)
        upper = sp.triu(sp.coo_matrix(L), k=1)
        alone = edge_fiedler(upper.row.astype(np.int64), upper.col.astype(np.int64), -upper.data, m,
                             np.array([0, len(v)]), v)
        assert np.isclose(local.eigenvalues[i], alone.eigenvalues[0], rtol=1e-6)


def test_a_dead_helper_is_replaced_by_local_work(worker):
    args, _ = _problem()
    local = halved_fiedler(*args, seed=2)
    worker._process.kill()
    worker._process.wait()
    assert not worker.alive
    assert _same(local, halved_fiedler(*args, seed=2, worker=worker))


def test_a_helper_that_dies_mid_request_fails_cleanly(worker):
    args, _ = _problem()
    pending = worker.submit("edge_fiedler", rows=args[0], cols=args[1], weights=args[2], mass=args[3], ptr=args[4],
                            points=args[5])
    worker._process.kill()
    with pytest.raises(WorkerFailed):
        pending.result()
    assert not worker.alive


def test_an_unknown_request_is_answered_with_an_error(worker):
    with pytest.raises(WorkerFailed, match="KeyError"):
        worker.submit("no such function").result()


def test_tree_is_the_same_with_and_without_the_helper(monkeypatch):
    v, f = shapes.torus(1.0, 0.4, 90, 40)
    assert len(v) >= SPLIT_MIN_ROWS // 2
    with_helper = build_tree(v, f, 7, seed=1)
    monkeypatch.setenv("FIEDLER_WORKERS", "0")
    assert SolveWorker.start() is None
    without = build_tree(v, f, 7, seed=1)
    assert np.array_equal(with_helper.labels, without.labels)
    assert np.array_equal(with_helper.vertices, without.vertices)
    assert np.array_equal(with_helper.node_eigenvalue, without.node_eigenvalue, equal_nan=True)
