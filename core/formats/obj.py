"""Wavefront OBJ reader: ``v`` and ``f`` lines; everything else is ignored."""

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
    fan_triangulate,
    strip_bom,
)

__all__ = ["read_obj"]


_SLASH_TAIL = re.compile(rb"/\S*")


def read_obj(data: bytes, path: str) -> RawMesh:
    """Parse a Wavefront OBJ file: ``v`` and ``f`` lines, everything else ignored.

    ``f`` entries may be ``a``, ``a/b``, ``a//c`` or ``a/b/c`` (only ``a`` is used, so
    vertices are never split at texture or normal seams) and may be negative
    (relative to the vertices defined so far). Indices start at 1. A leading UTF-8 byte
    order mark is skipped (it is not part of the first line).
    """
    data = strip_bom(data)
    if _looks_binary(data):
        raise MeshError(path, "not an OBJ/mesh file (binary content)")
    if b"\r" in data:  # CR LF and CR-only (old Mac) line ends
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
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
    last = lines[-1].split()
    if last[:1] == [b"f"] and len(last) < 4 and not data.endswith((b"\n", b"\r")):
        # a short face statement is dropped (and reported) inside a file, but as the file's
        # unterminated last line it is where the file was cut
        raise MeshError(path, f"truncated file: its last line (a face) ends after {len(last) - 1} "
                              "of at least 3 vertices")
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
