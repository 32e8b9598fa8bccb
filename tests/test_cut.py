"""The exact cut: area kept, crack-free manifold, zero set on the new vertices."""

import numpy as np
from meshcheck import edge_valence, euler_characteristic, oriented_consistently, straddling_triangles, triangle_areas

from fiedler.core.mesh import shapes
from fiedler.core.tree.cut import cut_mesh


def _plane_cut(v, f, normal, offset=0.0, patch=None, active=None):
    patch = np.ones(len(f), dtype=np.int64) if patch is None else patch
    active = np.ones(len(f), dtype=bool) if active is None else active
    values = v @ np.asarray(normal, dtype=float) - offset
    values[values == 0] = 1e-9
    return cut_mesh(v, f, patch, values[f], active), values


def test_sphere_cut_keeps_area_topology_and_orientation():
    v, f = shapes.icosphere(3)
    res, _ = _plane_cut(v, f, [0.3, 0.5, 0.8], 0.1)
    assert np.isclose(triangle_areas(res.vertices, res.faces).sum(), triangle_areas(v, f).sum(), rtol=1e-12)
    _, counts = edge_valence(res.faces)
    assert (counts == 2).all()  # closed, no cracks, no T-junctions
    assert oriented_consistently(res.faces)
    assert euler_characteristic(res.faces) == 2


def test_new_vertices_lie_on_the_zero_set_and_sides_are_consistent():
    v, f = shapes.torus(1.0, 0.4, 30, 12)
    n = np.array([1.0, 0.2, 0.1])
    res, _ = _plane_cut(v, f, n, 0.05)
    new = res.vertices[len(v):]
    assert len(new) > 0
    assert np.abs(new @ n - 0.05).max() < 1e-12
    centroid_value = res.vertices[res.faces].mean(axis=1) @ n - 0.05
    assert (np.sign(centroid_value) == res.side).all()


def test_crossed_triangle_becomes_three():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2]])
    res = cut_mesh(v, f, np.array([1]), np.array([[1.0, -1.0, -1.0]]), np.array([True]))
    assert len(res.faces) == 3
    assert sorted(res.side.tolist()) == [-1, -1, 1]
    assert np.isclose(res.chord_length[0], np.sqrt(2) / 2)


def test_neighbour_patch_triangle_is_split_conformingly():
    # Two patches; only the left one is cut, by a line that ends on the shared border.
    v, f = shapes.rectangle(2.0, 1.0, 8, 4)
    left = v[f].mean(axis=1)[:, 0] < 1.0
    patch = np.where(left, 2, 3)
    values = v[:, 1] - 0.4  # y = 0.4 crosses the border x = 1 inside an edge
    res = cut_mesh(v, f, patch, values[f], left)
    edges, counts = edge_valence(res.faces)
    assert counts.max() == 2
    boundary = edges[counts == 1]
    # The outer boundary is the only boundary: every boundary vertex lies on the rectangle's border.
    p = res.vertices[np.unique(boundary)]
    on_border = np.isclose(p[:, 0], 0) | np.isclose(p[:, 0], 2) | np.isclose(p[:, 1], 0) | np.isclose(p[:, 1], 1)
    assert on_border.all()
    assert (res.side[~left[res.parent]] == 0).all()


def test_two_zero_sets_on_one_shared_edge():
    # Both patches cut, by different lines, through the same border edges.
    v, f = shapes.rectangle(2.0, 1.0, 4, 2)
    left = v[f].mean(axis=1)[:, 0] < 1.0
    patch = np.where(left, 2, 3)
    fl = v[:, 1] - 0.3
    fr = v[:, 1] - 0.2
    corner = np.where(left[:, None], fl[f], fr[f])
    res = cut_mesh(v, f, patch, corner, np.ones(len(f), dtype=bool))
    _, counts = edge_valence(res.faces)
    assert counts.max() == 2
    assert oriented_consistently(res.faces)
    assert np.isclose(triangle_areas(res.vertices, res.faces).sum(), 2.0)
    on_border = np.isclose(res.vertices[len(v):, 0], 1.0)
    assert on_border.sum() == 2  # y = 0.3 and y = 0.2 on the border line x = 1


def test_every_patch_is_cut_exactly_on_its_zero_set_next_to_other_patches_cuts():
    # Eight patches, each cut by its own plane: triangles on patch borders also carry the
    # neighbours' points, and must still be split along their own zero set first.
    v, f = shapes.icosphere(4)
    c = v[f].mean(axis=1)
    patch = (c[:, 0] > 0) * 4 + (c[:, 1] > 0) * 2 + (c[:, 2] > 0)
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(8, 3))
    offsets = rng.uniform(-0.2, 0.2, size=8)
    corner = np.einsum("fkj,fj->fk", v[f], normals[patch]) - offsets[patch][:, None]
    corner[corner == 0] = 1e-9
    active = np.ones(len(f), dtype=bool)
    res = cut_mesh(v, f, patch, corner, active)
    straddling, n_new = straddling_triangles(v, f, corner, active, res)
    assert n_new > 400 and straddling == 0
    _, counts = edge_valence(res.faces)
    assert (counts == 2).all() and oriented_consistently(res.faces)
    assert np.isclose(triangle_areas(res.vertices, res.faces).sum(), triangle_areas(v, f).sum(), rtol=1e-12)


def test_triangle_with_points_on_all_three_edges_keeps_its_own_segment_as_an_edge():
    # Triangle 0 is crossed on edges 01 and 12; its neighbour across edge 20 (another patch)
    # puts a point on that edge too.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    corner = np.array([[1.0, -1.0, 1.0], [1.0, -0.5, 0.7]])  # triangle 1: 0 -> 2 crossed
    res = cut_mesh(v, f, np.array([1, 2]), corner, np.array([True, True]))
    straddling, _ = straddling_triangles(v, f, corner, np.array([True, True]), res)
    assert straddling == 0
    own = res.vertices[len(v):]
    p, q = [i + len(v) for i, x in enumerate(own) if np.isclose(x[1], 0) or np.isclose(x[0] + x[1], 1)][:2]
    edges = {tuple(sorted(e)) for t in res.faces for e in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))}
    assert (min(p, q), max(p, q)) in edges


def test_overwriting_the_values_gives_the_same_cut():
    """The builder lets the cut use its corner-value array as scratch: same result, bit for bit."""
    v, f = shapes.icosphere(4)
    c = v[f].mean(axis=1)
    patch = (c[:, 0] > 0) * 2 + (c[:, 1] > 0)
    active = patch != 3  # one patch is not cut: its values are overwritten
    corner = v[f][:, :, 2] - 0.1 * (patch[:, None] - 1.5)
    corner[corner == 0] = 1e-9
    kept = cut_mesh(v, f, patch, corner.copy(), active)
    scratch = corner.copy()
    overwritten = cut_mesh(v, f, patch, scratch, active, overwrite_values=True)
    for name in ("vertices", "faces", "parent", "side", "chord_length", "n_kept"):
        assert np.array_equal(getattr(kept, name), getattr(overwritten, name)), name
    assert np.array_equal(scratch[active], corner[active]) and (scratch[~active] == 1.0).all()
