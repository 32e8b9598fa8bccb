"""Array helpers shared by the core: integer sets and rows, tests over rows of three.

With numpy 2.4, ``np.unique`` on a large integer array (without ``return_inverse``)
takes a hash path that is about ten times slower than sorting; these sort instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["unique_ints", "unique_labels", "row_keys", "run_ranks", "any_of_three", "rows_differ"]


def unique_ints(values: np.ndarray, return_inverse: bool = False, return_counts: bool = False):
    """Sorted unique values of an integer array, by sorting (much faster than ``np.unique``'s hash path).

    Parameters
    ----------
    values : (n,) int64

    Returns
    -------
    unique : (u,) int64
    inverse : (n,) int64, if ``return_inverse``
        ``unique[inverse] == values``.
    counts : (u,) int64, if ``return_counts``
    """
    x = np.asarray(values).reshape(-1)
    if return_inverse:
        order = np.argsort(x)  # the order of equal values does not matter here; the default sort is 3x faster
        s = x[order]
    else:
        s = np.sort(x)
    start = np.ones(s.size, dtype=bool)
    start[1:] = s[1:] != s[:-1]
    uniq = s[start]
    out = [uniq]
    if return_inverse:
        inverse = np.empty(x.size, dtype=np.int64)
        inverse[order] = np.cumsum(start) - 1
        out.append(inverse)
    if return_counts:
        out.append(np.diff(np.append(np.flatnonzero(start), s.size)).astype(np.int64))
    return out[0] if len(out) == 1 else tuple(out)


def unique_labels(face_patch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted distinct labels and the index of every triangle's label among them.

    Returns
    -------
    patch_ids : (p,) int64
    index : (nf,) int64
    """
    labels = np.asarray(face_patch, dtype=np.int64).reshape(-1)
    if labels.size and labels.min() >= 0 and labels.max() <= 8 * labels.size + (1 << 16):
        present = np.zeros(int(labels.max()) + 1, dtype=bool)
        present[labels] = True
        patch_ids = np.flatnonzero(present).astype(np.int64)
        lookup = np.cumsum(present) - 1
        return patch_ids, lookup[labels].astype(np.int64)
    return unique_ints(labels, return_inverse=True)


def row_keys(rows: np.ndarray) -> np.ndarray:
    """One int64 key per row of small non-negative integers ``(n, k)`` (rows equal iff keys equal)."""
    r = np.asarray(rows, dtype=np.int64)
    if r.size == 0:
        return np.zeros(r.shape[0], dtype=np.int64)
    base = int(r.max()) + 1
    if base ** r.shape[1] >= 2 ** 63:
        raise ValueError("row values too large for int64 keys")
    key = np.zeros(r.shape[0], dtype=np.int64)
    for i in range(r.shape[1]):
        key = key * base + r[:, i]
    return key


def run_ranks(keys: np.ndarray) -> np.ndarray:
    """Position of every entry within its run of equal ``keys`` ((n,) sorted), (n,) int64: 0, 1, ... per run."""
    keys = np.asarray(keys)
    if keys.size == 0:
        return np.zeros(0, dtype=np.int64)
    start = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    return np.arange(keys.size) - np.repeat(start, np.diff(np.r_[start, keys.size]))


def any_of_three(mask: np.ndarray) -> np.ndarray:
    """Whether any of the three entries of each row is set, ((m, 3) bool) -> (m,) bool.

    ``mask.any(axis=1)``, several times faster: numpy reduces rows of three one short row at a time.
    """
    return mask[:, 0] | mask[:, 1] | mask[:, 2]


def rows_differ(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether the rows of two (m, 3) arrays differ anywhere, (m,) bool: ``np.any(a != b, axis=1)``, faster."""
    return (a[:, 0] != b[:, 0]) | (a[:, 1] != b[:, 1]) | (a[:, 2] != b[:, 2])
