"""Two trees of one surface side by side: matched patches, agreement per level, alignment, export.

GUI-free (numpy, scipy and :mod:`fiedler.core` only), so a worker builds a
:class:`Comparison` off the GUI thread and the window only draws from it.

* **Numbers** come from :func:`fiedler.core.evaluation.independence.mesh_independence`, the
  function ``fiedler compare`` calls, and each side's dual-mesh quality from the same
  :func:`~fiedler.core.dual.extraction.level_mesh` and
  :func:`~fiedler.core.mesh.quality.mesh_quality`, so every row equals ``fiedler compare
  --json`` for the same pair (tested).
* **Matching** at every level pairs each patch of B with at most one patch of A: B's
  triangles get A's labels from the closest A triangle
  (:func:`~fiedler.core.evaluation.independence.transfer_faces`), and the Hungarian method
  runs on the overlap-area matrix, exactly as for the ``matched_ba`` agreement (its matched
  area over B's area is that number).
* **Colours**: a B patch takes its A partner's patch colour when their overlap is at least
  :data:`MATCH_THRESHOLD` of their union (intersection over union, on B's area); otherwise,
  or without a partner, it is :data:`UNMATCHED_GREY`. A's patches without such a partner are
  grey too, so a colour seen on both sides always marks a pair.
* **Alignment for viewing** (:func:`view_alignment`) puts a mesh given in another position,
  orientation or scale onto the first by centroid and principal axes. Only the picture
  moves: the trees are intrinsic.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from fiedler.core.dual.extraction import level_mesh
from fiedler.core.evaluation import independence
from fiedler.core.formats.atomic import write_atomically
from fiedler.core.mesh.geometry import face_areas
from fiedler.core.mesh.quality import mesh_quality
from fiedler.core.tree.tree import FiedlerTree
from fiedler.widgets.model.colors import node_colors
from fiedler.widgets.model.scene import vertex_normals

__all__ = ["MATCH_THRESHOLD", "UNMATCHED_GREY", "QUALITY_KEYS", "LevelMatch", "Comparison", "iter_comparison",
           "build_comparison", "level_matching", "ViewAlignment", "view_alignment", "apply_transform",
           "MatchedScene"]

#: Least intersection over union of a B patch and its A partner for them to share a colour.
MATCH_THRESHOLD = 0.5
#: Colour of patches without a partner, or whose partner overlaps them less than MATCH_THRESHOLD.
UNMATCHED_GREY = np.array([128, 128, 128], dtype=np.uint8)
#: Quality numbers kept per side and level (the keys ``fiedler compare --json`` reports).
QUALITY_KEYS = ("rr_mean", "rr_min", "rr_good_pct", "min_angle_deg", "manifold", "components", "euler")
#: Agreement numbers of every level, in table order.
AGREEMENT_KEYS = ("matched", "direct", "hierarchical", "direct_outward", "matched_ab", "matched_ba",
                  "direct_ab", "direct_ba")


def _brief(quality: dict) -> dict:
    return {k: quality[k] for k in QUALITY_KEYS if k in quality}


# ------------------------------------------------------------------ matching
@dataclass(frozen=True)
class LevelMatch:
    """The pairing of B's patches with A's at one level.

    Attributes
    ----------
    level : int
    patches_b : (q,) int64
        Sorted heap labels of B's patches at this level.
    partner : (q,) int64
        A's label paired with each B patch (0: none, also when the level has more than
        ``independence.MAX_MATCH_PATCHES`` patches and no matching was made).
    overlap : (q,) float64
        Area of B's patch that carries its partner's label (0 without a partner).
    iou : (q,) float64
        Overlap over the union of the two patches (both measured on B's triangles).
    matched_area : float
        Fraction of B's area covered by the pairs: ``fiedler compare``'s ``matched_ba``.
    skipped : bool
        True when the level had too many patches for a one-to-one matching.
    """

    level: int
    patches_b: np.ndarray
    partner: np.ndarray
    overlap: np.ndarray
    iou: np.ndarray
    matched_area: float | None
    skipped: bool = False
    threshold: float = MATCH_THRESHOLD

    @property
    def good(self) -> np.ndarray:
        """(q,) bool: B patches that share their partner's colour."""
        return (self.partner > 0) & (self.iou >= self.threshold)

    @property
    def n_good(self) -> int:
        """Number of B patches well matched."""
        return int(np.count_nonzero(self.good))

    def partner_of_b(self, label_b: int) -> int:
        """A's label paired with B's patch ``label_b`` (0 if none or poorly overlapping)."""
        i = int(np.searchsorted(self.patches_b, int(label_b)))
        if i >= self.patches_b.size or self.patches_b[i] != int(label_b) or not self.good[i]:
            return 0
        return int(self.partner[i])

    def iou_of_b(self, label_b: int) -> float:
        """Intersection over union of B's patch ``label_b`` with its partner (0 if none)."""
        i = int(np.searchsorted(self.patches_b, int(label_b)))
        if i >= self.patches_b.size or self.patches_b[i] != int(label_b):
            return 0.0
        return float(self.iou[i])

    def partner_of_a(self, label_a: int) -> int:
        """B's label paired with A's patch ``label_a`` (0 if none or poorly overlapping)."""
        hit = np.flatnonzero(self.good & (self.partner == int(label_a)))
        return int(self.patches_b[hit[0]]) if hit.size else 0


def level_matching(labels_b: np.ndarray, labels_a_on_b: np.ndarray, area_b: np.ndarray, level: int,
                   threshold: float = MATCH_THRESHOLD) -> LevelMatch:
    """Pair B's patches with A's on B's triangles (the matching of ``matched_ba``).

    Parameters
    ----------
    labels_b : (nf_b,) int64
        B's labels at ``level`` on B's refined triangles.
    labels_a_on_b : (nf_b,) int64
        A's labels at ``level`` carried over to B's triangles (closest A triangle).
    area_b : (nf_b,) float64
        Areas of B's refined triangles.
    """
    area_b = np.asarray(area_b, dtype=np.float64)
    # The overlap matrix of independence.matched_agreement (same helper), B patches as rows.
    ub, ua, matrix = independence._overlap(labels_b, labels_a_on_b, area_b)
    partner = np.zeros(ub.size, dtype=np.int64)
    overlap = np.zeros(ub.size)
    iou = np.zeros(ub.size)
    if max(ua.size, ub.size) > independence.MAX_MATCH_PATCHES:
        return LevelMatch(int(level), ub, partner, overlap, iou, None, True, float(threshold))
    dense = matrix.toarray()
    rows, cols = linear_sum_assignment(dense, maximize=True)
    size_b = dense.sum(axis=1)
    size_a = dense.sum(axis=0)
    shared = dense[rows, cols]
    keep = shared > 0
    rows, cols, shared = rows[keep], cols[keep], shared[keep]
    partner[rows] = ua[cols]
    overlap[rows] = shared
    iou[rows] = shared / (size_b[rows] + size_a[cols] - shared)
    matched = float(dense[rows, cols].sum() / area_b.sum())
    return LevelMatch(int(level), ub, partner, overlap, iou, matched, False, float(threshold))


# ------------------------------------------------------------------ the comparison
@dataclass
class Comparison:
    """Everything the viewer shows about two trees of one surface.

    Build it with :func:`build_comparison` (or :func:`iter_comparison` for progress).

    Attributes
    ----------
    tree_a, tree_b : FiedlerTree
    rows : list of dict
        :func:`~fiedler.core.evaluation.independence.mesh_independence` rows, levels 1..n.
    quality : dict
        ``quality["a"][level]`` (and ``"b"``): the dual mesh's quality brief at that level
        plus ``fiedler_vertices``; ``quality["input_a"]``, ``["input_b"]`` for the inputs.
    matches : dict of int to LevelMatch
    """

    tree_a: FiedlerTree
    tree_b: FiedlerTree
    rows: list
    quality: dict
    matches: dict
    name_a: str = ""
    name_b: str = ""
    threshold: float = MATCH_THRESHOLD
    colors_a: np.ndarray = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.colors_a is None:
            self.colors_a = node_colors(self.tree_a.n_nodes)

    @property
    def levels(self) -> list[int]:
        """Compared levels, ``1 .. min(depth_a, depth_b)`` (or fewer when asked)."""
        return [int(r["level"]) for r in self.rows]

    def row(self, level: int) -> dict | None:
        """The agreement row of ``level`` (None if it was not compared)."""
        for r in self.rows:
            if r["level"] == int(level):
                return r
        return None

    def match(self, level: int) -> LevelMatch | None:
        """The matching of ``level`` (None at level 0 and at levels not compared)."""
        return self.matches.get(int(level))

    # ------------------------------------------------------------------ colours
    def node_rgb_b(self, level: int) -> np.ndarray:
        """(n_nodes_b, 3) uint8: colour of every B label at ``level`` (its partner's, or grey)."""
        out = np.empty((self.tree_b.n_nodes, 3), dtype=np.uint8)
        out[:] = UNMATCHED_GREY
        m = self.match(level)
        if m is None:
            if int(level) == 0:
                out[1] = self.colors_a[1]
            return out
        good = m.good
        out[m.patches_b[good]] = self.colors_a[m.partner[good]]
        return out

    def node_rgb_a(self, level: int) -> np.ndarray:
        """(n_nodes_a, 3) uint8: A's patch colours, grey where no B patch is well matched."""
        m = self.match(level)
        if m is None:
            out = self.colors_a.copy()
            if int(level) != 0:
                out[:] = UNMATCHED_GREY
            return out
        out = np.empty_like(self.colors_a)
        out[:] = UNMATCHED_GREY
        paired = m.partner[m.good]
        out[paired] = self.colors_a[paired]
        return out

    def face_rgb_b(self, level: int) -> np.ndarray:
        """(nf_b, 3) uint8: colour of every refined triangle of B at ``level``."""
        return self.node_rgb_b(level)[self.tree_b.labels_at(level)]

    def face_rgb_a(self, level: int) -> np.ndarray:
        """(nf_a, 3) uint8: colour of every refined triangle of A at ``level``."""
        return self.node_rgb_a(level)[self.tree_a.labels_at(level)]

    def partner(self, side: str, label: int, level: int) -> int:
        """The partner on the other side of patch ``label`` of ``side`` ("a" or "b"); 0 if none."""
        m = self.match(level)
        if m is None:
            return 1 if int(level) == 0 and int(label) == 1 else 0
        return m.partner_of_b(label) if side == "b" else m.partner_of_a(label)

    # ------------------------------------------------------------------ table and export
    def table(self) -> list[dict]:
        """One flat row per level: patches, agreements, well-matched patches, quality per side."""
        out = []
        for r in self.rows:
            level = int(r["level"])
            m = self.match(level)
            row = {"level": level, "patches_a": r["patches_a"], "patches_b": r["patches_b"]}
            row.update({k: r.get(k) for k in AGREEMENT_KEYS})
            row["well_matched_b"] = None if m is None or m.skipped else m.n_good
            for side in ("a", "b"):
                q = self.quality[side].get(level, {})
                row[f"dual_vertices_{side}"] = q.get("fiedler_vertices")
                for k in ("rr_mean", "rr_min", "rr_good_pct"):
                    row[f"{k}_{side}"] = q.get(k)
            out.append(row)
        return out

    def as_dict(self) -> dict:
        """JSON-ready: ``mesh_a``, ``mesh_b``, ``match_threshold``, ``levels`` (the table),
        ``compare`` (the rows ``fiedler compare --json`` prints under ``levels``) and ``quality``."""
        return _finite({
            "mesh_a": self.name_a, "mesh_b": self.name_b, "match_threshold": self.threshold,
            "levels": self.table(), "compare": self.rows,
            "quality": {
                "input_a": self.quality.get("input_a"), "input_b": self.quality.get("input_b"),
                "a": {str(k): v for k, v in self.quality["a"].items()},
                "b": {str(k): v for k, v in self.quality["b"].items()},
            },
        })

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), indent=1, allow_nan=False)

    def to_csv(self) -> str:
        table = [_finite(r) for r in self.table()]
        buffer = io.StringIO()
        if table:
            writer = csv.DictWriter(buffer, fieldnames=list(table[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in table)
        return buffer.getvalue()

    def save_json(self, path) -> str:
        """Write :meth:`to_json` atomically; returns the path."""
        data = self.to_json().encode("utf-8")
        write_atomically(path, lambda stream: stream.write(data))
        return str(path)

    def save_csv(self, path) -> str:
        """Write :meth:`to_csv` atomically; returns the path."""
        data = self.to_csv().encode("utf-8")
        write_atomically(path, lambda stream: stream.write(data))
        return str(path)

    def save(self, path) -> str:
        """CSV or JSON by the file's extension (``.csv``, anything else JSON)."""
        return self.save_csv(path) if str(path).lower().endswith(".csv") else self.save_json(path)


def _finite(value):
    """``value`` with NaN and infinities replaced by None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def _level_quality(tree: FiedlerTree, level: int) -> dict:
    """The quality brief ``fiedler compare`` reports for a side's dual mesh of ``level``."""
    dual = level_mesh(tree, level)
    out = _brief(mesh_quality(dual.vertices, dual.faces))
    out["fiedler_vertices"] = int(dual.vertices.shape[0])
    return out


def iter_comparison(tree_a: FiedlerTree, tree_b: FiedlerTree, levels: int | None = None,
                    name_a: str = "", name_b: str = "", threshold: float = MATCH_THRESHOLD,
                    quality_levels: str = "all", transform_b: np.ndarray | None = None
                    ) -> Generator[tuple[float, str], None, Comparison]:
    """Compare two trees, yielding ``(fraction, what)`` between steps; returns a :class:`Comparison`.

    Parameters
    ----------
    levels : int, optional
        Compare levels ``1 .. min(levels, depth_a, depth_b)`` (default all common levels),
        as ``fiedler compare --levels``.
    quality_levels : {"all", "last"}
        Dual-mesh quality at every compared level, or only the deepest (what ``fiedler
        compare`` prints).
    transform_b : (4, 4) float64, optional
        Where B's points go before labels are carried between the meshes by closest points
        (:attr:`ViewAlignment.matrix` when B was given in another position or scale). The
        trees are intrinsic, but the transfer is not: without it a moved copy would be
        compared with the wrong places. The agreements are then those of ``fiedler compare``
        on B moved by ``transform_b``; qualities are unaffected (radius ratios and angles do
        not change under a similarity).
    """
    depth = min(tree_a.depth, tree_b.depth)
    top = depth if levels is None else min(int(levels), depth)
    wanted = list(range(1, top + 1))
    placed_b = tree_b
    if transform_b is not None and not np.array_equal(transform_b, np.eye(4)):
        placed_b = replace(tree_b, vertices=apply_transform(transform_b, tree_b.vertices))
    yield 0.0, "matching the patches"
    rows = independence.mesh_independence(tree_a, placed_b, wanted) if wanted else []
    yield 0.4, "pairing B's patches with A's"
    nearest = independence.transfer_faces(placed_b, tree_a)
    area_b = face_areas(tree_b.vertices, tree_b.faces)
    matches = {}
    for k, level in enumerate(wanted):
        matches[level] = level_matching(tree_b.labels_at(level), tree_a.labels_at(level)[nearest], area_b,
                                        level, threshold)
        yield 0.4 + 0.2 * (k + 1) / len(wanted), f"pairing the patches of level {level}"
    quality: dict = {"a": {}, "b": {}}
    if quality_levels not in ("all", "last"):
        raise ValueError(f"quality_levels must be 'all' or 'last', not {quality_levels!r}")
    for s, (side, tree) in enumerate((("a", tree_a), ("b", tree_b))):
        quality[f"input_{side}"] = _brief(mesh_quality(tree.input_vertices, tree.input_faces))
        # Like `fiedler compare`: a side's deepest level is min(levels, its own depth).
        last = tree.depth if levels is None else min(int(levels), tree.depth)
        chosen = [j for j in range(1, last + 1)] if quality_levels == "all" else [last]
        for k, level in enumerate(chosen):
            quality[side][level] = _level_quality(tree, level)
            yield 0.6 + 0.2 * s + 0.2 * (k + 1) / len(chosen), f"dual mesh of {side.upper()}, level {level}"
    return Comparison(tree_a, tree_b, rows, quality, matches, name_a, name_b, float(threshold))


def build_comparison(tree_a: FiedlerTree, tree_b: FiedlerTree, levels: int | None = None,
                     progress: Callable[[float, str], object] | None = None,
                     cancel: Callable[[], bool] | None = None, **kwargs) -> Comparison | None:
    """:func:`iter_comparison` run to the end (None if ``cancel`` returned True between steps)."""
    gen = iter_comparison(tree_a, tree_b, levels, **kwargs)
    try:
        while True:
            fraction, what = next(gen)
            if progress is not None:
                progress(fraction, what)
            if cancel is not None and cancel():
                return None
    except StopIteration as stop:
        return stop.value
    finally:
        gen.close()


# ------------------------------------------------------------------ alignment for viewing
@dataclass(frozen=True)
class ViewAlignment:
    """A similarity transform that puts mesh B where mesh A is, for viewing only.

    Attributes
    ----------
    matrix : (4, 4) float64
        Homogeneous transform of B's points: ``x -> scale * R (x - c_b) + c_a``.
    needed : bool
        False when B already sits on A (centroids, sizes and the well-defined principal
        axes agree within the tolerances of :func:`view_alignment`): then ``matrix`` is
        the identity.
    scale : float
    angle_deg : float
        Rotation angle of ``R``.
    offset : float
        Distance between the centroids, in units of A's size (RMS radius).
    """

    matrix: np.ndarray
    needed: bool
    scale: float
    angle_deg: float
    offset: float

    def describe(self) -> str:
        """One sentence for the status bar."""
        if not self.needed:
            return "the second mesh already sits on the first (no alignment)"
        return (f"the second mesh is aligned for viewing by centroid and principal axes (scaled x{self.scale:.3g}, "
                f"turned {self.angle_deg:.0f} deg, its centre moved by {self.offset:.2g} times the first mesh's "
                "radius); the trees are not affected")


def _moments(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area-weighted centroid, second-moment matrix about it (per unit area), triangle centroids, areas."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    tri = v[f]
    area = face_areas(v, f)
    total = area.sum()
    if not total > 0:
        raise ValueError("a mesh of zero area cannot be aligned")
    centre = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / total
    p = tri - centre
    s = p.sum(axis=1)
    # Exact second moment of a triangle: A/12 (sum_i v_i v_i^T + s s^T), s = v_0 + v_1 + v_2.
    second = np.einsum("t,tki,tkj->ij", area, p, p) + np.einsum("t,ti,tj->ij", area, s, s)
    return centre, second / (12.0 * total), tri.mean(axis=1) - centre, area


def _frame(vertices: np.ndarray, faces: np.ndarray):
    """Centroid, principal axes as columns (largest first, signs fixed), eigenvalues, RMS radius
    and the third moment along each axis relative to the size (dimensionless, >= 0)."""
    centre, second, points, area = _moments(vertices, faces)
    values, axes = np.linalg.eigh(second)
    values, axes = values[::-1], axes[:, ::-1].copy()
    # Deterministic signs: the area-weighted third moment along each axis is positive
    # (the heavier tail points along +axis); a symmetric axis falls back to the first
    # nonzero component being positive.
    along = points @ axes
    skew = (area[:, None] * along ** 3).sum(axis=0)
    scale = max(float(np.sqrt(values.clip(0).sum())), 1e-300)
    for k in range(3):
        sign = np.sign(skew[k]) if abs(skew[k]) > 1e-6 * scale ** 3 * area.sum() else 0.0
        if sign == 0.0:
            big = np.flatnonzero(np.abs(axes[:, k]) > 1e-9)
            sign = np.sign(axes[big[0], k]) if big.size else 1.0
        axes[:, k] *= sign
    return centre, axes, values, scale, np.abs(skew) / (area.sum() * scale ** 3)


def view_alignment(vertices_b: np.ndarray, faces_b: np.ndarray, vertices_a: np.ndarray, faces_a: np.ndarray,
                   position_tol: float = 0.02, scale_tol: float = 0.02, angle_tol_deg: float = 5.0
                   ) -> ViewAlignment:
    """The transform that shows mesh B on mesh A: centroids, sizes and principal axes matched.

    Moments are those of the surfaces (area-weighted, exact per triangle), so two meshings
    of one surface give the same frame whatever their vertex density. The sign of each
    axis is chosen so that the surface's third moment along it is positive, which a
    rotated, moved or scaled copy shares; if the two frames differ by a reflection, the
    axis with the weakest third moment is flipped on B so that the transform is a rotation.

    Alignment is ``needed`` when the centroids differ by more than ``position_tol`` of A's
    RMS radius, the sizes by more than ``scale_tol``, or an axis whose eigenvalue is
    well separated (by 10 %) from the others turns by more than ``angle_tol_deg``; otherwise
    the identity is returned (a noisy copy or a remesh in place is not moved).

    Returns
    -------
    ViewAlignment
    """
    ca, ea, la, ra, ska = _frame(vertices_a, faces_a)
    cb, eb, lb, rb, skb = _frame(vertices_b, faces_b)
    if np.linalg.det(ea) * np.linalg.det(eb) < 0:
        _, _, pts, area = _moments(vertices_b, faces_b)
        skew = np.abs((area[:, None] * (pts @ eb) ** 3).sum(axis=0))
        eb[:, int(np.argmin(skew))] *= -1.0
    rotation = ea @ eb.T
    scale = ra / rb
    matrix = np.eye(4)
    matrix[:3, :3] = scale * rotation
    matrix[:3, 3] = ca - scale * rotation @ cb
    angle = float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0))))
    offset = float(np.linalg.norm(ca - cb) / ra)
    # Axes are only meaningful where the eigenvalue is separated from its neighbours.
    separated = []
    for k in range(3):
        others = [la[i] for i in range(3) if i != k]
        if all(abs(la[k] - o) > 0.1 * max(la[k], o) for o in others):
            separated.append(k)
    turned = []
    for k in separated:
        dot = float(ea[:, k] @ eb[:, k])
        if min(ska[k], skb[k]) < 0.05:  # a nearly symmetric axis: its sign says nothing
            dot = abs(dot)
        turned.append(float(np.degrees(np.arccos(np.clip(dot, -1.0, 1.0)))))
    needed = offset > position_tol or abs(scale - 1.0) > scale_tol or any(t > angle_tol_deg for t in turned)
    if not needed:
        return ViewAlignment(np.eye(4), False, 1.0, 0.0, offset)
    return ViewAlignment(matrix, True, float(scale), angle, offset)


def apply_transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 3) float64: ``points`` moved by the 4x4 ``matrix``."""
    p = np.asarray(points, dtype=np.float64)
    m = np.asarray(matrix, dtype=np.float64)
    return p @ m[:3, :3].T + m[:3, 3]


# ------------------------------------------------------------------ drawing one side with matched colours
class MatchedScene:
    """A side's :class:`~fiedler.widgets.model.scene.LevelScene` whose patch colours are the matched ones.

    Everything is the wrapped scene's (geometry, nodal lines, other colour modes, numbers)
    except :meth:`patch_rgb`, which gives :meth:`Comparison.face_rgb_a` or
    :meth:`Comparison.face_rgb_b`, and :attr:`colors` (the dual mesh's patch colours), which
    follows the level last drawn. Renderers draw it like any scene. With a ``transform``
    (a :attr:`ViewAlignment.matrix`) its points, and so everything drawn from it, are moved
    for viewing.
    """

    def __init__(self, scene, comparison: Comparison, side: str, transform: np.ndarray | None = None) -> None:
        if side not in ("a", "b"):
            raise ValueError(f"side must be 'a' or 'b', not {side!r}")
        self.base = scene
        self.comparison = comparison
        self.side = side
        self._level = 0
        self.transform = None
        self._normals: np.ndarray | None = None
        if transform is not None and not np.array_equal(transform, np.eye(4)):
            # Shown where the alignment puts it: the tree's points moved (dual meshes computed
            # from ``tree`` follow); labels, areas and eigenvalues are the tree's own.
            self.transform = np.asarray(transform, dtype=np.float64)
            self.tree = replace(scene.tree, vertices=apply_transform(self.transform, scene.tree.vertices))

    @property
    def vertices(self) -> np.ndarray:
        """(nv, 3) float64: the refined mesh's vertices, where they are shown."""
        return self.tree.vertices

    @property
    def point_normals(self) -> np.ndarray:
        """(nv, 3) float32: smooth-shading normals where the mesh is shown (moved with it)."""
        if self.transform is None:
            return self.base.point_normals
        if self._normals is None:
            self._normals = vertex_normals(self.tree.vertices, self.tree.faces)
        return self._normals

    def __getattr__(self, name):
        return getattr(self.base, name)

    def patch_rgb(self, level: int) -> np.ndarray:
        """(nf, 3) uint8: the matched colour of every refined triangle at ``level``."""
        level = self.base.clamp(level)
        self._level = level
        if self.side == "a":
            return self.comparison.node_rgb_a(level)[self.base.labels(level)]
        return self.comparison.node_rgb_b(level)[self.base.labels(level)]

    @property
    def colors(self) -> np.ndarray:
        """(n_nodes, 3) uint8: matched colour of every label at the level last drawn."""
        if self.side == "a":
            return self.comparison.node_rgb_a(self._level)
        return self.comparison.node_rgb_b(self._level)

    def partner_face(self, face: int, level: int, other) -> int | None:
        """A refined triangle of ``other`` (the other side's scene) in the partner of the patch
        that holds ``face`` at ``level``; None without a well-matched partner."""
        level = self.base.clamp(level)
        label = int(self.base.labels(level)[int(face)])
        partner = self.comparison.partner(self.side, label, level)
        if partner == 0:
            return None
        hit = np.flatnonzero(np.asarray(other.labels(level)) == partner)
        return int(hit[0]) if hit.size else None
