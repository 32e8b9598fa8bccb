"""The exact cut: area kept, crack-free manifold, zero set on the new vertices."""

import numpy as np

from fiedler.core import shapes
from fiedler.core.cut import cut_mesh
from meshcheck import edge_valence, euler_characteristic, oriented_consistently, triangle_areas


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
