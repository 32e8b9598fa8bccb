"""The Fiedler tree on analytic shapes: analytic cuts, labels, invariants, determinism."""

import numpy as np
import pytest
from meshcheck import edge_valence, euler_characteristic, oriented_consistently, triangle_areas

from fiedler.core.errors import BuildCancelled, FiedlerError
from fiedler.core.mesh import shapes
from fiedler.core.tree.builder import build_tree, iter_build
from fiedler.core.tree.tree import SplitKind, StopReason, ancestor_at, level_of


@pytest.fixture(scope="module")
def sphere_tree():
    v, f = shapes.icosphere(4)
    return build_tree(v, f, 7, seed=1)


def test_ellipsoid_first_cut_is_across_the_longest_axis():
    v, f = shapes.ellipsoid(3.0, 1.5, 1.0, 4)
    tree = build_tree(v, f, 1)
    c = tree.vertices[tree.faces].mean(axis=1)
    a = tree.face_areas()
    lab = tree.labels_at(1)
    centre = [np.average(c[lab == k], axis=0, weights=a[lab == k]) for k in (2, 3)]
    gap = np.abs(centre[0] - centre[1])
    assert gap[0] > 5 * max(gap[1], gap[2])
    # The mesh is symmetric under x -> -x, so the Fiedler vector is odd and its zero set is the
    # ellipse x = 0, except where a vertex on it is pushed off zero (README: a cut within 5 % of an
    # edge from a vertex; the push is at most 1.5 times what that needs): the cut then runs at most
    # 1.5 * 0.05 / 0.95 of an edge from that vertex, so |x| stays within that fraction of the edges' x extent.
    new = tree.vertices[tree.n_input_vertices:]
    dx = np.abs(v[f[:, [1, 2, 0]], 0] - v[f, 0]).max()
    assert np.abs(new[:, 0]).max() <= 1.5 * 0.05 / 0.95 * dx
    assert np.isclose(tree.node_area[2], tree.node_area[3], rtol=0.02)


def test_area_preserved_and_refined_mesh_manifold(sphere_tree):
    t = sphere_tree
    assert np.isclose(triangle_areas(t.vertices, t.faces).sum(), t.node_area[1], rtol=1e-9)
    v, f = shapes.icosphere(4)
    assert np.isclose(t.node_area[1], triangle_areas(v, f).sum(), rtol=1e-12)
    _, counts = edge_valence(t.faces)
    assert (counts == 2).all()
    assert oriented_consistently(t.faces)
    assert euler_characteristic(t.faces) == 2
    assert np.array_equal(t.vertices[: t.n_input_vertices], v)


def test_labels_are_consistent_across_levels(sphere_tree):
    t = sphere_tree
    for level in range(t.levels + 1):
        lab = t.labels_at(level)
        deeper = t.labels_at(min(level + 1, t.levels))
        moved = level_of(deeper) > level
        assert np.array_equal(deeper[moved] // 2, lab[moved])
        assert np.array_equal(deeper[~moved], lab[~moved])
        assert np.isclose(np.bincount(lab, weights=t.face_areas())[np.unique(lab)],
                          t.node_area[np.unique(lab)], rtol=1e-9).all()
    # Every node on the path of a label exists, and parents of existing nodes were split.
    exists = np.flatnonzero(t.node_exists)
    assert t.node_split[exists[exists > 1] // 2].all()
    assert ancestor_at(np.array([13]), 1)[0] == 3


def test_larger_child_is_2k(sphere_tree):
    t = sphere_tree
    split = np.flatnonzero(t.node_split)
    assert (t.node_area[2 * split] >= t.node_area[2 * split + 1]).all()
    assert np.isclose(t.node_area[2 * split] + t.node_area[2 * split + 1], t.node_area[split]).all()


def test_every_branch_reaches_the_last_level_on_a_sphere(sphere_tree):
    t = sphere_tree
    assert len(t.patches_at(t.levels)) == 2 ** t.levels
    assert (t.node_split_kind[np.flatnonzero(t.node_split)] == SplitKind.FIEDLER).all()
    last = t.nodes_at(t.levels)
    assert (t.node_reason[last] == StopReason.MAX_LEVEL).all()
    assert (t.node_nodal_length[np.flatnonzero(t.node_split)] > 0).all()
    # Root nodal line: a great circle of the unit sphere, length 2 pi.
    assert np.isclose(t.node_nodal_length[1], 2 * np.pi, rtol=0.02)


def test_same_seed_same_tree_and_other_seed_runs():
    v, f = shapes.torus(1.0, 0.4, 48, 16)
    a = build_tree(v, f, 6, seed=5)
    b = build_tree(v, f, 6, seed=5)
    for name in ("vertices", "faces", "labels", "node_area", "node_eigenvalue", "node_reason"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    c = build_tree(v, f, 6, seed=6)
    assert len(c.patches_at(6)) == 64


def test_torus_children_are_connected_and_balanced():
    v, f = shapes.torus(1.0, 0.35, 64, 20)
    t = build_tree(v, f, 6)
    from fiedler.core.mesh.topology import face_components
    comp = face_components(t.faces, len(t.vertices), t.labels)
    per_patch = np.array([len(np.unique(comp[t.labels == k])) for k in np.unique(t.labels)])
    # the connectivity step (README) hands stray pieces to the sibling: no leaf is in several pieces
    assert (per_patch == 1).all()
    split = np.flatnonzero(t.node_split)
    ratio = t.node_area[2 * split + 1] / t.node_area[2 * split]
    assert np.median(ratio) > 0.6


def test_disconnected_mesh_is_split_by_components_first():
    v1, f1 = shapes.icosphere(2)
    v2, f2 = shapes.icosphere(2, radius=0.5)
    v = np.concatenate([v1, v2 + [3.0, 0, 0]])
    f = np.concatenate([f1, f2 + len(v1)])
    t = build_tree(v, f, 3)
    assert t.node_split_kind[1] == SplitKind.COMPONENTS
    assert t.node_split_kind[2] == SplitKind.FIEDLER
    assert np.isclose(t.node_area[2], triangle_areas(v1, f1).sum(), rtol=1e-12)
    assert np.isclose(t.node_area[3], triangle_areas(v2, f2).sum(), rtol=1e-12)


def test_open_rectangle_first_cut_is_the_cosine_nodal_line():
    v, f = shapes.rectangle(2.0, 1.0, 40, 20)
    t = build_tree(v, f, 1)
    # Where the cut runs is held to 1e-4 on a symmetric cylinder (test_independent_oracles.py).
    # On this grid the cotangent Laplacian is the 5-point stencil: its mode cos(k x) has the
    # relative eigenvalue error (k h)^2 / 12 (h = 0.05, k = pi / 2); twice that for the lumped corners.
    k, h = np.pi / 2.0, 2.0 / 40
    assert np.isclose(t.node_eigenvalue[1], k ** 2, rtol=(k * h) ** 2 / 6, atol=0)
    # a line from the bottom side to the top one is at least the height long
    assert 1.0 - 1e-12 <= t.node_nodal_length[1] <= 1.0 + 1e-3


def test_progress_snapshots_and_cancel():
    v, f = shapes.icosphere(3)
    steps = list_steps = []  # noqa: F841
    gen = iter_build(v, f, 3)
    snapshots = []
    try:
        while True:
            step = next(gen)
            list_steps.append(step)
            if step.tree is not None:
                snapshots.append(step.tree.levels)
    except StopIteration as stop:
        final = stop.value
    assert snapshots == [1, 2, 3]
    assert final.levels == 3
    fractions = [s.fraction for s in steps]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    with pytest.raises(BuildCancelled):
        build_tree(v, f, 3, cancel=lambda: True)


def test_tiny_patches_stop_with_a_reason():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    t = build_tree(v, np.array([[0, 1, 2]]), 3)
    assert not t.node_split[1]
    assert t.node_reason[1] == StopReason.TOO_FEW_TRIANGLES
    assert np.array_equal(t.labels_at(3), [1])


def test_bad_input_is_refused():
    v, f = shapes.icosphere(1)
    with pytest.raises(FiedlerError):
        build_tree(v, f, -1)
    with pytest.raises(FiedlerError):
        build_tree(v, f + 1000, 2)
    with pytest.raises(FiedlerError):
        build_tree(v, f[:0], 2)


def test_too_many_levels_is_refused_before_any_work():
    from fiedler.core.tree.builder import MAX_LEVELS

    v, f = shapes.icosphere(1)
    with pytest.raises(FiedlerError, match="between 0 and"):
        build_tree(v, f, MAX_LEVELS + 1)
