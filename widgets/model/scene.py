"""What the viewer draws for one tree, level by level, as plain numpy arrays.

A :class:`LevelScene` is built once per tree (on a worker thread: it only uses numpy and
the core) and then answers, for any level, the face colours, the nodal lines, the sides
of the next split and the detail magnitudes in a few milliseconds, so that a slider step
only updates arrays in place. Both the window and ``fiedler render`` draw from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from fiedler.core.analysis import wavelets
from fiedler.core.dual import extraction
from fiedler.core.dual import uniform as dual
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.geometry import radius_ratio
from fiedler.core.mesh.topology import edge_keys
from fiedler.core.tree.patches import split_vectors
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, common_ancestor, level_of
from fiedler.widgets.model.colors import node_colors

#: Colour modes, in menu order, with the one sentence a tooltip shows for each.
COLOR_MODES = {
    "patches": "Each patch of the current level in its own colour; the two halves of a split "
               "share their parent's hue family.",
    "details": "How much the surface normal changes between the two halves of each patch "
               "(the wavelet detail magnitude ||d|| at this level): warm colours mark features.",
    "fiedler": "The Fiedler vector of each patch of this level (recomputed on its triangles); its zero set, "
               "white, is where the patch is cut next: blue becomes child 2k, orange child 2k+1.",
    "quality": "The dual mesh of this level coloured by triangle radius ratio "
               "(1 = equilateral, below 0.5 = poor).",
    "plain": "Plain shading of the surface, to look at its shape alone.",
}
COLOR_LABELS = {
    "patches": "Patches", "details": "Detail magnitude", "fiedler": "Fiedler vector (next cut)",
    "quality": "Dual mesh quality", "plain": "Plain shading",
}


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Smooth-shading normals, as VTK's ``vtkPolyDataNormals`` makes them without splitting.

    The sum of the unit normals of the triangles around each vertex, made unit; computed
    with numpy so that a worker can prepare them (on the GUI thread VTK takes 50-70 ms for
    armadillo's refined mesh).

    Parameters
    ----------
    vertices : (nv, 3) float
    faces : (nf, 3) int

    Returns
    -------
    (nv, 3) float32
        Unit normals (zero for a vertex of no triangle or only degenerate ones), float32 as
        VTK keeps them.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    out = np.zeros((v.shape[0], 3), dtype=np.float64)
    if f.shape[0] == 0:
        return out.astype(np.float32)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    length = np.linalg.norm(n, axis=1)
    n /= np.where(length > 0, length, 1.0)[:, None]
    corners = f.ravel()
    for k in range(3):
        out[:, k] = np.bincount(corners, weights=np.repeat(n[:, k], 3), minlength=v.shape[0])
    length = np.linalg.norm(out, axis=1)
    out /= np.where(length > 0, length, 1.0)[:, None]
    return out.astype(np.float32)


def divergence_level(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """First level at which the branches of two different leaves are different nodes.

    Parameters
    ----------
    a, b : (n,) int64
        Leaf heap labels, ``a != b``.

    Returns
    -------
    (n,) int64
        The level of the nodal line that separates them.
    """
    return level_of(common_ancestor(a, b)) + 1


@dataclass(frozen=True)
class DualResult:
    """The dual mesh of one level, ready to draw.

    Attributes
    ----------
    level : int
    alpha : float
        Embedding parameter the vertex positions were computed with.
    vertices : (p, 3) float64
    faces : (t, 3) int64
    patch_ids : (p,) int64
        Heap label of the patch of each dual vertex.
    quality : (t,) float64
        Radius ratio of each dual triangle.
    violations : int
        Number of closed-ball violations reported by the dual construction.
    note : str
        What the mesh is, in one line: whether (and why) patches were merged or refined to
        keep the closed-ball property, and whether the clean-up ran ("" for a plain level).
    cleaned : bool
        Whether the light clean-up (flips, smoothing) of ``fiedler remesh`` at alpha 0 ran.
    """

    level: int
    alpha: float
    vertices: np.ndarray
    faces: np.ndarray
    patch_ids: np.ndarray
    quality: np.ndarray
    violations: int = 0
    note: str = ""
    cleaned: bool = False
    #: The raw dual of the level (patch centres, no repair or improvement): drawn at once while
    #: the improved mesh is computed.
    raw: bool = False

    def summary(self) -> dict:
        """Counts and radius-ratio statistics for the statistics panel."""
        q = self.quality
        return {
            "dual_V": int(self.vertices.shape[0]),
            "dual_F": int(self.faces.shape[0]),
            "rr_mean": float(q.mean()) if q.size else float("nan"),
            "rr_min": float(q.min()) if q.size else float("nan"),
            "rr_good": float(100.0 * np.mean(q >= 0.5)) if q.size else float("nan"),
        }


def compute_dual(tree: FiedlerTree, level: int, alpha: float = 0.0,
                 progress: Callable[[float, str], None] | None = None) -> DualResult:
    """The dual mesh of ``tree`` at ``level`` (worker-safe: numpy only): exactly the mesh
    ``fiedler remesh --level LEVEL --alpha ALPHA`` writes.

    ``alpha`` moves each dual vertex from the patch's centre of mass (0) towards its
    quadric-error vertex (1). Like ``remesh``: closed-ball violations are repaired by
    merging (or refining) the patches involved, and at alpha 0 the clean-up runs (on a mesh
    without violations). ``progress(fraction)`` is called along the way where the core's uniform
    pipeline reports its progress (``uniform_mesh``'s ``progress(fraction, message)``).
    """
    alpha = float(alpha)
    mesh = dual.uniform_mesh(tree, int(level), repair=True, clean=remesh_cleans(alpha), alpha=alpha,
                             progress=progress)
    return dual_result(mesh, level, alpha)


def raw_dual(tree: FiedlerTree, level: int, alpha: float = 0.0) -> DualResult:
    """The raw dual of ``tree`` at ``level``: one vertex per patch (embedded with ``alpha``), one
    triangle where three patches meet, before any repair, size fitting or improvement. Cheap
    (milliseconds on the sample), so the viewer draws it at once while :func:`compute_dual` runs;
    where the level breaks the closed-ball property it is not a manifold, which its note says."""
    mesh = extraction.level_mesh(tree, int(level), float(alpha))
    result = dual_result(mesh, level, alpha)
    note = f"Level {int(level)}: raw dual (patch centres, not improved yet)"
    if result.violations:
        note += f"; {result.violations} closed-ball violations, not a manifold yet"
    return replace(result, note=note, raw=True)


def remesh_cleans(alpha: float) -> bool:
    """Whether ``fiedler remesh`` cleans the mesh by default at this ``alpha`` (only at 0)."""
    return float(alpha) == 0.0


def dual_note(mesh) -> str:
    """One line on what a uniform mesh is: repaired (merged or refined patches, and why), cleaned."""
    details = getattr(mesh, "details", None)
    parts = []
    summary = details.summary() if hasattr(details, "summary") else ""
    if summary:
        parts.append(f"Level {details.level}: {details.level_patches} patches, "
                     f"{details.level_report.violations} closed-ball violations; {summary}")
    elif getattr(mesh, "report", None) is not None and not mesh.report.ok:
        parts.append(f"{mesh.report.violations} closed-ball violations: the dual is not a manifold")
    stats = getattr(details, "clean_stats", None)
    if stats:
        parts.append(f"cleaned: {stats.get('flips', 0)} flips, {stats.get('moved', 0)} vertices smoothed")
    return "; ".join(parts)


def dual_result(mesh, level: int, alpha: float = 0.0) -> DualResult:
    """A :class:`DualResult` from a :class:`fiedler.core.dual.complex.DualMesh`."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    return DualResult(
        level=int(level), alpha=float(alpha), vertices=vertices, faces=faces,
        patch_ids=np.asarray(mesh.patch_ids, dtype=np.int64),
        quality=radius_ratio(vertices, faces) if faces.size else np.zeros(0),
        violations=int(mesh.report.violations),
        note=dual_note(mesh),
        cleaned=bool(getattr(getattr(mesh, "details", None), "clean_stats", None)),
    )


def patch_fiedler_values(tree: FiedlerTree, level: int, seed: int = 0) -> np.ndarray:
    """Fiedler vector of every patch of ``level`` that is split, recomputed on its refined triangles.

    Each patch is solved on its own copy of its vertices (free boundary), as the builder
    does (:func:`fiedler.core.tree.patches.level_fiedler`, before the near-zero push), scaled to a
    largest absolute value of 1 and signed so that child ``2k`` is on the negative side.

    Returns
    -------
    (nf,) float64
        Mean of the three corner values on every refined triangle, in [-1, 1]; NaN on the
        triangles of patches that are not split.
    """
    out = np.full(tree.faces.shape[0], np.nan)
    split = split_vectors(tree, level, seed)
    out[split.faces] = np.where(split.ok, split.corner_values.mean(axis=1), np.nan)
    return out


class LevelScene:
    """Per-level drawing data of one tree.

    Parameters
    ----------
    tree : FiedlerTree
        A final tree or a snapshot of the levels built so far.
    built_levels : int, optional
        Deepest level that may be shown (default ``tree.levels``).
    final : bool
        Whether the tree is complete (False for a snapshot during a build).
    """

    def __init__(self, tree: FiedlerTree, built_levels: int | None = None, final: bool = True) -> None:
        self.tree = tree
        self.final = bool(final)
        self.max_level = int(tree.levels if built_levels is None else min(built_levels, tree.levels))
        self.colors = node_colors(tree.n_nodes)
        self._labels_cache: dict[int, np.ndarray] = {}
        self._edges, self._edge_level = self._nodal_edges()
        self._feature: np.ndarray | None = None
        self._coefficients = None
        self._fiedler: dict[int, np.ndarray] = {}
        #: (nv, 3) float32 smooth-shading normals of the refined mesh, made here (on the worker
        #: that makes the scene) so that drawing a new tree does not compute them on the GUI thread.
        self.point_normals = vertex_normals(tree.vertices, tree.faces)
        self.point_normals.setflags(write=False)
        #: (max_level + 1,) int64: number of patches at every level (the statistics panel's, which
        #: counted the labels of all refined triangles on the GUI thread at every step).
        leaves = np.unique(np.asarray(tree.labels, dtype=np.int64))
        self._patch_counts = np.array([np.unique(ancestor_at(leaves, level)).size
                                       for level in range(self.max_level + 1)], dtype=np.int64)

    # ------------------------------------------------------------------ geometry
    def _nodal_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Refined edges between triangles of different leaves, sorted by nodal level."""
        f = np.asarray(self.tree.faces, dtype=np.int64)
        nf = f.shape[0]
        if nf == 0:
            return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
        e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        e.sort(axis=1)
        face_of = np.repeat(np.arange(nf, dtype=np.int64), 3)
        key = edge_keys(e[:, 0], e[:, 1], self.tree.vertices.shape[0])
        order = np.argsort(key, kind="stable")
        same = key[order[1:]] == key[order[:-1]]
        i, j = order[:-1][same], order[1:][same]
        labels = np.asarray(self.tree.labels, dtype=np.int64)
        a, b = labels[face_of[i]], labels[face_of[j]]
        cut = a != b
        edges = e[i[cut]]
        first = divergence_level(a[cut], b[cut])
        # An edge shared by more than two triangles appears several times: keep one.
        edges, unique_index = np.unique(edges, axis=0, return_index=True)
        first = first[unique_index]
        by_level = np.argsort(first, kind="stable")
        return edges[by_level], first[by_level]

    @property
    def vertices(self) -> np.ndarray:
        """(nv, 3) float64: the refined mesh's vertices."""
        return self.tree.vertices

    @property
    def faces(self) -> np.ndarray:
        """(nf, 3) int64: the refined mesh's triangles."""
        return self.tree.faces

    def clamp(self, level: int) -> int:
        """``level`` limited to the levels that exist."""
        return int(min(max(int(level), 0), self.max_level))

    def labels(self, level: int) -> np.ndarray:
        """(nf,) int64: heap label of every refined triangle at ``level`` (cached)."""
        level = self.clamp(level)
        cached = self._labels_cache.get(level)
        if cached is None:
            cached = self.tree.labels_at(level)
            cached.setflags(write=False)
            self._labels_cache[level] = cached
        return cached

    def nodal_edges(self, level: int) -> np.ndarray:
        """(k, 2) int64: vertex pairs of the nodal lines that bound the patches of ``level``."""
        level = self.clamp(level)
        count = int(np.searchsorted(self._edge_level, level, side="right"))
        return self._edges[:count]

    def patch_outline(self, level: int, face: int) -> np.ndarray:
        """(k, 2) int64: the boundary edges of the patch of ``level`` that holds triangle ``face``."""
        labels = self.labels(level)
        tri = self.faces[labels == labels[face]]
        edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        key = edge_keys(edges[:, 0], edges[:, 1], self.vertices.shape[0])
        order = np.argsort(key)
        ks = key[order]
        single = np.ones(len(ks), dtype=bool)
        same = ks[1:] == ks[:-1]
        single[1:] &= ~same
        single[:-1] &= ~same
        return edges[order[single]]

    def newest_edges(self, level: int) -> np.ndarray:
        """(k, 2) int64: the nodal lines cut when going from ``level - 1`` to ``level``."""
        level = self.clamp(level)
        lo = int(np.searchsorted(self._edge_level, level, side="left"))
        hi = int(np.searchsorted(self._edge_level, level, side="right"))
        return self._edges[lo:hi]

    # ------------------------------------------------------------------ colourings
    def patch_rgb(self, level: int) -> np.ndarray:
        """(nf, 3) uint8: patch colour of every refined triangle."""
        return self.colors[self.labels(level)]

    def split_sides(self, level: int) -> np.ndarray:
        """(nf,) int64: side of the next split (0 = child 2k, 1 = child 2k+1, -1 = none)."""
        level = self.clamp(level)
        here = self.labels(level)
        if level >= self.max_level:
            return np.full(here.shape, -1, dtype=np.int64)
        below = self.tree.labels_at(level + 1)
        return np.where(below != here, below & 1, -1).astype(np.int64)

    def fiedler_values(self, level: int) -> np.ndarray | None:
        """(nf,) float64 Fiedler values of ``level`` if computed (:meth:`set_fiedler_values`), else None."""
        return self._fiedler.get(self.clamp(level))

    def set_fiedler_values(self, level: int, values: np.ndarray) -> None:
        """Keep the result of :func:`patch_fiedler_values` (computed on a worker)."""
        values = np.asarray(values, dtype=np.float64)
        values.setflags(write=False)
        self._fiedler[self.clamp(level)] = values

    def compute_fiedler_values(self, level: int) -> np.ndarray:
        """:func:`patch_fiedler_values` of ``level`` (slow: call it on a worker), not stored."""
        return patch_fiedler_values(self.tree, self.clamp(level), seed=int(self.tree.seed))

    def coefficients(self):
        """Haar coefficients of the normals (:func:`fiedler.core.analysis.wavelets.normal_analysis`)."""
        if self._coefficients is None:
            self._coefficients = wavelets.normal_analysis(self.tree)
            self._feature = np.asarray(wavelets.feature_measure(self._coefficients), dtype=np.float64)
        return self._coefficients

    def feature(self) -> np.ndarray:
        """(n_nodes,) float64: ``||d_k||`` of the normals for split nodes, NaN elsewhere."""
        self.coefficients()
        return self._feature

    def pick_triangles(self):
        """The refined triangles prepared for picking (:class:`~fiedler.widgets.model.picking.Triangles`),
        made once."""
        if getattr(self, "_pick_triangles", None) is None:
            from fiedler.widgets.model.picking import Triangles

            self._pick_triangles = Triangles(self.vertices, self.faces)
        return self._pick_triangles

    def detail_values(self, level: int) -> np.ndarray:
        """(nf,) float64: detail magnitude of each triangle's patch at ``level`` (NaN if not split)."""
        feature = self.feature()
        labels = self.labels(level)
        values = feature[labels].copy()
        if self.clamp(level) >= self.max_level:
            values[:] = np.nan
        return values

    def detail_range(self, level: int | None = None) -> tuple[float, float]:
        """Colour range of the detail magnitudes: 0 to the largest at ``level`` (all levels if None)."""
        feature = self.feature()
        if level is not None:
            values = feature[np.unique(self.labels(level))]
        else:
            values = feature
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            return 0.0, 1.0
        top = float(finite.max())
        return 0.0, top if top > 0 else 1.0

    # ------------------------------------------------------------------ numbers
    def patch_info(self, face: int, level: int) -> dict:
        """What the viewer shows for a clicked triangle: its patch at ``level``."""
        level = self.clamp(level)
        label = int(self.labels(level)[int(face)])
        tree = self.tree
        eigen = float(tree.node_eigenvalue[label]) if label < tree.n_nodes else float("nan")
        try:
            feature = float(self.feature()[label])
        except FiedlerError:
            feature = float("nan")
        return {
            "id": label,
            "level": int(level_of(np.array([label]))[0]),
            "area": float(tree.node_area[label]),
            "eigenvalue": eigen,
            "feature": feature,
            "split": bool(tree.node_split[label]),
        }

    def stats(self, level: int) -> dict:
        """Input size, patch count and build time for the statistics panel."""
        tree = self.tree
        return {
            "input_V": int(tree.n_input_vertices),
            "input_F": int(tree.input_faces.shape[0]),
            "refined_V": int(tree.vertices.shape[0]),
            "refined_F": int(tree.faces.shape[0]),
            "level": self.clamp(level),
            "levels": self.max_level,
            "patches": int(self._patch_counts[self.clamp(level)]),
            # None for a tree file saved without its timings (NaN there: unknown)
            "build_seconds": (float(np.sum(tree.level_seconds))
                              if np.isfinite(tree.level_seconds).all() else None),
        }
