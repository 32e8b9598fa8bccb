"""Writers of the mesh file formats, each producing the whole file as bytes.

:func:`fiedler.core.formats.loading.save_mesh` chooses one by extension and writes its
bytes atomically. Numbers are written so that reading them back gives the same
float64 values (binary doubles in PLY, ``%.17g`` in OBJ and OFF); STL stores float32.
"""

from __future__ import annotations

import io

import numpy as np

from fiedler.core.mesh.geometry import face_normals

__all__ = ["ply_bytes", "obj_bytes", "off_bytes", "stl_bytes", "PLY_TYPE_NAMES"]

#: numpy dtype kind+size -> PLY type name
PLY_TYPE_NAMES = {
    "i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort",
    "i4": "int", "u4": "uint", "f4": "float", "f8": "double",
}


def ply_property_array(name: str, values: np.ndarray, length: int, what: str) -> np.ndarray:
    """A per-vertex or per-face array as a PLY-compatible 1-D array.

    Booleans become uchar, 64-bit integers become 32-bit when they fit,
    float16 becomes float. Raises ValueError (with a one-line reason) otherwise.
    """
    values = np.asarray(values)
    if values.shape != (length,):
        raise ValueError(f"{what} {name!r} has shape {values.shape}, expected ({length},)")
    if not name or any(c.isspace() for c in name) or not name.isprintable():
        raise ValueError(f"{what} name {name!r} is not a valid PLY property name")
    if values.dtype == bool:
        values = values.astype(np.uint8)
    elif values.dtype.kind in "iu" and values.dtype.itemsize == 8:
        small = np.int32 if values.dtype.kind == "i" else np.uint32
        info = np.iinfo(small)
        if len(values) and (values.min() < info.min or values.max() > info.max):
            raise ValueError(f"{what} {name!r} does not fit in 32 bits (PLY has no 64-bit integers)")
        values = values.astype(small)
    elif values.dtype == np.float16:
        values = values.astype(np.float32)
    code = f"{values.dtype.kind}{values.dtype.itemsize}"
    if code not in PLY_TYPE_NAMES:
        raise ValueError(f"{what} {name!r} has dtype {values.dtype}, which PLY cannot store")
    return values


def ply_bytes(vertices: np.ndarray, faces: np.ndarray, face_data: dict[str, np.ndarray] | None = None,
              vertex_data: dict[str, np.ndarray] | None = None) -> bytes:
    """Binary little-endian PLY: double x y z (+ vertex properties), uchar/int index lists (+ face properties).

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    face_data, vertex_data : dict[str, (m,) or (n,) array], optional
        Extra scalar properties (names must not clash with x, y, z, vertex_indices).
    """
    n, m = len(vertices), len(faces)
    vdata = {k: ply_property_array(k, v, n, "vertex property") for k, v in (vertex_data or {}).items()}
    fdata = {k: ply_property_array(k, v, m, "face property") for k, v in (face_data or {}).items()}
    for clash in {"x", "y", "z"} & set(vdata):
        raise ValueError(f"vertex property {clash!r} clashes with the coordinates")
    if "vertex_indices" in fdata:
        raise ValueError("face property 'vertex_indices' clashes with the index list")
    lines = ["ply", "format binary_little_endian 1.0", "comment written by Fiedler Tree Studio",
             f"element vertex {n}", "property double x", "property double y", "property double z"]
    lines += [f"property {PLY_TYPE_NAMES[v.dtype.str[1:]]} {k}" for k, v in vdata.items()]
    lines += [f"element face {m}", "property list uchar int vertex_indices"]
    lines += [f"property {PLY_TYPE_NAMES[v.dtype.str[1:]]} {k}" for k, v in fdata.items()]
    lines.append("end_header")
    header = ("\n".join(lines) + "\n").encode("ascii")

    vtype = np.dtype([("xyz", "<f8", (3,))] + [(k, v.dtype.newbyteorder("<")) for k, v in vdata.items()])
    vrec = np.empty(n, dtype=vtype)
    vrec["xyz"] = vertices
    for k, v in vdata.items():
        vrec[k] = v
    ftype = np.dtype([("count", "u1"), ("idx", "<i4", (3,))]
                     + [(k, v.dtype.newbyteorder("<")) for k, v in fdata.items()])
    frec = np.empty(m, dtype=ftype)
    frec["count"] = 3
    frec["idx"] = faces
    for k, v in fdata.items():
        frec[k] = v
    return header + vrec.tobytes() + frec.tobytes()


def _text_rows(prefix: str, values: np.ndarray, fmt: str) -> bytes:
    buffer = io.StringIO()
    if len(values):
        np.savetxt(buffer, values, fmt=fmt, delimiter=" ", newline="\n", header="", comments="")
    text = buffer.getvalue()
    if prefix and text:
        text = prefix + text[:-1].replace("\n", "\n" + prefix) + "\n"
    return text.encode("ascii")


def obj_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Wavefront OBJ: ``v x y z`` lines (17 significant digits) then ``f a b c`` (1-based)."""
    return (b"# written by Fiedler Tree Studio\n" + _text_rows("v ", vertices, "%.17g")
            + _text_rows("f ", np.asarray(faces) + 1, "%d"))


def off_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """ASCII OFF: counts line, vertices (17 significant digits), ``3 a b c`` faces (0-based)."""
    tri = np.column_stack([np.full(len(faces), 3, dtype=np.int64), faces]) if len(faces) else faces
    return (f"OFF\n{len(vertices)} {len(faces)} 0\n".encode("ascii")
            + _text_rows("", vertices, "%.17g") + _text_rows("", tri, "%d"))


def stl_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary STL: 80-byte header, count, then normal + 3 corners (float32) per triangle."""
    p = np.asarray(vertices, dtype=np.float64)[faces]
    normal = face_normals(vertices, faces)
    record = np.zeros(len(faces), dtype=[("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    record["normal"] = normal
    record["v"] = p
    header = b"binary STL written by Fiedler Tree Studio".ljust(80, b" ")
    return header + np.uint32(len(faces)).astype("<u4").tobytes() + record.tobytes()
