"""The tree's cuts against oracles that are not the product (issue 23, "oracles that are the product itself").

- A surface whose nodal line is known exactly by symmetry: an open cylinder triangulated as a
  stack of antiprism bands is mapped onto itself by the reflection through its middle plane
  combined with a half-step turn, and by every whole-step turn. Its Fiedler vector (a simple
  eigenvalue: the cylinder is longer than pi times its radius, so cos(pi z / L) comes first)
  is odd under the first and even under the others, so every vertex of a ring has one value,
  the two middle rings opposite values, and the zero set is exactly the middle plane: every
  cut point at z = L / 2. Only the solver's convergence moves it (about 1e-8 here); the
  bound is 1e-4, twenty times below the 0.002 shift that used to pass.
- Real meshes: every patch's Fiedler vector is solved again here, with the test's own
  cotangent operators and SciPy's shift-invert Lanczos (``eigsh``), on the mesh the builder
  solved it on (the tree of that many levels: the build's prefix is the same), and the
  builder's eigenvalue and cut are checked against it.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import shared_mesh_path
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh

from fiedler.core.formats.loading import load_mesh
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.tree import SplitKind


# ------------------------------------------------------------------ a nodal line known by symmetry
def antiprism_cylinder(n: int = 24, rings: int = 32, length: float = 8.0, radius: float = 1.0):
    """Open cylinder of ``rings`` rings of ``n`` vertices, every second ring turned by half a step."""
    k = np.arange(rings)[:, None]
    theta = 2 * np.pi * (np.arange(n)[None, :] + 0.5 * (k % 2)) / n
    z = np.broadcast_to(k * length / (rings - 1), theta.shape)
    v = np.stack([radius * np.cos(theta), radius * np.sin(theta), z], axis=-1).reshape(-1, 3)
    faces = []
    step = np.arange(n)
    for r in range(rings - 1):
        a, b = r * n + step, (r + 1) * n + step
        a1, b1 = r * n + (step + 1) % n, (r + 1) * n + (step + 1) % n
        if r % 2 == 0:  # ring r + 1 sits half a step ahead
            faces += [np.stack([a, a1, b], 1), np.stack([a1, b1, b], 1)]
        else:  # ring r sits half a step ahead
            faces += [np.stack([a, b1, b], 1), np.stack([a, a1, b1], 1)]
    return v, np.concatenate(faces)


def test_the_cut_of_a_symmetric_cylinder_is_its_middle_plane():
    n, rings, length, radius = 24, 32, 8.0, 1.0  # 31 bands: the middle plane halves the middle band
    v, f = antiprism_cylinder(n, rings, length, radius)
    tree = build_tree(v, f, 1, seed=0)
    cut = tree.vertices[len(v):]
    assert len(cut) == 2 * n  # one point on every edge of the middle band, nowhere else
    assert np.abs(cut[:, 2] - length / 2).max() < 1e-4
    # the points are the band's edge midpoints: a regular 2n-gon of radius r cos(pi / 2n)
    assert np.isclose(tree.node_nodal_length[1], 2 * n * radius * np.sin(np.pi / n), rtol=1e-6)
    assert np.allclose(tree.node_area[2:4], tree.node_area[1] / 2, rtol=1e-6)


# ------------------------------------------------------------------ real meshes: an independent solve
def _cotangent_operators(V: np.ndarray, F: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Cotangent stiffness and lumped mass, written here from the formulas (not the product's code)."""
    n = len(V)
    L = sp.csr_matrix((n, n))
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    rows, cols, vals = [], [], []
    for corner in range(3):
        i, j, k = F[:, corner], F[:, (corner + 1) % 3], F[:, (corner + 2) % 3]
        u, w = V[j] - V[i], V[k] - V[i]
        cot = np.einsum("ij,ij->i", u, w) / np.linalg.norm(np.cross(u, w), axis=1)  # angle at i, edge j-k
        rows += [j, k, j, k]
        cols += [k, j, j, k]
        vals += [-0.5 * cot, -0.5 * cot, 0.5 * cot, 0.5 * cot]
    L = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    mass = np.bincount(F.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
    return L, mass


def _fiedler(V: np.ndarray, F: np.ndarray) -> tuple[float, np.ndarray]:
    L, mass = _cotangent_operators(V, F)
    M = sp.diags(mass)
    shift = -1e-6 * float(np.mean(L.diagonal() / mass))
    values, vectors = eigsh(L.tocsc(), k=2, M=M.tocsc(), sigma=shift, which="LM", tol=1e-12)
    order = np.argsort(values)
    return float(values[order[1]]), vectors[:, order[1]]


@pytest.fixture(scope="module")
def spot_trees():
    mesh = load_mesh(shared_mesh_path("real", "spot.obj"))
    return {j: build_tree(mesh.vertices, mesh.faces, j, seed=4) for j in range(4)}


@pytest.mark.parametrize("level", [0, 1, 2])
def test_every_patch_is_cut_along_its_own_independently_solved_fiedler_vector(spot_trees, level):
    before, after = spot_trees[level], spot_trees[level + 1]
    n_old = len(before.vertices)
    assert np.array_equal(after.vertices[:n_old], before.vertices)  # the prefix of the build is the same
    checked = 0
    for node in before.nodes_at(level):
        if after.node_split_kind[node] != SplitKind.FIEDLER:
            continue
        mine = before.labels == node
        used, local = np.unique(before.faces[mine], return_inverse=True)
        F = local.reshape(-1, 3)
        V = before.vertices[used]
        eigenvalue, f = _fiedler(V, F)
        # the eigenvalue, to the solvers' precision
        assert np.isclose(after.node_eigenvalue[node], eigenvalue, rtol=1e-6), (node, eigenvalue)
        # the side every old vertex of the patch ended on (its triangles of this patch at level + 1)
        child = after.labels_at(level + 1)
        in_patch = np.flatnonzero(after.labels_at(level) == node)
        corners = after.faces[in_patch]
        side = np.full(len(used), -1)
        position = np.searchsorted(used, corners)
        old = corners < n_old
        side[position[old]] = (child[in_patch][:, None] == 2 * node).repeat(3, axis=1)[old]
        assert (side >= 0).all()
        sign = f > 0
        if np.mean(sign == side.astype(bool)) < 0.5:
            sign = ~sign  # an eigenvector's sign is arbitrary
        wrong = sign != side.astype(bool)
        # The builder moves the pieces of a cut child other than its largest to the sibling: those
        # are the only vertices allowed on the other side, and nothing else.
        _, mass = _cotangent_operators(V, F)
        allowed = _not_largest_pieces(F, len(V), sign, mass)
        assert not (wrong & ~allowed).any(), (node, int(wrong.sum()), int((wrong & ~allowed).sum()))
        checked += 1
    assert checked == len(before.nodes_at(level))


def _not_largest_pieces(F: np.ndarray, n: int, sign: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Vertices in a connected piece of their sign region other than its largest (by mass)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    same = sign[e[:, 0]] == sign[e[:, 1]]
    graph = sp.coo_matrix((np.ones(int(same.sum())), (e[same, 0], e[same, 1])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    out = np.zeros(n, dtype=bool)
    for s in (False, True):
        pieces = np.unique(piece[sign == s])
        if len(pieces) <= 1:
            continue
        weight = np.bincount(piece, weights=mass * (sign == s), minlength=piece.max() + 1)
        largest = pieces[np.argmax(weight[pieces])]
        out |= (sign == s) & (piece != largest)
    return out


# ------------------------------------------------------------------ the adaptive mesh's manifold repair
def test_fiedler_adaptive_repairs_a_known_manifold_violation(tmp_path):
    """On this torus's tree the adaptive antichain of 16 patches has 8 closed-ball violations (its
    dual has 8 edges on more than two triangles): ``fiedler adaptive`` must write a manifold torus."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from fiedler.core.analysis.adaptive import adaptive_mesh
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh import shapes
    from fiedler.core.tree.treefile import load_tree

    program = str(Path(sys.executable).with_name("fiedler"))
    mesh = tmp_path / "torus.off"
    save_mesh(mesh, *shapes.torus(1.0, 0.35, 48, 16))
    tree_path = tmp_path / "torus.npz"
    assert subprocess.run([program, "build", str(mesh), "--levels", "9", "--seed", "0", "-o", str(tree_path)],
                          capture_output=True, timeout=300).returncode == 0
    raw = adaptive_mesh(load_tree(tree_path), 16, by="feature")  # the violation, before any repair
    assert _edge_face_counts(raw.faces).max() > 2
    out = tmp_path / "adaptive.ply"
    run = subprocess.run([program, "adaptive", str(tree_path), "--vertices", "16", "-o", str(out), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "repaired" in json.loads(run.stdout)["closed_ball_repair"]
    written = load_mesh(out)  # the loader refuses non-manifold edges, and the counts are checked here again
    counts = _edge_face_counts(written.faces)
    assert (counts == 2).all()  # closed, every edge on exactly two triangles
    assert len(written.vertices) - len(counts) + len(written.faces) == 0  # Euler characteristic of a torus


def _edge_face_counts(faces: np.ndarray) -> np.ndarray:
    """Triangles on every undirected edge, counted here from the faces alone."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(edges, axis=0, return_counts=True)[1]
