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
    one_per_line = len(body) >= nv + nf and all(len(line.split()) >= 3 for line in body[:nv])
    if one_per_line:
        if len(body) > nv + nf:
            raise beyond_counts(path, "OFF", f"{nv} vertices and {nf} faces")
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
    flat = _ints([t for tok, k in zip(ftok, firsts.tolist(), strict=True) for t in tok[1:1 + k]], path, "face line")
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
    if pos < len(tokens):
        raise beyond_counts(path, "OFF", f"{nv} vertices and {nf} faces")
    flat = _ints([t for c in chunks for t in c], path, "face line") if chunks else np.zeros(0, np.int64)
    return vertices, counts, flat
