"""The symbolic cut: hat functions restricted to pieces of triangles, against the exact cut and analytic values.

Oracles: Neumann eigenvalues of rectangles (``(pi / w) ** 2`` for a ``w x h`` rectangle,
``w > h``), the exact cut's refined-mesh operator on the same region, and pieces clipped
here by an independent polygon clipping; thresholds from the P1 discretisation error
(``O(h ** 2)``) at the mesh sizes used.
"""

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from fiedler.core.evaluation.independence import mesh_independence
from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import face_areas
from fiedler.core.mesh.operators import corner_cotangents, laplacian, piece_triplets
from fiedler.core.tree import builder
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.cut import cut_mesh
from fiedler.core.tree.tree import SplitKind


def _clip(poly: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The part of the convex polygon ``poly`` (k, 2) where the affine ``g(p) = g0 + g1 x + g2 y`` <= 0."""
    out = []
    val = g[0] + poly @ g[1:]
    for i in range(len(poly)):
        a, b, va, vb = poly[i], poly[(i + 1) % len(poly)], val[i], val[(i + 1) % len(poly)]
        if va <= 0:
            out.append(a)
        if (va < 0) != (vb < 0) and va != 0 and vb != 0:
            out.append(a + va / (va - vb) * (b - a))
    return np.array(out).reshape(-1, 2)


def _area_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = poly[:, 0], poly[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum()
    return area, np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * area)


def _symbolic_eigenvalue(v: np.ndarray, f: np.ndarray, g: np.ndarray) -> float:
    """Second eigenvalue of the hat functions restricted to ``g <= 0``, pieces clipped here."""
    cot, area = corner_cotangents(v, f)
    keep, fraction, mass = [], [], []
    for t, tri in enumerate(f):
        p = v[tri, :2]
        piece = _clip(p, g)
        if len(piece) < 3:
            continue
        a, c = _area_centroid(piece)
        if a <= 1e-14 * area[t]:
            continue
        # barycentric coordinates of the piece's centroid in the triangle
        T = np.column_stack([p[1] - p[0], p[2] - p[0]])
        uv = np.linalg.solve(T, c - p[0])
        keep.append(t)
        fraction.append(a / area[t])
        mass.append(a * np.array([1 - uv.sum(), uv[0], uv[1]]))
    keep = np.array(keep)
    used, rows = np.unique(f[keep], return_inverse=True)
    rows = rows.reshape(-1, 3)
    r, c, w, m = piece_triplets(rows, cot[keep], np.array(fraction), np.array(mass))
    n = len(used)
    L = sp.coo_matrix((np.r_[-w, -w, w, w], (np.r_[r, c, r, c], np.r_[c, r, r, c])), shape=(n, n)).toarray()
    M = np.bincount(rows.ravel(), weights=m, minlength=n)
    return float(sla.eigh(L, np.diag(M), eigvals_only=True)[1])


def _exact_eigenvalue(v: np.ndarray, f: np.ndarray, g: np.ndarray) -> float:
    """Second eigenvalue of the exact cut's refined triangles where ``g <= 0``."""
    vals = g[0] + v[f][:, :, :2] @ g[1:]
    res = cut_mesh(v, f, np.ones(len(f), dtype=np.int64), vals, np.ones(len(f), dtype=bool))
    side = res.faces[res.side < 0]
    used, idx = np.unique(side, return_inverse=True)
    L, M = laplacian(res.vertices[used], idx.reshape(-1, 3))
    return float(sla.eigh(L.toarray(), np.diag(M), eigvals_only=True)[1])


@pytest.mark.parametrize("n", [20, 40])
def test_plane_cut_by_a_vertical_line_matches_the_analytic_eigenvalue(n):
    """[0, 2] x [0, 1] cut at x = 1.05 + half a cell: both cuts give (pi / c) ** 2 within P1 error."""
    v, f = shapes.rectangle(2.0, 1.0, 2 * n, n)
    c = 1.05 + 0.5 / n
    g = np.array([-c, 1.0, 0.0])
    analytic = (np.pi / c) ** 2
    sym, exact = _symbolic_eigenvalue(v, f, g), _exact_eigenvalue(v, f, g)
    h = 1.0 / n
    bound = 2.0 * (np.pi * h / c) ** 2  # P1 eigenvalue error, relative, with a safety factor 2
    assert abs(sym / analytic - 1) < bound, (sym, analytic)
    assert abs(exact / analytic - 1) < bound, (exact, analytic)


def test_plane_cut_by_a_slanted_line_symbolic_and_exact_agree_and_converge():
    """A trapezoid (no closed form): the two cuts differ by less than the discretisation error,
    and the difference shrinks under refinement."""
    g = np.array([-1.13, 1.0, 0.31])
    diffs = []
    for n in (16, 32):
        v, f = shapes.rectangle(2.0, 1.0, 2 * n, n)
        sym, exact = _symbolic_eigenvalue(v, f, g), _exact_eigenvalue(v, f, g)
        diffs.append(abs(sym - exact) / exact)
        assert diffs[-1] < 2.0 * (np.pi / n) ** 2
    assert diffs[1] < diffs[0]


def test_builder_symbolic_children_of_a_rectangle_have_the_analytic_eigenvalue():
    """[0, 2.1] x [0, 1]: the root is cut near x = 1.05, each child's Fiedler eigenvalue is
    about (pi / 1.05) ** 2 (its x-mode; the y-mode pi ** 2 is higher)."""
    n = 24
    v, f = shapes.rectangle(2.1, 1.0, 2 * n + 1, n)
    analytic_root, analytic_child = (np.pi / 2.1) ** 2, (np.pi / 1.05) ** 2
    for cut in ("symbolic", "exact"):
        tree = build_tree(v, f, 2, seed=0, cut=cut)
        assert tree.cut == cut
        assert abs(tree.node_eigenvalue[1] / analytic_root - 1) < 0.01
        for k in (2, 3):
            assert abs(tree.node_eigenvalue[k] / analytic_child - 1) < 0.03, (cut, k, tree.node_eigenvalue[k])


@pytest.fixture(scope="module", params=[0, None], ids=["all-symbolic", "small-patches-exact"])
def sphere_trees(request):
    """An ellipsoid's trees (642 vertices, 7 levels): symbolic at every level (``SYMBOLIC_MIN_ROWS``
    0), and as built (patches of fewer input vertices solved on their refined triangles), and exact."""
    v, f = shapes.ellipsoid(1.0, 0.8, 0.6, 3)
    mp = pytest.MonkeyPatch()
    if request.param is not None:
        mp.setattr(builder, "SYMBOLIC_MIN_ROWS", request.param)
    try:
        sym = build_tree(v, f, 7, seed=3, cut="symbolic")
    finally:
        mp.undo()
    return v, f, sym, build_tree(v, f, 7, seed=3, cut="exact"), request.param


def test_symbolic_tree_invariants(sphere_trees):
    v, f, tree, _, _ = sphere_trees
    area = face_areas(tree.vertices, tree.faces)
    total = face_areas(v, f).sum()
    assert np.isclose(tree.node_area[1], total, rtol=1e-12)
    # children's areas add up to the parent's, and are the areas of their triangles
    split = np.flatnonzero(tree.node_split)
    assert np.allclose(tree.node_area[2 * split] + tree.node_area[2 * split + 1], tree.node_area[split], rtol=1e-9)
    leaf_area = np.bincount(tree.labels, weights=area, minlength=tree.n_nodes)
    leaves = np.flatnonzero(tree.node_exists & ~tree.node_split)
    assert np.allclose(leaf_area[leaves], tree.node_area[leaves], rtol=1e-9)
    assert set(np.unique(tree.labels)) == set(leaves)
    assert (tree.node_split_kind[split] == SplitKind.FIEDLER).all()
    # refined triangles tile their input triangle
    per_input = np.bincount(tree.face_origin, weights=area, minlength=len(f))
    assert np.allclose(per_input, face_areas(v, f), rtol=1e-9)
    assert np.array_equal(tree.vertices[: len(v)], v)
    # every level halves the patches
    for level in range(1, 8):
        assert len(tree.patches_at(level)) == 2 ** level


def test_symbolic_refined_vertices_lie_on_their_input_triangles(sphere_trees):
    v, f, tree, _, _ = sphere_trees
    corners = v[f[tree.face_origin]]
    p = tree.vertices[tree.faces].mean(axis=1)
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    off = np.abs(((p - corners[:, 0]) * n).sum(axis=1))
    assert off.max() < 1e-12


def test_symbolic_build_is_deterministic(sphere_trees):
    v, f, tree, _, min_rows = sphere_trees
    with pytest.MonkeyPatch.context() as mp:
        if min_rows is not None:
            mp.setattr(builder, "SYMBOLIC_MIN_ROWS", min_rows)
        again = build_tree(v, f, 7, seed=3, cut="symbolic")
    for name in ("vertices", "faces", "labels", "face_origin", "node_area", "node_nodal_length"):
        assert np.array_equal(getattr(again, name), getattr(tree, name)), name
    assert np.array_equal(again.node_eigenvalue, tree.node_eigenvalue, equal_nan=True)


def test_symbolic_and_exact_trees_agree_on_a_smooth_surface(sphere_trees):
    """Same root problem, so the same first cut; eigenvalues close at the first levels."""
    _, _, sym, exact, _ = sphere_trees
    assert sym.node_eigenvalue[1] == pytest.approx(exact.node_eigenvalue[1], rel=1e-9)
    for k in range(2, 8):
        assert sym.node_eigenvalue[k] == pytest.approx(exact.node_eigenvalue[k], rel=0.02), k
    rows = mesh_independence(sym, exact, [2, 4])
    assert min(r["matched"] for r in rows) > 0.9, rows


def test_sliver_rows_dropped_or_kept_give_nearly_the_same_vector():
    """The kept-slivers solve (the builder's) against dropping rows with under 0.1 % of their hat's
    mass: a patch cut off near a corner, same eigenvalue within 1 %."""
    from fiedler.core.mesh.operators import corner_cotangents as cc
    from fiedler.core.tree.patches import piece_fiedler

    v, f = shapes.rectangle(2.0, 1.0, 20, 10)
    cot, area = cc(v, f)
    g = np.array([-1.0003, 1.0, 0.0])  # x <= 1.0003: thin slivers just right of the grid line x = 1
    cells, fraction, mass = [], [], []
    for t, tri in enumerate(f):
        piece = _clip(v[tri, :2], g)
        if len(piece) < 3:
            continue
        a, c = _area_centroid(piece)
        T = np.column_stack([v[tri[1], :2] - v[tri[0], :2], v[tri[2], :2] - v[tri[0], :2]])
        uv = np.linalg.solve(T, c - v[tri[0], :2])
        cells.append(t)
        fraction.append(a / area[t])
        mass.append(a * np.array([1 - uv.sum(), uv[0], uv[1]]))
    cells = np.array(cells)
    args = (v, f[cells], np.ones(len(cells), dtype=np.int64), cot[cells], np.array(fraction), np.array(mass))
    kept = piece_fiedler(*args)
    dropped = piece_fiedler(*args, sliver=1e-3)
    assert kept.ok.all() and dropped.ok.all()
    assert kept.eigenvalues[0] == pytest.approx(dropped.eigenvalues[0], rel=0.01)
    assert kept.eigenvalues[0] == pytest.approx((np.pi / 1.0003) ** 2, rel=0.02)


def test_unknown_cut_is_refused():
    from fiedler.core.errors import FiedlerError

    v, f = shapes.icosphere(1)
    with pytest.raises(FiedlerError, match="the cut must be one of exact, symbolic"):
        build_tree(v, f, 1, cut="fast")


def test_tree_file_keeps_the_cut(sphere_trees, tmp_path):
    import zipfile

    from fiedler.core.tree.treefile import load_tree, save_tree

    _, _, sym, exact, _ = sphere_trees
    for tree in (sym, exact):
        path = save_tree(tmp_path / f"{tree.cut}.npz", tree)
        back = load_tree(path)
        assert back.cut == tree.cut
        assert np.array_equal(back.labels, tree.labels) and np.array_equal(back.face_origin, tree.face_origin)
        names = zipfile.ZipFile(path).namelist()
        assert ("cut.npy" in names) == (tree.cut == "symbolic")  # exact trees' files are as before


def test_refined_vertices_are_kept_as_exact_weights_of_input_vertices():
    """The builder's weights of every refined vertex rebuild its position (to round-off), sum to 1,
    and name at most the three corners of one input triangle."""
    v, f = shapes.ellipsoid(1.0, 0.8, 0.6, 2)
    state = builder._State(v, f, 5, 0, "", cut="symbolic")
    for level in range(4):
        state.cut(level, state.solve(level, state.candidates(level)))
    ids, w = state.rep_ids, state.rep_w
    assert len(ids) == len(state.V) > len(v)
    padded = ids == len(v)
    assert (w[padded] == 0).all() and np.allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    pos = (np.where(padded, 0.0, w)[:, :, None] * v[np.minimum(ids, len(v) - 1)]).sum(axis=1)
    assert np.abs(pos - state.V).max() < 1e-12
    # the corners of the input triangle of every refined triangle hold its corners' weights
    corners = f[state.origin]
    for k in range(3):
        b = state._barycentric(state.F[:, k], corners)
        assert np.allclose(b.sum(axis=1), 1.0, atol=1e-12)
