"""Parsers of the mesh file formats: OBJ, OFF, PLY (ASCII and binary) and STL (ASCII and binary).

Each ``read_*`` function turns the bytes of one file into a :class:`RawMesh`: the
vertices and the polygons exactly as the file states them, polygons already
fan-triangulated, nothing validated or repaired yet (see :mod:`fiedler.core.formats.repair`).
The parsers read the whole file at once and convert numbers with numpy (no
per-number Python ``float()`` calls); only rare irregular layouts (PLY elements
whose list lengths vary, OFF files that do not put one record on a line) fall
back to a loop over records.

Every problem is raised as :class:`~fiedler.core.errors.MeshError` with a
one-line message; a parser never lets another exception escape for any input
bytes (``tests/test_faulty_meshes.py`` feeds them random and truncated files).
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

from fiedler.core.errors import MeshError
from fiedler.core.formats.repair import unique_rows

__all__ = ["RawMesh", "read_obj", "read_off", "read_ply", "read_stl", "fan_triangulate", "decode_tristrips"]


@dataclass
class RawMesh:
    """A mesh as read from a file, before validation and repairs.

    Attributes
    ----------
    vertices : (n, 3) float64
        Vertex positions in file order.
    faces : (m, 3) int64
        Triangles, 0-based vertex indices (possibly out of range: not checked here).
    face_source : (m,) int64
        Index of the file polygon (or strip) each triangle comes from.
    n_polygons : int
        Number of faces (polygons) or strips in the file.
    index_base : int
        How the file counts vertices (1 for OBJ, 0 otherwise), for error messages.
    face_data : dict[str, (n_polygons,) ndarray]
        Scalar per-face properties of a PLY file (e.g. an int32 ``patch`` label).
    notes : list[str]
        One-line notes on the decoding (triangulated polygons, decoded strips, ...).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_source: np.ndarray
    n_polygons: int
    index_base: int = 0
    face_data: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- helpers


def _floats(tokens: list[bytes] | np.ndarray, path: str, what: str) -> np.ndarray:
    """Text tokens to float64, raising MeshError on a token that is not a number."""
    try:
        return np.asarray(tokens, dtype=np.bytes_).astype(np.float64)
    except (ValueError, OverflowError):
        bad = next((t for t in tokens if not _is_float(t)), b"?")
        raise MeshError(path, f"{what}: {_show(bad)} is not a number") from None


def _ints(tokens: list[bytes] | np.ndarray, path: str, what: str) -> np.ndarray:
    """Text tokens to int64, raising MeshError on a token that is not an integer."""
    try:
        return np.asarray(tokens, dtype=np.bytes_).astype(np.int64)
    except (ValueError, OverflowError):
        bad = next((t for t in tokens if not _is_int(t)), b"?")
        raise MeshError(path, f"{what}: {_show(bad)} is not an integer vertex index") from None


def _is_float(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _is_int(token: bytes) -> bool:
    try:
        int(token)
    except ValueError:
        return False
    return abs(int(token)) < 2**63


def _show(token: bytes, limit: int = 20) -> str:
    text = token.decode("latin-1")
    text = "".join(c if c.isprintable() else "?" for c in text)
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _looks_binary(data: bytes) -> bool:
    """True when the first bytes contain NUL or many control characters (not a text file)."""
    head = data[:4096]
    if b"\x00" in head:
        return True
    controls = sum(1 for b in head if b < 32 and b not in (9, 10, 12, 13))
    return controls > len(head) // 20


def fan_triangulate(counts: np.ndarray, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Fan-triangulate polygons given as lengths and concatenated vertex indices.

    Parameters
    ----------
    counts : (p,) int64
        Number of vertices of each polygon.
    flat : (counts.sum(),) int64
        Vertex indices of all polygons, one after the other.

    Returns
    -------
    faces : (m, 3) int64
        Triangles ``(v0, vi, vi+1)`` of every polygon with at least 3 vertices.
    source : (m,) int64
        Polygon of each triangle.
    n_small : int
        Number of polygons with fewer than 3 vertices (they give no triangle).
    """
    counts = np.asarray(counts, dtype=np.int64)
    flat = np.asarray(flat, dtype=np.int64)
    if len(counts) == 0:
        return np.zeros((0, 3), dtype=np.int64), np.zeros(0, dtype=np.int64), 0
    if np.all(counts == 3):
        return flat.reshape(-1, 3), np.arange(len(counts), dtype=np.int64), 0
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    n_tri = np.maximum(counts - 2, 0)
    source = np.repeat(np.arange(len(counts), dtype=np.int64), n_tri)
    first = np.repeat(starts, n_tri)
    # local position i = 1 .. k-2 of each triangle inside its polygon
    offsets = np.concatenate([[0], np.cumsum(n_tri)[:-1]]).astype(np.int64)
    local = np.arange(len(source), dtype=np.int64) - np.repeat(offsets, n_tri) + 1
    faces = np.stack([flat[first], flat[first + local], flat[first + local + 1]], axis=1)
    return faces, source, int(np.count_nonzero(counts < 3))


def decode_tristrips(strips: np.ndarray) -> np.ndarray:
    """Triangles of triangle strips separated by ``-1`` restart markers.

    Every second triangle of a strip has its winding reversed so that all
    triangles of a strip share one orientation; degenerate triangles (a repeated
    index, the usual way strips turn corners) are dropped.

    Parameters
    ----------
    strips : (k,) int64
        Concatenated strips, ``-1`` between two strips.

    Returns
    -------
    (m, 3) int64
    """
    s = np.asarray(strips, dtype=np.int64)
    if len(s) < 3:
        return np.zeros((0, 3), dtype=np.int64)
    restart = s < 0
    # position of each index inside its strip
    strip_id = np.cumsum(restart)
    starts = np.flatnonzero(np.concatenate([[True], restart[:-1]]))
    first_of = np.zeros(len(s), dtype=np.int64)
    first_of[starts] = starts
    first_of = np.maximum.accumulate(first_of)
    pos = np.arange(len(s)) - first_of
    a, b, c = s[:-2], s[1:-1], s[2:]
    valid = (a >= 0) & (b >= 0) & (c >= 0) & (strip_id[:-2] == strip_id[2:])
    odd = (pos[:-2] % 2 == 1)
    tri = np.stack([a, b, c], axis=1)
    tri[odd] = tri[odd][:, [1, 0, 2]]
    tri = tri[valid]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]


# --------------------------------------------------------------------------- OBJ

_SLASH_TAIL = re.compile(rb"/\S*")


def read_obj(data: bytes, path: str) -> RawMesh:
    """Parse a Wavefront OBJ file: ``v`` and ``f`` lines, everything else ignored.

    ``f`` entries may be ``a``, ``a/b``, ``a//c`` or ``a/b/c`` (only ``a`` is used, so
    vertices are never split at texture or normal seams) and may be negative
    (relative to the vertices defined so far). Indices start at 1.
    """
    if _looks_binary(data):
        raise MeshError(path, "not an OBJ/mesh file (binary content)")
    if b"\\\n" in data or b"\\\r\n" in data:  # line continuations
        data = data.replace(b"\\\r\n", b" ").replace(b"\\\n", b" ")
    lines = data.split(b"\n")
    if data[:1] in (b" ", b"\t") or re.search(rb"\n[ \t]+[vf][ \t]", data):
        lines = [line.lstrip() for line in lines]
    v_at = [i for i, line in enumerate(lines) if line[:2] in (b"v ", b"v\t")]
    f_at = [i for i, line in enumerate(lines) if line[:2] in (b"f ", b"f\t")]
    if not v_at and not f_at:
        raise MeshError(path, "not an OBJ/mesh file (no 'v' or 'f' lines)")

    vtok = [lines[i].split()[1:4] for i in v_at]
    short = next((k for k, t in enumerate(vtok) if len(t) < 3), None)
    if short is not None:
        raise MeshError(path, f"vertex {short + 1} (line {v_at[short] + 1}) has fewer than 3 coordinates")
    vertices = _floats([t for tok in vtok for t in tok], path, "vertex coordinates").reshape(-1, 3)

    ftext = [lines[i][2:] for i in f_at]
    if any(b"#" in t for t in ftext):  # trailing comments
        ftext = [t.split(b"#", 1)[0] for t in ftext]
    counts = np.fromiter((len(t.split()) for t in ftext), dtype=np.int64, count=len(ftext))
    joined = b" ".join(ftext)
    if b"/" in joined:
        joined = _SLASH_TAIL.sub(b"", joined)
    flat = _ints(joined.split(), path, "face line")
    if len(flat) != counts.sum():  # a token like '/2' that had no vertex index
        raise MeshError(path, "a face line has an entry without a vertex index")
    negative = flat < 0
    if negative.any():
        # relative index -k means the k-th vertex defined before the face line
        before = np.searchsorted(np.asarray(v_at), np.asarray(f_at))
        before = np.repeat(before, counts)
        resolved = flat + before + 1
        bad = np.flatnonzero(negative & (resolved < 1))
        if len(bad):
            face = int(np.searchsorted(np.cumsum(counts), bad[0], side="right"))
            raise MeshError(path, f"face {face + 1} (counting from 1) of {len(counts)} refers to relative vertex "
                                  f"index {flat[bad[0]]}, out of range: only {before[bad[0]]} vertices precede it")
        flat = np.where(negative, resolved, flat)
    flat = np.where(flat == 0, -(2**62), flat - 1)  # 0 is not an OBJ index: keep it out of range
    faces, source, n_small = fan_triangulate(counts, flat)
    return RawMesh(vertices, faces, source, len(counts), 1, {}, _polygon_notes(counts, n_small, len(faces)))


def _polygon_notes(counts: np.ndarray, n_small: int, n_triangles: int) -> list[str]:
    notes = []
    n_poly = int(np.count_nonzero(counts > 3))
    if n_poly:
        notes.append(f"triangulated {n_poly} {'polygon' if n_poly == 1 else 'polygons'} with more than 3 sides "
                     f"(fan): {n_triangles} triangles in all")
    if n_small:
        notes.append(f"dropped {n_small} {'face' if n_small == 1 else 'faces'} with fewer than 3 vertices")
    return notes


# --------------------------------------------------------------------------- OFF

_OFF_HEADER = re.compile(rb"^(ST)?(C)?(N)?(4)?(n)?OFF$")


def read_off(data: bytes, path: str) -> RawMesh:
    """Parse an OFF file (``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``, ``nOFF`` with dimension 3).

    ``#`` starts a comment. Vertex lines may carry colours, normals or texture
    coordinates after x y z; face lines are ``k i1 .. ik`` followed by an
    optional colour. Indices start at 0. Binary OFF is refused.
    """
    first = re.match(rb"\s*(?:#[^\n]*\n\s*)*(\S+)[ \t]*(\S*)", data)
    if first is None or _OFF_HEADER.match(first.group(1)) is None:
        raise MeshError(path, "not an OFF/mesh file (it does not start with 'OFF')")
    if first.group(2).upper() == b"BINARY":
        raise MeshError(path, "binary OFF files are not supported (save it as ASCII OFF, PLY or OBJ)")
    if _looks_binary(data):
        raise MeshError(path, "not an OFF/mesh file (binary content)")
    lines = [line.split(b"#", 1)[0].strip() for line in data.splitlines()]
    lines = [line for line in lines if line]
    head = lines[0].split()
    match = _OFF_HEADER.match(head[0])
    if match is None:
        raise MeshError(path, "not an OFF/mesh file (it does not start with 'OFF')")
    rest = [head[1:]] if len(head) > 1 else []
    rest_lines = lines[1:]
    tokens_iter: list[list[bytes]] = rest + [line.split() for line in rest_lines[:3]]
    flat_head = [t for tok in tokens_iter for t in tok]
    dim = 3
    used = 0
    if match.group(4):
        dim = 4
    if match.group(5):
        if not flat_head:
            raise MeshError(path, "truncated OFF file (no dimension line)")
        try:
            dim = int(flat_head[0]) + (1 if match.group(4) else 0)
        except ValueError:
            raise MeshError(path, "not an OFF/mesh file (bad dimension)") from None
        used = 1
    if dim != 3:
        raise MeshError(path, f"only 3-D OFF files are supported (this one has dimension {dim})")
    if len(flat_head) < used + 3:
        raise MeshError(path, "truncated OFF file (no vertex/face count line)")
    try:
        nv, nf = int(flat_head[used]), int(flat_head[used + 1])
        int(flat_head[used + 2])
    except ValueError:
        raise MeshError(path, "not an OFF/mesh file (bad vertex/face count line)") from None
    if nv < 0 or nf < 0:
        raise MeshError(path, "not an OFF/mesh file (negative vertex/face count)")
    # The counts are the 3 tokens after the dimension: find the line they end on.
    need = used + 3
    body_start = 0
    seen = 0
    for k, tok in enumerate(tokens_iter):
        seen += len(tok)
        if seen >= need:
            if seen > need:
                raise MeshError(path, "unsupported OFF layout (data on the count line)")
            body_start = k + 1 - len(rest)
            break
    body = rest_lines[body_start:]
    if len(body) >= nv + nf:
        vertices, counts, flat = _off_by_lines(body, nv, nf, path)
    else:
        vertices, counts, flat = _off_by_tokens(body, nv, nf, path)
    faces, source, n_small = fan_triangulate(counts, flat)
    return RawMesh(vertices, faces, source, nf, 0, {}, _polygon_notes(counts, n_small, len(faces)))


def _off_by_lines(body: list[bytes], nv: int, nf: int, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vtok = [line.split()[:3] for line in body[:nv]]
    short = next((k for k, t in enumerate(vtok) if len(t) < 3), None)
    if short is not None:
        raise MeshError(path, f"vertex {short} has fewer than 3 coordinates")
    vertices = _floats([t for tok in vtok for t in tok], path, "vertex coordinates").reshape(-1, 3)
    ftok = [line.split() for line in body[nv:nv + nf]]
    lengths = np.fromiter((len(t) for t in ftok), dtype=np.int64, count=nf)
    if nf and np.all(lengths == lengths[0]):
        table = _ints([t for tok in ftok for t in tok], path, "face line").reshape(nf, -1)
        counts = table[:, 0]
        if np.all(counts == counts[0]) and 0 <= counts[0] <= table.shape[1] - 1:
            return vertices, counts, table[:, 1:1 + counts[0]].ravel()
    firsts = _ints([t[0] for t in ftok], path, "face line")
    bad = np.flatnonzero((firsts < 0) | (firsts > lengths - 1))
    if len(bad):
        raise MeshError(path, f"face {bad[0]} announces {firsts[bad[0]]} vertices but its line holds fewer")
    flat = _ints([t for tok, k in zip(ftok, firsts.tolist()) for t in tok[1:1 + k]], path, "face line")
    return vertices, firsts, flat


def _off_by_tokens(body: list[bytes], nv: int, nf: int, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tokens = b" ".join(body).split()
    if len(tokens) < 3 * nv + nf:
        raise MeshError(path, f"truncated OFF file: the header promises {nv} vertices and {nf} faces "
                              "but the file ends early")
    vertices = _floats(tokens[:3 * nv], path, "vertex coordinates").reshape(-1, 3)
    pos = 3 * nv
    counts = np.zeros(nf, dtype=np.int64)
    chunks = []
    for i in range(nf):
        if pos >= len(tokens):
            raise MeshError(path, f"truncated OFF file: the header promises {nf} faces but only {i} are there")
        k = int(_ints(tokens[pos:pos + 1], path, "face line")[0])
        if k < 0 or pos + 1 + k > len(tokens):
            raise MeshError(path, f"truncated OFF file: the header promises {nf} faces but only {i} are there")
        counts[i] = k
        chunks.append(tokens[pos + 1:pos + 1 + k])
        pos += 1 + k
    flat = _ints([t for c in chunks for t in c], path, "face line") if chunks else np.zeros(0, np.int64)
    return vertices, counts, flat


# --------------------------------------------------------------------------- PLY

_PLY_TYPES = {
    b"char": "i1", b"int8": "i1", b"uchar": "u1", b"uint8": "u1",
    b"short": "i2", b"int16": "i2", b"ushort": "u2", b"uint16": "u2",
    b"int": "i4", b"int32": "i4", b"uint": "u4", b"uint32": "u4",
    b"float": "f4", b"float32": "f4", b"double": "f8", b"float64": "f8",
}


@dataclass
class _Prop:
    name: str
    dtype: str  # numpy code without byte order, e.g. 'i4'
    count_dtype: str | None = None  # set for list properties


@dataclass
class _Element:
    name: str
    count: int
    props: list[_Prop] = field(default_factory=list)


def _parse_ply_header(data: bytes, path: str) -> tuple[str, list[_Element], int]:
    if not data.startswith(b"ply") or data[3:4] not in (b"\n", b"\r"):
        raise MeshError(path, "not a PLY/mesh file (it does not start with 'ply')")
    end = re.search(rb"(?:^|[\r\n])end_header[ \t]*(\r\n|\n|\r)", data[:1 << 20])
    if end is None:
        raise MeshError(path, "truncated or not a PLY/mesh file (no 'end_header' line)")
    header = data[:end.start()].decode("latin-1").splitlines()
    fmt = None
    elements: list[_Element] = []
    for number, line in enumerate(header[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
                if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                    raise MeshError(path, f"unknown PLY format {fmt!r}")
            elif words[0] == "element":
                count = int(words[2])
                if count < 0:
                    raise ValueError
                elements.append(_Element(words[1], count))
            elif words[0] == "property":
                if not elements:
                    raise ValueError
                if words[1] == "list":
                    prop = _Prop(words[4], _PLY_TYPES[words[3].encode()], _PLY_TYPES[words[2].encode()])
                    if prop.count_dtype[0] == "f":
                        raise ValueError
                else:
                    prop = _Prop(words[2], _PLY_TYPES[words[1].encode()])
                elements[-1].props.append(prop)
            else:
                raise ValueError
        except (ValueError, IndexError, KeyError):
            raise MeshError(path, f"not a valid PLY header (line {number}: {line[:40]!r})") from None
    if fmt is None:
        raise MeshError(path, "not a valid PLY header (no 'format' line)")
    return fmt, elements, end.end()


def read_ply(data: bytes, path: str) -> RawMesh:
    """Parse a PLY file (ASCII, binary little or big endian).

    The ``vertex`` element gives x, y, z; faces come from a ``face`` element (its
    list property ``vertex_indices`` or ``vertex_index``, any count/index types)
    and/or a ``tristrips`` element (strips with ``-1`` restarts). Other scalar
    face properties are kept in ``face_data``; other elements are skipped.
    """
    fmt, elements, start = _parse_ply_header(data, path)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise MeshError(path, "PLY file has no 'vertex' element")
    promised = " and ".join(f"{e.count} '{e.name}'" for e in elements) + " records"
    values: dict[str, dict[str, object]] = {}
    if fmt == "ascii":
        tokens = data[start:].split()
        pos = 0
        for element in elements:
            values[element.name], pos = _ascii_element(tokens, pos, element, path, promised)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        pos = start
        for element in elements:
            values[element.name], pos = _binary_element(data, pos, element, order, path, promised)

    vertex = values["vertex"]
    if not all(k in vertex for k in ("x", "y", "z")):
        raise MeshError(path, "PLY vertex element has no x, y, z properties")
    vertices = np.stack([np.asarray(vertex[k], dtype=np.float64) for k in ("x", "y", "z")], axis=1)

    faces_parts, sources, notes = [], [], []
    face_data: dict[str, np.ndarray] = {}
    n_polygons = 0
    if "face" in values:
        face = values["face"]
        lists = [p for p in next(e for e in elements if e.name == "face").props if p.count_dtype]
        key = next((p.name for p in lists if p.name in ("vertex_indices", "vertex_index")),
                   lists[0].name if len(lists) == 1 else None)
        if key is None:
            raise MeshError(path, "PLY face element has no 'vertex_indices' list")
        counts, flat = face[key]
        tris, source, n_small = fan_triangulate(counts, flat)
        n_polygons = len(counts)
        faces_parts.append(tris)
        sources.append(source)
        for name, value in face.items():
            if not isinstance(value, tuple):
                face_data[name] = np.asarray(value)
        notes += _polygon_notes(counts, n_small, len(tris))
    if "tristrips" in values:
        strips = values["tristrips"]
        key = next((k for k, v in strips.items() if isinstance(v, tuple)), None)
        if key is None:
            raise MeshError(path, "PLY tristrips element has no index list")
        counts, flat = strips[key]
        # strips of several records are separated by restarts as well
        ends = np.cumsum(counts)
        flat = np.insert(flat.astype(np.int64), ends[:-1], -1) if len(counts) > 1 else flat.astype(np.int64)
        tris = decode_tristrips(flat)
        faces_parts.append(tris)
        sources.append(np.full(len(tris), n_polygons, dtype=np.int64))
        n_polygons += 1
        n_strips = int(np.count_nonzero((flat >= 0) & np.concatenate([[True], flat[:-1] < 0])))
        notes.append(f"decoded {n_strips} triangle strips into {len(tris)} triangles")
        face_data = {}  # strip triangles carry no per-face properties
    if not faces_parts:
        faces = np.zeros((0, 3), dtype=np.int64)
        source = np.zeros(0, dtype=np.int64)
    else:
        faces = np.concatenate(faces_parts).astype(np.int64)
        source = np.concatenate(sources)
    return RawMesh(vertices, faces, source, n_polygons, 0, face_data, notes)


def _truncated(path: str, promised: str) -> MeshError:
    return MeshError(path, f"truncated PLY file: the header promises {promised} but the file ends early")


def _ascii_element(tokens: list[bytes], pos: int, element: _Element, path: str,
                   promised: str) -> tuple[dict[str, object], int]:
    n = element.count
    props = element.props
    out: dict[str, object] = {}
    if not props:
        return out, pos
    if n == 0:
        for p in props:
            out[p.name] = (np.zeros(0, np.int64), np.zeros(0, np.int64)) if p.count_dtype else np.zeros(0)
        return out, pos
    # assume every record has the list lengths of the first record, then check it
    lengths = []
    cursor = pos
    for p in props:
        if cursor >= len(tokens):
            raise _truncated(path, promised)
        if p.count_dtype:
            k = _ascii_count(tokens[cursor], path, element)
            lengths.append(k)
            cursor += 1 + k
        else:
            cursor += 1
    width = cursor - pos
    if pos + n * width <= len(tokens):
        table = np.array(tokens[pos:pos + n * width], dtype=np.bytes_).reshape(n, width)
        col = 0
        ok = True
        for p, k in zip(props, _list_lengths(props, lengths)):
            if p.count_dtype:
                if not np.all(table[:, col] == table[0, col]):
                    ok = False
                    break
                col += 1 + k
            else:
                col += 1
        if ok:
            col = 0
            for p, k in zip(props, _list_lengths(props, lengths)):
                if p.count_dtype:
                    flat = _ascii_numbers(table[:, col + 1:col + 1 + k].ravel(), p.dtype, path, element)
                    out[p.name] = (np.full(n, k, dtype=np.int64), flat)
                    col += 1 + k
                else:
                    out[p.name] = _ascii_numbers(table[:, col], p.dtype, path, element)
                    col += 1
            return out, pos + n * width
    # irregular lists: walk the records
    columns: dict[str, list] = {p.name: [] for p in props}
    counts: dict[str, list[int]] = {p.name: [] for p in props if p.count_dtype}
    for _ in range(n):
        for p in props:
            if pos >= len(tokens):
                raise _truncated(path, promised)
            if p.count_dtype:
                k = _ascii_count(tokens[pos], path, element)
                if pos + 1 + k > len(tokens):
                    raise _truncated(path, promised)
                counts[p.name].append(k)
                columns[p.name].extend(tokens[pos + 1:pos + 1 + k])
                pos += 1 + k
            else:
                columns[p.name].append(tokens[pos])
                pos += 1
    for p in props:
        flat = _ascii_numbers(columns[p.name], p.dtype, path, element)
        out[p.name] = (np.asarray(counts[p.name], dtype=np.int64), flat) if p.count_dtype else flat
    return out, pos


def _list_lengths(props: list[_Prop], lengths: list[int]) -> list[int]:
    it = iter(lengths)
    return [next(it) if p.count_dtype else 1 for p in props]


def _ascii_count(token: bytes, path: str, element: _Element) -> int:
    try:
        k = int(token)
    except ValueError:
        raise MeshError(path, f"PLY {element.name} element: list length {_show(token)} is not an integer") from None
    if k < 0:
        raise MeshError(path, f"PLY {element.name} element: negative list length {k}")
    return k


def _ascii_numbers(tokens, dtype: str, path: str, element: _Element) -> np.ndarray:
    what = f"PLY {element.name} element"
    if dtype[0] == "f":
        return _floats(tokens, path, what)
    try:
        return np.asarray(tokens, dtype=np.bytes_).astype(np.int64)
    except (ValueError, OverflowError):
        values = _floats(tokens, path, what)  # some writers print integers as 1.0
        if not np.all(np.isfinite(values)) or np.any(values != np.round(values)):
            raise MeshError(path, f"{what}: an integer property holds a non-integer value") from None
        return values.astype(np.int64)


def _binary_element(data: bytes, pos: int, element: _Element, order: str, path: str,
                    promised: str) -> tuple[dict[str, object], int]:
    n = element.count
    props = element.props
    out: dict[str, object] = {}
    left = len(data) - pos
    if not props:
        return out, pos
    if n == 0:
        for p in props:
            out[p.name] = (np.zeros(0, np.int64), np.zeros(0, np.int64)) if p.count_dtype else np.zeros(0)
        return out, pos
    min_size = sum(np.dtype(p.count_dtype or p.dtype).itemsize for p in props)
    if min_size == 0 or n * min_size > left:
        raise _truncated(path, promised)
    # layout of the first record, assumed for all and then checked
    lengths = []
    cursor = pos
    for p in props:
        if p.count_dtype:
            size = np.dtype(p.count_dtype).itemsize
            if cursor + size > len(data):
                raise _truncated(path, promised)
            k = int(np.frombuffer(data, order + p.count_dtype, 1, cursor)[0])
            if k < 0:
                raise MeshError(path, f"PLY {element.name} element: negative list length {k}")
            lengths.append(k)
            cursor += size + k * np.dtype(p.dtype).itemsize
        else:
            cursor += np.dtype(p.dtype).itemsize
        if cursor > len(data):
            raise _truncated(path, promised)
    fields = []
    for i, (p, k) in enumerate(zip(props, _list_lengths(props, lengths))):
        if p.count_dtype:
            fields.append((f"c{i}", order + p.count_dtype))
            fields.append((f"v{i}", order + p.dtype, (k,)))
        else:
            fields.append((f"v{i}", order + p.dtype))
    record = np.dtype(fields)
    if n * record.itemsize <= left:
        table = np.frombuffer(data, record, n, pos)
        uniform = all(np.all(table[f"c{i}"] == k)
                      for i, (p, k) in enumerate(zip(props, _list_lengths(props, lengths))) if p.count_dtype)
        if uniform:
            for i, (p, k) in enumerate(zip(props, _list_lengths(props, lengths))):
                if p.count_dtype:
                    out[p.name] = (np.full(n, k, dtype=np.int64), table[f"v{i}"].reshape(-1).astype(np.int64))
                else:
                    out[p.name] = table[f"v{i}"].astype(p.dtype)
            return out, pos + n * record.itemsize
    # irregular lists: walk the records
    columns: dict[str, list] = {p.name: [] for p in props}
    counts: dict[str, list[int]] = {p.name: [] for p in props if p.count_dtype}
    codes = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}
    end = len(data)
    for _ in range(n):
        for p in props:
            if p.count_dtype:
                size = struct.calcsize(codes[p.count_dtype])
                if pos + size > end:
                    raise _truncated(path, promised)
                (k,) = struct.unpack_from(order + codes[p.count_dtype], data, pos)
                pos += size
                if k < 0:
                    raise MeshError(path, f"PLY {element.name} element: negative list length {k}")
                fmt = f"{order}{k}{codes[p.dtype]}"
                size = struct.calcsize(fmt)
                if pos + size > end:
                    raise _truncated(path, promised)
                columns[p.name].extend(struct.unpack_from(fmt, data, pos))
                counts[p.name].append(k)
                pos += size
            else:
                fmt = order + codes[p.dtype]
                size = struct.calcsize(fmt)
                if pos + size > end:
                    raise _truncated(path, promised)
                columns[p.name].append(struct.unpack_from(fmt, data, pos)[0])
                pos += size
    for p in props:
        if p.count_dtype:
            out[p.name] = (np.asarray(counts[p.name], dtype=np.int64), np.asarray(columns[p.name], dtype=np.int64))
        else:
            out[p.name] = np.asarray(columns[p.name], dtype=p.dtype)
    return out, pos


# --------------------------------------------------------------------------- STL

_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def read_stl(data: bytes, path: str) -> RawMesh:
    """Parse an STL file, binary or ASCII.

    STL stores each triangle with its own three corners; corners with exactly
    equal coordinates become one vertex (otherwise no two triangles would be
    connected). Binary is recognised by its size ``84 + 50 * count``.
    """
    binary_count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    expected = 84 + 50 * binary_count
    is_ascii_start = data.lstrip()[:5].lower() == b"solid"
    if binary_count >= 0 and (len(data) == expected or (len(data) > expected and not is_ascii_start)):
        corners = np.frombuffer(data, _STL_RECORD, binary_count, 84)["v"].reshape(-1, 3)
        kind = "binary"
    elif is_ascii_start and not _looks_binary(data):
        tokens = np.array(data.split(), dtype=np.bytes_)
        at = np.flatnonzero(np.char.lower(tokens) == b"vertex")
        if len(at) % 3 or (len(at) and at[-1] + 3 >= len(tokens)):
            raise MeshError(path, "truncated or malformed ASCII STL file (a facet without 3 vertices)")
        corners = _floats(tokens[at[:, None] + np.arange(1, 4)].ravel(), path, "STL vertex").reshape(-1, 3)
        facets = int(np.count_nonzero(np.char.lower(tokens) == b"facet"))
        if facets * 3 != len(corners):
            raise MeshError(path, "truncated or malformed ASCII STL file (a facet without 3 vertices)")
        kind = "ASCII"
    elif binary_count >= 0 and not is_ascii_start and len(data) < expected:
        raise MeshError(path, f"truncated or not an STL file: the binary header promises {binary_count} "
                              f"triangles ({expected} bytes) but the file has {len(data)} bytes")
    else:
        raise MeshError(path, "not an STL/mesh file")
    corners = corners.astype(np.float64)
    if len(corners) == 0:
        return RawMesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64), 0)
    finite = np.all(np.isfinite(corners), axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise MeshError(path, f"triangle {bad // 3 + 1} (counting from 1) has a non-finite vertex coordinate "
                              f"({', '.join(repr(float(x)) for x in corners[bad])})")
    first, group = unique_rows(corners + 0.0)
    vertices = corners[first]
    faces = group.reshape(-1, 3)
    raw = RawMesh(vertices, faces, np.arange(len(faces), dtype=np.int64), len(faces))
    raw.notes.append(f"{kind} STL: joined {len(corners)} triangle corners into {len(vertices)} vertices "
                     "(exactly equal coordinates)")
    return raw
