"""PLY reader: ASCII, binary little and big endian; faces from a ``face`` element and/or ``tristrips``."""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

from fiedler.core.errors import MeshError
from fiedler.core.formats.common import (
    RawMesh,
    _floats,
    _polygon_notes,
    _show,
    beyond_counts,
    check_numbers,
    check_tokens,
    decode_tristrips,
    fan_triangulate,
    strip_bom,
)

__all__ = ["read_ply"]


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


#: Bytes of whitespace (a line end, say) accepted after the last binary record.
_BINARY_SLACK = 16


def read_ply(data: bytes, path: str) -> RawMesh:
    """Parse a PLY file (ASCII, binary little or big endian).

    The ``vertex`` element gives x, y, z; faces come from a ``face`` element (its
    list property ``vertex_indices`` or ``vertex_index``, any count/index types)
    and/or a ``tristrips`` element (strips with ``-1`` restarts). Other scalar
    face properties are kept in ``face_data``; other elements are skipped. Data after the
    records the header announces is refused (the header's counts would be wrong); a leading
    UTF-8 byte order mark is skipped.
    """
    data = strip_bom(data)
    fmt, elements, start = _parse_ply_header(data, path)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise MeshError(path, "PLY file has no 'vertex' element")
    promised = " and ".join(f"{e.count} '{e.name}'" for e in elements) + " records"
    values: dict[str, dict[str, object]] = {}
    if fmt == "ascii":
        tokens = data[start:].split()
        check_tokens(tokens, path, "PLY data")
        pos = 0
        for element in elements:
            values[element.name], pos = _ascii_element(tokens, pos, element, path, promised)
        if pos < len(tokens):
            raise beyond_counts(path, "PLY", promised)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        pos = start
        for element in elements:
            values[element.name], pos = _binary_element(data, pos, element, order, path, promised)
        rest = data[pos:]
        # a line end (or a little padding) after binary data is common; records are not
        if len(rest) > _BINARY_SLACK or rest.strip(b" \t\r\n"):
            raise beyond_counts(path, "PLY", promised)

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
        _no_empty_records(counts, "face", path)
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
        _no_empty_records(counts, "tristrips", path)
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


def _no_empty_records(counts: np.ndarray, name: str, path: str) -> None:
    """A face (or strip) with no vertex at all means nothing: it is what a wrong count in the
    header makes of misaligned data, which can re-align itself and end exactly at the end."""
    empty = np.flatnonzero(np.asarray(counts) == 0)
    if len(empty):
        raise MeshError(path, f"PLY {name} record {int(empty[0])} has no vertices (is a count in the header wrong?)")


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
        for p, k in zip(props, _list_lengths(props, lengths), strict=True):
            if p.count_dtype:
                if not np.all(table[:, col] == table[0, col]):
                    ok = False
                    break
                col += 1 + k
            else:
                col += 1
        if ok:
            col = 0
            for p, k in zip(props, _list_lengths(props, lengths), strict=True):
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
        if b"_" in token:
            raise ValueError(token)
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
    check_numbers(tokens, path, what)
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
    for i, (p, k) in enumerate(zip(props, _list_lengths(props, lengths), strict=True)):
        if p.count_dtype:
            fields.append((f"c{i}", order + p.count_dtype))
            fields.append((f"v{i}", order + p.dtype, (k,)))
        else:
            fields.append((f"v{i}", order + p.dtype))
    record = np.dtype(fields)
    if n * record.itemsize <= left:
        table = np.frombuffer(data, record, n, pos)
        pairs = list(zip(props, _list_lengths(props, lengths), strict=True))
        uniform = all(np.all(table[f"c{i}"] == k) for i, (p, k) in enumerate(pairs) if p.count_dtype)
        if uniform:
            for i, (p, k) in enumerate(zip(props, _list_lengths(props, lengths), strict=True)):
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
