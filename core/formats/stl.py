"""STL reader, binary and ASCII; corners with exactly equal coordinates become one vertex."""

from __future__ import annotations

import numpy as np

from fiedler.core.errors import MeshError
from fiedler.core.formats.common import RawMesh, _floats, _looks_binary, check_tokens, strip_bom
from fiedler.core.formats.repair import unique_rows

__all__ = ["read_stl"]


_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])


def read_stl(data: bytes, path: str) -> RawMesh:
    """Parse an STL file, binary or ASCII.

    STL stores each triangle with its own three corners; corners with exactly
    equal coordinates become one vertex (otherwise no two triangles would be
    connected). Binary is recognised by its size, exactly ``84 + 50 * count``; a file
    of another size that is not ASCII STL is refused.
    """
    binary_count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    expected = 84 + 50 * binary_count
    # a byte order mark only counts as one in a text file (binary headers hold any bytes)
    text = strip_bom(data) if len(data) != expected else data
    is_ascii_start = text.lstrip()[:5].lower() == b"solid"
    if binary_count >= 0 and len(data) == expected:
        corners = np.frombuffer(data, _STL_RECORD, binary_count, 84)["v"].reshape(-1, 3)
        kind = "binary"
    elif is_ascii_start and not _looks_binary(text):
        # the solid's name (first line) may be anything; the rest is keywords and numbers
        _, _, body = text.lstrip().partition(b"\n")
        # ... and so may the name repeated after 'endsolid' (CAD tools write full paths there):
        # the long-token guard is for numbers, so the names are left out of the tokens
        end = body.lower().rfind(b"endsolid")
        words = body[:end].split() + [b"endsolid"] if end >= 0 else body.split()
        check_tokens(words, path, "ASCII STL")
        tokens = np.array(words, dtype=np.bytes_)
        lower = np.char.lower(tokens)
        at = np.flatnonzero(lower == b"vertex")
        if len(at) % 3 or (len(at) and at[-1] + 3 >= len(tokens)):
            raise MeshError(path, "truncated or malformed ASCII STL file (a facet without 3 vertices)")
        corners = _floats(tokens[at[:, None] + np.arange(1, 4)].ravel(), path, "STL vertex").reshape(-1, 3)
        facets = int(np.count_nonzero(lower == b"facet"))
        ends = np.flatnonzero(lower == b"endsolid")
        if not len(ends) or (len(at) and ends[-1] < at[-1]):
            raise MeshError(path, "truncated ASCII STL file (no 'endsolid' after the last facet)")
        if facets * 3 != len(corners):
            raise MeshError(path, "truncated or malformed ASCII STL file (a facet without 3 vertices)")
        kind = "ASCII"
    elif binary_count >= 0 and not is_ascii_start and len(data) > expected:
        raise MeshError(path, f"not a valid binary STL file: the header announces {binary_count} triangles "
                              f"({expected} bytes) but the file has {len(data)} bytes")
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
