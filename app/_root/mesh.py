"""The public API's triangle mesh: arrays plus conversions to pyvista, trimesh and Open3D.

:class:`Mesh` holds what a core function returned (a :class:`~fiedler.core.formats.loading.LoadedMesh`
or a :class:`~fiedler.core.dual.result.MeshResult`) and adds what the core must not have:
conversions to the GUI and geometry libraries. Each library is imported only when its
conversion is called, so ``import fiedler`` never loads pyvista, trimesh or Open3D.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fiedler.core.formats.loading import save_mesh

__all__ = ["Mesh"]


class Mesh:
    """A triangle mesh loaded from a file or made from a Fiedler tree.

    Parameters
    ----------
    record : object
        The core's record, with ``vertices`` ``(n, 3) float64`` and ``faces`` ``(m, 3) int64``:
        a :class:`~fiedler.core.formats.loading.LoadedMesh` (``repairs``, ``path``, ...) or a
        :class:`~fiedler.core.dual.result.MeshResult` (``patch_ids``, ``kind``, ``report``, ...).
        Its other attributes read through the mesh: ``mesh.repairs``, ``mesh.patch_ids``.
    """

    __slots__ = ("record",)

    def __init__(self, record: object) -> None:
        self.record = record

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return getattr(object.__getattribute__(self, "record"), name)
        except AttributeError:
            raise AttributeError(f"'Mesh' object has no attribute {name!r}") from None

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(dir(self.record)))

    def __repr__(self) -> str:
        kind = getattr(self.record, "kind", None) or type(self.record).__name__
        return f"<fiedler.Mesh {kind}: {self.n_vertices} vertices, {self.n_faces} triangles>"

    @property
    def vertices(self) -> np.ndarray:
        """(n, 3) float64 vertex positions."""
        return self.record.vertices

    @property
    def faces(self) -> np.ndarray:
        """(m, 3) int64 triangles (vertex indices), consistently oriented."""
        return self.record.faces

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def save(self, path: str | os.PathLike, face_data: dict[str, np.ndarray] | None = None) -> Path:
        """Write the mesh (``.ply``, ``.obj``, ``.off`` or ``.stl``, by extension), atomically.

        ``face_data`` holds per-face scalar properties (PLY only), e.g. ``{"patch": ids}``.
        Raises :class:`~fiedler.core.errors.ExportError` with a one-line message.
        """
        save_mesh(path, self.vertices, self.faces, face_data=face_data)
        return Path(path)

    def to_pyvista(self):
        """A ``pyvista.PolyData`` of the triangles (a copy of the arrays)."""
        import pyvista

        return pyvista.PolyData.from_regular_faces(np.array(self.vertices, dtype=np.float64),
                                                  np.array(self.faces, dtype=np.int64))

    def to_trimesh(self):
        """A ``trimesh.Trimesh`` (``process=False``: the vertices and faces are kept as they are)."""
        try:
            import trimesh
        except ImportError:
            raise ImportError("Mesh.to_trimesh needs the trimesh package (pip install trimesh)") from None
        return trimesh.Trimesh(vertices=np.array(self.vertices, dtype=np.float64),
                               faces=np.array(self.faces, dtype=np.int64), process=False)

    def to_open3d(self):
        """An ``open3d.geometry.TriangleMesh``."""
        import open3d

        return open3d.geometry.TriangleMesh(
            open3d.utility.Vector3dVector(np.ascontiguousarray(self.vertices, dtype=np.float64)),
            open3d.utility.Vector3iVector(np.ascontiguousarray(self.faces, dtype=np.int32)),
        )
