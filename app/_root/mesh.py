"""The public API's triangle mesh: arrays, their patch labels, and conversions to pyvista, trimesh and Open3D.

A :class:`Mesh` is made from arrays (``fiedler.Mesh(vertices, faces)``), read from a file
(:func:`fiedler.load_mesh`) or made from a tree (``tree.uniform_mesh(level)``,
``tree.labelled_mesh(level)``, :func:`fiedler.decimate`, :func:`fiedler.adaptive_mesh`).
A mesh made from a tree carries ``patch``: the heap label of the tree patch behind every
vertex (a dual mesh: one vertex per patch) or every triangle (a labelled mesh), and every
door out of the mesh keeps it: :meth:`Mesh.save` (PLY properties), :meth:`Mesh.to_pyvista`
(``point_data`` / ``cell_data``), :meth:`Mesh.to_trimesh` (``vertex_attributes`` /
``face_attributes``) and :meth:`Mesh.to_open3d`. Each library is imported only when its
conversion is called, so ``import fiedler`` never loads pyvista, trimesh or Open3D.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from fiedler.core.errors import MeshError
from fiedler.core.formats.loading import save_mesh

if TYPE_CHECKING:
    import open3d
    import pyvista
    import trimesh

__all__ = ["Mesh", "MeshKind", "PatchLocation", "as_arrays", "patch_properties"]

#: Where a mesh's ``patch`` labels live: one per vertex (dual meshes) or one per triangle.
PatchLocation = Literal["vertex", "face"]
#: How a mesh was made: from arrays or a file (``"mesh"``) or from a tree.
MeshKind = Literal["mesh", "uniform", "decimate", "adaptive", "labelled"]


def as_arrays(vertices: npt.ArrayLike, faces: npt.ArrayLike, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``vertices`` as ``(n, 3) float64`` and ``faces`` as ``(m, 3) int64``, or a one-line MeshError.

    Parameters
    ----------
    vertices : (n, 3) array of numbers
    faces : (m, 3) array of integers (an empty array is read as no faces)
    name : str
        Names the input in the error (``"(vertices, faces)"``, ``"pyvista.PolyData"``, ...).

    Raises
    ------
    MeshError
        Wrong shape or type of either array.
    """
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or not np.issubdtype(V.dtype, np.number) or V.dtype == np.bool_:
        raise MeshError(name, f"vertices must be an (n, 3) array of numbers, not {V.shape} {V.dtype}")
    if F.size == 0:
        F = F.reshape(0, 3).astype(np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise MeshError(name, f"faces must be an (m, 3) array of integers, not {F.shape} {F.dtype}")
    return V.astype(np.float64), F.astype(np.int64)


def patch_properties(patch: np.ndarray) -> dict[str, np.ndarray]:
    """The PLY properties of patch labels: int ``patch`` and the viewer's patch colour as uchar ``red``,
    ``green``, ``blue`` (which MeshLab, pyvista and trimesh show; they drop an unknown integer property).

    Parameters
    ----------
    patch : (k,) int64
        Heap labels, one per vertex or per face.
    """
    from fiedler.widgets.model.colors import node_colors

    patch = np.asarray(patch, dtype=np.int64)
    rgb = node_colors(int(patch.max()) + 1 if patch.size else 1)[patch]
    return {"patch": patch.astype(np.int32), "red": rgb[:, 0], "green": rgb[:, 1], "blue": rgb[:, 2]}


class Mesh:
    """A triangle mesh, optionally with the tree patch of every vertex or triangle.

    Parameters
    ----------
    vertices : (n, 3) array of numbers
        Vertex positions (kept as float64).
    faces : (m, 3) array of integers
        Triangles as vertex indices (kept as int64), each within ``0 .. n - 1``.
    patch : (n,) or (m,) array of integers, optional
        Heap label of the tree patch of every vertex (``patch_on="vertex"``) or triangle
        (``patch_on="face"``).
    patch_on : {"vertex", "face"}
        Where ``patch`` lives.
    kind : {"mesh", "uniform", "decimate", "adaptive", "labelled"}
        How the mesh was made (``"mesh"``: from arrays or a file).
    record : object, optional
        The core's full record of how the mesh was made (a
        :class:`~fiedler.core.formats.loading.LoadedMesh` or a
        :class:`~fiedler.core.dual.result.MeshResult`); see :attr:`record`.

    Raises
    ------
    MeshError
        The arrays have the wrong shape or type, a face refers to a vertex that does not
        exist, or ``patch`` has the wrong length.

    Examples
    --------
    >>> import fiedler
    >>> from fiedler.core.mesh.shapes import icosphere
    >>> mesh = fiedler.Mesh(*icosphere(1))
    >>> mesh.n_vertices, mesh.n_faces
    (42, 80)
    """

    __slots__ = ("_vertices", "_faces", "_patch", "_patch_on", "_kind", "_record")

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike, *, patch: npt.ArrayLike | None = None,
                 patch_on: PatchLocation = "vertex", kind: MeshKind = "mesh", record: object = None) -> None:
        V, F = as_arrays(vertices, faces, "fiedler.Mesh")
        if F.size and (F.min() < 0 or F.max() >= V.shape[0]):
            raise MeshError("fiedler.Mesh", f"faces refer to vertices outside 0 .. {V.shape[0] - 1}")
        if patch_on not in ("vertex", "face"):
            raise MeshError("fiedler.Mesh", f"patch_on must be 'vertex' or 'face', not {patch_on!r}")
        labels = None
        if patch is not None:
            labels = np.asarray(patch)
            length = V.shape[0] if patch_on == "vertex" else F.shape[0]
            if labels.shape != (length,) or not np.issubdtype(labels.dtype, np.integer):
                raise MeshError("fiedler.Mesh", f"patch must be ({length},) integers (one per {patch_on}), "
                                                f"not {labels.shape} {labels.dtype}")
            labels = labels.astype(np.int64)
        self._vertices = V
        self._faces = F
        self._patch = labels
        self._patch_on: PatchLocation = patch_on
        self._kind: MeshKind = kind
        self._record = record

    @classmethod
    def from_record(cls, record: Any) -> Mesh:
        """The mesh of a core record: a ``LoadedMesh`` (no patch) or a ``MeshResult`` (patch per vertex)."""
        patch = getattr(record, "patch_ids", None)
        kinds: dict[str, MeshKind] = {"uniform": "uniform", "decimate": "decimate", "adaptive": "adaptive"}
        kind = kinds.get(str(getattr(record, "kind", "")), "mesh")
        return cls(record.vertices, record.faces, patch=patch, patch_on="vertex", kind=kind, record=record)

    def __repr__(self) -> str:
        patch = "" if self._patch is None else f", patch per {self._patch_on}"
        return f"<fiedler.Mesh {self._kind}: {self.n_vertices} vertices, {self.n_faces} triangles{patch}>"

    # ------------------------------------------------------------------ arrays
    @property
    def vertices(self) -> np.ndarray:
        """(n, 3) float64 vertex positions."""
        return self._vertices

    @property
    def faces(self) -> np.ndarray:
        """(m, 3) int64 triangles (vertex indices), consistently oriented."""
        return self._faces

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return int(self._vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of triangles."""
        return int(self._faces.shape[0])

    @property
    def patch(self) -> np.ndarray | None:
        """(n,) or (m,) int64 heap label of the tree patch of every vertex or triangle (:attr:`patch_on`), or None."""
        return self._patch

    @property
    def patch_on(self) -> PatchLocation:
        """Where :attr:`patch` lives: ``"vertex"`` (dual meshes) or ``"face"`` (labelled meshes)."""
        return self._patch_on

    @property
    def patch_ids(self) -> np.ndarray | None:
        """(n,) int64 patch of every vertex of a dual mesh (the core's name; None on other meshes)."""
        return self._patch if self._patch_on == "vertex" else None

    @property
    def patch_rgb(self) -> np.ndarray | None:
        """(n, 3) or (m, 3) uint8 colour of every :attr:`patch`, the viewer's patch colours; None without patch."""
        if self._patch is None:
            return None
        from fiedler.widgets.model.colors import node_colors

        table = node_colors(int(self._patch.max()) + 1 if self._patch.size else 1)
        return table[self._patch]

    @property
    def kind(self) -> MeshKind:
        """How the mesh was made: ``"mesh"`` (arrays or a file), ``"uniform"``, ``"decimate"``,
        ``"adaptive"`` or ``"labelled"``."""
        return self._kind

    @property
    def record(self) -> Any:
        """The core's record of how the mesh was made, or None for a mesh made from arrays.

        A :class:`~fiedler.core.formats.loading.LoadedMesh` for a file (``path``, ``repairs``,
        ``n_components``, ...), a :class:`~fiedler.core.dual.result.MeshResult` for a mesh made
        from a tree (``report``: the closed-ball report, ``details``: the kind's own record).
        """
        return self._record

    @property
    def repairs(self) -> list[str]:
        """The repairs made when the mesh was read (one line each); empty for other meshes."""
        return list(getattr(self._record, "repairs", []) or [])

    @property
    def path(self) -> str | None:
        """The file the mesh was read from, or None."""
        path = getattr(self._record, "path", None)
        return None if path is None else str(path)

    @property
    def target(self) -> int | None:
        """Vertices asked for, for a mesh made from a tree (``2 ** level`` for a uniform mesh); else None."""
        target = getattr(self._record, "target", None)
        return None if target is None else int(target)

    @property
    def report(self) -> Any:
        """The closed-ball report of a mesh made from a tree
        (:class:`~fiedler.core.dual.complex.ClosedBallReport`: ``ok``, ``violations``, ...); else None."""
        return getattr(self._record, "report", None)

    @property
    def details(self) -> Any:
        """The kind's own record of a mesh made from a tree (e.g. the uniform mesh's
        :class:`~fiedler.core.dual.uniform.UniformRepair`); else None."""
        return getattr(self._record, "details", None)

    # ------------------------------------------------------------------ doors out
    def _properties(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Per-vertex and per-face properties: ``patch`` and its colour as ``red``, ``green``, ``blue``."""
        if self._patch is None:
            return {}, {}
        data = patch_properties(self._patch)
        return (data, {}) if self._patch_on == "vertex" else ({}, data)

    def save(self, path: str | os.PathLike[str], face_data: dict[str, np.ndarray] | None = None,
             vertex_data: dict[str, np.ndarray] | None = None) -> Path:
        """Write the mesh (``.ply``, ``.obj``, ``.off`` or ``.stl``, by extension), atomically.

        A PLY file keeps :attr:`patch` as an int property ``patch`` of the vertices or faces, with
        the patch colours as uchar ``red``, ``green``, ``blue`` (which MeshLab, pyvista and
        trimesh show); the other formats hold the geometry only.

        Parameters
        ----------
        path : str or path-like
        face_data, vertex_data : dict[str, (m,) or (n,) ndarray], optional
            More scalar properties (PLY only), added to the patch's.

        Raises
        ------
        ExportError
            One line naming the file: unknown extension, properties for a format that cannot
            hold them, missing folder, permission, disk full (the old file is kept).
        """
        vdata, fdata = ({}, {}) if not str(path).lower().endswith(".ply") else self._properties()
        vdata.update(vertex_data or {})
        fdata.update(face_data or {})
        save_mesh(path, self._vertices, self._faces, face_data=fdata or None, vertex_data=vdata or None)
        return Path(path)

    def to_pyvista(self) -> pyvista.PolyData:
        """A ``pyvista.PolyData`` of the triangles (a copy of the arrays).

        With :attr:`patch`, ``point_data`` (per vertex) or ``cell_data`` (per triangle) holds
        ``"patch"`` (int64) and ``"rgb"`` ((k, 3) uint8, the viewer's colours: plot with
        ``scalars="rgb", rgb=True``).
        """
        try:
            import pyvista
        except ImportError:
            raise ImportError("to_pyvista needs pyvista (pip install 'fiedler-tree-studio[render]')") from None
        faces: Any = np.array(self._faces, dtype=np.int64)
        poly = pyvista.PolyData.from_regular_faces(np.array(self._vertices, dtype=np.float64), faces)
        if self._patch is not None:
            data = poly.point_data if self._patch_on == "vertex" else poly.cell_data
            data["patch"] = np.array(self._patch, dtype=np.int64)
            data["rgb"] = self.patch_rgb
        return poly

    def to_trimesh(self) -> trimesh.Trimesh:
        """A ``trimesh.Trimesh`` (``process=False``: the vertices and faces are kept as they are).

        With :attr:`patch`, ``vertex_attributes["patch"]`` or ``face_attributes["patch"]`` holds it
        and the visual's vertex or face colours are the patch colours.
        """
        try:
            import trimesh
        except ImportError:
            raise ImportError("Mesh.to_trimesh needs the trimesh package (pip install trimesh)") from None
        mesh = trimesh.Trimesh(vertices=np.array(self._vertices, dtype=np.float64),
                               faces=np.array(self._faces, dtype=np.int64), process=False)
        if self._patch is not None:
            rgb = self.patch_rgb
            assert rgb is not None
            rgba = np.concatenate([rgb, np.full((rgb.shape[0], 1), 255, np.uint8)], axis=1)
            visual: Any = mesh.visual
            if self._patch_on == "vertex":
                mesh.vertex_attributes["patch"] = np.array(self._patch)
                visual.vertex_colors = rgba
            else:
                mesh.face_attributes["patch"] = np.array(self._patch)
                visual.face_colors = rgba
        return mesh

    def to_open3d(self) -> open3d.geometry.TriangleMesh:
        """An ``open3d.geometry.TriangleMesh``.

        With a per-triangle :attr:`patch`, ``triangle_material_ids`` holds it (Open3D's one
        integer per triangle); with a per-vertex one, ``vertex_colors`` are the patch colours
        (Open3D's legacy mesh has no integer per vertex: use :attr:`patch` itself).
        """
        try:
            import open3d
        except ImportError:
            raise ImportError("Mesh.to_open3d needs Open3D (pip install 'fiedler-tree-studio[open3d]')") from None
        mesh = open3d.geometry.TriangleMesh(
            open3d.utility.Vector3dVector(np.ascontiguousarray(self._vertices, dtype=np.float64)),
            open3d.utility.Vector3iVector(np.ascontiguousarray(self._faces, dtype=np.int32)),
        )
        if self._patch is not None:
            if self._patch_on == "face":
                mesh.triangle_material_ids = open3d.utility.IntVector(self._patch.astype(np.int32).tolist())
            else:
                rgb = self.patch_rgb
                assert rgb is not None
                mesh.vertex_colors = open3d.utility.Vector3dVector(rgb.astype(np.float64) / 255.0)
        return mesh
