"""Fiedler vectors of many patches at once.

Every level of the tree solves ``L f = lambda M f`` on each of its patches, where
``L`` and ``M`` are block diagonal (one block per patch, rows contiguous). The
smallest eigenvalue of a connected patch is 0 (constant vector); the Fiedler
vector is the eigenvector of the next one.

Two solvers share the work, chosen per block size:

- small blocks (the thousands of tiny patches of the deep levels) are padded to
  a few common sizes and solved with one batched dense ``numpy.linalg.eigh`` per
  size, on the symmetric form ``M^-1/2 L M^-1/2``;
- large blocks are solved together by inverse subspace iteration: one sparse LU
  factorisation of ``L + delta M`` for all of them, a block of start vectors
  made of the centred coordinate functions (a good guess for the first
  eigenfunctions of a surface patch) and a seeded random one, the constant
  removed M-orthogonally, and a Rayleigh-Ritz step per block, all vectorised
  over blocks. The fill-reducing ordering is chosen per block size, by
  measurement (:mod:`fiedler.core.tree.ordering`): blocks of at least
  ``METIS_MIN_ROWS`` rows are factored together in METIS's nested-dissection
  order, the others together in SuperLU's ``MMD_AT_PLUS_A`` order.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from fiedler.core.tree.ordering import metis_order, nested_dissection

#: Largest block solved densely; larger ones go to the sparse iteration.
DENSE_MAX = 192
_DENSE_SIZES = (4, 6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48, 56, 64, 80, 96, 112, 128, 160, 192, 256)
#: Up to this padded size one batched ``eigh`` is fastest; above it, LAPACK's
#: ``dsyevr`` asked for the second smallest pair only (the first is the constant), block by block:
#: 12-18 % less than asking for both (benchmarks/RESULTS.md, "tree-cuts").
_BATCH_MAX = 16
_SUBSPACE = 4
#: Blocks with at least this many rows are ordered by METIS, the others by SuperLU's
#: minimum degree (whose own cost grows too fast above it: benchmarks/RESULTS.md).
METIS_MIN_ROWS = 60000
#: ``"auto"`` (the above) or ``"geometric"`` (the earlier nested dissection, kept to compare;
#: ``FIEDLER_ORDERING=geometric`` in the environment selects it in the helper process too).
SPARSE_ORDERING = os.environ.get("FIEDLER_ORDERING", "auto")
_LU_OPTIONS = {"diag_pivot_thresh": 0.0, "options": {"SymmetricMode": True}}


@dataclass(frozen=True)
class BlockSolution:
    """Fiedler vectors of a block-diagonal problem.

    Attributes
    ----------
    vectors : (n,) float64
        The Fiedler vector of every block, on that block's rows, scaled so that
        its largest absolute value is 1.
    eigenvalues : (b,) float64
        The Fiedler eigenvalue of every block (NaN where the solve failed).
    ok : (b,) bool
        Whether the block's vector is usable (finite, converged or close).
    iterations : int
        Sparse iterations done (0 when every block was dense).
    """

    vectors: np.ndarray
    eigenvalues: np.ndarray
    ok: np.ndarray
    iterations: int


def block_fiedler(L: sp.spmatrix, mass: np.ndarray, ptr: np.ndarray, points: np.ndarray, seed: int = 0,
                  dense_max: int = DENSE_MAX, tol: float = 1e-5, max_iter: int = 60) -> BlockSolution:
    """Fiedler vector of every diagonal block of ``L f = lambda diag(mass) f``.

    Parameters
    ----------
    L : (n, n) scipy.sparse matrix of float64
        Block-diagonal Laplacian (rows summing to zero); block ``b`` holds rows
        ``ptr[b]:ptr[b+1]``.
    mass, ptr, points, seed, dense_max, tol, max_iter
        As in :func:`edge_fiedler`.

    Returns
    -------
    BlockSolution
    """
    upper = sp.triu(sp.coo_matrix(L), k=1)
    return edge_fiedler(upper.row.astype(np.int64), upper.col.astype(np.int64), -upper.data, mass, ptr, points,
                        seed=seed, dense_max=dense_max, tol=tol, max_iter=max_iter)


def edge_fiedler(rows: np.ndarray, cols: np.ndarray, weights: np.ndarray, mass: np.ndarray, ptr: np.ndarray,
                 points: np.ndarray, seed: int | tuple[int, ...] = 0, dense_max: int = DENSE_MAX,
                 tol: float = 1e-5, max_iter: int = 60) -> BlockSolution:
    """Fiedler vector of every block of the Laplacian ``sum_e w_e (x_r - x_c)^2``.

    Parameters
    ----------
    rows, cols : (e,) int64
        The two rows joined by every edge term (an edge may repeat; terms add up).
        Both ends of an edge must lie in the same block.
    weights : (e,) float64
        Weight of every edge term.
    mass : (n,) float64
        Lumped mass of every row, all positive.
    ptr : (b + 1,) int64
        Row offsets of the blocks, increasing, ``ptr[0] == 0``, ``ptr[-1] == n``.
    points : (n, 3) float64
        Position of the vertex of every row (used for the start vectors).
    seed : int or tuple of int
        Seed of the random start vector (anything ``numpy.random.default_rng`` takes).
    dense_max : int
        Blocks with at most this many rows are solved densely.
    tol : float
        Relative residual at which a sparse block counts as converged.
    max_iter : int
        Bound on the sparse iterations.

    Returns
    -------
    BlockSolution
    """
    ptr = np.asarray(ptr, dtype=np.int64)
    n_blocks = len(ptr) - 1
    sizes = np.diff(ptr)
    block_of_row = np.repeat(np.arange(n_blocks), sizes)
    vectors = np.zeros(len(mass))
    eigenvalues = np.full(n_blocks, np.nan)
    iterations = 0

    dense = (sizes <= min(dense_max, _DENSE_SIZES[-1])) & (sizes >= 2)
    edge_block = block_of_row[rows]
    if dense.any():
        keep = dense[edge_block]
        _solve_dense(rows[keep], cols[keep], weights[keep], mass, ptr, sizes, block_of_row,
                     np.flatnonzero(dense), vectors, eigenvalues)
    big = np.flatnonzero(~dense & (sizes >= 2))
    if big.size:
        keep = ~dense[edge_block]
        iterations = _solve_sparse(rows[keep], cols[keep], weights[keep], mass, ptr, sizes, big, points, seed,
                                   tol, max_iter, vectors, eigenvalues)

    # Canonical scale: largest absolute value 1 per block.
    nonempty = sizes > 0
    peak = np.zeros(n_blocks)
    peak[nonempty] = np.maximum.reduceat(np.abs(vectors), ptr[:-1][nonempty])
    good = np.isfinite(eigenvalues) & (peak > 0)
    scale = np.where(good, peak, 1.0)
    vectors = vectors / scale[block_of_row]
    vectors[~good[block_of_row]] = 0.0
    return BlockSolution(vectors=vectors, eigenvalues=eigenvalues, ok=good, iterations=iterations)


def _solve_dense(r: np.ndarray, c: np.ndarray, w: np.ndarray, mass: np.ndarray, ptr: np.ndarray, sizes: np.ndarray,
                 block_of_row: np.ndarray, blocks: np.ndarray, vectors: np.ndarray,
                 eigenvalues: np.ndarray) -> None:
    """Dense solves of the blocks ``blocks``, grouped by padded size."""
    bucket_sizes = np.array(_DENSE_SIZES)
    bucket = np.searchsorted(bucket_sizes, sizes[blocks])
    scale = 1.0 / np.sqrt(mass)
    entry_block = block_of_row[r]
    # The edges of every bucket, in their own order, from one stable (radix) sort.
    bucket_of_block = np.full(len(sizes), -1, dtype=np.int8)
    bucket_of_block[blocks] = bucket
    entry_bucket = bucket_of_block[entry_block]
    by_bucket = np.argsort(entry_bucket, kind="stable")
    edge_ptr = np.searchsorted(entry_bucket[by_bucket], np.arange(len(bucket_sizes) + 1))
    slot_of_block = np.full(len(sizes), -1, dtype=np.int64)
    for bi in np.unique(bucket):
        s = int(bucket_sizes[bi])
        members = blocks[bucket == bi]
        slot_of_block[members] = np.arange(len(members))
        e = by_bucket[edge_ptr[bi]:edge_ptr[bi + 1]]
        re, ce, eb = r[e], c[e], entry_block[e]
        base = ptr[eb]
        lr = re - base
        lc = ce - base
        sk = slot_of_block[eb] * (s * s)
        ww = w[e]
        sr, sc = scale[re], scale[ce]
        off = -ww * sr * sc
        flat = np.concatenate([sk + lr * s + lc, sk + lc * s + lr, sk + lr * (s + 1), sk + lc * (s + 1)])
        val = np.concatenate([off, off, ww * sr ** 2, ww * sc ** 2])
        A = np.bincount(flat, weights=val, minlength=len(members) * s * s).reshape(len(members), s, s)
        rows = ptr[members][:, None] + np.arange(s)[None, :]
        pad = np.arange(s)[None, :] >= sizes[members][:, None]
        valid = ~pad
        if s <= _BATCH_MAX:
            # Padding rows get a diagonal above every real eigenvalue (Gershgorin bound).
            bound = 2.0 * np.abs(A).sum(axis=2).max() + 1.0
            A[:, np.arange(s), np.arange(s)] += np.where(pad, bound, 0.0)
            lam, U = np.linalg.eigh(A)
            eigenvalues[members] = lam[:, 1]
            vectors[rows[valid]] = U[:, :, 1][valid] * scale[rows[valid]]
            continue
        second = np.zeros((len(members), s))
        for i, n in enumerate(sizes[members]):
            lam, z, _, _, info = lapack.dsyevr(A[i, :n, :n], compute_v=1, range="I", il=2, iu=2, lower=1,
                                               overwrite_a=1)
            if info == 0:
                eigenvalues[members[i]] = lam[0]
                second[i, :n] = z[:, 0]
        vectors[rows[valid]] = second[valid] * scale[rows[valid]]


def _solve_sparse(r: np.ndarray, c: np.ndarray, w: np.ndarray, mass: np.ndarray, ptr: np.ndarray,
                  sizes: np.ndarray, blocks: np.ndarray, points: np.ndarray, seed: int | tuple[int, ...], tol: float,
                  max_iter: int,
                  vectors: np.ndarray, eigenvalues: np.ndarray) -> int:
    """Inverse subspace iteration on the union of the large blocks; returns the iteration count."""
    in_big = np.zeros(len(sizes), dtype=bool)
    in_big[blocks] = True
    rows = np.flatnonzero(np.repeat(in_big, sizes))
    compact = np.full(len(mass), -1, dtype=np.int64)
    compact[rows] = np.arange(len(rows))
    nb = len(blocks)
    blk = np.repeat(np.arange(nb), sizes[blocks])
    n = len(rows)
    if SPARSE_ORDERING == "geometric":
        perm = nested_dissection(compact[r], compact[c], points[rows], blk)
        groups = [(0, n, "NATURAL")]
    else:
        perm, groups = _order(compact[r], compact[c], blk, sizes[blocks], n)
    rows, blk = rows[perm], blk[perm]
    compact[rows] = np.arange(n)
    rr, cc = compact[r], compact[c]
    diag = np.bincount(rr, weights=w, minlength=n) + np.bincount(cc, weights=w, minlength=n)
    A = sp.csc_matrix((np.concatenate([-w, -w, diag]),
                       (np.concatenate([rr, cc, np.arange(n)]), np.concatenate([cc, rr, np.arange(n)]))),
                      shape=(n, n))
    m = mass[rows]
    block_area = np.bincount(blk, weights=m, minlength=nb)
    # A tiny positive shift makes the matrix definite without moving the spectrum much.
    delta = 1e-8 * np.bincount(blk, weights=diag, minlength=nb) / block_area
    K = (A + sp.diags(delta[blk] * m)).tocsc()
    lu = _GroupedLU(K, groups)

    rng = np.random.default_rng(seed)
    p = points[rows]
    S = _Blocks(blk, nb)
    X = np.concatenate([p - S.mean(p, m), rng.standard_normal((n, _SUBSPACE - 3))], axis=1)
    theta = np.full(nb, np.inf)
    done = np.zeros(nb, dtype=bool)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        X = lu.solve(m[:, None] * X)
        X -= S.mean(X, m)
        X, theta, residual = _rayleigh_ritz(A, X, m, S)
        done = residual < tol
        if done.all():
            break
    eigenvalues[blocks] = theta
    vectors[rows] = X[:, 0]
    return it


def _order(r: np.ndarray, c: np.ndarray, blk: np.ndarray, block_sizes: np.ndarray, n: int
           ) -> tuple[np.ndarray, list[tuple[int, int, str]]]:
    """Rows of the blocks of at least ``METIS_MIN_ROWS`` first, in METIS order, then the others.

    Returns the permutation and the row ranges to factor on their own, each with
    SuperLU's ``permc_spec`` for it.
    """
    huge = (block_sizes >= METIS_MIN_ROWS)[blk]
    if not huge.any():
        return np.arange(n), [(0, n, "MMD_AT_PLUS_A")]
    hrows = np.flatnonzero(huge)
    local = np.full(n, -1, dtype=np.int64)
    local[hrows] = np.arange(len(hrows))
    e = huge[r]
    perm = np.concatenate([hrows[metis_order(local[r[e]], local[c[e]], len(hrows))], np.flatnonzero(~huge)])
    nh = len(hrows)
    groups = [(0, nh, "NATURAL")] + ([(nh, n, "MMD_AT_PLUS_A")] if nh < n else [])
    return perm, groups


class _GroupedLU:
    """Sparse LU factors of independent diagonal ranges of one matrix, each in its own ordering."""

    def __init__(self, K: sp.csc_matrix, groups: list[tuple[int, int, str]]) -> None:
        n = K.shape[0]
        self.parts = [(a, b, spla.splu(K if (a, b) == (0, n) else K[a:b, a:b].tocsc(), permc_spec=spec,
                                       **_LU_OPTIONS)) for a, b, spec in groups]

    def solve(self, X: np.ndarray) -> np.ndarray:
        if len(self.parts) == 1:
            return self.parts[0][2].solve(X)
        out = np.empty_like(X)
        for a, b, lu in self.parts:
            out[a:b] = lu.solve(np.ascontiguousarray(X[a:b]))
        return out


class _Blocks:
    """Sums over the blocks of the sparse solve's rows: per-block slices and BLAS when the blocks'
    rows are contiguous and few (the common case: 1-60 blocks per part), one sparse product otherwise.

    Parameters
    ----------
    blk : (n,) int64
        Block of every row, 0 .. nb - 1.
    nb : int
        Number of blocks.
    """

    #: Up to this many contiguous blocks the sums loop over slices; above, one vectorised pass.
    LOOP_MAX = 64

    def __init__(self, blk: np.ndarray, nb: int) -> None:
        self.blk = blk
        self.nb = nb
        n = len(blk)
        contiguous = n == 0 or bool(np.all(blk[1:] >= blk[:-1]))
        self.ptr = np.searchsorted(blk, np.arange(nb + 1)) if contiguous else None
        self.loop = contiguous and nb <= self.LOOP_MAX
        self.S = None if contiguous else sp.csr_matrix((np.ones(n), (blk, np.arange(n))), shape=(nb, n))

    def sum(self, Z: np.ndarray) -> np.ndarray:
        """Per-block sums of the rows of ``Z`` ((n,) or (n, c)), shape (nb,) or (nb, c)."""
        if self.S is not None:
            return self.S @ Z
        return np.add.reduceat(Z, self.ptr[:-1], axis=0)

    def mean(self, X: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Mass-weighted mean of every column over its block, broadcast back to the rows, shape (n, k)."""
        return (self.sum(m[:, None] * X) / self.sum(m)[:, None])[self.blk]

    def gram(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Per-block ``X_b^T Y_b``, shape (nb, k, k)."""
        k = X.shape[1]
        if self.loop:
            p = self.ptr
            return np.stack([X[p[b]:p[b + 1]].T @ Y[p[b]:p[b + 1]] for b in range(self.nb)])
        return self.sum((X[:, :, None] * Y[:, None, :]).reshape(len(X), k * k)).reshape(-1, k, k)

    def combine(self, X: np.ndarray, C: np.ndarray) -> np.ndarray:
        """Every block's rows of ``X`` (n, k) times its own ``C[b]`` (nb, k, j), shape (n, j)."""
        if self.loop:
            p = self.ptr
            return np.concatenate([X[p[b]:p[b + 1]] @ C[b] for b in range(self.nb)])
        return np.einsum("ij,ijk->ik", X, C[self.blk])


def _rayleigh_ritz(A: sp.csc_matrix, X: np.ndarray, m: np.ndarray, S: _Blocks
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ritz vectors (M-orthonormal, ascending) of every block's subspace.

    Returns the new basis (n, k), the smallest Ritz value per block and the
    relative residual of its Ritz vector.
    """
    k = X.shape[1]
    AX = A @ X
    GM = S.gram(X, m[:, None] * X)
    GA = S.gram(X, AX)
    GM = 0.5 * (GM + GM.transpose(0, 2, 1))
    GA = 0.5 * (GA + GA.transpose(0, 2, 1))
    # M-orthonormalise through an eigen-decomposition of the Gram matrix (robust to rank loss).
    s, Q = np.linalg.eigh(GM)
    floor = 1e-14 * s[:, -1:]
    inv_sqrt = np.where(s > floor, 1.0 / np.sqrt(np.maximum(s, floor)), 0.0)
    T = Q * inv_sqrt[:, None, :]
    H = np.einsum("bji,bjk,bkl->bil", T, GA, T)
    H[:, np.arange(k), np.arange(k)] += np.where(inv_sqrt == 0, 1e300, 0.0)
    w, Z = np.linalg.eigh(H)
    C = T @ Z
    Xn = S.combine(X, C)
    AXn = S.combine(AX, C)
    theta = w[:, 0]
    r = AXn[:, 0] - theta[S.blk] * m * Xn[:, 0]
    rnorm = np.sqrt(S.sum(r * r / m))
    scale = np.sqrt(S.sum(AXn[:, 0] ** 2 / m))
    residual = rnorm / np.where(scale > 0, scale, 1.0)
    return Xn, theta, residual
