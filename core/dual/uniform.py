"""Uniform meshes of a tree level, with sporadic closed-ball violations repaired by merging.

:func:`uniform_mesh` is the level mesh as ``fiedler remesh`` makes it: where a level has a few
sporadic violations deep in the tree (e.g. two patches sharing two arcs, a patch that is
not a disk), each patch taking part in one is merged with its sibling into their parent
(again further up while the merged patch still takes part in one), so the dual of that
nearly uniform antichain is a manifold with the input's Euler characteristic; the number of
patches replaced and of vertices lost is reported (:class:`UniformRepair`). Where merging
cannot help (coarse levels of a surface of higher genus) the plain level is kept, its
violations counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from fiedler.core.dual.cleanup import clean_dual
from fiedler.core.dual.complex import ClosedBallReport
from fiedler.core.dual.extraction import antichain_topology, level_topology, tree_mesh
from fiedler.core.dual.result import MeshResult
from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, level_of

__all__ = ["UniformRepair", "coarsest_merged_ancestor", "uniform_mesh"]


@dataclass(frozen=True, eq=False)
class UniformRepair:
    """How :func:`uniform_mesh` made a level's mesh: its :attr:`MeshResult.details`.

    Attributes
    ----------
    level : int
    level_report : ClosedBallReport
        The plain level's closed-ball report (before any repair).
    level_patches : int
        Patches of the plain level.
    repaired : bool
        Whether the mesh is the dual of a repaired (nearly uniform) antichain.
    replaced : int
        Patches of the level replaced by a coarser node (0 unless ``repaired``).
    merges : int
        Patches fewer than the level has: ``level_patches - len(result.patch_ids)``.
    merged_nodes : (m,) int64
        The coarser nodes of the repaired antichain that replace level patches (sorted).
    bad_patches : int
        Level patches that take part in a violation (``level_report`` is not ok iff > 0).
    rounds : int
        Repair rounds run (one per coarser step; 0 without a repair).
    failed : bool
        A repair was tried but the antichain still had violations after ``max_rounds``:
        the mesh is then the plain level's, with its violations counted.
    clean_stats : dict | None
        :func:`~fiedler.core.dual.cleanup.clean_dual`'s statistics when the clean-up ran.
    """

    level: int
    level_report: ClosedBallReport
    level_patches: int
    repaired: bool = False
    replaced: int = 0
    merges: int = 0
    merged_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    bad_patches: int = 0
    rounds: int = 0
    failed: bool = False
    clean_stats: dict | None = None

    def summary(self) -> str:
        """One line describing the repair ("" when the level needed none)."""
        if self.repaired:
            return (f"repaired: {self.replaced} patches merged into their parents ({self.merges} vertices fewer) "
                    f"to keep the closed-ball property")
        if self.failed:
            return (f"not repaired: merging the {self.bad_patches} violating patches into their parents did not "
                    f"remove the violations; level {self.level} is left as it is")
        return ""

    def as_dict(self) -> dict:
        """Plain dict for JSON reports."""
        return {"level": self.level, "repaired": self.repaired, "replaced_patches": self.replaced,
                "merges": self.merges, "merged_nodes": [int(k) for k in self.merged_nodes],
                "level_patches": self.level_patches, "level_bad_patches": self.bad_patches,
                "level_violations": self.level_report.violations, "rounds": self.rounds, "failed": self.failed,
                "level_closed_ball": self.level_report.as_dict()}


def coarsest_merged_ancestor(labels: np.ndarray, merged: np.ndarray) -> np.ndarray:
    """Replace every label by its coarsest ancestor marked in ``merged`` (itself if none is).

    Parameters
    ----------
    labels : (n,) int64
        Heap labels.
    merged : (n_nodes,) bool
        Nodes whose whole subtree becomes one patch.

    Returns
    -------
    (n,) int64
    """
    labels = np.asarray(labels, dtype=np.int64)
    out = labels.copy()
    if labels.size == 0:
        return out
    lv = level_of(labels)
    for j in range(int(lv.max()) - 1, -1, -1):  # deep to shallow: the coarsest hit is written last
        anc = ancestor_at(labels, j)
        hit = (lv > j) & merged[anc]
        out[hit] = anc[hit]
    return out


def uniform_mesh(tree: FiedlerTree, level: int, repair: bool = True, clean: bool = True, alpha: float = 0.0,
                 max_rounds: int = 6) -> MeshResult:
    """Dual mesh of a level, with its sporadic closed-ball violations repaired by merging.

    The plain level mesh (:func:`~fiedler.core.dual.extraction.level_mesh`) is kept when the closed-ball property holds.
    Otherwise every patch taking part in a violation (:attr:`~fiedler.core.dual.complex.DualMesh.bad_patches`) is
    replaced, with its sibling (the sibling's whole subtree when it is split further), by
    their parent, the dual of that nearly uniform antichain is built
    (:func:`~fiedler.core.dual.extraction.antichain_mesh`'s machinery) and checked again; patches of the new antichain that
    still take part in a violation are merged into their own parents in turn, up to
    ``max_rounds`` rounds. If that reaches an antichain without violations, its dual is a
    manifold with the input's Euler characteristic and ``merges`` vertices fewer than the
    level; if not (e.g. coarse levels of a surface of higher genus, where no nearby
    antichain has the property), the plain level mesh is returned with its violations
    counted and ``failed`` set. The clean-up (:func:`~fiedler.core.dual.cleanup.clean_dual`) runs only on a mesh without
    violations.

    Parameters
    ----------
    tree : FiedlerTree
    level : int
    repair : bool
        False gives the plain level mesh, violations and all.
    clean : bool
        Apply :func:`~fiedler.core.dual.cleanup.clean_dual` to a mesh without violations.
    alpha : float
        Dual vertex positions, 0 (centroids) .. 1 (quadric points).
    max_rounds : int
        Merge rounds tried (each goes at most one level coarser).

    Returns
    -------
    MeshResult
        ``kind="uniform"``, ``target = 2 ** level``; ``details`` is the :class:`UniformRepair`.
    """
    level = int(level)
    plain = level_topology(tree, level, True)
    level_ids = plain.patch_ids
    mesh = tree_mesh(tree, plain, alpha)
    result = dict(level=level, level_report=plain.report, level_patches=int(level_ids.size),
                  bad_patches=int(np.count_nonzero(plain.bad_patches)))
    if not plain.report.ok and repair:
        merged = np.zeros(tree.n_nodes, dtype=bool)
        split = np.asarray(tree.node_split)
        face_index = np.searchsorted(level_ids, tree.labels_at(level))
        culprits = level_ids[plain.bad_patches]
        repaired = None
        rounds = 0
        for rounds in range(1, max(int(max_rounds), 1) + 1):
            parents = unique_ints(culprits >> 1)
            parents = parents[(parents >= 1) & ~merged[parents]]
            parents = parents[split[parents]]
            if parents.size == 0:
                break
            merged[parents] = True
            mapped = coarsest_merged_ancestor(level_ids, merged)
            topo = antichain_topology(tree, mapped[face_index], True)
            if topo.report.ok:
                repaired = (mapped, tree_mesh(tree, topo, alpha))
                break
            culprits = topo.patch_ids[topo.bad_patches]
        if repaired is not None:
            mapped, mesh = repaired
            changed = mapped != level_ids
            result.update(repaired=True, replaced=int(np.count_nonzero(changed)),
                          merges=int(level_ids.size - mesh.patch_ids.size),
                          merged_nodes=unique_ints(mapped[changed]), rounds=rounds)
        else:
            result.update(failed=True, rounds=rounds)
    stats = None
    if clean and mesh.report.ok:
        mesh, stats = clean_dual(tree, mesh)
    return MeshResult.from_dual(mesh, kind="uniform", target=2 ** level,
                                details=UniformRepair(clean_stats=stats, **result))
