"""The public API: ``fiedler.load_mesh``, ``fiedler.build_tree`` and the meshes and wavelets of a tree.

Thin functions over :mod:`fiedler.core`; meshes come back as :class:`fiedler.Mesh` and trees
as :class:`Tree`. Meshes from pyvista, trimesh and Open3D are recognised by the module of
their type, so none of those libraries is imported unless one of its objects is passed.

Arguments are checked as the command line checks its options: levels and seeds are
integers (``int`` or a numpy integer, never a ``bool``, ``float`` or ``str``) within their
range, a level within the tree, a vertex count within the tree's leaves; a wrong one
raises :class:`~fiedler.core.errors.ArgumentError` (a ``ValueError``) with one line.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from fiedler import DEFAULT_LEVELS
from fiedler.core.analysis import wavelets
from fiedler.core.errors import ArgumentError, MeshError
from fiedler.core.formats import loading
from fiedler.core.formats.repair import repair, validate
from fiedler.core.mesh.geometry import barycentric_coordinates
from fiedler.core.tree import builder, treefile
from fiedler.core.tree.tree import FiedlerTree
from fiedler.mesh import Mesh, as_arrays

__all__ = ["Tree", "load_mesh", "build_tree", "load_tree", "decimate", "adaptive_mesh", "haar",
           "DEFAULT_LEVELS", "MAX_LEVELS", "SEED_LIMIT", "Signal", "SignalWhere", "AdaptiveBy", "QuadricPoint"]

#: Deepest tree the builder makes (the command line's ``--levels`` limit too).
MAX_LEVELS = builder.MAX_LEVELS
#: Seeds are integers ``0 <= seed < SEED_LIMIT`` (stored as int64 in tree files).
SEED_LIMIT = 2**63
#: The shallowest level with a uniform mesh: the dual of fewer than 4 patches is no surface.
MIN_UNIFORM_LEVEL = 2
#: The fewest vertices a decimated or adaptive mesh may ask for (a tetrahedron).
MIN_VERTICES = 4

#: The signals :func:`haar` knows by name.
Signal = Literal["normals", "positions"]
#: What the rows of an array signal are: refined triangles or vertices, input triangles or vertices.
SignalWhere = Literal["auto", "faces", "vertices", "input_faces", "input_vertices"]
#: Merge priority of :func:`adaptive_mesh`.
AdaptiveBy = Literal["feature", "quadric"]
#: Where :func:`decimate` evaluates each node's quadric error.
QuadricPoint = Literal["quadric", "centroid"]
#: What every patch's Fiedler problem is solved on (:mod:`fiedler.core.tree.builder`).
Cut = Literal["exact", "symbolic"]

#: What ``build_tree`` accepts, named in its error for anything else.
MESH_KINDS = ("a mesh file path", "a fiedler.Mesh", "a (vertices, faces) pair", "a pyvista.PolyData of triangles",
              "a trimesh.Trimesh", "an open3d.geometry.TriangleMesh")


# ------------------------------------------------------------------ argument checks
def checked_int(value: object, name: str, low: int, high: int | None = None) -> int:
    """``value`` as an ``int`` if it is an integer (not a bool) with ``low <= value <= high``.

    Raises
    ------
    ArgumentError
        ``value`` is no integer (a float, a string, a bool, ...) or is out of range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArgumentError(f"{name} must be an integer, not {type(value).__name__} {value!r}")
    number = int(value)
    if number < low or (high is not None and number > high):
        span = f"between {low} and {high}" if high is not None else f"at least {low}"
        raise ArgumentError(f"{name} must be {span}, not {number}")
    return number


def checked_real(value: object, name: str, low: float, high: float) -> float:
    """``value`` as a finite ``float`` with ``low <= value <= high`` (a bool or a string is refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentError(f"{name} must be a number, not {type(value).__name__} {value!r}")
    number = float(value)
    if not math.isfinite(number) or not low <= number <= high:
        raise ArgumentError(f"{name} must be between {low:g} and {high:g}, not {value!r}")
    return number


def checked_choice(value: object, name: str, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise ArgumentError(f"{name} must be one of {', '.join(map(repr, choices))}, not {value!r}")
    return value


# ------------------------------------------------------------------ the tree
class Tree:
    """A Fiedler tree: the refined mesh, its binary hierarchy of patches, and what is made from it.

    Nodes are heap labels: the root is 1, the children of node ``k`` are ``2k`` and ``2k + 1``,
    and the nodes of level ``j`` are ``2**j .. 2**(j+1) - 1`` (those that exist). Made by
    :func:`build_tree` or :func:`load_tree`; the core's tree is :attr:`core`.

    Parameters
    ----------
    core : fiedler.core.tree.tree.FiedlerTree
    """

    __slots__ = ("_core",)

    def __init__(self, core: FiedlerTree) -> None:
        if not isinstance(core, FiedlerTree):
            raise TypeError(f"Tree wraps a fiedler.core.tree.tree.FiedlerTree, not {type(core).__name__}")
        self._core = core

    def __repr__(self) -> str:
        core = self._core
        return (f"<fiedler.Tree of {core.source or 'a mesh'}: {core.levels} levels, "
                f"{core.faces.shape[0]} refined triangles>")

    # ------------------------------------------------------------------ the arrays
    @property
    def core(self) -> FiedlerTree:
        """The core's :class:`~fiedler.core.tree.tree.FiedlerTree` (for :mod:`fiedler.core` functions)."""
        return self._core

    @property
    def levels(self) -> int:
        """Levels built below the root; nodes exist at levels ``0 .. levels``."""
        return int(self._core.levels)

    @property
    def depth(self) -> int:
        """Deepest level that has a node (``levels``, or less where every branch ended early)."""
        return self._core.depth

    @property
    def seed(self) -> int:
        """Seed of the build: the same mesh and seed give the same tree, bit for bit."""
        return int(self._core.seed)

    @property
    def source(self) -> str:
        """Name of the input (its file path, or a description such as ``"(vertices, faces)"``)."""
        return str(self._core.source)

    @property
    def vertices(self) -> np.ndarray:
        """(nv, 3) float64 vertices of the refined mesh: the input's first, then those on nodal lines."""
        return self._core.vertices

    @property
    def faces(self) -> np.ndarray:
        """(nf, 3) int64 triangles of the refined mesh (every nodal line runs along its edges)."""
        return self._core.faces

    @property
    def labels(self) -> np.ndarray:
        """(nf,) int64 leaf (finest heap label) of every refined triangle."""
        return self._core.labels

    @property
    def input_vertices(self) -> np.ndarray:
        """(n0, 3) float64 vertices of the input mesh (after the loader's repairs)."""
        return self._core.input_vertices

    @property
    def input_faces(self) -> np.ndarray:
        """(m0, 3) int64 triangles of the input mesh."""
        return self._core.input_faces

    @property
    def face_origin(self) -> np.ndarray | None:
        """(nf,) int64 input triangle holding each refined triangle; None for old tree files."""
        return self._core.face_origin

    @property
    def n_nodes(self) -> int:
        """Length of the per-node arrays, ``2 ** (levels + 1)`` (index = heap label)."""
        return self._core.n_nodes

    @property
    def node_exists(self) -> np.ndarray:
        """(n_nodes,) bool: whether each heap label is a node of the tree."""
        return self._core.node_exists

    @property
    def node_area(self) -> np.ndarray:
        """(n_nodes,) float64 surface area of every node's patch (0 where there is no node)."""
        return self._core.node_area

    @property
    def node_eigenvalue(self) -> np.ndarray:
        """(n_nodes,) float64 Fiedler eigenvalue of every node that was solved (NaN elsewhere)."""
        return self._core.node_eigenvalue

    @property
    def node_split(self) -> np.ndarray:
        """(n_nodes,) bool: whether each node has children."""
        return self._core.node_split

    @property
    def level_seconds(self) -> np.ndarray:
        """(levels,) float64 wall time of each level's split."""
        return self._core.level_seconds

    # ------------------------------------------------------------------ checks
    def _level(self, level: object, name: str = "level", low: int = 0) -> int:
        return checked_int(level, name, low, self.levels)

    def _node(self, k: object) -> int:
        node = checked_int(k, "node", 1, self.n_nodes - 1)
        if not self._core.node_exists[node]:
            raise ArgumentError(f"node {node} is not in the tree (its parent was not split)")
        return node

    def _vertex_count(self, vertices: object) -> int:
        leaves = int(np.unique(self._core.labels).size)
        if leaves < MIN_VERTICES:
            raise ArgumentError(f"the tree has only {leaves} leaf patches: build it with more levels")
        return checked_int(vertices, "vertices", MIN_VERTICES, leaves)

    # ------------------------------------------------------------------ walking the tree
    def children(self, k: int) -> tuple[int, ...]:
        """The children of node ``k``: ``(2k, 2k + 1)``, or ``()`` for a leaf."""
        node = self._node(k)
        return (2 * node, 2 * node + 1) if bool(self._core.node_split[node]) else ()

    def parent(self, k: int) -> int | None:
        """The parent of node ``k`` (``k // 2``), or None for the root."""
        node = self._node(k)
        return None if node == 1 else node // 2

    def area(self, k: int) -> float:
        """Surface area of node ``k``'s patch."""
        return float(self._core.node_area[self._node(k)])

    def level_of(self, k: int) -> int:
        """The level of node ``k`` (0 for the root)."""
        return self._node(k).bit_length() - 1

    def nodes_at(self, level: int) -> np.ndarray:
        """(p,) int64 sorted labels of the nodes that exist exactly at ``level``."""
        return self._core.nodes_at(self._level(level))

    def patches_at(self, level: int) -> np.ndarray:
        """(p,) int64 sorted labels of the patches covering the surface at ``level`` (with earlier leaves)."""
        return self._core.patches_at(self._level(level))

    # ------------------------------------------------------------------ per triangle and per vertex
    def labels_at(self, level: int) -> np.ndarray:
        """(nf,) int64 patch (heap label) of every refined triangle at ``level``.

        A triangle whose branch ended above ``level`` keeps its leaf's label.
        """
        return self._core.labels_at(self._level(level))

    def input_labels(self, level: int) -> np.ndarray:
        """(m0,) int64 patch of every input triangle at ``level``: the patch holding most of its area.

        Ties go to the smaller label. Raises ``ValueError`` for a tree file from a version that
        did not record :attr:`face_origin`.
        """
        return self._core.input_labels(self._level(level))

    def fiedler_vector(self, level: int) -> np.ndarray:
        """The Fiedler vectors that split the patches of ``level``, one value per refined vertex.

        Each patch split at ``level`` is solved again on its own refined triangles (free boundary),
        as the builder solved it and as the viewer's "Fiedler vector" colouring shows it: scaled
        to a largest absolute value of 1 and signed so that the child ``2k`` is on the negative
        side. A vertex on the border of two patches takes the value of the smaller label's patch.

        Returns
        -------
        (nv,) float64
            In ``[-1, 1]``; NaN on the vertices of patches that are not split at ``level``
            (leaves, and every patch at ``level == levels``).
        """
        from fiedler.core.tree.patches import split_vectors

        level = self._level(level)
        core = self._core
        out = np.full(core.vertices.shape[0], np.nan)
        split = split_vectors(core, level, core.seed)
        faces = np.asarray(core.faces, dtype=np.int64)[split.faces]
        here = core.labels_at(level)[split.faces]
        usable = split.ok
        owner = np.full(core.vertices.shape[0], np.iinfo(np.int64).max)
        np.minimum.at(owner, faces[usable].ravel(), np.repeat(here[usable], 3))
        mine = usable[:, None] & (owner[faces] == here[:, None])
        out[faces[mine]] = split.corner_values[mine]
        return out

    # ------------------------------------------------------------------ meshes
    def input_mesh(self) -> Mesh:
        """The input mesh (after the loader's repairs)."""
        return Mesh(self.input_vertices, self.input_faces)

    def labelled_mesh(self, level: int) -> Mesh:
        """The refined mesh with the patch of every triangle at ``level`` (``patch`` per face)."""
        return Mesh(self.vertices, self.faces, patch=self.labels_at(level), patch_on="face", kind="labelled")

    def to_pyvista(self, level: int) -> Any:
        """The refined mesh as a ``pyvista.PolyData`` coloured by the patches of ``level``.

        ``cell_data["patch"]`` (int64) is each triangle's patch and ``cell_data["rgb"]`` ((nf, 3)
        uint8) its colour in the viewer's patch colours: ``polydata.plot(scalars="rgb", rgb=True)``.
        Needs pyvista (``pip install 'fiedler-tree-studio[render]'``).
        """
        return self.labelled_mesh(level).to_pyvista()

    def uniform_mesh(self, level: int, alpha: float = 0.0, clean: bool = True, repair: bool = True) -> Mesh:
        """The uniform mesh of ``level``: one vertex per patch, one triangle where three patches meet.

        The mesh ``fiedler remesh --level LEVEL`` writes (``patch`` per vertex).

        Parameters
        ----------
        level : int
            2 .. :attr:`levels` (about ``2 ** level`` vertices).
        alpha : float
            Vertex positions, from each patch's centre of mass (0) to its quadric-error point (1).
        clean : bool
            Improve the triangles (flips, relaxation on the input; keeps the topology).
        repair : bool
            Merge or refine the patches of closed-ball violations so the mesh is a manifold.
        """
        from fiedler.core.dual.uniform import uniform_mesh

        level = self._level(level, low=MIN_UNIFORM_LEVEL)
        alpha = checked_real(alpha, "alpha", 0.0, 1.0)
        return Mesh.from_record(uniform_mesh(self._core, level, repair=bool(repair), clean=bool(clean),
                                             alpha=alpha))

    def decimate(self, vertices: int, alpha: float = 0.0, min_level: int = 0, point: QuadricPoint = "quadric"
                 ) -> Mesh:
        """Quadric-error mesh of about ``vertices`` vertices (``fiedler decimate``; ``patch`` per vertex).

        Parameters
        ----------
        vertices : int
            4 .. the number of leaf patches.
        alpha : float
            Vertex positions, 0 (centres of mass) .. 1 (quadric points).
        min_level : int
            Coarsest level a patch may be at.
        point : {"quadric", "centroid"}
            Where each node's quadric error is evaluated.
        """
        from fiedler.core.analysis.decimate import decimate

        n = self._vertex_count(vertices)
        return Mesh.from_record(decimate(self._core, n, alpha=checked_real(alpha, "alpha", 0.0, 1.0),
                                         min_level=self._level(min_level, "min_level"),
                                         point=checked_choice(point, "point", ("quadric", "centroid"))))

    def adaptive_mesh(self, vertices: int, by: AdaptiveBy = "feature", balance: bool = True, min_level: int = 0
                      ) -> Mesh:
        """Feature-sensitive (``by="feature"``) or quadric-driven (``by="quadric"``) mesh (``fiedler adaptive``).

        Closed-ball violations are repaired as ``fiedler adaptive`` repairs them; a mesh that
        stays non-manifold raises :class:`~fiedler.core.errors.FiedlerError`.

        Parameters
        ----------
        vertices : int
            4 .. the number of leaf patches.
        by : {"feature", "quadric"}
        balance : bool
            Keep neighbouring patches at most one level apart.
        min_level : int
            Never merge patches into nodes coarser than this level.
        """
        from fiedler.app.export import manifold_adaptive_mesh

        n = self._vertex_count(vertices)
        mesh, _ = manifold_adaptive_mesh(self._core, n, by=checked_choice(by, "by", ("feature", "quadric")),
                                         balance=bool(balance), min_level=self._level(min_level, "min_level"))
        return Mesh.from_record(mesh)

    def haar(self, signal: Signal | npt.ArrayLike = "normals", where: SignalWhere = "auto"
             ) -> wavelets.HaarCoefficients:
        """Haar wavelet coefficients of a signal on the tree (see :func:`fiedler.haar`)."""
        return haar(self, signal, where)

    # ------------------------------------------------------------------ files and summary
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the tree to a ``.npz`` file, atomically; returns the path."""
        return treefile.save_tree(path, self._core)

    def summary(self) -> dict[str, Any]:
        """Counts per level: ``source``, ``input`` and ``refined`` (``{"V", "F"}``), ``levels``, ``depth``,
        ``seed``, ``seconds`` and the ``per_level`` rows of ``fiedler info --json`` (which names the
        input mesh's counts ``input_mesh`` and its tree file ``input``)."""
        return self._core.summary()


def _core_tree(tree: Tree | FiedlerTree) -> FiedlerTree:
    if isinstance(tree, Tree):
        return tree.core
    if isinstance(tree, FiedlerTree):
        return tree
    raise TypeError(f"expected a fiedler.Tree (from fiedler.build_tree or fiedler.load_tree), "
                    f"not {type(tree).__name__}")


def _tree(tree: Tree | FiedlerTree) -> Tree:
    return tree if isinstance(tree, Tree) else Tree(_core_tree(tree))


# ------------------------------------------------------------------ meshes in
def load_mesh(path: str | os.PathLike[str]) -> Mesh:
    """Read a ``.obj``, ``.off``, ``.ply`` or ``.stl`` file, check it and apply the safe repairs.

    The repairs done are listed in ``mesh.repairs``; a file that is not a usable surface raises
    :class:`~fiedler.core.errors.MeshError` with one line naming the file and the problem
    (:func:`fiedler.core.formats.loading.load_mesh`).
    """
    return Mesh.from_record(loading.load_mesh(path))


def _library(obj: object) -> str:
    """``"pyvista"``, ``"trimesh"`` or ``"open3d"`` when ``obj``'s type (or a base) comes from it."""
    for cls in type(obj).__mro__:
        top = (getattr(cls, "__module__", None) or "").split(".")[0]
        if top in ("pyvista", "trimesh", "open3d"):
            return top
    return ""


def _arrays(mesh: Any) -> tuple[Any, Any, str]:
    """Vertices, faces and a name for messages, from any accepted kind of in-memory mesh."""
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
    if isinstance(mesh, Mesh):
        return mesh.vertices, mesh.faces, "fiedler.Mesh"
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
    if isinstance(mesh, str | os.PathLike):
        return loading.load_mesh(mesh)
    record = mesh.record if isinstance(mesh, Mesh) else mesh
    if isinstance(record, loading.LoadedMesh):
        return record  # checked and repaired when it was read
    vertices, faces, name = _arrays(mesh)
    V, F = as_arrays(vertices, faces, name)
    validate(V, F, name)
    with np.errstate(all="ignore"):
        result = repair(V, F, name)
    loading.check_coordinates(result.vertices, name)
    return loading.LoadedMesh(
        vertices=result.vertices, faces=result.faces, path=name, repairs=result.repairs,
        n_components=result.n_components, n_boundary_loops=result.n_boundary_loops,
        n_input_vertices=len(V), n_input_faces=len(F),
    )


def build_tree(mesh: str | os.PathLike[str] | Mesh | object, levels: int = DEFAULT_LEVELS, seed: int = 0,
               progress: Callable[[builder.Progress], object] | None = None,
               cut: Cut | None = None) -> Tree:
    """Build the Fiedler tree of a mesh.

    Parameters
    ----------
    mesh : str, os.PathLike, Mesh or object
        A mesh file (read with :func:`load_mesh`), a :class:`fiedler.Mesh`, a ``(vertices, faces)``
        pair, a ``pyvista.PolyData`` of triangles, a ``trimesh.Trimesh`` or an
        ``open3d.geometry.TriangleMesh``. Anything but a mesh from :func:`load_mesh` gets the same
        checks and repairs first.
    levels : int
        Levels below the root, 0 .. :data:`MAX_LEVELS` (default :data:`fiedler.DEFAULT_LEVELS`,
        the command line's default too).
    seed : int
        ``0 <= seed < 2**63``. The same mesh and seed give the same tree, bit for bit.
    progress : callable, optional
        Called with a :class:`fiedler.core.tree.builder.Progress` after every step.
    cut : {"exact", "symbolic"}, optional
        What every patch is solved on (:mod:`fiedler.core.tree.builder`); default
        :data:`fiedler.core.tree.builder.DEFAULT_CUT`.

    Returns
    -------
    Tree

    Raises
    ------
    ArgumentError
        ``levels`` or ``seed`` is no integer or out of range.
    MeshError
        The mesh is not a usable surface (one line naming it).
    """
    levels = checked_int(levels, "levels", 0, MAX_LEVELS)
    seed = checked_int(seed, "seed", 0, SEED_LIMIT - 1)
    if cut is not None and cut not in builder.CUTS:
        raise ArgumentError(f"cut must be one of {', '.join(map(repr, builder.CUTS))}, not {cut!r}")
    checked = checked_mesh(mesh)
    return Tree(builder.build_tree(checked.vertices, checked.faces, levels, seed=seed,
                                   progress=progress, source=checked.path,
                                   cut=builder.DEFAULT_CUT if cut is None else cut))


def load_tree(path: str | os.PathLike[str]) -> Tree:
    """Read a tree written by :meth:`Tree.save` (or ``fiedler build``).

    Raises :class:`~fiedler.core.errors.TreeFileError` (one line naming the file) for a file that
    is not a tree file, is damaged or is of an unsupported version.
    """
    return Tree(treefile.load_tree(path))


# ------------------------------------------------------------------ meshes and signals out
def decimate(tree: Tree | FiedlerTree, vertices: int, alpha: float = 0.0, min_level: int = 0,
             point: QuadricPoint = "quadric") -> Mesh:
    """Quadric-error mesh of about ``vertices`` vertices: :meth:`Tree.decimate`."""
    return _tree(tree).decimate(vertices, alpha=alpha, min_level=min_level, point=point)


def adaptive_mesh(tree: Tree | FiedlerTree, vertices: int, by: AdaptiveBy = "feature", balance: bool = True,
                  min_level: int = 0) -> Mesh:
    """Feature-sensitive or quadric-driven mesh of ``vertices`` vertices: :meth:`Tree.adaptive_mesh`."""
    return _tree(tree).adaptive_mesh(vertices, by=by, balance=balance, min_level=min_level)


def _refined_from_input_vertices(core: FiedlerTree, values: np.ndarray) -> np.ndarray:
    """A per-input-vertex signal at every refined vertex, linear within the input triangle holding it."""
    if core.face_origin is None:
        raise ArgumentError("this tree does not record which input triangle holds each refined one "
                            "(a tree file from an older version): build it again for input-vertex signals")
    n0, nv = core.n_input_vertices, core.vertices.shape[0]
    out = np.empty((nv,) + values.shape[1:], dtype=np.float64)
    out[:n0] = values
    if nv == n0:
        return out
    # one refined triangle at every new vertex, and the input triangle that holds it
    used, at = np.unique(np.asarray(core.faces).ravel(), return_index=True)
    first = np.zeros(nv, dtype=np.int64)  # every refined vertex is a corner of a refined triangle
    first[used] = at // 3
    new = np.arange(n0, nv)
    corners = np.asarray(core.input_faces)[core.face_origin[first[new]]]
    bary = barycentric_coordinates(core.vertices[new], core.vertices[corners])
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    shape = (-1,) + (1,) * (values.ndim - 1)
    out[n0:] = sum(bary[:, i].reshape(shape) * values[corners[:, i]] for i in range(3))
    return out


def _where(core: FiedlerTree, n: int, where: str) -> str:
    """``where`` for an array of ``n`` rows: as given, or told by ``n`` for ``"auto"``."""
    sizes = {"faces": core.faces.shape[0], "vertices": core.vertices.shape[0],
             "input_faces": core.input_faces.shape[0], "input_vertices": core.n_input_vertices}
    if where != "auto":
        if sizes[where] != n:
            raise ArgumentError(f"a signal on the {where.replace('_', ' ')} needs {sizes[where]} rows, not {n}")
        return where
    unrefined = sizes["faces"] == sizes["input_faces"] and sizes["vertices"] == sizes["input_vertices"]
    matches = [name for name, size in sizes.items() if size == n and not (unrefined and name.startswith("input"))]
    if not matches:
        raise ArgumentError(f"a signal of {n} rows fits none of the tree's {sizes['faces']} refined triangles, "
                            f"{sizes['vertices']} refined vertices, {sizes['input_faces']} input triangles or "
                            f"{sizes['input_vertices']} input vertices")
    if len(matches) > 1:
        raise ArgumentError(f"a signal of {n} rows could be on the {' or the '.join(matches)}: give where=")
    return matches[0]


def haar(tree: Tree | FiedlerTree, signal: Signal | npt.ArrayLike = "normals", where: SignalWhere = "auto"
         ) -> wavelets.HaarCoefficients:
    """Haar wavelet coefficients of a signal on the tree.

    Parameters
    ----------
    tree : Tree
    signal : "normals", "positions", or (n,) / (n, d) array of numbers
        An array has one row per refined triangle, refined vertex, input triangle or input
        vertex. An input triangle's value holds on every refined triangle inside it; an input
        vertex signal is interpolated linearly within the input triangles (so it is exact at
        the refined vertices on the input's edges).
    where : {"auto", "faces", "vertices", "input_faces", "input_vertices"}
        What the rows are; ``"auto"`` tells by the length (and asks for ``where`` when two
        of the four counts are equal).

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
        raise ArgumentError(f"signal must be 'normals', 'positions' or an array, not {signal!r}")
    values = np.asarray(signal)
    if values.ndim not in (1, 2) or not np.issubdtype(values.dtype, np.number) or values.dtype == np.bool_:
        raise ArgumentError(f"an array signal must be (n,) or (n, d) numbers, not {values.shape} {values.dtype}")
    values = values.astype(np.float64)
    if not np.all(np.isfinite(values)):
        raise ArgumentError("the signal has NaN or infinite values")
    place = _where(core, values.shape[0], checked_choice(where, "where", ("auto", "faces", "vertices",
                                                                          "input_faces", "input_vertices")))
    if place == "input_faces":
        if core.face_origin is None:
            raise ArgumentError("this tree does not record which input triangle holds each refined one "
                                "(a tree file from an older version): build it again for input-face signals")
        values, place = values[core.face_origin], "faces"
    elif place == "input_vertices":
        values, place = _refined_from_input_vertices(core, values), "vertices"
    return wavelets.haar_analysis(core, values, where=place)
