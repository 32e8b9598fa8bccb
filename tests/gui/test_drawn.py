"""What is drawn, checked against values the test computes itself (issue 21, "tests that look at
what is drawn"): the flat / smooth toggle re-renders, the detail colours are the level's own
Haar detail norms (an independent area-weighted sum), the Fiedler colours have the sign of an
independently solved Fiedler vector (scipy on each patch), and the exported wavelet details are
``scaling[2k] - scaling[2k+1]``. Toggles and modes are chosen with real key presses."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from qtpy import QtCore

from .test_views_follow import choose_colour, drawn_frame

pytestmark = pytest.mark.gui


def area_normals(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(n, axis=1)
    return 0.5 * length, n / np.where(length > 0, length, 1.0)[:, None]


def patch_means(labels: np.ndarray, area: np.ndarray, normals: np.ndarray) -> dict[int, np.ndarray]:
    """Area-weighted mean unit normal of every patch: the patch's Haar scaling coefficient."""
    out = {}
    for label in np.unique(labels):
        mine = labels == label
        out[int(label)] = (area[mine, None] * normals[mine]).sum(axis=0) / area[mine].sum()
    return out


def test_flat_and_smooth_shading_redraw_the_view(qtbot, built):
    window = built
    view = window.view_a
    view.render()
    smooth = drawn_frame(view)
    for expected in ("flat", "smooth", "flat"):
        window.activateWindow()
        qtbot.keyClick(window, QtCore.Qt.Key.Key_F)
        assert window.model.shading == expected
        frame = drawn_frame(view)  # what the view shows now, without rendering it again
        assert (np.abs(frame.astype(int) - smooth).sum() > 0) == (expected == "flat")
        view.plotter.render()
        np.testing.assert_array_equal(drawn_frame(view), frame)  # the frame was up to date


@pytest.mark.parametrize("level", [1, 3])
def test_detail_colours_are_the_levels_own_detail_norms(qtbot, built, level):
    from fiedler.widgets.model.colors import map_values

    window = built
    choose_colour(qtbot, window, "details")
    window.slider.set_value(level)
    tree = window.sides["original"].scene.tree
    v, f = np.asarray(tree.vertices), np.asarray(tree.faces)
    area, normals = area_normals(v, f)
    here, below = tree.labels_at(level), tree.labels_at(level + 1)
    means = patch_means(below, area, normals)
    norm = np.full(f.shape[0], np.nan)
    for label in np.unique(here):
        if 2 * label in means and 2 * label + 1 in means:  # split at this level
            norm[here == label] = np.linalg.norm(means[2 * label] - means[2 * label + 1])
    expected = map_values(norm, 0.0, np.nanmax(norm), "details")
    drawn = np.asarray(window.view_a.renderer.surface.cell_data["rgb"])
    same = (np.abs(drawn.astype(int) - expected).max(axis=1) <= 1)
    assert same.mean() > 0.999, f"{(~same).sum()} triangles of {same.size} differ"


def cotangent_problem(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense cotangent Laplacian and lumped (one third of the areas) mass of a small mesh."""
    n = v.shape[0]
    L = np.zeros((n, n))
    mass = np.zeros(n)
    for tri in f:
        p = v[tri]
        mass[tri] += np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) / 6.0
        for k in range(3):
            i, j, o = tri[(k + 1) % 3], tri[(k + 2) % 3], tri[k]
            a, b = v[i] - v[o], v[j] - v[o]
            w = 0.5 * np.dot(a, b) / max(np.linalg.norm(np.cross(a, b)), 1e-300)
            L[i, j] -= w
            L[j, i] -= w
            L[i, i] += w
            L[j, j] += w
    return L, np.diag(mass)


@pytest.mark.parametrize("level", [1, 2])
def test_fiedler_colours_have_the_sign_of_an_independent_solve(qtbot, built, level):
    window = built
    window.slider.set_value(level)
    with qtbot.waitSignal(window.fiedlerReady, timeout=60000):
        choose_colour(qtbot, window, "fiedler")
    tree = window.sides["original"].scene.tree
    v, f = np.asarray(tree.vertices), np.asarray(tree.faces)
    here, below = tree.labels_at(level), tree.labels_at(level + 1)
    drawn = np.asarray(window.view_a.renderer.surface.cell_data["rgb"]).astype(int)
    checked = 0
    for label in np.unique(here):
        faces = np.flatnonzero(here == label)
        if not (below[faces] == 2 * label).any():
            continue
        used, local = np.unique(f[faces], return_inverse=True)
        L, M = cotangent_problem(v[used], local.reshape(-1, 3))
        _w, vectors = scipy.linalg.eigh(L, M, subset_by_index=[1, 1])
        corner = vectors[:, 0][local.reshape(-1, 3)].mean(axis=1)
        corner /= np.abs(corner).max()
        even = below[faces] == 2 * label
        if corner[even].sum() > 0:  # blue (negative) is child 2k
            corner = -corner
        clear = np.abs(corner) > 0.2
        blue = drawn[faces, 2] > drawn[faces, 0]
        agree = (blue == (corner < 0))[clear]
        assert agree.mean() > 0.95, (label, agree.mean())
        checked += 1
    assert checked >= 2 ** (level - 1)


def test_exported_wavelet_details_are_scaling_differences(qtbot, built, tmp_path):
    from .test_exports import export

    window = built
    path = tmp_path / "w.npz"
    export(qtbot, window, "wavelets", path)
    tree = window.sides["original"].scene.tree
    v, f = np.asarray(tree.vertices), np.asarray(tree.faces)
    area, normals = area_normals(v, f)
    with np.load(path) as data:
        labels, scaling, detail = data["label"], data["scaling"], data["detail"]
        feature = data["feature"]
    row = {int(label): k for k, label in enumerate(labels)}
    split = 0
    for k, label in enumerate(labels):
        level = int(np.floor(np.log2(label)))
        mine = tree.labels_at(level) == label
        np.testing.assert_allclose(scaling[k], (area[mine, None] * normals[mine]).sum(0) / area[mine].sum(),
                                   atol=1e-12)
        if 2 * label in row and 2 * label + 1 in row:
            np.testing.assert_allclose(detail[k], scaling[row[2 * label]] - scaling[row[2 * label + 1]], atol=1e-12)
            assert feature[k] == pytest.approx(np.linalg.norm(detail[k]), abs=1e-12)
            split += 1
        else:
            assert np.isnan(detail[k]).all()
    assert split >= 2 ** 4 - 1
