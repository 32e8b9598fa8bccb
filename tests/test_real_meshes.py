"""Tree invariants on the shared real meshes (skipped without ../shared, required under CI)."""

import numpy as np
import pytest
from meshcheck import edge_valence, euler_characteristic, oriented_consistently, straddling_triangles, triangle_areas

from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh.topology import face_components
from fiedler.core.tree.builder import build_tree

CASES = [("bunny.off", 9, "exact"), ("fertility.off", 9, "exact"), ("camelhead.off", 8, "exact"),
         ("spot.obj", 8, "exact"), ("camelhead.off", 10, "symbolic"), ("fertility.off", 12, "symbolic")]


@pytest.fixture(scope="module", params=CASES, ids=[f"{c[0]}-{c[2]}" for c in CASES])
def built(request):
    from conftest import shared_mesh_path

    name, levels, cut = request.param
    mesh = load_mesh(shared_mesh_path("real", name))
    return mesh, build_tree(mesh.vertices, mesh.faces, levels, seed=0, source=name, cut=cut)


def test_area_preserved(built):
    mesh, tree = built
    area_in = triangle_areas(mesh.vertices, mesh.faces).sum()
    assert abs(triangle_areas(tree.vertices, tree.faces).sum() - area_in) <= 1e-9 * area_in
    assert np.isclose(tree.node_area[1], area_in, rtol=1e-12)


def test_refined_mesh_is_a_manifold_with_the_input_topology(built):
    mesh, tree = built
    _, counts_in = edge_valence(mesh.faces)
    _, counts = edge_valence(tree.faces)
    assert counts.max() == 2
    assert oriented_consistently(tree.faces)
    assert euler_characteristic(tree.faces) == euler_characteristic(mesh.faces)
    # No new boundary: boundary edges only where the input had boundary.
    assert (counts == 1).any() == (counts_in == 1).any()
    assert (triangle_areas(tree.vertices, tree.faces) > 0).all()


def test_labels_consistent_and_patches_connected(built, record_property):
    _, tree = built
    for level in range(1, tree.levels + 1):
        lab = tree.labels_at(level)
        up = tree.labels_at(level - 1)
        deeper = lab != up
        assert np.array_equal(lab[deeper] // 2, up[deeper])
    comp = face_components(tree.faces, len(tree.vertices), tree.labels)
    leaves = np.unique(tree.labels)
    pieces = np.bincount(np.unique(np.stack([tree.labels, comp], 1), axis=0)[:, 0], minlength=leaves.max() + 1)[leaves]
    disconnected = int((pieces > 1).sum())
    record_property("disconnected_leaves", f"{disconnected}/{len(leaves)}")
    # the connectivity step hands stray pieces to the sibling and splits a patch still in
    # several pieces by components, so no leaf is left in more than one piece
    assert disconnected == 0


def test_children_have_similar_areas(built, record_property):
    _, tree = built
    split = np.flatnonzero(tree.node_split)
    ratio = tree.node_area[2 * split + 1] / tree.node_area[2 * split]
    q = np.quantile(ratio, [0.1, 0.5, 0.9])
    record_property("child_area_ratio_q10_q50_q90", np.round(q, 3).tolist())
    assert (ratio <= 1.0).all()
    assert q[1] > 0.6 and q[0] > 0.3


def test_every_level_is_cut_exactly_on_the_zero_sets(monkeypatch):
    from conftest import shared_mesh_path

    import fiedler.core.tree.builder as builder

    cut = builder.cut_mesh
    found = []

    def checked(vertices, faces, patch, corner_values, active, **options):
        values = corner_values.copy()  # the builder lets the cut overwrite its array
        res = cut(vertices, faces, patch, corner_values, active, **options)
        found.append(straddling_triangles(vertices, faces, values, active, res))
        return res

    monkeypatch.setattr(builder, "cut_mesh", checked)
    mesh = load_mesh(shared_mesh_path("real", "spot.obj"))
    build_tree(mesh.vertices, mesh.faces, 8)
    assert len(found) == 8 and sum(n for _, n in found) > 10_000
    assert [s for s, _ in found] == [0] * 8
