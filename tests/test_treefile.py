"""Tree files: round trip, determinism, and clear errors for corrupt or foreign files."""

import numpy as np
import pytest

from fiedler.core.errors import ExportError, TreeFileError
from fiedler.core.mesh import shapes
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.treefile import load_tree, save_tree

ARRAYS = ("vertices", "faces", "labels", "input_faces", "node_area", "node_eigenvalue", "node_nodal_length",
          "node_split", "node_split_kind", "node_reason")


@pytest.fixture(scope="module")
def tree():
    v, f = shapes.torus(1.0, 0.4, 32, 12)
    return build_tree(v, f, 5, seed=2, source="torus")


def test_round_trip(tree, tmp_path):
    path = save_tree(tmp_path / "t.npz", tree)
    back = load_tree(path)
    for name in ARRAYS:
        assert np.array_equal(getattr(back, name), getattr(tree, name), equal_nan=True), name
    assert np.isnan(back.level_seconds).all() and len(back.level_seconds) == 5  # timings only when asked for
    timed = load_tree(save_tree(tmp_path / "timed.npz", tree, timings=True))
    assert np.array_equal(timed.level_seconds, tree.level_seconds)
    assert (back.levels, back.seed, back.source, back.n_input_vertices) == (5, 2, "torus", tree.n_input_vertices)
    assert not back.labels.flags.writeable
    assert not list(tmp_path.glob("*.tmp"))


def test_two_builds_with_the_same_seed_give_identical_files(tmp_path):
    v, f = shapes.ellipsoid(2.0, 1.0, 0.7, 3)
    a = save_tree(tmp_path / "a.npz", build_tree(v, f, 6, seed=9))
    b = save_tree(tmp_path / "b.npz", build_tree(v, f, 6, seed=9))
    assert a.read_bytes() == b.read_bytes()  # identical bytes: the wall-clock timings are not stored


@pytest.mark.parametrize("content", [b"", b"not a zip at all", b"PK\x03\x04garbage"])
def test_corrupt_files_are_refused(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(TreeFileError, match="bad.npz"):
        load_tree(path)


def test_truncated_tree_file(tree, tmp_path):
    path = save_tree(tmp_path / "t.npz", tree)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TreeFileError):
        load_tree(path)


def test_foreign_npz_and_wrong_version(tree, tmp_path):
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    with pytest.raises(TreeFileError, match="not a Fiedler tree"):
        load_tree(tmp_path / "other.npz")
    path = save_tree(tmp_path / "t.npz", tree)
    with np.load(path) as data:
        content = dict(data)
    content["version"] = np.array(99)
    np.savez(tmp_path / "v99.npz", **content)
    with pytest.raises(TreeFileError, match="version 99"):
        load_tree(tmp_path / "v99.npz")
    content["version"] = np.array(1)
    content["labels"] = content["labels"][:-1]
    np.savez(tmp_path / "short.npz", **content)
    with pytest.raises(TreeFileError, match="corrupt"):
        load_tree(tmp_path / "short.npz")


def test_missing_file_and_unwritable_folder(tree, tmp_path):
    with pytest.raises(TreeFileError, match="no such file"):
        load_tree(tmp_path / "nope.npz")
    with pytest.raises(ExportError):
        save_tree(tmp_path / "missing" / "t.npz", tree)


def _point_in_triangle_labels(tree, level):
    """Independent oracle: for every input triangle, the label of the refined triangles whose
    centroids lie in it, weighted by area, found by barycentric point location (not face_origin)."""
    V, F = tree.vertices, tree.faces
    labels = tree.labels_at(level)
    centroids = V[F].mean(axis=1)
    areas = tree.face_areas()
    inp = tree.input_faces
    a, b, c = (V[inp[:, i]] for i in range(3))
    best = np.zeros(len(inp), dtype=np.int64)
    for i in range(len(inp)):
        e1, e2 = b[i] - a[i], c[i] - a[i]
        n = np.cross(e1, e2)
        d = centroids - a[i]
        plane = np.abs(d @ n) <= 1e-9 * np.linalg.norm(n)
        inv = np.linalg.pinv(np.stack([e1, e2], axis=1))
        uv = d[plane] @ inv.T
        inside = np.flatnonzero(plane)[(uv >= -1e-9).all(axis=1) & (uv.sum(axis=1) <= 1 + 1e-9)]
        sums = np.bincount(labels[inside], weights=areas[inside])
        best[i] = int(np.argmax(sums))
    return best


def test_input_labels_are_the_patch_holding_most_of_each_input_triangle(tmp_path):
    v, f = shapes.rectangle(2.0, 1.0, 12, 6)
    tree = build_tree(v, f, 4, seed=0)
    assert tree.face_origin is not None and len(tree.face_origin) == len(tree.faces)
    back = load_tree(save_tree(tmp_path / "r.npz", tree))
    for level in (1, 3, 4):
        assert np.array_equal(back.input_labels(level), _point_in_triangle_labels(tree, level))


def test_altered_face_origin_is_refused(tree, tmp_path):
    path = save_tree(tmp_path / "t.npz", tree)
    with np.load(path) as data:
        members = {name: data[name] for name in data.files}
    origin = members["face_origin"].copy()
    origin[[0, -1]] = origin[[-1, 0]] if origin[0] != origin[-1] else (origin[0] + 1) % len(tree.input_faces)
    members["face_origin"] = origin
    bad = tmp_path / "bad.npz"
    np.savez(bad, **members)
    with pytest.raises(TreeFileError, match="face_origin"):
        load_tree(bad)
