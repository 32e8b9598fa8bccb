"""Fill-reducing orderings for the sparse factorisations of the tree build.

Measured on the matrices of every level of rocker-arm, armadillo and igea
(``benchmarks/RESULTS.md``, "Fill-reducing ordering"): SuperLU's own
``MMD_AT_PLUS_A`` with ``SymmetricMode`` leaves about half the fill of the
geometric nested dissection below and is the fastest in all (ordering, factor
and solves) for blocks up to some 60K rows; above that its ordering time grows
much faster than the factor, and METIS's nested dissection (``pymetis``) wins
(igea's root, 134K rows: 1.8 s against 2.4 s geometric and 6.2 s MMD). The
geometric nested dissection is kept as a reference (and where ``pymetis`` is
missing): every part is cut at the median of its longest spread axis, the
vertices of one side that touch the other form the separator, and separators are
numbered after the two halves they separate (post order). All blocks of a level
are dissected together, one vectorised pass per depth.
"""

from __future__ import annotations

import numpy as np


def nested_dissection(rows: np.ndarray, cols: np.ndarray, points: np.ndarray, block: np.ndarray,
                      leaf: int = 64) -> np.ndarray:
    """Permutation of the rows that keeps blocks contiguous and dissects each one.

    Parameters
    ----------
    rows, cols : (e,) int64
        The two ends of every edge of the matrix graph (both in the same block).
    points : (n, 3) float64
        Position of every row.
    block : (n,) int64
        Block of every row, non-decreasing.
    leaf : int
        Parts of at most this many rows are not dissected further.

    Returns
    -------
    (n,) int64
        ``perm`` such that ``A[perm][:, perm]`` is the reordered matrix.
    """
    n = len(points)
    node = np.ones(n, dtype=np.int64)  # heap label of the part (or separator) holding each row
    depth = np.zeros(n, dtype=np.int64)
    settled = np.zeros(n, dtype=bool)  # separators and rows of small parts
    max_depth = 0
    for d in range(40):
        live = np.flatnonzero(~settled)
        if live.size == 0:
            break
        # One sort per depth: by part, then along the part's axis of largest spread.
        key = block[live] * (np.int64(1) << 41) + node[live]
        first = np.lexsort((key,))
        ks = key[first]
        head = np.r_[True, ks[1:] != ks[:-1]]
        inv = np.empty(len(live), dtype=np.int64)
        inv[first] = np.cumsum(head) - 1
        nparts = int(head.sum())
        cnt = np.bincount(inv, minlength=nparts)
        big = cnt[inv] > leaf
        settled[live[~big]] = True
        if not big.any():
            break
        keep_part = np.cumsum(cnt > leaf) - 1
        live, inv = live[big], keep_part[inv[big]]
        cnt = cnt[cnt > leaf]
        nparts = len(cnt)
        p = points[live]
        mean = np.stack([np.bincount(inv, weights=p[:, k], minlength=nparts) for k in range(3)], 1) / cnt[:, None]
        var = np.stack([np.bincount(inv, weights=(p[:, k] - mean[inv, k]) ** 2, minlength=nparts)
                        for k in range(3)], 1)
        axis = np.argmax(var, axis=1)
        coord = p[np.arange(len(live)), axis[inv]]
        order = np.lexsort((live, coord, inv))
        start = np.r_[0, np.cumsum(cnt)[:-1]]
        rank = np.empty(len(live), dtype=np.int64)
        rank[order] = np.arange(len(live)) - start[inv[order]]
        side = (rank >= cnt[inv] // 2).astype(np.int64)

        # Separator: rows of side 0 with a neighbour of side 1 in the same part.
        part_of = np.full(n, -1, dtype=np.int64)
        part_of[live] = inv
        side_of = np.full(n, -1, dtype=np.int64)
        side_of[live] = side
        same = (part_of[rows] >= 0) & (part_of[rows] == part_of[cols])
        cross = same & (side_of[rows] != side_of[cols])
        sep = np.zeros(n, dtype=bool)
        r, c = rows[cross], cols[cross]
        sep[np.where(side_of[r] == 0, r, c)] = True
        sep_live = sep[live]
        settled[live[sep_live]] = True
        moving = live[~sep_live]
        node[moving] = 2 * node[moving] + side[~sep_live]
        depth[moving] += 1
        max_depth = max(max_depth, d + 1)
    # Post order: a node's rows come after all of its descendants.
    right_leaf = ((node + 1) << (max_depth - depth)) - 1
    return np.lexsort((np.arange(n), -depth, right_leaf, block)).astype(np.int64)


def metis_order(rows: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """METIS nested dissection (``pymetis``) of the graph of ``n`` rows joined by the edges.

    Parameters
    ----------
    rows, cols : (e,) int64
        The two ends of every edge (repeats and self loops are ignored).
    n : int
        Number of rows.

    Returns
    -------
    (n,) int64
        ``perm`` such that ``A[perm][:, perm]`` is the reordered matrix.
    """
    import pymetis
    import scipy.sparse as sp

    keep = rows != cols
    r, c = rows[keep], cols[keep]
    G = sp.csr_matrix((np.ones(2 * len(r), dtype=np.int8), (np.r_[r, c], np.r_[c, r])), shape=(n, n))
    G.sum_duplicates()
    adjacency = pymetis.CSRAdjacency(G.indptr.astype(np.int32), G.indices.astype(np.int32))
    try:
        perm, _ = pymetis.nested_dissection(adjacency)
    except RuntimeError:
        _terminated_in_metis()
        raise
    return np.asarray(perm, dtype=np.int64)


def _terminated_in_metis() -> None:
    """Deliver again the SIGTERM that METIS swallowed.

    While it runs, METIS (GKlib's ``gk_sigtrap``) catches SIGTERM itself and returns an error,
    which pymetis raises as ``RuntimeError: Caught an unknown exception!``; the signal is gone.
    On a valid graph that error has no other cause than such a signal (GKlib's own internal
    errors raise SIGTERM too), so the signal is raised again now that the process's own handler
    is back: by default the process ends as SIGTERM ends it (exit 143), and the command line
    turns it into its clean interruption (``fiedler build: terminated``). GKlib leaves its
    handler with ``longjmp``, which keeps SIGTERM blocked: it is unblocked here, so it is
    delivered now (and later ones are too).
    """
    import signal

    signal.raise_signal(signal.SIGTERM)  # pending while blocked ...
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})  # ... and delivered here
