"""OFF reader (``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``, ``nOFF`` of dimension 3; ASCII only)."""

from __future__ import annotations

import re

import numpy as np

from fiedler.core.errors import MeshError
from fiedler.core.formats.common import (
    RawMesh,
    _floats,
    _ints,
    _looks_binary,
    _polygon_notes,
    beyond_counts,
    fan_triangulate,
    strip_bom,
)

__all__ = ["read_off"]


_OFF_HEADER = re.compile(rb"^(ST)?(C)?(N)?(4)?(n)?OFF$")


def read_off(data: bytes, path: str) -> RawMesh:
    """Parse an OFF file (``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``, ``nOFF`` with dimension 3).

    ``#`` starts a comment. Vertex lines may carry colours, normals or texture
    coordinates after x y z; face lines are ``k i1 .. ik`` followed by an
    optional colour. Indices start at 0. Binary OFF is refused, and so is a file with more
    records than its counts announce. A leading UTF-8 byte order mark is skipped.
    """
    data = strip_bom(data)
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
    if len(body) >= nv + nf and all(len(line.split()) >= 3 for line in body[:nv]):
        # one vertex per line (colours, normals or texture coordinates may follow x y z)
        vertices = _off_vertices_by_lines(body[:nv], path)
        face_lines = body[nv:]
        if len(face_lines) == nf:
            counts, flat = _off_faces_by_lines(face_lines, nf, path)
        else:  # face records over several lines (libigl ships such files), or more lines than faces
            counts, flat = _off_faces_by_records(face_lines, nv, nf, path)
    else:
        vertices, counts, flat = _off_by_tokens(body, nv, nf, path)
    faces, source, n_small = fan_triangulate(counts, flat)
    return RawMesh(vertices, faces, source, nf, 0, {}, _polygon_notes(counts, n_small, len(faces)))


def _off_vertices_by_lines(lines: list[bytes], path: str) -> np.ndarray:
    vtok = [line.split()[:3] for line in lines]
    return _floats([t for tok in vtok for t in tok], path, "vertex coordinates").reshape(-1, 3)


def _off_faces_by_lines(lines: list[bytes], nf: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """Faces, one record a line: ``k i1 .. ik`` and an optional colour (integers or floats) after them."""
    ftok = [line.split() for line in lines]
    lengths = np.fromiter((len(t) for t in ftok), dtype=np.int64, count=nf)
    firsts = _ints([t[0] for t in ftok], path, "face line")
    bad = np.flatnonzero((firsts < 0) | (firsts > lengths - 1))
    if len(bad):
        raise MeshError(path, f"face {bad[0]} announces {firsts[bad[0]]} vertices but its line holds fewer")
    if nf and np.all(lengths == lengths[0]) and np.all(firsts == firsts[0]):
        k = int(firsts[0])
        table = np.array([t[1:1 + k] for t in ftok], dtype=np.bytes_)
        return firsts, _ints(table.ravel(), path, "face line")
    flat = _ints([t for tok, k in zip(ftok, firsts.tolist(), strict=True) for t in tok[1:1 + k]], path, "face line")
    return firsts, flat


def _off_faces_by_records(lines: list[bytes], nv: int, nf: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """Faces whose records may run over several lines: a record starts on a new line with its count
    ``k``, takes the next ``k`` indices wherever they are, and what is left of its last line is
    its colour. More records than ``nf`` is a header that lies."""
    counts = np.zeros(nf, dtype=np.int64)
    chunks: list[list[bytes]] = []
    row = 0
    for i in range(nf):
        if row >= len(lines):
            raise MeshError(path, f"truncated OFF file: the header promises {nf} faces but only {i} are there")
        words = lines[row].split()
        row += 1
        k = int(_ints(words[:1], path, "face line")[0])
        if k < 0:
            raise MeshError(path, f"face {i} announces {k} vertices")
        indices = words[1:1 + k]
        while len(indices) < k and row < len(lines):
            more = lines[row].split()
            row += 1
            indices += more[:k - len(indices)]
        if len(indices) < k:
            raise MeshError(path, f"truncated OFF file: face {i} announces {k} vertices but the file ends early")
        counts[i] = k
        chunks.append(indices)
    if row < len(lines):
        raise beyond_counts(path, "OFF", f"{nv} vertices and {nf} faces")
    flat = _ints([t for c in chunks for t in c], path, "face line") if chunks else np.zeros(0, np.int64)
    return counts, flat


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
    if pos < len(tokens):
        raise beyond_counts(path, "OFF", f"{nv} vertices and {nf} faces")
    flat = _ints([t for c in chunks for t in c], path, "face line") if chunks else np.zeros(0, np.int64)
    return vertices, counts, flat
