"""The public API: ``fiedler.load_mesh``, ``fiedler.build_tree`` and the meshes and wavelets of a tree.

Thin functions over :mod:`fiedler.core`; meshes come back as :class:`fiedler.Mesh` and trees
as :class:`Tree`. Meshes from pyvista, trimesh and Open3D are recognised by the module of
their type, so none of those libraries is imported unless one of its objects is passed.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fiedler.core.analysis import wavelets
from fiedler.core.analysis.adaptive import adaptive_mesh as _adaptive_mesh
from fiedler.core.analysis.decimate import decimate as _decimate
from fiedler.core.dual.uniform import uniform_mesh as _uniform_mesh
from fiedler.core.errors import MeshError
from fiedler.core.formats import loading
from fiedler.core.formats.repair import repair, validate
from fiedler.core.tree import builder, treefile
from fiedler.core.tree.tree import FiedlerTree
from fiedler.mesh import Mesh

__all__ = ["Tree", "load_mesh", "build_tree", "load_tree", "decimate", "adaptive_mesh", "haar"]

#: What ``build_tree`` accepts, named in its error for anything else.
MESH_KINDS = ("a fiedler.Mesh", "a (vertices, faces) pair", "a pyvista.PolyData of triangles",
              "a trimesh.Trimesh", "an open3d.geometry.TriangleMesh")


class Tree:
    """A Fiedler tree with the public API's methods.

    Every attribute of the core tree (:class:`~fiedler.core.tree.tree.FiedlerTree`: ``levels``,
    ``vertices``, ``faces``, ``labels``, ``labels_at(level)``, ``summary()``, ...) reads
    through; the core tree itself is ``tree.core``.
    """

    __slots__ = ("core",)

    def __init__(self, core: FiedlerTree) -> None:
        self.core = core

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        try:
            return getattr(object.__getattribute__(self, "core"), name)
        except AttributeError:
            raise AttributeError(f"'Tree' object has no attribute {name!r}") from None

    def __dir__(self):
        return sorted(set(super().__dir__()) | {n for n in dir(self.core) if not n.startswith("_")})

    def __repr__(self) -> str:
        core = self.core
        return (f"<fiedler.Tree of {core.source or 'a mesh'}: {core.levels} levels, "
                f"{core.faces.shape[0]} refined triangles>")

    def save(self, path: str | os.PathLike) -> Path:
        """Write the tree to a ``.npz`` file, atomically; returns the path."""
        return treefile.save_tree(path, self.core)

    def uniform_mesh(self, level: int, alpha: float = 0.0, clean: bool = True, repair: bool = True) -> Mesh:
        """The uniform mesh of ``level``: one vertex per patch, one triangle where three patches meet.

        ``alpha`` moves each vertex from its patch's centre of mass (0) towards its quadric-error
        point (1); ``clean`` and ``repair`` are those of
        :func:`fiedler.core.dual.uniform.uniform_mesh` (whose :class:`MeshResult` the mesh holds).
        """
        return Mesh(_uniform_mesh(self.core, int(level), repair=repair, clean=clean, alpha=float(alpha)))


def _core_tree(tree: Tree | FiedlerTree) -> FiedlerTree:
    if isinstance(tree, Tree):
        return tree.core
    if isinstance(tree, FiedlerTree):
        return tree
    raise TypeError(f"expected a fiedler.Tree (from fiedler.build_tree or fiedler.load_tree), "
                    f"not {type(tree).__name__}")


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Read a ``.obj``, ``.off``, ``.ply`` or ``.stl`` file, check it and apply the safe repairs.

    The repairs done are listed in ``mesh.repairs``; a file that is not a usable surface raises
    :class:`~fiedler.core.errors.MeshError` with one line naming the file and the problem
    (:func:`fiedler.core.formats.loading.load_mesh`).
    """
    return Mesh(loading.load_mesh(path))


def _library(obj: object) -> str:
    """``"pyvista"``, ``"trimesh"`` or ``"open3d"`` when ``obj``'s type (or a base) comes from it."""
    for cls in type(obj).__mro__:
        top = (getattr(cls, "__module__", None) or "").split(".")[0]
        if top in ("pyvista", "trimesh", "open3d"):
            return top
    return ""


def _arrays(mesh: object) -> tuple[object, object, str]:
    """Vertices, faces and a name for messages, from any accepted kind of mesh."""
    library = _library(mesh)
    if library == "pyvista":
        if mesh.n_cells and not mesh.is_all_triangles:
            raise MeshError("pyvista.PolyData", "has cells that are not triangles (call .triangulate() first)")
        faces = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:] if mesh.n_cells else np.zeros((0, 3), np.int64)
        return np.asarray(mesh.points), faces, "pyvista.PolyData"
    if library == "trimesh":
        return np.asarray(mesh.vertices), np.asarray(mesh.faces), "trimesh.Trimesh"
    if library == "open3d":
        return np.asarray(mesh.vertices), np.asarray(mesh.triangles), "open3d TriangleMesh"
    if isinstance(mesh, tuple | list) and len(mesh) == 2:
        return mesh[0], mesh[1], "(vertices, faces)"
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        return mesh.vertices, mesh.faces, type(mesh).__name__
    raise TypeError(f"build_tree takes {', '.join(MESH_KINDS)}; not {type(mesh).__name__}")


def checked_mesh(mesh: object) -> loading.LoadedMesh:
    """Any accepted kind of mesh, with the checks and repairs :func:`load_mesh` applies to a file.

    Raises
    ------
    MeshError
        The same one-line message ``load_mesh`` gives for the same surface (named after the
        kind of input instead of a file).
    TypeError
        ``mesh`` is none of :data:`MESH_KINDS`.
    """
    record = mesh.record if isinstance(mesh, Mesh) else mesh
    if isinstance(record, loading.LoadedMesh):
        return record  # checked and repaired when it was read
    vertices, faces, name = _arrays(mesh)
    V = np.asarray(vertices)
    F = np.asarray(faces)
    if V.ndim != 2 or V.shape[1] != 3 or not np.issubdtype(V.dtype, np.number):
        raise MeshError(name, f"vertices must be an (n, 3) array of numbers, not {V.shape} {V.dtype}")
    if F.size == 0:
        F = F.reshape(0, 3).astype(np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise MeshError(name, f"faces must be an (m, 3) array of integers, not {F.shape} {F.dtype}")
    V = V.astype(np.float64)
    F = F.astype(np.int64)
    validate(V, F, name)
    with np.errstate(all="ignore"):
        result = repair(V, F, name)
    loading.check_coordinates(result.vertices, name)
    return loading.LoadedMesh(
        vertices=result.vertices, faces=result.faces, path=name, repairs=result.repairs,
        n_components=result.n_components, n_boundary_loops=result.n_boundary_loops,
        n_input_vertices=len(V), n_input_faces=len(F),
    )


def build_tree(mesh: object, levels: int = 12, seed: int = 0,
               progress: Callable[[builder.Progress], object] | None = None, cut: str = builder.DEFAULT_CUT) -> Tree:
    """Build the Fiedler tree of a mesh.

    Parameters
    ----------
    mesh : fiedler.Mesh, (vertices, faces), pyvista.PolyData, trimesh.Trimesh or open3d TriangleMesh
        Anything but a mesh from :func:`load_mesh` gets the same checks and repairs first.
    levels : int
        Levels below the root.
    seed : int
        The same mesh and seed give the same tree, bit for bit.
    progress : callable, optional
        Called with a :class:`fiedler.core.tree.builder.Progress` after every step.
    cut : str
        ``"exact"`` or ``"symbolic"``: what every patch is solved on (:mod:`fiedler.core.tree.builder`).

    Returns
    -------
    Tree
    """
    checked = checked_mesh(mesh)
    return Tree(builder.build_tree(checked.vertices, checked.faces, int(levels), seed=int(seed),
                                   progress=progress, source=checked.path, cut=cut))


def load_tree(path: str | os.PathLike) -> Tree:
    """Read a tree written by :meth:`Tree.save` (or ``fiedler build``)."""
    return Tree(treefile.load_tree(path))


def decimate(tree: Tree | FiedlerTree, vertices: int, **options) -> Mesh:
    """Quadric-error mesh of about ``vertices`` vertices (:func:`fiedler.core.analysis.decimate.decimate`;
    ``options``: ``alpha``, ``min_level``, ``point``, ``max_rounds``)."""
    return Mesh(_decimate(_core_tree(tree), int(vertices), **options))


def adaptive_mesh(tree: Tree | FiedlerTree, vertices: int, by: str = "feature", **options) -> Mesh:
    """Feature-sensitive (``by="feature"``) or quadric-driven (``by="quadric"``) mesh of ``vertices``
    vertices (:func:`fiedler.core.analysis.adaptive.adaptive_mesh`; ``options``: ``balance``, ``min_level``)."""
    return Mesh(_adaptive_mesh(_core_tree(tree), int(vertices), by=by, **options))


def haar(tree: Tree | FiedlerTree, signal: str | np.ndarray = "normals", where: str = "auto"
         ) -> wavelets.HaarCoefficients:
    """Haar wavelet coefficients of a signal on the tree.

    Parameters
    ----------
    signal : "normals", "positions", or (n,) / (n, d) array
        An array has one row per refined triangle or per refined vertex (``where``:
        ``"faces"``, ``"vertices"`` or ``"auto"`` to tell by its length).

    Returns
    -------
    fiedler.core.analysis.wavelets.HaarCoefficients
        ``scaling`` and ``detail`` per node (heap label).
    """
    core = _core_tree(tree)
    if isinstance(signal, str):
        if signal == "normals":
            return wavelets.normal_analysis(core)
        if signal == "positions":
            return wavelets.position_analysis(core)
        raise ValueError(f"signal must be 'normals', 'positions' or an array, not {signal!r}")
    return wavelets.haar_analysis(core, np.asarray(signal), where=where)
