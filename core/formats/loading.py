"""Reading and writing triangle meshes: OBJ, OFF, PLY and STL.

:func:`load_mesh` reads a file with the project's own numpy parsers
(one module per format: :mod:`~fiedler.core.formats.obj`, ``off``, ``ply``, ``stl``), checks it, applies safe repairs
(:mod:`fiedler.core.formats.repair`) and returns a :class:`LoadedMesh` that the Fiedler
tree builder can use as it is: a manifold, consistently oriented triangle
surface. :func:`save_mesh` writes (vertices, faces) and optional per-face and
per-vertex properties, atomically.

Formats read
------------
* OBJ: ``v`` and ``f`` lines (``a``, ``a/b``, ``a//c``, ``a/b/c``, negative =
  relative indices); every other line (``vt``, ``vn``, ``g``, ``usemtl``, ...)
  is ignored. Vertices are never split at texture or normal seams.
* OFF: ``OFF``, ``COFF``, ``NOFF``, ``CNOFF``, ``STOFF``, ``nOFF`` (dimension 3),
  ``#`` comments, colours after the indices; binary OFF is refused.
* PLY: ASCII, binary little and big endian; faces from a ``face`` element
  (list property ``vertex_indices``/``vertex_index``, any count and index types)
  and/or a ``tristrips`` element (``-1`` restarts; every second triangle of a
  strip has its winding reversed; degenerate strip triangles are dropped).
* STL: ASCII and binary (told apart by the binary size ``84 + 50 * count``);
  corners with exactly equal coordinates are joined into one vertex.

Polygons with more than three vertices are fan-triangulated.
Open3D, pyvista and VTK readers are not used: they silently drop PLY triangle
strips and split OBJ vertices at texture seams.

Policy
------
Refused, with :class:`~fiedler.core.errors.MeshError` and a one-line message
naming the file: a missing, unreadable or empty file, an unknown extension, a
file that is not a mesh, a truncated file (the header promises more than the
file holds), no faces (a PLY with vertices but no faces never passes; nor does
a mesh whose faces are all removed by the repairs), a NaN or infinite
coordinate (the vertex is named), a coordinate beyond +-1e30 (the range is given: areas,
cotangents and quadrics would overflow), anything that is not a regular file (a FIFO, a
device, also behind a link: checked before opening, so nothing hangs), a number token longer
than 64 characters (refused before parsing, so the cost stays linear in the file size), a
file whose content disagrees with its header (more data than the counts announce, a binary
STL whose size is not ``84 + 50 * count``), a face index out of range (the face and the
index are named, as the file counts them), non-manifold edges (an edge shared
by more than two triangles; their number is given), a non-orientable surface.

Repaired, each repair reported as one line in ``LoadedMesh.repairs`` (see
:mod:`fiedler.core.formats.repair` for the order): exactly duplicated vertices merged,
faces with a repeated vertex or exactly zero area dropped, duplicated faces
dropped, unreferenced vertices dropped, non-manifold vertices split (one copy
per fan of triangles; the geometry does not change), orientation made
consistent in each component (the minority of faces is flipped). The repairs
keep the input order of vertices and faces, apart from what is dropped and the
appended vertex copies.

Accepted and reported (as ``n_boundary_loops`` / ``n_components`` and as info
lines at the end of ``repairs``): open boundaries (the tree uses free, Neumann,
boundary conditions) and several connected components (the tree builder
separates them at its top levels).

Per-face properties
-------------------
Scalar face properties of a PLY file (e.g. the int32 ``patch`` label that
:func:`save_mesh` writes from ``face_data``) come back in
``LoadedMesh.face_data``, one value per output face (dropped faces dropped;
a triangulated polygon repeats its value); :func:`read_ply_face_property` is a
shortcut for one of them. Vertex properties are not read back (the repairs may
merge or split vertices, so they would need their own policy).

Speed: the shared meshes load in well under a second each on the 2-core
machine (armadillo 43K vertices about 0.5 s, igea 134K vertices about 0.5 s,
including the repairs and topology checks).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fiedler.core.errors import ExportError, MeshError
from fiedler.core.formats import writers
from fiedler.core.formats.atomic import write_atomically
from fiedler.core.formats.common import RawMesh
from fiedler.core.formats.obj import read_obj
from fiedler.core.formats.off import read_off
from fiedler.core.formats.ply import read_ply
from fiedler.core.formats.repair import MIN_EXTENT, repair, validate
from fiedler.core.formats.stl import read_stl
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.mesh.topology import face_edge_keys

__all__ = ["LoadedMesh", "load_mesh", "read_mesh_as_is", "save_mesh",
           "read_ply_face_property", "check_coordinates", "read_regular_file",
           "READ_FORMATS", "WRITE_FORMATS", "MAX_COORDINATE", "MIN_EXTENT"]

READ_FORMATS = {".obj": read_obj, ".off": read_off, ".ply": read_ply, ".stl": read_stl}
WRITE_FORMATS = (".ply", ".obj", ".off", ".stl")


@dataclass(frozen=True)
class LoadedMesh:
    """A triangle surface read from a file, checked and repaired.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Consistently oriented triangles; every edge has one or two of them.
    path : str
        The file it was read from.
    repairs : list[str]
        One line per repair done, then info lines (components, boundary loops).
    n_components : int
        Face-connected components.
    n_boundary_loops : int
        Closed loops of boundary edges (0 for a closed surface).
    n_input_vertices : int
        Vertices in the file.
    n_input_faces : int
        Faces (polygons, or strips for a PLY ``tristrips`` element) in the file.
    format : str
        ``"obj"``, ``"off"``, ``"ply"`` or ``"stl"``.
    face_data : dict[str, (m,) ndarray]
        Scalar per-face properties of a PLY file, aligned with ``faces``.
    notes : list[str]
        How the file was decoded (triangulated polygons, strips, STL corners joined).
    """

    vertices: np.ndarray
    faces: np.ndarray
    path: str
    repairs: list[str] = field(default_factory=list)
    n_components: int = 1
    n_boundary_loops: int = 0
    n_input_vertices: int = 0
    n_input_faces: int = 0
    format: str = ""
    face_data: dict[str, np.ndarray] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def n_edges(self) -> int:
        """Number of distinct edges."""
        return len(unique_ints(face_edge_keys(self.faces, len(self.vertices))))

    @property
    def euler_characteristic(self) -> int:
        """``V - E + F``: 2 for a sphere, ``2 - 2g`` for a closed genus-g surface."""
        return len(self.vertices) - self.n_edges + len(self.faces)


#: Largest coordinate magnitude accepted. The computations square and cube coordinates
#: (areas, cotangents, circumradii, quadrics), so far larger ones overflow to inf/NaN.
MAX_COORDINATE = 1e30
def read_regular_file(path: Path, shown: str, error=MeshError, missing: str = "file not found") -> bytes:
    """The bytes of a regular file; anything else (FIFO, device, socket, folder) is refused.

    Links are followed: ``/dev/zero`` behind a link is refused like ``/dev/zero``. The check
    comes before ``open``, which would block forever on a FIFO with no writer.
    """
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise error(shown, missing) from None
    except OSError as problem:
        raise error(shown, f"cannot read the file ({problem.strerror or problem})") from None
    if stat.S_ISDIR(info.st_mode):
        raise error(shown, "is a folder, not a file")
    if not stat.S_ISREG(info.st_mode):
        kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(info.st_mode) else
                "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else
                "a socket" if stat.S_ISSOCK(info.st_mode) else "not a regular file")
        raise error(shown, f"is {kind}, not a regular file")
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the check, open() still returns
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
        with os.fdopen(fd, "rb") as handle:
            if not stat.S_ISREG(os.fstat(handle.fileno()).st_mode):
                raise error(shown, "is not a regular file")
            return handle.read()
    except PermissionError:
        raise error(shown, "cannot read the file (permission denied)") from None
    except MemoryError:
        raise error(shown, f"out of memory reading the file ({info.st_size} bytes)") from None
    except OSError as problem:
        raise error(shown, f"cannot read the file ({problem.strerror or problem})") from None


def _read_bytes(path: Path, shown: str) -> bytes:
    return read_regular_file(path, shown)


def check_coordinates(vertices: np.ndarray, shown: str | None) -> None:
    """Refuse coordinates so large that the computations would overflow (one line, with the range).

    Called by :func:`load_mesh`; the library's entry points for arrays may call it too.
    """
    vertices = np.asarray(vertices)
    if not vertices.size:
        return
    with np.errstate(all="ignore"):
        low, high = float(np.min(vertices)), float(np.max(vertices))
    if max(abs(low), abs(high)) > MAX_COORDINATE:
        raise MeshError(shown, f"coordinates range from {low:.3g} to {high:.3g}; coordinates beyond "
                               f"+-{MAX_COORDINATE:.0e} are refused (the computations would overflow): "
                               "scale the mesh to a sensible unit")


def _parse(path: str | os.PathLike) -> RawMesh:
    """The file's vertices and polygons as its parser reads them (nothing checked or repaired yet)."""
    shown = str(path)
    file = Path(path)
    suffix = file.suffix.lower()
    if suffix not in READ_FORMATS:
        known = ", ".join(READ_FORMATS)
        raise MeshError(shown, f"unknown mesh format {file.suffix or '(no extension)'!r} (expected {known})")
    data = _read_bytes(file, shown)
    if not data.strip():
        raise MeshError(shown, "empty file")
    try:
        # odd bit patterns (signalling NaNs, huge numbers) are checked explicitly, not warned about
        with np.errstate(all="ignore"):
            return READ_FORMATS[suffix](data, shown)
    except MeshError:
        raise
    except MemoryError:
        raise MeshError(shown, f"out of memory while parsing the file ({len(data)} bytes)") from None
    except (ValueError, IndexError, TypeError, OverflowError, UnicodeError) as error:
        # a parser bug or an input nobody foresaw: still one clear line, never a traceback
        raise MeshError(shown, f"not a valid {suffix[1:].upper()} file ({type(error).__name__})") from None


def read_mesh_as_is(path: str | os.PathLike) -> RawMesh:
    """The triangles of a mesh file as the file states them, for diagnosing it (``fiedler quality``).

    Only what makes the file unreadable is refused (see :func:`load_mesh`: no faces, NaN,
    infinite or too large coordinates, a mesh too small, indices out of range, a file that is not
    a mesh); nothing is
    repaired, so non-manifold edges, duplicated and degenerate triangles are all still there.

    Raises
    ------
    MeshError
    """
    raw = _parse(path)
    validate(raw.vertices, raw.faces, str(path), raw.index_base, raw.face_source, raw.n_polygons)
    check_coordinates(raw.vertices, str(path))  # the measures would overflow too
    return raw


def load_mesh(path: str | os.PathLike) -> LoadedMesh:
    """Read a mesh file, check it and apply the safe repairs.

    Parameters
    ----------
    path : str or path-like
        A ``.obj``, ``.off``, ``.ply`` or ``.stl`` file (extension case-insensitive).

    Returns
    -------
    LoadedMesh

    Raises
    ------
    MeshError
        One-line message naming the file and the problem (see the module docstring).
    """
    shown = str(path)
    raw = _parse(path)
    suffix = Path(path).suffix.lower()
    try:
        validate(raw.vertices, raw.faces, shown, raw.index_base, raw.face_source, raw.n_polygons)
        with np.errstate(all="ignore"):
            result = repair(raw.vertices, raw.faces, shown)
    except MemoryError:
        raise MeshError(shown, f"out of memory while checking and repairing the mesh ({len(raw.faces)} "
                               "triangles)") from None
    check_coordinates(result.vertices, shown)
    source = raw.face_source[result.face_index]
    face_data = {name: np.asarray(values)[source] for name, values in raw.face_data.items()
                 if len(values) == raw.n_polygons}
    return LoadedMesh(
        vertices=result.vertices,
        faces=result.faces,
        path=shown,
        repairs=result.repairs,
        n_components=result.n_components,
        n_boundary_loops=result.n_boundary_loops,
        n_input_vertices=len(raw.vertices),
        n_input_faces=raw.n_polygons,
        format=suffix[1:],
        face_data=face_data,
        notes=raw.notes,
    )


def read_ply_face_property(path: str | os.PathLike, name: str) -> np.ndarray:
    """One scalar face property of a PLY file, aligned with ``load_mesh(path).faces``.

    Parameters
    ----------
    path : str or path-like
    name : str
        Property name, e.g. ``"patch"``.

    Returns
    -------
    (m,) ndarray

    Raises
    ------
    MeshError
        The file cannot be loaded or has no such face property.
    """
    mesh = load_mesh(path)
    if name not in mesh.face_data:
        have = ", ".join(sorted(mesh.face_data)) or "none"
        raise MeshError(str(path), f"no face property {name!r} (face properties: {have})")
    return mesh.face_data[name]


def save_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              face_data: dict[str, np.ndarray] | None = None,
              vertex_data: dict[str, np.ndarray] | None = None) -> None:
    """Write a triangle mesh, the format chosen by the extension, atomically.

    The bytes go to a temporary file in the target folder, which then replaces
    ``path`` (``os.replace``); on any failure the temporary file is removed and
    the previous content of ``path``, if any, is untouched.

    Parameters
    ----------
    path : str or path-like
        ``.ply`` (binary little endian, keeps ``face_data`` and ``vertex_data`` as
        properties), ``.obj``, ``.off`` or ``.stl`` (binary, float32).
    vertices : (n, 3) float64
    faces : (m, 3) int64
    face_data : dict[str, (m,) ndarray], optional
        Per-face scalar properties, e.g. ``{"patch": labels.astype(np.int32)}`` (PLY only).
    vertex_data : dict[str, (n,) ndarray], optional
        Per-vertex scalar properties (PLY only).

    Raises
    ------
    ExportError
        Unknown extension, invalid arrays, properties for a format that cannot hold
        them, or the file cannot be written (missing folder, permission, disk full).
    """
    shown = str(path)
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in WRITE_FORMATS:
        raise ExportError(shown, f"unknown mesh format {target.suffix or '(no extension)'!r} "
                                 f"(expected {', '.join(WRITE_FORMATS)})")
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.issubdtype(vertices.dtype, np.number):
        raise ExportError(shown, f"vertices must be an (n, 3) array, not {vertices.shape} {vertices.dtype}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise ExportError(shown, f"faces must be an (m, 3) integer array, not {faces.shape} {faces.dtype}")
    if not np.all(np.isfinite(vertices)):
        raise ExportError(shown, "vertices have NaN or infinite coordinates")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ExportError(shown, "faces refer to vertices that do not exist")
    if suffix != ".ply" and (face_data or vertex_data):
        raise ExportError(shown, f"{suffix} files cannot hold per-face or per-vertex properties (use .ply)")
    try:
        if suffix == ".ply":
            data = writers.ply_bytes(vertices.astype(np.float64), faces.astype(np.int64), face_data, vertex_data)
        elif suffix == ".obj":
            data = writers.obj_bytes(vertices.astype(np.float64), faces.astype(np.int64))
        elif suffix == ".off":
            data = writers.off_bytes(vertices.astype(np.float64), faces.astype(np.int64))
        else:
            data = writers.stl_bytes(vertices.astype(np.float64), faces.astype(np.int64))
    except ValueError as error:
        raise ExportError(shown, str(error)) from None
    write_atomically(target, lambda stream: stream.write(data), shown)
