"""Analytic eigenpairs: sphere, rectangle, and agreement of the dense and sparse solvers."""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fiedler.core.mesh import shapes
from fiedler.core.mesh.operators import laplacian
from fiedler.core.tree.eigen import block_fiedler


def _solve(v, f, **kw):
    L, mass = laplacian(v, f)
    return block_fiedler(L, mass, np.array([0, len(v)]), v, **kw)


def test_unit_sphere_first_eigenvalue_is_two_with_multiplicity_three():
    v, f = shapes.icosphere(4)
    L, mass = laplacian(v, f)
    w = np.sort(spla.eigsh(L, k=5, M=sp.diags(mass), sigma=-0.1, which="LM", return_eigenvectors=False))
    assert abs(w[0]) < 1e-8
    # the cotangent Laplacian converges like h^4 on the icosphere (errors 4.6e-5, 4.1e-6, 3.2e-7 at
    # subdivisions 2, 3, 4): 1e-6 is that discretisation error at 4 with a factor 3 of margin
    assert np.allclose(w[1:4], 2.0, rtol=1e-6, atol=0)
    assert w[4] > 5.0  # next one is 6 (l = 2)
    sol = _solve(v, f)
    assert np.isclose(sol.eigenvalues[0], 2.0, rtol=1e-6, atol=0)  # the solver finds the same value


def test_rectangle_fiedler_vector_is_cosine_along_long_side():
    a, b = 2.0, 1.0
    v, f = shapes.rectangle(a, b, 60, 30)
    sol = _solve(v, f)
    # On this grid the cotangent Laplacian is the 5-point stencil, whose mode cos(k x) has the
    # relative eigenvalue error (k h)^2 / 12 and is exact at the grid points; the lumped corners
    # (a sixth and a third of a cell, not a quarter each) perturb both at the same order: bound
    # (k h)^2 / 6 (measured 2.7e-4 and 2.3e-4 against 4.6e-4; the old bounds were 0.01 and 0.02).
    k, h = np.pi / a, a / 60
    assert np.isclose(sol.eigenvalues[0], k ** 2, rtol=(k * h) ** 2 / 6, atol=0)
    expected = np.cos(k * v[:, 0])
    got = sol.vectors * np.sign(sol.vectors @ expected)
    assert np.abs(got - expected).max() < (k * h) ** 2 / 6


def test_dense_and_sparse_paths_agree():
    v, f = shapes.rectangle(1.5, 1.0, 9, 6)  # 70 vertices
    dense = _solve(v, f, dense_max=128)
    sparse = _solve(v, f, dense_max=8)
    assert dense.iterations == 0 and sparse.iterations > 0
    assert np.isclose(dense.eigenvalues[0], sparse.eigenvalues[0], rtol=1e-8)
    s = np.sign(dense.vectors @ sparse.vectors)
    assert np.abs(dense.vectors - s * sparse.vectors).max() < 1e-5


def test_blocks_are_solved_independently():
    parts = [shapes.rectangle(2.0, 1.0, 8, 4), shapes.rectangle(3.0, 1.0, 40, 12), shapes.icosphere(2)]
    Ls, masses, points, ptr = [], [], [], [0]
    for v, f in parts:
        L, m = laplacian(v, f)
        Ls.append(L), masses.append(m), points.append(v), ptr.append(ptr[-1] + len(v))
    sol = block_fiedler(sp.block_diag(Ls).tocsr(), np.concatenate(masses), np.array(ptr), np.concatenate(points))
    for i, (v, f) in enumerate(parts):
        alone = _solve(v, f)
        assert np.isclose(sol.eigenvalues[i], alone.eigenvalues[0], rtol=1e-8)
    assert sol.ok.all()


def test_same_seed_same_vectors():
    v, f = shapes.ellipsoid(2.0, 1.0, 0.8, 3)
    a, b = _solve(v, f, seed=3, dense_max=8), _solve(v, f, seed=3, dense_max=8)
    assert np.array_equal(a.vectors, b.vectors)


def test_orderings_agree_and_blocks_split_between_metis_and_mmd(monkeypatch):
    from fiedler.core.tree import eigen

    parts = [shapes.rectangle(2.0, 1.0, 40, 20), shapes.rectangle(3.0, 1.0, 30, 10)]  # 861 and 341 rows
    Ls, masses, points, ptr = [], [], [], [0]
    for v, f in parts:
        L, m = laplacian(v, f)
        Ls.append(L), masses.append(m), points.append(v), ptr.append(ptr[-1] + len(v))
    args = (sp.block_diag(Ls).tocsr(), np.concatenate(masses), np.array(ptr), np.concatenate(points))
    results = []
    # Geometric only; MMD only; the large block by METIS and the small one by MMD, factored apart.
    for ordering, metis_min in (("geometric", 60000), ("auto", 60000), ("auto", 500)):
        monkeypatch.setattr(eigen, "SPARSE_ORDERING", ordering)
        monkeypatch.setattr(eigen, "METIS_MIN_ROWS", metis_min)
        results.append(block_fiedler(*args, dense_max=8, tol=1e-9, max_iter=200))
    for sol in results:
        assert sol.ok.all()
        assert np.allclose(sol.eigenvalues, [(np.pi / 2.0) ** 2, (np.pi / 3.0) ** 2], rtol=0.01)
        assert np.allclose(sol.eigenvalues, results[0].eigenvalues, rtol=1e-8)
        s = np.sign(np.repeat([sol.vectors[: ptr[1]] @ results[0].vectors[: ptr[1]],
                               sol.vectors[ptr[1]:] @ results[0].vectors[ptr[1]:]], np.diff(ptr)))
        assert np.abs(sol.vectors - s * results[0].vectors).max() < 1e-5


def test_sparse_block_sums_by_slices_by_reduceat_and_by_sparse_product_give_the_dense_eigenpairs(monkeypatch):
    """The sparse iteration's per-block sums (slices, one reduceat pass, or a sparse product when
    an ordering interleaves the blocks' rows) all give each block's Fiedler pair as dense eigh does."""
    import scipy.linalg as sla

    from fiedler.core.tree import eigen

    parts = [shapes.rectangle(2.0, 1.0, 24, 12), shapes.rectangle(3.0, 1.0, 30, 10), shapes.ellipsoid(1.5, 1.0, 0.7, 2)]
    Ls, masses, points, ptr = [], [], [], [0]
    oracle = []
    for v, f in parts:
        L, m = laplacian(v, f)
        Ls.append(L), masses.append(m), points.append(v), ptr.append(ptr[-1] + len(v))
        w, U = sla.eigh(L.toarray(), np.diag(m), subset_by_index=[1, 1])
        oracle.append((w[0], U[:, 0]))
    args = (sp.block_diag(Ls).tocsr(), np.concatenate(masses), np.array(ptr), np.concatenate(points))
    seen = []
    real_init = eigen._Blocks.__init__

    def spy(self, blk, nb):
        real_init(self, blk, nb)
        seen.append("slices" if self.loop else "reduceat" if self.S is None else "sparse product")

    monkeypatch.setattr(eigen._Blocks, "__init__", spy)
    for loop_max, metis_min in ((64, 60000), (0, 60000), (64, 100)):
        monkeypatch.setattr(eigen._Blocks, "LOOP_MAX", loop_max)
        monkeypatch.setattr(eigen, "METIS_MIN_ROWS", metis_min)
        sol = block_fiedler(*args, dense_max=8, tol=1e-10, max_iter=300)
        assert sol.ok.all()
        for b, (lam, u) in enumerate(oracle):
            assert np.isclose(sol.eigenvalues[b], lam, rtol=1e-8)
            x = sol.vectors[ptr[b]:ptr[b + 1]]
            x = x / np.abs(x).max()
            u = u / np.abs(u).max() * np.sign(u @ x)
            assert np.abs(x - u).max() < 1e-4
    assert seen == ["slices", "reduceat", "sparse product"]
