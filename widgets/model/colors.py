"""Colours of the viewer: patch colours that follow the tree, and the side colours of a split.

Plain numpy (no Qt, no VTK), so the off-screen ``fiedler render`` command colours a view
exactly as the window does.
"""

from __future__ import annotations

import numpy as np

#: Colour of the faces of a patch that is not split further (its branch ended).
LEAF_GREY = np.array([200, 200, 200], dtype=np.uint8)
#: The two sides of a split: the child ``2k`` and the child ``2k + 1``.
SIDE_COLORS = np.array([[59, 110, 200], [214, 96, 56]], dtype=np.uint8)
#: Colour of the surface under "plain shading".
PLAIN = np.array([215, 210, 200], dtype=np.uint8)


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectorised HSV to RGB, every input (n,) float64 in [0, 1]; returns (n, 3) float64."""
    i = np.floor(h * 6.0).astype(np.int64) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p = v * (1.0 - s)
    q = v * (1.0 - f * s)
    t = v * (1.0 - (1.0 - f) * s)
    table = np.stack([
        np.stack([v, t, p], axis=1), np.stack([q, v, p], axis=1), np.stack([p, v, t], axis=1),
        np.stack([p, q, v], axis=1), np.stack([t, p, v], axis=1), np.stack([v, p, q], axis=1),
    ])
    return table[i, np.arange(h.size)]


def node_colors(n_nodes: int) -> np.ndarray:
    """Colour of every heap label, related along the tree.

    The root owns the whole hue circle; each child takes one half of its parent's hue
    interval (``2k`` the first half, ``2k + 1`` the second), so a patch's colour is the
    midpoint of its interval and the two halves of a split have neighbouring hues of the
    parent's family. Saturation and brightness alternate with the last two bits of the
    label, so siblings stay distinguishable at deep levels where hue steps get small.

    Parameters
    ----------
    n_nodes : int
        Length of the tree's per-node arrays (``2 ** (levels + 1)``).

    Returns
    -------
    (n_nodes, 3) uint8
        Entry 0 (no node) is grey.
    """
    labels = np.arange(max(int(n_nodes), 1), dtype=np.int64)
    level = np.frexp(np.maximum(labels, 1).astype(np.float64))[1] - 1
    offset = labels - (np.int64(1) << level)
    # Start the circle at an orange, not at pure red, and go round once.
    hue = ((offset + 0.5) / np.exp2(level) + 0.08) % 1.0
    bit0 = labels & 1
    bit1 = (labels >> 1) & 1
    sat = np.where(level == 0, 0.15, 0.50 + 0.25 * bit0 + 0.1 * bit1)
    val = np.where(level == 0, 0.85, 0.98 - 0.18 * bit0 - 0.08 * (1 - bit1))
    rgb = _hsv_to_rgb(hue, sat, val)
    out = np.round(rgb * 255.0).astype(np.uint8)
    out[0] = LEAF_GREY
    return out


def side_colors(sides: np.ndarray) -> np.ndarray:
    """Colours of the sides of a split.

    Parameters
    ----------
    sides : (n,) int64
        0 for the child ``2k``, 1 for ``2k + 1``, -1 where the patch is not split.

    Returns
    -------
    (n, 3) uint8
    """
    sides = np.asarray(sides)
    out = np.empty((sides.size, 3), dtype=np.uint8)
    out[:] = LEAF_GREY
    keep = sides >= 0
    out[keep] = SIDE_COLORS[sides[keep]]
    return out


#: Control points of the colour maps (value in [0, 1], then RGB in [0, 1]).
COLORMAPS = {
    # A perceptually ordered dark-blue-to-yellow map (close to "inferno"): warm = strong detail.
    "details": np.array([
        [0.00, 0.10, 0.07, 0.25], [0.25, 0.34, 0.06, 0.43], [0.50, 0.73, 0.21, 0.33],
        [0.75, 0.97, 0.52, 0.10], [1.00, 0.99, 0.96, 0.55],
    ]),
    # The two sides of a split (SIDE_COLORS) through white at the zero set, for Fiedler vectors.
    "fiedler": np.array([
        [0.00, 0.23, 0.43, 0.78], [0.50, 0.97, 0.97, 0.95], [1.00, 0.84, 0.38, 0.22],
    ]),
    # Red (poor) through yellow to green (good), for radius ratios.
    "quality": np.array([
        [0.00, 0.65, 0.05, 0.10], [0.50, 0.96, 0.55, 0.22], [0.75, 0.98, 0.90, 0.45],
        [1.00, 0.15, 0.60, 0.30],
    ]),
}


def colormap_table(name: str, n: int = 256) -> np.ndarray:
    """A colour map sampled at ``n`` values.

    Parameters
    ----------
    name : {"details", "fiedler", "quality"}
    n : int

    Returns
    -------
    (n, 3) uint8
    """
    points = COLORMAPS[name]
    x = np.linspace(0.0, 1.0, n)
    rgb = np.stack([np.interp(x, points[:, 0], points[:, c]) for c in (1, 2, 3)], axis=1)
    return np.round(rgb * 255.0).astype(np.uint8)


def map_values(values: np.ndarray, lo: float, hi: float, name: str) -> np.ndarray:
    """Colours of scalar values through a colour map; NaN values are grey.

    Parameters
    ----------
    values : (n,) float64
    lo, hi : float
        Values at the two ends of the map.
    name : {"details", "quality"}

    Returns
    -------
    (n, 3) uint8
    """
    table = colormap_table(name)
    values = np.asarray(values, dtype=np.float64)
    span = hi - lo if hi > lo else 1.0
    t = np.clip((np.nan_to_num(values, nan=lo) - lo) / span, 0.0, 1.0)
    out = table[np.round(t * (table.shape[0] - 1)).astype(np.int64)]
    out[~np.isfinite(values)] = LEAF_GREY
    return out
