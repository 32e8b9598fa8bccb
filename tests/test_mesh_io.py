"""Reading, repairing and writing meshes (fiedler.core.formats.loading): small hand-made files and the shared meshes."""

from __future__ import annotations

import os
import shutil
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from fiedler.core.errors import ExportError, MeshError
from fiedler.core.formats import loading as mesh_io
from fiedler.core.formats.common import decode_tristrips, fan_triangulate
from fiedler.core.formats.loading import LoadedMesh, load_mesh, read_ply_face_property, save_mesh
from fiedler.core.mesh.shapes import icosphere, rectangle, torus

# --------------------------------------------------------------------------- helpers

TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)  # outward


def write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def corners(mesh: LoadedMesh) -> np.ndarray:
    """(m, 3, 3) corner positions: comparable whatever the vertex numbering."""
    return mesh.vertices[mesh.faces]


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    p = vertices[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def directed_edges_unique(faces: np.ndarray) -> bool:
    """Consistent orientation: no directed edge appears twice."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return len(np.unique(e, axis=0)) == len(e)


# --------------------------------------------------------------------------- LoadedMesh


def test_loaded_mesh_is_frozen_with_the_contract_types(tmp_path):
    path = tmp_path / "t.obj"
    save_mesh(path, TETRA_V, TETRA_F)
    mesh = load_mesh(path)
    assert mesh.vertices.dtype == np.float64 and mesh.vertices.shape == (4, 3)
    assert mesh.faces.dtype == np.int64 and mesh.faces.shape == (4, 3)
    assert mesh.path == str(path)
    assert mesh.repairs == [] and mesh.n_components == 1 and mesh.n_boundary_loops == 0
    assert mesh.n_input_vertices == 4 and mesh.n_input_faces == 4 and mesh.format == "obj"
    assert mesh.euler_characteristic == 2
    with pytest.raises(AttributeError):
        mesh.path = "other"  # type: ignore[misc]


# --------------------------------------------------------------------------- OBJ


def test_obj_slash_forms_negative_indices_and_ignored_lines(tmp_path):
    text = """# comment
mtllib x.mtl
o thing
v 0 0 0
v 1 0 0 1.0
v 0 1 0
vt 0 0
vt 1 0
vn 0 0 1
g group
usemtl m
s off
f 1/1/1 3/2/1 2//1
v 0 0 1
f -1/1 -4/2 -3
f 1 4 3
f 2/1 3/1 4/1
l 1 2
f 1 2 3 # a duplicate with a comment
"""
    mesh = load_mesh(write(tmp_path, "forms.obj", text))
    assert len(mesh.vertices) == 4
    np.testing.assert_array_equal(mesh.faces, [[0, 2, 1], [3, 0, 1], [0, 3, 2], [1, 2, 3]])
    assert mesh.repairs == ["dropped 1 duplicated face (same three vertices)"]


def test_obj_polygons_are_fan_triangulated(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 2 0.5 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4 5\n"
    mesh = load_mesh(write(tmp_path, "pentagon.obj", text))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    assert mesh.n_input_faces == 1 and mesh.n_boundary_loops == 1
    assert mesh.notes == ["triangulated 1 polygon with more than 3 sides (fan): 3 triangles in all"]


def test_obj_does_not_split_texture_seams(tmp_path):
    # two triangles sharing the edge 2-3 with different texture coordinates on each side
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nvt 0.5 0.5\n"
            "f 1/1 2/2 3/3\nf 2/5 4/4 3/5\n")
    mesh = load_mesh(write(tmp_path, "seam.obj", text))
    assert len(mesh.vertices) == 4 and mesh.n_components == 1 and mesh.n_boundary_loops == 1


def test_obj_with_crlf_and_indented_lines(tmp_path):
    text = "  v 0 0 0\r\n\tv 1 0 0\r\nv 0 1 0\r\n  f 1 2 3\r\n"
    mesh = load_mesh(write(tmp_path, "crlf.obj", text))
    assert mesh.faces.tolist() == [[0, 1, 2]]


@pytest.mark.parametrize("index", ["0", "4", "-4"])
def test_obj_index_zero_or_beyond_is_refused(tmp_path, index):
    path = write(tmp_path, "bad.obj", f"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 {index} 2\n")
    with pytest.raises(MeshError, match=r"face 2 .*out of range"):
        load_mesh(path)


def test_obj_vertex_with_two_coordinates_is_refused(tmp_path):
    with pytest.raises(MeshError, match="fewer than 3 coordinates"):
        load_mesh(write(tmp_path, "short.obj", "v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"))


def test_obj_garbage_number_is_refused(tmp_path):
    with pytest.raises(MeshError, match="not a number"):
        load_mesh(write(tmp_path, "word.obj", "v 0 zero 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"))


# --------------------------------------------------------------------------- OFF


def test_off_variants_comments_and_colours(tmp_path):
    body = "0 0 0 {c}\n1 0 0 {c}\n0 1 0 {c}\n0 0 1 {c}\n"
    faces = "3 0 2 1\n3 0 1 3 255 0 0\n3 0 3 2\n3 1 2 3\n"
    for header, extra in [("OFF", ""), ("COFF", "255 255 255 255"), ("NOFF", "0 0 1"), ("CNOFF", "0 0 1 1 1 1 1")]:
        text = f"# made by hand\n{header}\n# counts follow\n4 4 6\n" + body.format(c=extra) + faces
        mesh = load_mesh(write(tmp_path, f"{header}.off", text))
        np.testing.assert_array_equal(mesh.vertices, TETRA_V)
        np.testing.assert_array_equal(mesh.faces, TETRA_F)


def test_off_counts_on_header_line_and_quads(tmp_path):
    text = "OFF 4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"
    mesh = load_mesh(write(tmp_path, "quad.off", text))
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3]])


def test_off_not_one_record_per_line(tmp_path):
    text = "OFF\n4 4 6\n0 0 0 1 0 0 0 1 0\n0 0 1\n3 0 2 1 3 0 1 3\n3 0 3 2 3 1 2 3\n"
    mesh = load_mesh(write(tmp_path, "packed.off", text))
    np.testing.assert_array_equal(mesh.faces, TETRA_F)


def test_off_truncated_and_not_off(tmp_path):
    with pytest.raises(MeshError, match="truncated"):
        load_mesh(write(tmp_path, "short.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n"))
    with pytest.raises(MeshError, match="not an OFF"):
        load_mesh(write(tmp_path, "other.off", "PLY\n3 1 0\n"))


# --------------------------------------------------------------------------- PLY


def ply_header(fmt: str, nv: int, nf: int, face_props: str, vertex_props: str = "property float x\n"
               "property float y\nproperty float z\n", face_element: str = "face") -> bytes:
    return (f"ply\nformat {fmt} 1.0\ncomment test\nelement vertex {nv}\n{vertex_props}"
            f"element {face_element} {nf}\n{face_props}end_header\n").encode()


@pytest.mark.parametrize("fmt", ["binary_little_endian", "binary_big_endian"])
@pytest.mark.parametrize("count_type,index_type", [("uchar", "int"), ("uint8", "uint32"), ("int", "int"),
                                                   ("ushort", "uint"), ("uchar", "ushort")])
def test_binary_ply_list_types(tmp_path, fmt, count_type, index_type):
    o = "<" if fmt == "binary_little_endian" else ">"
    codes = {"uchar": "B", "uint8": "B", "int": "i", "ushort": "H", "uint": "I", "uint32": "I"}
    data = ply_header(fmt, 4, 4, f"property list {count_type} {index_type} vertex_indices\nproperty int patch\n")
    data += struct.pack(f"{o}12f", *TETRA_V.ravel())
    for k, face in enumerate(TETRA_F):
        data += struct.pack(f"{o}{codes[count_type]}3{codes[index_type]}i", 3, *face, 10 + k)
    mesh = load_mesh(write(tmp_path, "t.ply", data))
    np.testing.assert_array_equal(mesh.vertices, TETRA_V)
    np.testing.assert_array_equal(mesh.faces, TETRA_F)
    np.testing.assert_array_equal(mesh.face_data["patch"], [10, 11, 12, 13])


def test_binary_ply_mixed_polygons_and_extra_elements(tmp_path):
    # a quad and two triangles: irregular list lengths, followed by an element the loader skips
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], dtype=np.float64)
    data = ply_header("binary_little_endian", 5, 3, "property uchar flags\nproperty list uchar int vertex_index\n",
                      "property double x\nproperty double y\nproperty double z\n")
    data = data.replace(b"end_header\n", b"element edge 1\nproperty int a\nproperty int b\nend_header\n")
    data += vertices.astype("<f8").tobytes()
    data += struct.pack("<BB4i", 7, 4, 0, 3, 2, 1)
    data += struct.pack("<BB3i", 8, 3, 0, 1, 4) + struct.pack("<BB3i", 9, 3, 1, 2, 4)
    data += struct.pack("<2i", 0, 1)
    mesh = load_mesh(write(tmp_path, "mixed.ply", data))
    np.testing.assert_array_equal(mesh.faces, [[0, 3, 2], [0, 2, 1], [0, 1, 4], [1, 2, 4]])
    np.testing.assert_array_equal(mesh.face_data["flags"], [7, 7, 8, 9])  # the quad's value repeats
    assert mesh.n_boundary_loops == 1


def test_ascii_ply_with_face_property_and_quads(tmp_path):
    data = ply_header("ascii", 5, 3, "property list uchar int vertex_indices\nproperty int patch\n")
    data += b"0 0 0\n1 0 0\n1 1 0\n0 1 0\n0.5 0.5 1\n4 0 3 2 1 5\n3 0 1 4 6\n3 1 2 4 6\n"
    mesh = load_mesh(write(tmp_path, "a.ply", data))
    np.testing.assert_array_equal(mesh.faces, [[0, 3, 2], [0, 2, 1], [0, 1, 4], [1, 2, 4]])
    np.testing.assert_array_equal(read_ply_face_property(mesh.path, "patch"), [5, 5, 6, 6])
    with pytest.raises(MeshError, match="no face property 'label'"):
        read_ply_face_property(mesh.path, "label")


def test_decode_tristrips_alternates_winding_restarts_and_drops_degenerates():
    strips = np.array([0, 1, 2, 3, 3, 4, -1, 5, 6, 7])
    # (2, 3, 3) and (3, 3, 4) are the degenerate turn triangles; (1, 2, 3) is odd, so reversed
    np.testing.assert_array_equal(decode_tristrips(strips), [[0, 1, 2], [2, 1, 3], [5, 6, 7]])


def test_tristrip_grid_comes_out_consistently_oriented(tmp_path):
    # a 2 x 3 grid of quads as two strips, each strip a row: x varies fastest
    nx, ny = 4, 3
    xy = np.array([[x, y, 0.0] for y in range(ny) for x in range(nx)])
    strips = []
    for row in range(ny - 1):
        strip = []
        for x in range(nx):
            strip += [(row + 1) * nx + x, row * nx + x]
        strips += strip + [-1]
    strips = strips[:-1]
    data = ply_header("binary_little_endian", len(xy), 1, "property list int int vertex_indices\n",
                      face_element="tristrips")
    data += xy.astype("<f4").tobytes() + struct.pack(f"<i{len(strips)}i", len(strips), *strips)
    mesh = load_mesh(write(tmp_path, "strips.ply", data))
    assert len(mesh.faces) == 2 * (nx - 1) * (ny - 1)
    assert mesh.repairs == ["open surface: 1 boundary loop"]  # nothing had to be flipped
    p = corners(mesh)
    normals = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(normals[:, 2] == normals[0, 2]) and normals[0, 2] != 0


def test_ply_with_vertices_but_no_faces_never_passes(tmp_path):
    data = ply_header("ascii", 3, 0, "property list uchar int vertex_indices\n") + b"0 0 0\n1 0 0\n0 1 0\n"
    with pytest.raises(MeshError, match="no faces"):
        load_mesh(write(tmp_path, "cloud.ply", data))
    cloud = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
             b"property float z\nend_header\n" + np.zeros(9, "<f4").tobytes())
    with pytest.raises(MeshError, match="no faces"):
        load_mesh(write(tmp_path, "points.ply", cloud))


def test_ply_header_problems(tmp_path):
    with pytest.raises(MeshError, match="end_header"):
        load_mesh(write(tmp_path, "h1.ply", b"ply\nformat ascii 1.0\nelement vertex 3\n"))
    with pytest.raises(MeshError, match="unknown PLY format"):
        load_mesh(write(tmp_path, "h2.ply", b"ply\nformat binary_middle_endian 1.0\nend_header\n"))
    with pytest.raises(MeshError, match="header"):
        load_mesh(write(tmp_path, "h3.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n"))
    with pytest.raises(MeshError, match="x, y, z"):
        load_mesh(write(tmp_path, "h4.ply", ply_header("ascii", 3, 1, "property list uchar int vertex_indices\n",
                                                        "property float u\n") + b"0\n0\n0\n3 0 1 2\n"))


# --------------------------------------------------------------------------- STL


def test_ascii_and_binary_stl_join_equal_corners(tmp_path):
    p = TETRA_V[TETRA_F]
    text = "solid t\n" + "".join(
        "  facet normal 0 0 0\n    outer loop\n" + "".join(f"      vertex {x!r} {y!r} {z!r}\n" for x, y, z in tri)
        + "    endloop\n  endfacet\n" for tri in p.tolist()) + "endsolid t\n"
    ascii_mesh = load_mesh(write(tmp_path, "a.stl", text))
    binary_mesh = load_mesh(write(tmp_path, "b.stl", mesh_io.writers.stl_bytes(TETRA_V, TETRA_F)))
    for mesh in (ascii_mesh, binary_mesh):
        assert len(mesh.vertices) == 4 and len(mesh.faces) == 4
        np.testing.assert_array_equal(corners(mesh), p)
        assert mesh.n_boundary_loops == 0 and mesh.n_components == 1


def test_binary_stl_whose_header_starts_with_solid(tmp_path):
    data = bytearray(mesh_io.writers.stl_bytes(TETRA_V, TETRA_F))
    data[:5] = b"solid"
    mesh = load_mesh(write(tmp_path, "s.stl", bytes(data)))
    assert len(mesh.faces) == 4


def test_truncated_binary_stl(tmp_path):
    data = mesh_io.writers.stl_bytes(TETRA_V, TETRA_F)
    with pytest.raises(MeshError, match="truncated"):
        load_mesh(write(tmp_path, "t.stl", data[:-10]))


# --------------------------------------------------------------------------- triangulation helper


def test_fan_triangulate_counts_and_sources():
    counts = np.array([3, 5, 2, 4])
    flat = np.arange(14)
    faces, source, n_small = fan_triangulate(counts, flat)
    np.testing.assert_array_equal(faces, [[0, 1, 2], [3, 4, 5], [3, 5, 6], [3, 6, 7], [10, 11, 12], [10, 12, 13]])
    np.testing.assert_array_equal(source, [0, 1, 1, 1, 3, 3])
    assert n_small == 1


# --------------------------------------------------------------------------- repairs


def test_duplicated_vertices_faces_and_unreferenced_are_repaired(tmp_path):
    v = np.concatenate([TETRA_V, TETRA_V[[1]], [[5.0, 5.0, 5.0]]])  # vertex 4 duplicates 1; 5 is unused
    f = np.concatenate([TETRA_F, [[2, 4, 3]], [[3, 1, 0]]])  # [1,2,3] again via the copy, and [0,1,3] again
    path = tmp_path / "dups.off"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.vertices, TETRA_V)
    np.testing.assert_array_equal(mesh.faces, TETRA_F)
    assert mesh.repairs == ["merged 1 duplicated vertex (exactly equal coordinates)",
                            "dropped 2 duplicated faces (same three vertices)",
                            "dropped 1 unreferenced vertex"]


def test_negative_zero_equals_zero_when_merging(tmp_path):
    v = np.concatenate([TETRA_V, [[-0.0, 0.0, -0.0]]])
    f = TETRA_F.copy()
    f[0, 0] = 4
    path = tmp_path / "zero.ply"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    assert len(mesh.vertices) == 4 and mesh.n_boundary_loops == 0


def test_repeated_index_and_zero_area_faces_are_dropped(tmp_path):
    text = "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 4\nf 1 1 2\nf 1 2 3\n"
    mesh = load_mesh(write(tmp_path, "degenerate.obj", text))
    assert mesh.faces.tolist() == [[0, 1, 2]] and len(mesh.vertices) == 3
    assert mesh.repairs[:3] == ["dropped 1 face with a repeated vertex (zero area)",
                                "dropped 1 zero-area face (collinear corners)",
                                "dropped 1 unreferenced vertex"]


def test_no_faces_left_after_repairs(tmp_path):
    with pytest.raises(MeshError, match="no faces left after repairs"):
        load_mesh(write(tmp_path, "line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 3 2 1\n"))


def test_non_manifold_vertex_is_split_per_fan(tmp_path):
    # two tetrahedra sharing only vertex 0: a bowtie in 3-D
    second = TETRA_V * -1.0
    v = np.concatenate([TETRA_V, second[1:]])
    f = np.concatenate([TETRA_F, np.where(TETRA_F == 0, 0, TETRA_F + 3)[:, [0, 2, 1]]])
    path = tmp_path / "bowtie.obj"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    assert len(mesh.vertices) == 8
    np.testing.assert_array_equal(mesh.vertices[:7], v)
    np.testing.assert_array_equal(mesh.vertices[7], [0, 0, 0])
    np.testing.assert_array_equal(corners(mesh), v[f])  # geometry unchanged
    assert mesh.faces[:4].tolist() == TETRA_F.tolist()  # the first fan keeps the vertex
    assert mesh.n_components == 2
    assert mesh.repairs[0].startswith("split 1 non-manifold vertex")
    assert "2 connected components" in mesh.repairs


def test_orientation_is_made_consistent_and_flips_are_counted(tmp_path, rng):
    v, f = icosphere(2)
    flip = rng.random(len(f)) < 0.3
    bad = f.copy()
    bad[flip] = bad[flip][:, [0, 2, 1]]
    path = tmp_path / "mixed.ply"
    save_mesh(path, v, bad)
    mesh = load_mesh(path)
    assert mesh.repairs == [f"flipped {int(flip.sum())} faces to make the orientation consistent"]
    np.testing.assert_array_equal(np.sort(mesh.faces, axis=1), np.sort(f, axis=1))
    assert directed_edges_unique(mesh.faces)
    assert signed_volume(mesh.vertices, mesh.faces) > 0  # the majority was outward


def test_orientation_per_component_and_boundary_loops(tmp_path):
    v1, f1 = torus(1.0, 0.3, 12, 8)
    v2, f2 = rectangle(1.0, 1.0, 3, 3)
    v = np.concatenate([v1, v2 + [5.0, 0, 0]])
    f = np.concatenate([f1, f2[:, [0, 2, 1]] + len(v1)])
    path = tmp_path / "two.obj"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    assert mesh.n_components == 2 and mesh.n_boundary_loops == 1
    assert mesh.repairs == ["2 connected components", "open surface: 1 boundary loop"]
    assert mesh.euler_characteristic == 0 + 1  # torus + disc


def test_non_manifold_edge_is_refused(tmp_path):
    # three triangles on the edge 0-1
    text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n"
    with pytest.raises(MeshError, match="1 non-manifold edge .*manifold surface"):
        load_mesh(write(tmp_path, "fin.obj", text))


def test_moebius_strip_is_refused(tmp_path):
    n = 12
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    inner = np.stack([np.cos(t) * (1 - 0.2 * np.cos(t / 2)), np.sin(t) * (1 - 0.2 * np.cos(t / 2)),
                      -0.2 * np.sin(t / 2)], 1)
    outer = np.stack([np.cos(t) * (1 + 0.2 * np.cos(t / 2)), np.sin(t) * (1 + 0.2 * np.cos(t / 2)),
                      0.2 * np.sin(t / 2)], 1)
    v = np.concatenate([inner, outer])
    faces = []
    for i in range(n):
        j = (i + 1) % n
        a, b = i, n + i
        c, d = (j, n + j) if j else (n + j, j)  # the half twist swaps inner and outer
        faces += [[a, b, d], [a, d, c]]
    path = tmp_path / "moebius.obj"
    save_mesh(path, v, np.array(faces))
    with pytest.raises(MeshError, match="non-orientable"):
        load_mesh(path)


# --------------------------------------------------------------------------- file problems


def test_file_level_errors(tmp_path):
    with pytest.raises(MeshError, match="file not found"):
        load_mesh(tmp_path / "missing.obj")
    (tmp_path / "folder.obj").mkdir()
    with pytest.raises(MeshError, match="folder"):
        load_mesh(tmp_path / "folder.obj")
    with pytest.raises(MeshError, match=r"unknown mesh format '\.xyz'"):
        load_mesh(write(tmp_path, "points.xyz", "0 0 0\n"))
    with pytest.raises(MeshError, match="empty file"):
        load_mesh(write(tmp_path, "blank.off", " \n\n"))
    with pytest.raises(MeshError, match="infinite"):
        load_mesh(write(tmp_path, "inf.obj", "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n"))


def _unprivileged(code: str) -> None:
    """Run ``code`` in a subprocess as the unprivileged user ``nobody`` (root reads and writes
    everywhere, so permission checks are only real without its privileges); the code prints OK."""
    if shutil.which("setpriv") is None:
        pytest.skip("this machine cannot drop privileges (no setpriv) and the test runs as root")
    run = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", sys.executable, "-c", code],
                         capture_output=True, text=True, timeout=120, cwd="/")
    if run.returncode != 0 and "Operation not permitted" in run.stderr and "setpriv" in run.stderr:
        pytest.skip(f"this machine does not let root drop privileges (setpriv: {run.stderr.strip()})")
    assert run.returncode == 0 and run.stdout.strip().endswith("OK"), run.stdout + run.stderr


@pytest.fixture
def shared_tmp():
    """A folder the unprivileged user can enter (pytest's tmp_path is root's own, mode 0700)."""
    folder = Path(tempfile.mkdtemp(prefix="fiedler-perm-"))
    folder.chmod(0o777)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def test_unreadable_file(tmp_path, shared_tmp):
    root = hasattr(os, "geteuid") and os.geteuid() == 0
    path = (shared_tmp if root else tmp_path) / "secret.obj"
    save_mesh(path, TETRA_V, TETRA_F)
    path.chmod(0)
    if not root:
        with pytest.raises(MeshError, match="permission denied"):
            load_mesh(path)
        return
    _unprivileged(f"""
from fiedler.core.errors import MeshError
from fiedler.core.formats.loading import load_mesh
try:
    load_mesh({str(path)!r})
except MeshError as error:
    assert str(error).startswith({str(path)!r}) and "permission denied" in str(error), error
    print("OK")
""")


def test_uppercase_extension(tmp_path):
    path = tmp_path / "T.OBJ"
    save_mesh(path, TETRA_V, TETRA_F)
    assert len(load_mesh(path).faces) == 4


# --------------------------------------------------------------------------- save_mesh


@pytest.mark.parametrize("ext", ["ply", "obj", "off"])
def test_round_trip_exact(tmp_path, ext, rng):
    v, f = icosphere(2)
    v = v * rng.uniform(0.5, 2.0, 3) + rng.normal(size=3) * 1e3  # digits that need all 17
    path = tmp_path / f"sphere.{ext}"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.vertices, v)
    np.testing.assert_array_equal(mesh.faces, f)
    assert mesh.repairs == []


def test_round_trip_stl_up_to_float32(tmp_path):
    v, f = icosphere(2)
    path = tmp_path / "sphere.stl"
    save_mesh(path, v, f)
    mesh = load_mesh(path)
    assert len(mesh.vertices) == len(v) and len(mesh.faces) == len(f)
    np.testing.assert_array_equal(corners(mesh), v[f].astype(np.float32).astype(np.float64))
    assert mesh.repairs == []


def test_ply_face_and_vertex_properties(tmp_path, rng):
    v, f = icosphere(1)
    patch = rng.integers(0, 16, len(f)).astype(np.int32)
    area = rng.random(len(f))
    path = tmp_path / "labels.ply"
    save_mesh(path, v, f, face_data={"patch": patch, "area": area, "big": patch.astype(np.int64)},
              vertex_data={"quality": rng.random(len(v)).astype(np.float32), "flag": np.ones(len(v), bool)})
    header = path.read_bytes().split(b"end_header")[0].decode()
    assert "property int patch" in header and "property double area" in header
    assert "property int big" in header and "property float quality" in header and "property uchar flag" in header
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.face_data["patch"], patch)
    assert mesh.face_data["patch"].dtype == np.int32
    np.testing.assert_array_equal(mesh.face_data["area"], area)
    np.testing.assert_array_equal(read_ply_face_property(path, "big"), patch)
    np.testing.assert_array_equal(mesh.vertices, v)


def test_face_data_follows_dropped_faces(tmp_path):
    v = np.concatenate([TETRA_V, [[2.0, 0, 0]]])
    f = np.concatenate([TETRA_F[:2], [[0, 1, 4]], TETRA_F[2:]])  # face 2 has zero area
    path = tmp_path / "drop.ply"
    save_mesh(path, v, f, face_data={"patch": np.arange(5, dtype=np.int32)})
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.face_data["patch"], [0, 1, 3, 4])


def test_save_errors(tmp_path):
    with pytest.raises(ExportError, match="unknown mesh format"):
        save_mesh(tmp_path / "x.vtk", TETRA_V, TETRA_F)
    with pytest.raises(ExportError, match="does not exist"):
        save_mesh(tmp_path / "no" / "x.ply", TETRA_V, TETRA_F)
    with pytest.raises(ExportError, match="shape"):
        save_mesh(tmp_path / "x.ply", TETRA_V, TETRA_F, face_data={"patch": np.zeros(3, np.int32)})
    with pytest.raises(ExportError, match="64"):
        save_mesh(tmp_path / "x.ply", TETRA_V, TETRA_F, face_data={"patch": np.full(4, 2**40)})
    with pytest.raises(ExportError, match="use .ply"):
        save_mesh(tmp_path / "x.obj", TETRA_V, TETRA_F, face_data={"patch": np.zeros(4, np.int32)})
    with pytest.raises(ExportError, match="do not exist"):
        save_mesh(tmp_path / "x.off", TETRA_V, TETRA_F + 1)
    with pytest.raises(ExportError, match="NaN"):
        save_mesh(tmp_path / "x.off", TETRA_V * np.nan, TETRA_F)
    (tmp_path / "dir.ply").mkdir()
    with pytest.raises(ExportError, match="folder"):
        save_mesh(tmp_path / "dir.ply", TETRA_V, TETRA_F)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.ply"]


def test_save_is_atomic_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "keep.ply"
    save_mesh(path, TETRA_V, TETRA_F)
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mesh_io.os, "replace", broken_replace)
    with pytest.raises(ExportError, match="No space left"):
        save_mesh(path, *icosphere(1))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.ply"]  # no temporary file left


def test_save_into_read_only_folder(tmp_path, shared_tmp):
    root = hasattr(os, "geteuid") and os.geteuid() == 0
    folder = (shared_tmp if root else tmp_path) / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        if not root:
            with pytest.raises(ExportError, match="permission denied"):
                save_mesh(folder / "x.ply", TETRA_V, TETRA_F)
            return
        _unprivileged(f"""
from fiedler.core.errors import ExportError
from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh.shapes import icosphere
try:
    save_mesh({str(folder / "x.ply")!r}, *icosphere(1))
except ExportError as error:
    assert "permission denied" in str(error) and "x.ply" in str(error), error
    print("OK")
""")
        assert list(folder.iterdir()) == []  # nothing written, no temporary file left
    finally:
        folder.chmod(0o700)


def test_saved_file_gets_normal_permissions(tmp_path):
    path = tmp_path / "perm.obj"
    save_mesh(path, TETRA_V, TETRA_F)
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


# --------------------------------------------------------------------------- shared real meshes

REAL = [
    ("bunny.off", 3485, 6966, 2, 0),
    ("fertility.off", 4494, 9000, -6, 0),
    ("spot.obj", 2930, 5856, 2, 0),
    ("fandisk.off", 7229, 14454, 2, 0),
    ("rocker-arm.obj", 10044, 20088, 0, 0),
    ("camelhead.off", 11381, 22704, 1, 1),
    ("bumpy-cube.obj", 19970, 39936, 2, 0),
    pytest.param("armadillo.obj", 43243, 86482, 2, 0, marks=pytest.mark.slow),
    pytest.param("igea.ply", 134345, 268686, 2, 0, marks=pytest.mark.slow),
]


@pytest.mark.parametrize("name,n_vertices,n_faces,euler,loops", REAL)
def test_real_meshes_load_with_their_published_counts(shared_mesh, name, n_vertices, n_faces, euler, loops):
    mesh = load_mesh(shared_mesh("real", name))
    assert (len(mesh.vertices), len(mesh.faces)) == (n_vertices, n_faces)
    assert mesh.n_components == 1 and mesh.n_boundary_loops == loops
    assert mesh.euler_characteristic == euler
    assert mesh.repairs == ([] if loops == 0 else ["open surface: 1 boundary loop"])
    assert directed_edges_unique(mesh.faces)
    assert signed_volume(mesh.vertices, mesh.faces) > 0  # the files are oriented outwards and stay so


@pytest.mark.slow
def test_igea_strips_decode_to_a_closed_outward_surface(shared_mesh):
    mesh = load_mesh(shared_mesh("real", "igea.ply"))
    assert len(mesh.faces) == 268686 and mesh.n_input_faces == 1
    assert mesh.notes and "triangle strips" in mesh.notes[0]
    assert mesh.repairs == []  # the strip windings agree: nothing flipped
    assert signed_volume(mesh.vertices, mesh.faces) > 0


def test_obj_relative_index_before_the_first_vertex_is_named(tmp_path):
    path = write(tmp_path, "rel.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -3\nf -1 -2 -4\n")
    with pytest.raises(MeshError, match=r"face 2 .* relative vertex index -4, out of range: only 3 vertices"):
        load_mesh(path)


def test_binary_off_is_refused_clearly(tmp_path):
    with pytest.raises(MeshError, match="binary OFF files are not supported"):
        load_mesh(write(tmp_path, "b.off", b"OFF BINARY\n" + bytes(range(256))))


def test_permission_errors_are_reported_even_as_root(tmp_path, monkeypatch):
    path = tmp_path / "m.obj"
    save_mesh(path, TETRA_V, TETRA_F)

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as patch:
        patch.setattr(mesh_io.os, "open", denied)
        with pytest.raises(MeshError, match="cannot read the file \\(permission denied\\)"):
            load_mesh(path)
    with monkeypatch.context() as patch:
        patch.setattr(mesh_io.os, "open", denied)
        with pytest.raises(ExportError, match="permission denied"):
            save_mesh(tmp_path / "new.ply", TETRA_V, TETRA_F)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.obj"]


def test_tristrips_in_several_records(tmp_path):
    vertices = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]], dtype=np.float32)
    data = ply_header("ascii", 5, 2, "property list uchar int vertex_indices\n", face_element="tristrips")
    data += b"".join(b"%r %r %r\n" % tuple(v) for v in vertices.tolist()) + b"3 0 2 1\n4 1 2 3 4\n"
    mesh = load_mesh(write(tmp_path, "records.ply", data))
    assert mesh.faces.tolist() == [[0, 2, 1], [1, 2, 3], [3, 2, 4]]
    assert mesh.notes == ["decoded 2 triangle strips into 3 triangles"]
    assert mesh.repairs == ["open surface: 1 boundary loop"]
