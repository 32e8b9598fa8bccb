"""Save and load Fiedler trees as versioned ``.npz`` files.

A tree file is a NumPy ``.npz`` archive (no pickles) holding the refined mesh, the
finest label of every triangle and the per-node arrays, plus a ``format`` marker
and a ``version`` number. Files are written atomically: a temporary file in the
same folder is renamed into place, so an interrupted save never leaves a
half-written tree behind.

The same tree gives the same bytes: members are written in a fixed order with a fixed
timestamp, and the wall-clock ``level_seconds`` (not part of the tree's value) are left out
unless asked for (``save_tree(..., timings=True)``, ``fiedler build --store-timings``; then
last and uncompressed), so two builds of the same input and seed give byte-identical files
(``tests/test_bad_input_round3.py`` compares them).

Loading reads each member's ``.npy`` header before its data and bounds what the member may
unpack to by what the tree's counts need (the node arrays by ``levels``, the per-triangle
arrays by the triangles, the triangles and vertices by how far such data packs), so a small
file that claims or unpacks to gigabytes is refused as corrupt before it costs the memory.
It then checks every member's type, shape and range, and what every valid tree satisfies
(a surface with area, labels inside the tree, each leaf's area equal to the area of its
triangles), and refuses anything else with one line naming the file and the field; pickles
are never loaded.
"""

from __future__ import annotations

import io
import numbers
import os
import zipfile
from pathlib import Path
from typing import NamedTuple
from zlib import error as zlib_error

import numpy as np

from fiedler.core.errors import FiedlerError, TreeFileError
from fiedler.core.formats.atomic import write_atomically
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.geometry import face_areas, unit_scale
from fiedler.core.tree.tree import FiedlerTree, SplitKind, StopReason, level_of

FORMAT = "fiedler-tree"
VERSION = 1
#: Seeds are 0 <= seed < 2**63: they are stored as int64.
SEED_LIMIT = 2**63
#: Deepest tree a file may hold (the builder's ``MAX_LEVELS``; a test keeps them equal).
MAX_FILE_LEVELS = 20

_ARRAYS = {
    # name: (dtype kind, ndim)
    "vertices": ("f", 2),
    "faces": ("i", 2),
    "labels": ("i", 1),
    "input_faces": ("i", 2),
    "node_area": ("f", 1),
    "node_eigenvalue": ("f", 1),
    "node_nodal_length": ("f", 1),
    "node_split": ("b", 1),
    "node_split_kind": ("i", 1),
    "node_reason": ("i", 1),
    "level_seconds": ("f", 1),
}
#: Members written only when asked for, last and uncompressed: not part of the tree's value
#: (wall-clock timings); optional on load.
_TIMINGS = ("level_seconds",)
#: The scalar members (each one value: a marker, counts, the source's name).
_SCALARS = ("format", "version", "levels", "seed", "n_input_vertices", "source")
#: Largest scalar member's data (the source is a file name: 1 MB is far more than any path).
_SCALAR_BYTES = 1 << 20
#: Members whose length is the number of refined triangles.
_PER_TRIANGLE = ("labels", "face_origin")
#: Members whose length is the number of tree nodes, ``2 ** (levels + 1)``.
_PER_NODE = ("node_area", "node_eigenvalue", "node_nodal_length", "node_split", "node_split_kind", "node_reason")
#: Most a triangle or vertex member may unpack to per byte it takes in the file. Distinct
#: coordinates and vertex indices pack about 1-5 to 1 with deflate (measured on real trees:
#: vertices 1.1, faces 3.2); a run of zeros packs 1000 to 1, which is what a zip bomb is.
_MAX_PACKING = 64
#: Small members are never refused for packing well (1 MB).
_PACKING_FREE_BYTES = 1 << 20
#: Fixed member timestamp (the earliest a zip file can hold), so the bytes do not depend on the day.
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class InvalidSeed(FiedlerError, ValueError):
    """A seed that is not an integer 0 <= seed < 2**63."""


def check_seed(seed: object, what: str = "seed") -> int:
    """The seed as an ``int``, or :class:`InvalidSeed` (also a ``ValueError``) when it is not 0 <= seed < 2**63.

    The builder calls it at its entrance, the command line at its door, so a seed that a
    tree file cannot hold never starts a build.
    """
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
        raise InvalidSeed(f"{what} must be an integer 0 <= {what} < 2**63, not {seed!r}")
    value = int(seed)
    if not 0 <= value < SEED_LIMIT:
        raise InvalidSeed(f"{what} must be 0 <= {what} < 2**63, not {value}")
    return value


def save_tree(path: str | os.PathLike, tree: FiedlerTree, timings: bool = False) -> Path:
    """Write ``tree`` to ``path`` (``.npz``), atomically; the same tree always gives the same bytes.

    Parameters
    ----------
    timings : bool
        Also store the wall-clock seconds of every level (then the bytes of two builds differ
        in that last member); off by default.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ExportError
        The folder does not exist or cannot be written.
    """
    path = Path(path)
    seed = check_seed(tree.seed, "the tree's seed")
    members = [
        ("format", np.array(FORMAT)),
        ("version", np.array(VERSION, dtype=np.int64)),
        ("levels", np.array(int(tree.levels), dtype=np.int64)),
        ("seed", np.array(seed, dtype=np.int64)),
        ("n_input_vertices", np.array(int(tree.n_input_vertices), dtype=np.int64)),
        ("source", np.array(str(tree.source))),
    ]
    if tree.cut != "exact":  # optional member: files of exact trees stay as they were
        members.append(("cut", np.array(str(tree.cut))))
    members += [(name, np.asarray(getattr(tree, name))) for name in _ARRAYS if name not in _TIMINGS]
    if tree.face_origin is not None:
        members.append(("face_origin", np.asarray(tree.face_origin, dtype=np.int64)))
    if timings:
        members += [(name, np.asarray(getattr(tree, name))) for name in _TIMINGS]
    write_atomically(path, lambda stream: _write_npz(stream, members))
    return path


def _write_npz(stream, members: list[tuple[str, np.ndarray]]) -> None:
    """An ``.npz`` archive numpy can read, with no time or order that varies between runs."""
    with zipfile.ZipFile(stream, "w", allowZip64=True) as archive:
        for name, array in members:
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_STORED if name in _TIMINGS else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)


def load_tree(path: str | os.PathLike) -> FiedlerTree:
    """Read a tree written by :func:`save_tree`.

    Raises
    ------
    TreeFileError
        The file is missing, not a regular file, not an ``.npz`` archive, not a Fiedler tree,
        of another version, or a member has the wrong type, shape or content (named).
    """
    from fiedler.core.formats.loading import read_regular_file

    path = Path(path)
    raw = read_regular_file(path, str(path), TreeFileError, missing="no such file")
    if raw[:4] != b"PK\x03\x04":
        raise TreeFileError(path, "not a Fiedler tree file (not an .npz archive)")
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
        headers = _member_headers(path, archive)
        content = {name: _read_member(path, archive, headers[name]) for name in _SCALARS if name in headers}
        fmt = content.get("format")
        if fmt is None or fmt.shape != () or fmt.dtype.kind != "U" or str(fmt) != FORMAT:
            raise TreeFileError(path, "not a Fiedler tree file (no 'fiedler-tree' marker)")
        if "version" not in content:
            raise TreeFileError(path, "corrupt tree file: no 'version'")
        version = _scalar_int(path, content, "version", 0, 2**31)
        if version != VERSION:
            raise TreeFileError(path, f"tree file version {version} is not supported "
                                      f"(this program reads version {VERSION})")
        if "levels" not in content:
            raise TreeFileError(path, "corrupt tree file: missing levels")
        levels = _scalar_int(path, content, "levels", 0, MAX_FILE_LEVELS)
        _check_sizes(path, headers, levels)
        for name in headers:
            if name not in content:
                content[name] = _read_member(path, archive, headers[name])
    except TreeFileError:
        raise
    except MemoryError:
        raise TreeFileError(path, "out of memory reading the tree file") from None
    except (ValueError, zipfile.BadZipFile, EOFError, KeyError, OSError, zlib_error, NotImplementedError) as error:
        raise TreeFileError(path, f"not a Fiedler tree file or damaged ({_short(error)})") from None
    missing = [name for name in _ARRAYS if name not in content and name not in _TIMINGS]
    if missing:
        raise TreeFileError(path, f"corrupt tree file: missing {', '.join(missing)}")
    seed = _scalar_int(path, content, "seed", 0, SEED_LIMIT - 1) if "seed" in content else 0
    n_input = _scalar_int(path, content, "n_input_vertices", 0, 2**62) if "n_input_vertices" in content else 0
    source = content.get("source", np.array(""))
    if source.shape != () or source.dtype.kind != "U":
        raise TreeFileError(path, "corrupt tree file: 'source' is not a text")
    for name, (kind, ndim) in _ARRAYS.items():
        if name not in content:
            continue
        array = content[name]
        kinds = (kind, "u") if kind == "i" else (kind,)
        if array.ndim != ndim or (array.size and array.dtype.kind not in kinds):
            raise TreeFileError(path, f"corrupt tree file: '{name}' has the wrong shape or type "
                                      f"({array.dtype} {array.shape}, expected {ndim}-D {_KIND_NAMES[kind]})")
    cut = content.get("cut", np.array("exact"))
    if cut.shape != () or cut.dtype.kind != "U" or str(cut) not in ("exact", "symbolic"):
        raise TreeFileError(path, "corrupt tree file: 'cut' is not 'exact' or 'symbolic'")
    _check_consistent(path, content, levels, n_input)
    if "level_seconds" not in content:  # stored only when asked for: unknown
        content["level_seconds"] = np.full(levels, np.nan)
    origin = _face_origin(path, content) if "face_origin" in content else None
    return FiedlerTree(
        **{name: content[name] for name in _ARRAYS},
        levels=levels,
        seed=seed,
        source=str(source),
        n_input_vertices=n_input,
        face_origin=origin,
        cut=str(cut),
    )


class _Member(NamedTuple):
    """A tree file member as its ``.npy`` header describes it, before its data is read."""

    name: str
    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype
    data_bytes: int


def _member_headers(path: Path, archive: zipfile.ZipFile) -> dict[str, _Member]:
    """Every member's ``.npy`` header (shape, type, size), read without unpacking its data.

    A member that is not a NumPy array, holds Python objects, or whose data is not the size
    its header declares (a header claiming terabytes in a file of kilobytes) is corrupt.
    """
    headers: dict[str, _Member] = {}
    for info in archive.infolist():
        if not info.filename.endswith(".npy"):
            raise TreeFileError(path, f"corrupt tree file: member '{_show_name(info.filename)}' is not a "
                                      "NumPy array (.npy)")
        name = info.filename[:-4]
        if name in headers:
            raise TreeFileError(path, f"corrupt tree file: '{_show_name(name)}' is stored twice")
        with archive.open(info) as member:
            try:
                version = np.lib.format.read_magic(member)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                else:
                    raise ValueError(f"unsupported .npy version {version}")
            except (ValueError, EOFError, OSError, SyntaxError) as error:
                raise TreeFileError(path, f"corrupt tree file: '{_show_name(name)}' is not a NumPy array "
                                          f"({_short(error)})") from None
            offset = member.tell()
        if dtype.hasobject:
            raise TreeFileError(path, f"corrupt tree file: '{_show_name(name)}' holds Python objects "
                                      "(pickles are never loaded)")
        count = int(np.prod(shape, dtype=object))
        data_bytes = count * dtype.itemsize
        if info.file_size - offset != data_bytes:
            raise TreeFileError(path, f"corrupt tree file: '{_show_name(name)}' claims {shape} {dtype} "
                                      f"({_bytes(data_bytes)}) but its member holds {_bytes(info.file_size - offset)}")
        headers[name] = _Member(name, info, tuple(shape), dtype, data_bytes)
    return headers


def _check_sizes(path: Path, headers: dict[str, _Member], levels: int) -> None:
    """Bound every member's size by what the tree's counts need, before any large one is read."""
    def fail(problem: str) -> None:
        raise TreeFileError(path, f"corrupt tree file: {problem}")

    def rows(name: str) -> int:
        return headers[name].shape[0] if name in headers and headers[name].shape else 0

    for name, member in headers.items():
        if name in _SCALARS and member.data_bytes > _SCALAR_BYTES:
            fail(f"'{name}' holds {_bytes(member.data_bytes)}, not one value")
    n_nodes = 1 << (levels + 1)
    for name in _PER_NODE:
        if name in headers and headers[name].shape != (n_nodes,):
            fail(f"'{name}' has shape {headers[name].shape}, not the ({n_nodes},) of {levels} levels")
    if "level_seconds" in headers and headers["level_seconds"].shape != (levels,):
        fail(f"'level_seconds' has shape {headers['level_seconds'].shape} for {levels} levels")
    for name in ("vertices", "faces"):
        member = headers.get(name)
        if member is not None and member.data_bytes > max(_PACKING_FREE_BYTES,
                                                          _MAX_PACKING * member.info.compress_size):
            fail(f"'{name}' unpacks to {_bytes(member.data_bytes)} from {_bytes(member.info.compress_size)} "
                 f"(more than {_MAX_PACKING} to 1: no mesh data packs so well; a zip bomb?)")
    n_faces = rows("faces")
    for name in _PER_TRIANGLE:
        if name in headers and headers[name].shape != (n_faces,):
            fail(f"'{name}' has shape {headers[name].shape} for {n_faces} triangles")
    if rows("input_faces") > n_faces:
        fail(f"'input_faces' has {rows('input_faces')} triangles, more than the {n_faces} refined ones")
    if "input_faces" in headers and headers["input_faces"].data_bytes > 3 * 8 * max(n_faces, 1):
        fail(f"'input_faces' holds {_bytes(headers['input_faces'].data_bytes)}, more than {n_faces} triangles need")


def _read_member(path: Path, archive: zipfile.ZipFile, member: _Member) -> np.ndarray:
    with archive.open(member.info) as stream:
        try:
            return np.lib.format.read_array(stream, allow_pickle=False)
        except ValueError as error:
            raise TreeFileError(path, f"corrupt tree file: '{_show_name(member.name)}' cannot be read "
                                      f"({_short(error)})") from None


def _bytes(n: int) -> str:
    for unit, size in (("TB", 1 << 40), ("GB", 1 << 30), ("MB", 1 << 20), ("KB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"


def _show_name(name: str) -> str:
    text = "".join(c if c.isprintable() else "?" for c in name)
    return text if len(text) <= 40 else text[:40] + "..."


def _face_origin(path: Path, c: dict) -> np.ndarray:
    """The optional ``face_origin`` member, checked: one input triangle per refined triangle, and
    each input triangle's area equal to the area of the refined triangles it holds."""
    origin = c["face_origin"]
    n_faces, n_input_faces = len(c["faces"]), len(c["input_faces"])
    if origin.ndim != 1 or (origin.size and origin.dtype.kind not in "iu"):
        raise TreeFileError(path, f"corrupt tree file: 'face_origin' has the wrong shape or type "
                                  f"({origin.dtype} {origin.shape}, expected 1-D integers)")
    if len(origin) != n_faces:
        raise TreeFileError(path, f"corrupt tree file: 'face_origin' has {len(origin)} entries "
                                  f"for {n_faces} triangles")
    if n_faces and (origin.min() < 0 or origin.max() >= n_input_faces):
        raise TreeFileError(path, "corrupt tree file: 'face_origin' refers to a missing input triangle")
    if n_faces:
        V = c["vertices"]
        with np.errstate(all="ignore"):
            refined = np.bincount(origin, weights=_areas(V, c["faces"]), minlength=n_input_faces)
            given = _areas(V, c["input_faces"])
        scale = max(float(given.sum()), 1e-300)
        if not np.allclose(refined, given, rtol=1e-6, atol=1e-9 * scale):
            raise TreeFileError(path, "corrupt tree file: 'face_origin' does not match the input triangles' areas")
    return origin.astype(np.int64)


_KIND_NAMES = {"f": "floats", "i": "integers", "b": "booleans"}


def _areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Triangle areas, computed at unit size (the squares of a tiny mesh's cross products underflow)."""
    k = unit_scale(V)
    return face_areas(V * k, F) / (k * k) if k != 1.0 else face_areas(V, F)


def _scalar_int(path: Path, content: dict, name: str, low: int, high: int) -> int:
    """A 0-d integer member within ``[low, high]``, or a one-line error naming it."""
    value = content[name]
    if value.shape != ():
        raise TreeFileError(path, f"corrupt tree file: '{name}' must be one integer, "
                                  f"not an array of shape {value.shape}")
    if value.dtype.kind not in "iu":
        raise TreeFileError(path, f"corrupt tree file: '{name}' must be an integer, not {value.dtype} "
                                  f"({_short_value(value)})")
    number = int(value)
    if not low <= number <= high:
        raise TreeFileError(path, f"corrupt tree file: '{name}' is {number}, outside {low} .. {high}")
    return number


def _short_value(value: np.ndarray) -> str:
    text = repr(value.item()) if value.dtype.kind != "V" else "?"
    return text if len(text) <= 30 else text[:30] + "..."


def _check_consistent(path: Path, c: dict, levels: int, n_input: int) -> None:
    """Shapes, ranges and sums that every valid tree satisfies; the first problem is named."""
    def fail(problem: str) -> None:
        raise TreeFileError(path, f"corrupt tree file: {problem}")

    V, F, labels = c["vertices"], c["faces"], c["labels"]
    nv, nf = len(V), len(F)
    n_nodes = 1 << (levels + 1)
    for name in ("vertices", "faces", "input_faces"):
        if c[name].shape[1:] != (3,):
            fail(f"'{name}' is not an (n, 3) array")
    if not np.isfinite(V).all():
        fail("'vertices' has non-finite coordinates")
    if nf and (F.min() < 0 or F.max() >= nv):
        fail("'faces' refers to a missing vertex")
    if not 0 < n_input <= nv and "n_input_vertices" in c:
        fail(f"'n_input_vertices' is {n_input}, outside 1 .. {nv} (the refined mesh's vertices)")
    inp = c["input_faces"]
    if len(inp) and (inp.min() < 0 or (n_input and inp.max() >= n_input)):
        fail("'input_faces' refers to a missing input vertex")
    if len(labels) != nf:
        fail(f"'labels' has {len(labels)} entries for {nf} triangles")
    for name in ("node_area", "node_eigenvalue", "node_nodal_length", "node_split", "node_split_kind", "node_reason"):
        if len(c[name]) != n_nodes:
            fail(f"'{name}' has {len(c[name])} entries, not the {n_nodes} of {levels} levels")
    if "level_seconds" in c and len(c["level_seconds"]) != levels:
        fail(f"'level_seconds' has {len(c['level_seconds'])} entries for {levels} levels")
    if nf:
        if labels.min() < 1 or int(level_of(labels).max()) > levels:
            fail("'labels' has labels outside the tree")
    area, eig, length = c["node_area"], c["node_eigenvalue"], c["node_nodal_length"]
    if not (np.isfinite(area).all() and (area >= 0).all()):
        fail("'node_area' has NaN, infinite or negative areas")
    if np.isinf(eig).any():
        fail("'node_eigenvalue' has infinite values")
    if not (np.isfinite(length).all() and (length >= 0).all()):
        fail("'node_nodal_length' has NaN, infinite or negative lengths")
    if not np.isin(c["node_split_kind"], [int(k) for k in SplitKind]).all():
        fail("'node_split_kind' holds unknown kinds")
    if not np.isin(c["node_reason"], [int(k) for k in StopReason]).all():
        fail("'node_reason' holds unknown reasons")
    seconds = c.get("level_seconds", np.zeros(0))
    if seconds.size and not (np.isfinite(seconds).all() and (seconds >= 0).all()):
        fail("'level_seconds' has NaN, infinite or negative times")
    if nf:
        # every triangle's area belongs to its leaf: a shuffled or altered mesh breaks the sums
        with np.errstate(all="ignore"):
            tri = _areas(V, F)
        if not float(tri.sum()) > 0 or not float(area[1]) > 0:
            fail("the surface has no area (all vertices in one point, or every triangle degenerate)")
        sums = np.bincount(labels.astype(np.int64), weights=tri, minlength=n_nodes)[:n_nodes]
        leaves = unique_ints(labels.astype(np.int64))  # every leaf that holds triangles, with area or not
        scale = max(float(area[1]) if n_nodes > 1 else 0.0, float(tri.sum()), 1e-300)
        if not np.allclose(sums[leaves], area[leaves], rtol=1e-6, atol=1e-9 * scale):
            fail("'node_area' does not match the triangles of its patches (faces, labels or areas altered)")


def _short(error: BaseException) -> str:
    return str(error).splitlines()[0][:120] if str(error) else type(error).__name__
