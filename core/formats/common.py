"""What the mesh readers share: the raw result, number parsing, polygon and strip decoding.

Each ``read_*`` function (:mod:`~fiedler.core.formats.obj`, :mod:`~fiedler.core.formats.off`,
:mod:`~fiedler.core.formats.ply`, :mod:`~fiedler.core.formats.stl`) turns the bytes of one
file into a :class:`RawMesh`: the vertices and the polygons exactly as the file states them,
polygons already fan-triangulated, nothing validated or repaired yet (see
:mod:`fiedler.core.formats.repair`). The parsers read the whole file at once and convert
numbers with numpy (no per-number Python ``float()`` calls); only rare irregular layouts
(PLY elements whose list lengths vary, OFF files that do not put one record on a line)
fall back to a loop over records.

Every problem is raised as :class:`~fiedler.core.errors.MeshError` with a one-line message;
a parser never lets another exception escape for any input bytes
(``tests/test_faulty_meshes.py`` and ``tests/test_fuzz_readers.py`` feed them broken files).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fiedler.core.errors import MeshError

__all__ = ["RawMesh", "fan_triangulate", "decode_tristrips"]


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


#: Longest number token accepted (a double needs at most 24 characters). Longer ones are refused
#: before numpy sees them: a fixed-width array of N tokens costs N times the longest one.
MAX_TOKEN = 64
#: A UTF-8 byte order mark, which some editors put before the first line of a text file.
BOM = b"\xef\xbb\xbf"


def strip_bom(data: bytes) -> bytes:
    """The text without a leading UTF-8 byte order mark (a BOM is not part of the first line)."""
    return data[len(BOM):] if data.startswith(BOM) else data


def check_tokens(tokens: list[bytes] | np.ndarray, path: str, what: str) -> None:
    """Refuse a token longer than :data:`MAX_TOKEN` (no mesh number is that long)."""
    if isinstance(tokens, np.ndarray):
        longest = tokens.dtype.itemsize if tokens.dtype.kind == "S" else 0
        if longest <= MAX_TOKEN:
            return
        longest = int(np.char.str_len(tokens).max()) if tokens.size else 0
    else:
        longest = max(map(len, tokens), default=0)
    if longest > MAX_TOKEN:
        raise MeshError(path, f"{what}: a token of {longest} characters is not a number (at most {MAX_TOKEN})")


def check_no_underscore(tokens: list[bytes] | np.ndarray, path: str, what: str) -> None:
    """Refuse a number written with an underscore: Python's ``int``/``float`` (and numpy's casts, which
    use them) read ``1_0`` as 10, but no mesh format writes numbers that way."""
    joined = tokens.tobytes() if isinstance(tokens, np.ndarray) else b" ".join(tokens)
    if b"_" in joined:
        bad = next((t for t in (tokens.tolist() if isinstance(tokens, np.ndarray) else tokens) if b"_" in t), b"_")
        raise MeshError(path, f"{what}: {_show(bad)} is not a number (an underscore is not part of a number)")


def check_numbers(tokens: list[bytes] | np.ndarray, path: str, what: str) -> None:
    """The checks every number token passes before it is converted: its length and no underscore."""
    check_tokens(tokens, path, what)
    check_no_underscore(tokens, path, what)


def _floats(tokens: list[bytes] | np.ndarray, path: str, what: str) -> np.ndarray:
    """Text tokens to float64, raising MeshError on a token that is not a number."""
    check_numbers(tokens, path, what)
    try:
        return np.asarray(tokens, dtype=np.bytes_).astype(np.float64)
    except (ValueError, OverflowError):
        bad = next((t for t in tokens if not _is_float(t)), b"?")
        raise MeshError(path, f"{what}: {_show(bad)} is not a number") from None


def _ints(tokens: list[bytes] | np.ndarray, path: str, what: str) -> np.ndarray:
    """Text tokens to int64, raising MeshError on a token that is not an integer."""
    check_numbers(tokens, path, what)
    try:
        return np.asarray(tokens, dtype=np.bytes_).astype(np.int64)
    except (ValueError, OverflowError):
        bad = next((t for t in tokens if not _is_int(t)), b"?")
        raise MeshError(path, f"{what}: {_show(bad)} is not an integer vertex index") from None


def beyond_counts(path: str, fmt: str, promised: str) -> MeshError:
    """The error for a file holding more than its header announces (a header that lies)."""
    return MeshError(path, f"the {fmt} header announces {promised} but the file holds more data after them "
                           "(a wrong count in the header?)")


def _is_float(token: bytes) -> bool:
    if b"_" in token:
        return False
    try:
        float(token)
    except ValueError:
        return False
    return True


def _is_int(token: bytes) -> bool:
    if b"_" in token:
        return False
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


def _polygon_notes(counts: np.ndarray, n_small: int, n_triangles: int) -> list[str]:
    notes = []
    n_poly = int(np.count_nonzero(counts > 3))
    if n_poly:
        notes.append(f"triangulated {n_poly} {'polygon' if n_poly == 1 else 'polygons'} with more than 3 sides "
                     f"(fan): {n_triangles} triangles in all")
    if n_small:
        notes.append(f"dropped {n_small} {'face' if n_small == 1 else 'faces'} with fewer than 3 vertices")
    return notes
