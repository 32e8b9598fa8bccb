"""Faulty inputs: the shared faulty meshes, random, truncated and corrupted files.

Each case states its right outcome: a clear MeshError naming the file, or a load (with the
repairs reported) of exactly the mesh the bytes describe.
"""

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


# The right outcome of a truncated or corrupted copy, decided by what the bytes say, parsed here
# independently of the loader: a text file whose prefix is still a complete file (OBJ: every
# line whole; OFF/PLY: as many numbers as the header announces, the last one possibly shortened)
# is a valid mesh and must load as exactly that mesh (unless its triangles share an edge three
# times: refused as non-manifold); any other prefix is a truncated file and must be refused.


def _reference_text(kind: str, data: bytes):
    """(vertices, faces) the bytes describe, or None when they are not a complete file."""
    text = data.decode("ascii")
    if kind == "obj":
        vertices, faces = [], []
        for line in text.split("\n"):
            words = line.split()
            if not words or words[0] == "#":
                continue
            try:
                if words[0] == "v" and len(words) == 4:
                    vertices.append([float(w) for w in words[1:]])
                elif words[0] == "f" and len(words) == 4:
                    faces.append([int(w) - 1 for w in words[1:]])
                else:
                    return None
            except ValueError:
                return None
    else:
        words = text.split()
        try:
            if kind == "ascii.ply":
                body = words[words.index("end_header") + 1:]
                n_v, n_f = int(words[words.index("vertex") + 1]), int(words[words.index("face") + 1])
            else:
                if words[0] != "OFF":
                    return None
                n_v, n_f, body = int(words[1]), int(words[2]), words[4:]
                int(words[3])
        except (ValueError, IndexError):
            return None  # the header itself is cut
        if len(body) != 3 * n_v + 4 * n_f:
            return None
        vertices = np.array(body[:3 * n_v], dtype=float).reshape(-1, 3).tolist()
        faces = np.array(body[3 * n_v:], dtype=np.int64).reshape(-1, 4)[:, 1:].tolist()
    if not faces or any(not 0 <= i < len(vertices) for face in faces for i in face):
        return None
    return np.array(vertices), np.array(faces)


def _triangles(vertices, faces) -> set:
    """Triangles as sets of corner coordinates (independent of numbering and orientation)."""
    return {frozenset(map(tuple, vertices[face].tolist())) for face in faces if len(set(face.tolist())) == 3}


def _edge_multiplicity(faces) -> int:
    """Most triangles on one edge, after dropping faces like "f 3 5 3" and repeated faces (the repairs)."""
    faces = np.unique(np.sort(faces, axis=1), axis=0)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])]
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return int(np.unique(edges, axis=0, return_counts=True)[1].max())


def _assert_right_outcome(path: Path, kind: str, data: bytes) -> None:
    reference = _reference_text(kind, data)
    if reference is None or not _triangles(*reference):  # incomplete, or only faces like "f 3 5 3"
        with pytest.raises(MeshError) as error:
            load_mesh(path)
        message = str(error.value)
        assert message.startswith(f"{path}: ") and "\n" not in message, message
        return
    if _edge_multiplicity(reference[1]) > 2:
        with pytest.raises(MeshError, match=f"^{path}: .*non-manifold edge"):
            load_mesh(path)
        return
    mesh = load_mesh(path)
    assert _triangles(mesh.vertices, mesh.faces) == _triangles(*reference), f"{path.name} is not what its bytes say"


TEXT_KINDS = ["ascii.ply", "obj", "off"]


@pytest.mark.parametrize("kind", TEXT_KINDS)
def test_truncated_text_copies_load_only_when_still_complete(tmp_path, kind):
    data = VALID[kind]
    ext = kind.split(".")[-1]
    loaded = 0
    for cut in sorted(set(range(1, len(data), 3)) | set(range(len(data) - 60, len(data)))):
        if kind == "obj" and _ends_in_a_short_face(data[:cut]):
            continue  # a known defect, kept failing in test_a_cut_obj_face_statement_is_refused
        path = tmp_path / f"t.{ext}"
        path.write_bytes(data[:cut])
        _assert_right_outcome(path, kind, data[:cut])
        loaded += _reference_text(kind, data[:cut]) is not None
    # OFF and PLY announce their counts: only the cuts inside the last number or its newline
    # leave a complete file; an OBJ cut after any whole face line is an OBJ of fewer faces
    assert loaded == 2 if kind != "obj" else loaded > 50, loaded  # the sweep does reach the loading branch


def _ends_in_a_short_face(data: bytes) -> bool:
    last = data.split(b"\n")[-1].split()
    return bool(last) and last[0] == b"f" and len(last) < 4


@pytest.mark.parametrize("last", ["f", "f 1", "f 1 2"])
def test_a_cut_obj_face_statement_is_refused(tmp_path, last):
    path = tmp_path / "cut.obj"
    path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n{last}")
    with pytest.raises(MeshError, match=f"^{path}: "):
        load_mesh(path)


def test_truncated_ascii_stl_is_refused_until_endsolid(tmp_path):
    data = VALID["ascii.stl"]
    end = data.index(b"endsolid") + len(b"endsolid")
    wrongly_loaded = []
    for cut in range(1, len(data), 7):
        path = tmp_path / "t.stl"
        path.write_bytes(data[:cut])
        try:
            load_mesh(path)
            wrongly_loaded += [cut] if cut < end else []
        except MeshError as error:
            assert str(error).startswith(f"{path}: ") and cut < end
    assert wrongly_loaded == []


@pytest.mark.parametrize("kind", ["ply", "stl"])
def test_truncated_binary_copies_are_refused(tmp_path, rng, kind):
    data = VALID[kind]  # the header (PLY) or the triangle count (STL) promises more than the file holds
    for cut in sorted(set(rng.integers(1, len(data) - 1, 40).tolist()) | set(range(1, 300, 11))):
        path = tmp_path / f"t{cut}.{kind}"
        path.write_bytes(data[:cut])
        with pytest.raises(MeshError) as error:
            load_mesh(path)
        assert str(error.value).startswith(f"{path}: ") and "\n" not in str(error.value)


def _first_vertex_and_face(kind: str, data: bytes):
    """Where the first vertex's x and the first face's first index are: (line, word) or byte offsets."""
    n_v = len(icosphere(1)[0])
    if kind == "ply":
        start = data.index(b"end_header\n") + len(b"end_header\n")
        return start, start + 24 * n_v + 1, "<d", n_v  # double x y z, then uchar count + int indices
    if kind == "stl":
        return 84 + 12, None, "<f", None  # 80-byte header, count, then normal + corners (float32)
    lines = data.decode().split("\n")
    if kind == "obj":
        v = next(i for i, line in enumerate(lines) if line.startswith("v "))
        return (v, 1), (next(i for i, line in enumerate(lines) if line.startswith("f ")), 1), None, n_v + 1
    if kind == "ascii.stl":
        return (next(i for i, line in enumerate(lines) if line.startswith("vertex ")), 1), None, None, None
    v = 2 if kind == "off" else lines.index("end_header") + 1
    return (v, 0), (v + n_v, 1), None, n_v


def corrupted(kind: str, how: str) -> bytes | None:
    import struct

    data = VALID[kind]
    x, index, fmt, bad = _first_vertex_and_face(kind, data)
    if kind in ("ply", "stl"):
        out = bytearray(data)
        size = struct.calcsize(fmt)
        value = {"nan": float("nan"), "inf": float("inf"),
                 "moved": struct.unpack(fmt, data[x:x + size])[0] + 0.25}.get(how)
        if value is not None:
            out[x:x + size] = struct.pack(fmt, value)
        elif how == "index" and index is not None:
            out[index:index + 4] = struct.pack("<i", bad)
        elif how == "tail":  # one whole record more than the header announces
            out += b"\x03" + struct.pack("<4i", 0, 1, 2, 0) if kind == "ply" else bytes(50)
        elif how == "magic":
            out[:3] = b"plx" if kind == "ply" else out[:3]
            if kind == "stl":
                out[80:84] = struct.pack("<I", 81)
        else:
            return None
        return bytes(out)
    lines = data.decode().split("\n")

    def put(where, word):
        words = lines[where[0]].split(" ")
        words[where[1]] = word
        lines[where[0]] = " ".join(words)

    original = lines[x[0]].split(" ")[x[1]]
    if how in ("nan", "inf", "word", "moved"):
        put(x, {"nan": "nan", "inf": "inf", "word": "x1", "moved": repr(float(original) + 0.25)}[how])
    elif how == "index" and index is not None:
        put(index, str(bad))
    elif how == "tail" and kind != "ascii.stl":
        lines.insert(len(lines) - 1, "unknown 1 2 3")
    elif how == "magic" and kind != "obj":
        lines[0] = lines[0].replace("solid", "solix").replace("ply", "plx").replace("OFF", "OFX")
    else:
        return None
    return "\n".join(lines).encode()


CORRUPTIONS = {  # what is wrong -> the right outcome: a message (refused) or "loads"
    "nan": "NaN coordinate|non-finite",
    "inf": "infinite coordinate|non-finite",
    "word": "'x1' is not a number",
    "index": "out of range",
    "magic": "not an? (PLY|OFF|STL)|truncated or not an STL",
    # one more record than announced: a wrong count in the header; an OBJ statement the
    # reader does not know is skipped, as OBJ readers do (the mesh is the same)
    "tail": "holds more data|header announces|loads",
    # a coordinate changed to another finite number: a valid mesh, the vertex is moved
    "moved": "loads",
}


# every corruption a format can have (STL has no indices, OBJ no magic word, binary no words)
CORRUPTED = [(kind, how) for kind in sorted(VALID) for how in sorted(CORRUPTIONS) if corrupted(kind, how)]


@pytest.mark.parametrize("kind,how", CORRUPTED)
def test_corrupted_copies_have_the_right_outcome(tmp_path, kind, how):
    content = corrupted(kind, how)
    path = tmp_path / f"c.{kind.split('.')[-1]}"
    path.write_bytes(content)
    reference = load_mesh(_write(tmp_path / f"ok.{kind.split('.')[-1]}", VALID[kind]))
    expected = CORRUPTIONS[how]
    if how == "tail" and kind == "obj":
        expected = "loads"
    if expected != "loads":
        with pytest.raises(MeshError, match=f"^{path}: .*({expected})") as error:
            load_mesh(path)
        assert "\n" not in str(error.value)
        return
    mesh = load_mesh(path)
    if how == "tail":
        np.testing.assert_array_equal(mesh.vertices, reference.vertices)
        np.testing.assert_array_equal(mesh.faces, reference.faces)
        return
    # moved: exactly one corner is somewhere else; with shared vertices the mesh is otherwise the
    # same, a triangle soup (STL) comes apart there (one vertex more, one boundary loop)
    shared = kind not in ("stl", "ascii.stl")
    assert len(mesh.vertices) == len(reference.vertices) + (0 if shared else 1)
    assert len(mesh.faces) == len(reference.faces)
    same = np.isin(mesh.vertices.view([("", float)] * 3), reference.vertices.view([("", float)] * 3)).ravel()
    assert np.count_nonzero(~same) == 1
    assert mesh.repairs == ([] if shared else ["open surface: 1 boundary loop"])


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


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
