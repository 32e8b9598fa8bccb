"""Faulty inputs: the shared faulty meshes, and random or truncated files, give a clear MeshError or a reported repair."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from fiedler.core.errors import MeshError
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh.shapes import icosphere

# --------------------------------------------------------------------------- shared faulty meshes


@pytest.mark.parametrize("name,pattern", [
    ("empty.obj", r"empty\.obj: empty file$"),
    ("truncated.ply", r"truncated PLY file: the header promises 3 'vertex' and 1 'face' records"),
    ("nan-vertex.obj", r"vertex 3 \(counting from 1\) of 4 has a NaN coordinate \(nan, 1\.0, 0\.0\)"),
    ("bad-index.obj", r"face 2 \(counting from 1\) of 2 refers to vertex index 9, out of range: "
                      r"the file has 3 vertices \(indices from 1 to 3\)"),
    ("random-bytes.ply", r"not a PLY/mesh file"),
    ("truck.obj", r"54 non-manifold edges \(shared by more than two triangles\)"),
    ("beetle.obj", r"47 non-manifold edges \(shared by more than two triangles\)"),
])
def test_faulty_mesh_is_refused_with_a_clear_message(shared_mesh, name, pattern):
    path = shared_mesh("faulty", name)
    with pytest.raises(MeshError, match=pattern) as error:
        load_mesh(path)
    message = str(error.value)
    assert message.startswith(str(path)) and "\n" not in message


def test_degenerate_obj_keeps_one_triangle(shared_mesh):
    mesh = load_mesh(shared_mesh("faulty", "degenerate.obj"))
    assert mesh.faces.tolist() == [[0, 1, 2]]
    np.testing.assert_array_equal(mesh.vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert mesh.repairs == ["dropped 1 zero-area face (collinear corners)", "dropped 1 unreferenced vertex",
                            "open surface: 1 boundary loop"]


def test_stanford_bunny_drops_unreferenced_vertices_and_reports_holes(shared_mesh):
    mesh = load_mesh(shared_mesh("faulty", "stanford-bunny.obj"))
    assert mesh.n_input_vertices == 35947 and len(mesh.vertices) == 35947 - 1113
    assert len(mesh.faces) == 69451
    assert mesh.n_boundary_loops == 5 and mesh.n_components == 1
    assert mesh.repairs == ["dropped 1113 unreferenced vertices", "open surface: 5 boundary loops"]
    assert mesh.euler_characteristic == 2 - 5  # a sphere with 5 holes


def test_cow_non_manifold_vertex_is_split(shared_mesh):
    mesh = load_mesh(shared_mesh("faulty", "cow.obj"))
    assert mesh.n_input_vertices == 2903 and len(mesh.vertices) == 2904 and len(mesh.faces) == 5804
    assert mesh.repairs == ["split 1 non-manifold vertex (several fans of triangles meeting at one point) "
                            "by adding 1 vertex copy"]
    assert mesh.n_components == 1 and mesh.n_boundary_loops == 0 and mesh.euler_characteristic == 2
    # the copy sits where its original is
    copy = mesh.vertices[-1]
    assert np.count_nonzero(np.all(mesh.vertices == copy, axis=1)) == 2


def test_ogre_is_accepted_with_its_44_components(shared_mesh):
    # what the file really has: 44 components, open (9 boundary loops), 9 exactly duplicated
    # vertices and 4 zero-area (collinear) faces
    mesh = load_mesh(shared_mesh("faulty", "ogre.obj"))
    assert mesh.n_components == 44 and mesh.n_boundary_loops == 9
    assert len(mesh.vertices) == 62194 - 9 and len(mesh.faces) == 124008 - 4
    assert mesh.repairs == ["merged 9 duplicated vertices (exactly equal coordinates)",
                            "dropped 4 zero-area faces (collinear corners)",
                            "44 connected components", "open surface: 9 boundary loops"]


# --------------------------------------------------------------------------- fuzz-ish robustness


def _valid_files() -> dict[str, bytes]:
    """A small valid mesh in every format and flavour the loader reads."""
    v, f = icosphere(1)
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory() as folder:
        for ext in ("ply", "obj", "off", "stl"):
            path = Path(folder) / f"m.{ext}"
            save_mesh(path, v, f, face_data={"patch": np.arange(len(f), dtype=np.int32)} if ext == "ply" else None)
            files[ext] = path.read_bytes()
    header = (f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
              f"property float z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    files["ascii.ply"] = (header + "".join(f"{a!r} {b!r} {c!r}\n" for a, b, c in v.tolist())
                          + "".join(f"3 {a} {b} {c}\n" for a, b, c in f.tolist())).encode()
    files["ascii.stl"] = ("solid s\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {a!r} {b!r} {c!r}\n" for a, b, c in v[t].tolist())
        + "endloop\nendfacet\n" for t in f) + "endsolid s\n").encode()
    return files


VALID = _valid_files()


def _load_or_mesh_error(path: Path) -> bool:
    """True if the file loaded, False if it raised MeshError; any other exception fails the test."""
    try:
        mesh = load_mesh(path)
    except MeshError as error:
        assert "\n" not in str(error) and str(error).startswith(str(path))
        return False
    assert len(mesh.faces) > 0 and mesh.faces.max() < len(mesh.vertices)
    assert np.all(np.isfinite(mesh.vertices))
    return True


@pytest.mark.parametrize("kind", sorted(VALID))
def test_valid_small_files_load(tmp_path, kind):
    path = tmp_path / f"m.{kind.split('.')[-1]}"
    path.write_bytes(VALID[kind])
    assert _load_or_mesh_error(path)


@pytest.mark.parametrize("ext", ["ply", "obj", "off", "stl"])
def test_random_bytes_are_refused(tmp_path, rng, ext):
    for k in range(40):
        path = tmp_path / f"r{k}.{ext}"
        path.write_bytes(rng.bytes(int(rng.integers(1, 4000))))
        assert not _load_or_mesh_error(path)


@pytest.mark.parametrize("kind", sorted(VALID))
def test_truncated_copies_fail_cleanly(tmp_path, rng, kind):
    data = VALID[kind]
    ext = kind.split(".")[-1]
    binary = kind in ("ply", "stl")
    cuts = sorted(set(rng.integers(1, len(data) - 1, 40).tolist()) | set(range(1, 300, 11)))
    for cut in cuts:
        path = tmp_path / f"t{cut}.{ext}"
        path.write_bytes(data[:cut])
        loaded = _load_or_mesh_error(path)
        if binary:  # the header promises more than the file holds
            assert not loaded, f"{kind} cut at {cut} bytes loaded"


@pytest.mark.parametrize("kind", sorted(VALID))
def test_corrupted_copies_fail_cleanly(tmp_path, rng, kind):
    data = VALID[kind]
    ext = kind.split(".")[-1]
    for k in range(60):
        corrupted = np.frombuffer(data, dtype=np.uint8).copy()
        where = rng.integers(0, len(data), int(rng.integers(1, 12)))
        corrupted[where] = rng.integers(0, 256, len(where))
        if k % 3 == 0:  # a valid start followed by garbage
            corrupted = np.frombuffer(data[:int(rng.integers(1, 400))] + rng.bytes(int(rng.integers(1, 400))),
                                      dtype=np.uint8)
        path = tmp_path / f"c{k}.{ext}"
        path.write_bytes(corrupted.tobytes())
        _load_or_mesh_error(path)


@pytest.mark.parametrize("ext,header", [
    ("ply", b"ply\nformat ascii 1.0\nelement vertex 999999999999\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 999999999999\nproperty list uint int vertex_indices\nend_header\n0 0 0\n"),
    ("ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 1\nproperty list int int vertex_indices\nend_header\n"
            + bytes(36) + b"\xff\xff\xff\x7f" + bytes(12)),
    ("off", b"OFF\n999999999999 999999999999 0\n0 0 0\n"),
    ("stl", bytes(80) + b"\xff\xff\xff\xff" + bytes(50)),
])
def test_absurd_counts_fail_fast(tmp_path, ext, header):
    path = tmp_path / f"huge.{ext}"
    path.write_bytes(header)
    with pytest.raises(MeshError, match="truncated"):
        load_mesh(path)
