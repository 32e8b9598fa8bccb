"""The one result shape of every mesh made from the tree: uniform, quadric-error and adaptive."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["MeshResult"]


@dataclass(frozen=True, eq=False)
class MeshResult:
    """A triangle mesh made from a Fiedler tree, with how it was made.

    Attributes
    ----------
    vertices : (p, 3) float64
        One vertex per patch.
    faces : (t, 3) int64
        Triangles, oriented like the input surface.
    patch_ids : (p,) int64
        Heap label of the patch behind every vertex (sorted).
    kind : str
        ``"uniform"``, ``"decimate"`` or ``"adaptive"``.
    target : int
        Vertices asked for (``2 ** level`` for a uniform mesh).
    report : object
        The closed-ball report of the patch complex (:class:`~fiedler.core.dual.complex.ClosedBallReport`).
    details : object
        The kind's own record: :class:`~fiedler.core.dual.uniform.UniformRepair`,
        :class:`~fiedler.core.analysis.decimate.Decimation` or
        :class:`~fiedler.core.analysis.adaptive.AdaptiveResult`.
    face_zero_cell : (t,) int64
        The refined-mesh vertex (0-cell) each triangle comes from (-1 where the clean-up
        changed it).
    bad_patches : (p,) bool
        Patches taking part in a closed-ball violation.
    """

    vertices: np.ndarray
    faces: np.ndarray
    patch_ids: np.ndarray
    kind: str
    target: int
    report: object = None
    details: object = None
    face_zero_cell: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bad_patches: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @classmethod
    def from_dual(cls, mesh, kind: str, target: int, details: object = None) -> MeshResult:
        """The result for a :class:`~fiedler.core.dual.complex.DualMesh` (same arrays, not copied)."""
        return cls(vertices=mesh.vertices, faces=mesh.faces, patch_ids=mesh.patch_ids, kind=kind, target=int(target),
                   report=mesh.report, details=details, face_zero_cell=mesh.face_zero_cell,
                   bad_patches=mesh.bad_patches)

    @property
    def n_vertices(self) -> int:
        """Number of vertices."""
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        """Number of triangles."""
        return int(self.faces.shape[0])
