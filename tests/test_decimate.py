"""Quadric-error meshing on the tree."""

from __future__ import annotations

import heapq

import numpy as np
import pytest

from fiedler.core.analysis.decimate import decimate, merge_keys, select_antichain
from fiedler.core.dual.extraction import closed_ball_levels
from fiedler.core.mesh import shapes
from fiedler.core.mesh.quality import topology
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.tree import level_of


@pytest.fixture(scope="module")
def tree():
    v, f = shapes.ellipsoid(1.0, 0.6, 0.4, 3)
    return build_tree(v, f, 8)


def _heap_reference(tree, key, n_patches, min_level):
    """Plain priority queue: merge two sibling patches into their parent, cheapest first."""
    alive = set(np.unique(tree.labels).tolist())
    heap = []

    def push(k):
        if k >= 1 and level_of(np.array([k]))[0] >= min_level and tree.node_split[k] \
                and 2 * k in alive and 2 * k + 1 in alive:
            heapq.heappush(heap, (key[k], -int(level_of(np.array([k]))[0]), k))

    for k in {x >> 1 for x in alive}:
        push(k)
    while len(alive) > n_patches and heap:
        _, _, k = heapq.heappop(heap)
        alive -= {2 * k, 2 * k + 1}
        alive.add(k)
        push(k >> 1)
    return np.array(sorted(alive))


def test_keys_are_monotone_up_the_tree(tree):
    key = merge_keys(tree)
    split = np.flatnonzero(tree.node_split)
    assert np.all(np.isfinite(key[split])) and np.all(key[split] >= 0)
    assert np.all(key[split] >= key[2 * split]) and np.all(key[split] >= key[2 * split + 1])
    leaves = np.unique(tree.labels)
    assert np.all(key[leaves] == -np.inf)


@pytest.mark.parametrize("n", [40, 100, 180])
def test_vectorised_selection_equals_the_priority_queue(tree, n):
    key = merge_keys(tree)
    face_patch, _ = select_antichain(tree, n, min_level=3)
    assert np.array_equal(np.unique(face_patch), _heap_reference(tree, key, n, 3))


@pytest.mark.parametrize("target", [12, 60, 150])
def test_decimated_mesh_is_a_valid_antichain_and_manifold(tree, target):
    result = decimate(tree, target)
    assert result.details.nodes.size == result.vertices.shape[0]
    # merging stops when exactly N patches remain (README: "until N patches remain")
    assert result.details.nodes.size == target
    # every patch is an ancestor (or the leaf) of each of its triangles' leaves
    lv = level_of(result.details.face_patch)
    assert np.array_equal(tree.labels >> (level_of(tree.labels) - lv), result.details.face_patch)
    assert result.report.ok
    t = topology(result.vertices, result.faces)
    assert t["manifold"] and t["euler"] == 2
    bad = closed_ball_levels(tree).bad_nodes
    assert not bad[result.details.nodes].any()


def test_bad_nodes_are_merged_only_with_a_good_ancestor(tree):
    bad = np.zeros(tree.n_nodes, dtype=bool)
    split = np.flatnonzero(tree.node_split)
    bad[split[level_of(split) == 5]] = True  # no patch may be at level 5
    for n in (20, 40, 70, 100):
        face_patch, _ = select_antichain(tree, n, bad_nodes=bad)
        nodes = np.unique(face_patch)
        assert not bad[nodes].any()
        assert nodes.size <= n


def test_targets_outside_the_reachable_range(tree):
    leaves = np.unique(tree.labels).size
    assert decimate(tree, 10 * leaves).details.nodes.size == leaves
    coarse = decimate(tree, 4)
    assert coarse.report.ok and coarse.details.nodes.size >= 4
    assert decimate(tree, 100, min_level=6).details.nodes.size == 100
    assert level_of(decimate(tree, 100, min_level=6).details.nodes).min() >= 6
    with pytest.raises(ValueError):
        decimate(tree, 0)


def test_flat_regions_merge_first():
    # a box: flat faces cost nothing, so the patches left at the end sit on the edges
    v, f = shapes.icosphere(3)
    v = np.clip(v * 1.6, -1.0, 1.0)
    box = build_tree(v, f, 7)
    result = decimate(box, 60, min_level=3)
    nodes = result.details.nodes
    deep = level_of(nodes)
    assert deep.max() > deep.min()  # adaptive: mixed levels
    key = merge_keys(box)
    # every merge left as a candidate (both children patches) costs at least the dearest merge taken
    parents = np.unique(nodes[nodes > 1] >> 1)
    candidates = parents[np.isin(2 * parents, nodes) & np.isin(2 * parents + 1, nodes) & (level_of(parents) >= 3)]
    assert candidates.size
    assert result.details.max_error <= key[candidates].min()
    assert np.isclose(result.details.max_error, key[nodes[box.node_split[nodes]]].max())


def test_alpha_moves_vertices_towards_features(tree):
    a0 = decimate(tree, 120, alpha=0.0)
    a1 = decimate(tree, 120, alpha=1.0)
    assert np.array_equal(a0.details.face_patch, a1.details.face_patch)
    assert np.array_equal(a0.faces, a1.faces)
    assert not np.allclose(a0.vertices, a1.vertices)
