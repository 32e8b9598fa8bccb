"""The one half-edge structure (core/mesh/topology.HalfEdges): local updates by flips equal a rebuild."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.mesh import shapes
from fiedler.core.mesh.topology import HalfEdges, boundary_loops, edge_keys


def _fields(he: HalfEdges) -> dict:
    return {"faces": he.faces, "src": he.src, "dst": he.dst, "twin": he.twin, "next_corner": he.next_corner,
            "twin_face": he.twin_face, "is_boundary_half": he.is_boundary_half, "on_boundary": he.on_boundary,
            "degree": he.degree, "edge_keys": he.edge_keys}


def _disjoint_flips(he: HalfEdges, rng: np.random.Generator, count: int) -> np.ndarray:
    """Up to ``count`` interior half-edges whose quads share no vertex and whose new edge is new."""
    h = np.flatnonzero(he.twin > np.arange(he.twin.size))
    rng.shuffle(h)
    used = np.zeros(he.n_vertices, dtype=bool)
    out = []
    for e in h.tolist():
        t = int(he.twin[e])
        a, b = int(he.src[e]), int(he.dst[e])
        c = int(he.faces[e // 3, (e % 3 + 2) % 3])
        d = int(he.faces[t // 3, (t % 3 + 2) % 3])
        quad = [a, b, c, d]
        if used[quad].any() or c == d or he.has_edges(np.array([c]), np.array([d]))[0]:
            continue
        if he.degree[a] <= 3 or he.degree[b] <= 3:
            continue
        used[quad] = True
        out.append(e)
        if len(out) == count:
            break
    return np.asarray(out, dtype=np.int64)


@pytest.mark.parametrize("mesh", ["sphere", "holed plane"])
def test_flips_update_the_half_edges_as_a_rebuild_would(mesh):
    v, f = shapes.icosphere(2) if mesh == "sphere" else shapes.cut_holes(
        *shapes.rectangle(2.0, 1.0, 20, 10), np.array([[0.5, 0.5, 0.0], [1.4, 0.4, 0.0]]), 0.2)
    he = HalfEdges(np.array(f, dtype=np.int64), len(v))
    loops = he.boundary_loops().n_loops
    _ = he.degree, he.edge_keys  # the cached ones are updated too
    rng = np.random.default_rng(3)
    for _round in range(5):
        flips = _disjoint_flips(he, rng, 12)
        assert flips.size
        before = he.faces.copy()
        he.flip(flips)
        fresh = HalfEdges(he.faces.copy(), len(v))  # the oracle: built from scratch
        for name, value in _fields(fresh).items():
            assert np.array_equal(_fields(he)[name], value), name
        # one triangle pair per flip changed; the corners of a vertex still start at it
        assert np.count_nonzero(np.any(he.faces != before, axis=1)) == 2 * flips.size
        used = he.vertex_corner >= 0
        assert np.array_equal(he.src[he.vertex_corner[used]], np.flatnonzero(used))
    assert he.boundary_loops().n_loops == loops == boundary_loops(he.faces, len(v)).n_loops
    assert np.array_equal(he.edge_keys, np.unique(edge_keys(he.src, he.dst, len(v))))
