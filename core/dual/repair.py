"""Repair of a tree level's closed-ball violations that keeps the level's size.

A level of a Fiedler tree may violate the closed-ball property where the patches meet
awkwardly (two patches sharing two arcs around a handle, a patch that is an annulus or
pinched against the surface boundary). Each violation is a *cluster* of the patches taking
part in it (bad patches joined through dual edges). :func:`repair_antichain` tries, for every
cluster at once, replacing its patches by their children, by their grandchildren, or merging
them with their siblings into their parents; it keeps, per cluster, the option that removes
the violation with the fewest vertices added or lost (:data:`OPTIONS` order breaks ties), and
repeats on what is left. So a repaired level keeps close to ``2 ** level`` vertices, and where
refining is what removes a violation (coarse levels around handles) the size even stays exact
up to a few vertices.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fiedler.core.dual.complex import Topology
from fiedler.core.dual.extraction import antichain_topology, tree_halfedges
from fiedler.core.mesh.topology import components
from fiedler.core.tree.tree import FiedlerTree, level_of

__all__ = ["OPTIONS", "RepairOutcome", "violation_clusters", "coarsest_merged_ancestor", "unrepairable_leaves",
           "repair_antichain", "balance_antichain"]

#: The replacements tried for the patches of a violation, in the order that breaks ties.
OPTIONS = ("children", "merge", "grandchildren")


class RepairOutcome(NamedTuple):
    """What :func:`repair_antichain` found.

    Attributes
    ----------
    face_patch : (nf,) int64
        Node of every refined triangle in the last antichain tried.
    topology : Topology
        Its complex (``topology.report.ok`` iff the repair succeeded).
    rounds : int
        Rounds run.
    choices : dict
        How often each option of :data:`OPTIONS` was chosen for a cluster (plus ``"none"``
        for clusters no option removed in its round).
    """

    face_patch: np.ndarray
    topology: Topology
    rounds: int
    choices: dict


def _per_label(ids: np.ndarray, values: np.ndarray, n_nodes: int) -> np.ndarray:
    """``values`` ((p,) int64, one per node of ``ids``) as a table over every node, (n_nodes,) int64 (-1 elsewhere).

    Indexing it with a labelling of those nodes is ``values[np.searchsorted(ids, labels)]`` without the search.
    """
    out = np.full(int(n_nodes), -1, dtype=np.int64)
    out[ids] = values
    return out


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
    merged = np.asarray(merged, dtype=bool)
    if labels.size == 0:
        return labels.copy()
    # per node, not per label: a tree has far fewer nodes than an antichain has triangles
    nodes = np.arange(max(merged.size, int(labels.max()) + 1), dtype=np.int64)
    out = nodes.copy()
    lv = level_of(np.maximum(nodes, 1))
    marked = np.flatnonzero(merged)
    merged = np.append(merged, np.zeros(nodes.size - merged.size, dtype=bool))
    for j in np.unique(level_of(marked[marked >= 1]))[::-1]:  # deep to shallow: the coarsest hit is written last
        hit = lv > j
        anc = nodes[hit] >> (lv[hit] - j)
        take = merged[anc]
        out[np.flatnonzero(hit)[take]] = anc[take]
    return out[labels]


def violation_clusters(topo: Topology) -> np.ndarray:
    """Cluster of every patch taking part in a violation, -1 for the others, (p,) int64.

    Bad patches joined by a dual edge (or sharing a dual triangle) belong to one cluster;
    clusters are numbered 0, 1, ... in the order of their smallest patch.
    """
    p = topo.patch_ids.size
    bad = np.asarray(topo.bad_patches, dtype=bool)
    out = np.full(p, -1, dtype=np.int64)
    if not bad.any():
        return out
    f = np.asarray(topo.faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = e[bad[e[:, 0]] & bad[e[:, 1]]]
    comp = components(p, e[:, 0], e[:, 1])
    idx = np.flatnonzero(bad)
    _, out[idx] = np.unique(comp[idx], return_inverse=True)
    return out


def unrepairable_leaves(tree: FiedlerTree) -> np.ndarray:
    """The leaves whose triangles touch two or more boundary loops of the surface, (k,) int64 (sorted).

    Every antichain covers a leaf's triangles with one node, the leaf or an ancestor, and that
    node then meets both loops: it pinches against the boundary (two runs) or has a whole loop
    among its own boundary loops (not a disk). So where such a leaf exists no antichain of the
    tree has the closed-ball property and no repair can work. Computed once per tree
    (``tree._cache``), from the refined mesh's boundary half-edges only.
    """
    out = tree._cache.get("dual.unrepairable_leaves")
    if out is None:
        he = tree_halfedges(tree)
        bh = np.flatnonzero(he.is_boundary_half)
        out = np.zeros(0, dtype=np.int64)
        if bh.size:
            # loops sharing a vertex count as one here: that only misses leaves, never adds one
            loop = components(he.n_vertices, he.src[bh], he.dst[bh])[he.src[bh]]
            leaf = np.asarray(tree.labels, dtype=np.int64)[bh // 3]
            n_loops = int(loop.max()) + 1
            pairs = np.unique(leaf * n_loops + loop)
            leaves, count = np.unique(pairs // n_loops, return_counts=True)
            out = leaves[count > 1]
        out.setflags(write=False)
        tree._cache["dual.unrepairable_leaves"] = out
    return out


def _option_labels(tree: FiedlerTree, fp: np.ndarray, face_bad: np.ndarray, option: str) -> np.ndarray:
    """Per-triangle labels with ``option`` applied to every bad patch, (nf,) int64."""
    out = fp.copy()
    split = np.asarray(tree.node_split)
    if option == "merge":
        bad_nodes = np.unique(fp[face_bad])
        parents = bad_nodes >> 1
        parents = parents[parents >= 1]
        merged = np.zeros(tree.n_nodes, dtype=bool)
        merged[parents] = True
        return coarsest_merged_ancestor(fp, merged)
    steps = 1 if option == "children" else 2
    sel = face_bad & split[fp]
    leaf = np.asarray(tree.labels, dtype=np.int64)[sel]
    target = level_of(fp[sel]) + steps
    out[sel] = leaf >> np.maximum(level_of(leaf) - target, 0)
    return out


def _attribute(fp_old: np.ndarray, fp_new: np.ndarray, face_cluster: np.ndarray, new_ids: np.ndarray,
               n_clusters: int) -> tuple[np.ndarray, np.ndarray]:
    """Cluster of every new patch and the vertices each cluster gained (negative: lost).

    Returns
    -------
    new_cluster : (q,) int64
        The largest cluster id among the old bad patches a new patch overlaps (-1 for none).
    delta : (n_clusters,) int64
    """
    new_idx = _per_label(new_ids, np.arange(new_ids.size), int(new_ids[-1]) + 1 if new_ids.size else 1)[fp_new]
    new_cluster = np.full(new_ids.size, -1, dtype=np.int64)
    np.maximum.at(new_cluster, new_idx, face_cluster)
    face_new_cluster = new_cluster[new_idx]
    # old patches covered: the old patch of every triangle whose new patch belongs to a cluster
    hit = face_new_cluster >= 0
    old_keys = np.unique(fp_old[hit] * (n_clusters + 1) + face_new_cluster[hit])
    n_old = np.bincount(old_keys % (n_clusters + 1), minlength=n_clusters)[:n_clusters]
    n_new = np.bincount(new_cluster[new_cluster >= 0], minlength=n_clusters)[:n_clusters]
    return new_cluster, n_new - n_old


def repair_antichain(tree: FiedlerTree, face_patch: np.ndarray, topo: Topology, max_rounds: int = 8,
                     options: tuple = OPTIONS) -> RepairOutcome:
    """Remove the closed-ball violations of an antichain, per violation the cheapest way.

    Each round clusters the bad patches (:func:`violation_clusters`) and builds, for every
    option of ``options`` (``"children"``, ``"grandchildren"``, ``"merge"``), the antichain
    with that option applied to every bad patch; a cluster counts as removed by an option
    when none of the new patches overlapping it is bad. Every cluster takes the removing
    option with the smallest change of vertex count (ties in the order of ``options``); a
    cluster no option removes takes the option leaving the fewest bad patches overlapping
    it (ties: refining before merging, so a patch around a handle is cut further down
rather than merged towards the root). The chosen options are applied
    together (a merge covers anything finer below it) and the round repeats until no
    violation is left or ``max_rounds`` rounds have run.

    Parameters
    ----------
    tree : FiedlerTree
    face_patch : (nf,) int64
        The antichain to repair, per refined triangle.
    topo : Topology
        Its complex (:func:`~fiedler.core.dual.extraction.antichain_topology`).
    max_rounds : int
    options : tuple of str

    Returns
    -------
    RepairOutcome
    """
    fp = np.asarray(face_patch, dtype=np.int64)
    choices = {name: 0 for name in (*options, "none")}
    rounds = 0
    seen = set()
    for rounds in range(1, max(int(max_rounds), 1) + 1):
        cluster = violation_clusters(topo)
        n_c = int(cluster.max()) + 1
        if n_c == 0:
            rounds -= 1
            break
        face_cluster = _per_label(topo.patch_ids, cluster, tree.n_nodes)[fp]
        face_bad = face_cluster >= 0
        labels, removed, delta, left = [], [], [], []
        for name in options:
            lab = _option_labels(tree, fp, face_bad, name)
            t = antichain_topology(tree, lab, True)
            new_cluster, d = _attribute(fp, lab, face_cluster, t.patch_ids, n_c)
            still = np.bincount(new_cluster[t.bad_patches & (new_cluster >= 0)], minlength=n_c)[:n_c]
            unchanged = np.bincount(face_cluster[face_bad & (lab == fp)], minlength=n_c)[:n_c] > 0
            labels.append(lab)
            removed.append((still == 0) & ~unchanged)
            delta.append(d)
            left.append(np.where(unchanged, np.iinfo(np.int64).max // 4, still))
        removed, delta, left = np.array(removed), np.abs(np.array(delta)), np.array(left)
        big = np.iinfo(np.int64).max // 2
        cost = np.where(removed, delta, big)
        best = np.argmin(cost, axis=0)  # first minimum: the order of ``options``
        none = ~removed.any(axis=0)
        fallback_order = sorted(range(len(options)), key=lambda i: (options[i] == "merge", i))
        fallback = np.array(fallback_order)[np.argmin(left[fallback_order], axis=0)]
        best = np.where(none, fallback, best)
        for i, name in enumerate(options):
            choices[name] += int(np.count_nonzero((best == i) & ~none))
        choices["none"] += int(np.count_nonzero(none))
        # compose: refinements first, merges over them (coarsest wins)
        new = fp.copy()
        chosen = best[np.maximum(face_cluster, 0)]
        for i, name in enumerate(options):
            if name == "merge":
                continue
            sel = face_bad & (chosen == i)
            new[sel] = labels[i][sel]
        is_merge = [i for i, name in enumerate(options) if name == "merge"]
        if is_merge:
            sel = face_bad & (chosen == is_merge[0])
            nodes = np.unique(fp[sel]) >> 1
            merged = np.zeros(tree.n_nodes, dtype=bool)
            merged[nodes[nodes >= 1]] = True
            new = coarsest_merged_ancestor(new, merged)
        key = new.tobytes()
        if np.array_equal(new, fp) or key in seen:  # no progress, or back to an antichain already tried
            break
        seen.add(key)
        fp = new
        topo = antichain_topology(tree, fp, True)
        if topo.report.ok:
            break
    return RepairOutcome(fp, topo, rounds, choices)


def _split_labels(tree: FiedlerTree, fp: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Per-triangle labels with every node of ``nodes`` (split ones) replaced by its children."""
    mark = np.zeros(tree.n_nodes, dtype=bool)
    mark[nodes] = True
    sel = mark[fp]
    out = fp.copy()
    leaf = np.asarray(tree.labels, dtype=np.int64)[sel]
    out[sel] = leaf >> np.maximum(level_of(leaf) - (level_of(fp[sel]) + 1), 0)
    return out


def _merge_labels(fp: np.ndarray, parents: np.ndarray, n_nodes: int) -> np.ndarray:
    """Per-triangle labels with both children of every node of ``parents`` merged into it."""
    mark = np.zeros(n_nodes, dtype=bool)
    mark[parents] = True
    out = fp.copy()
    sel = mark[fp >> 1]
    out[sel] = fp[sel] >> 1
    return out


def balance_antichain(tree: FiedlerTree, face_patch: np.ndarray, topo: Topology, target: int,
                      max_batches: int = 64, max_checks: int = 24) -> tuple[np.ndarray, Topology, int]:
    """Bring a closed-ball antichain to ``target`` patches, splitting the largest or merging the smallest.

    With too few patches the largest split patches are replaced by their children; with too
    many, the sibling pairs of smallest total area are merged into their parents (so the
    patches stay close to the same area). Each batch changes as many patches as the
    count is off, rejects for good the changes whose new patches take part in a violation
    and retries the rest; where the violations come from changes together (no single culprit),
    it retries with the first half of the batch. The closed-ball property holds after every
    accepted batch.

    Parameters
    ----------
    tree : FiedlerTree
    face_patch : (nf,) int64
        A closed-ball antichain (``topo.report.ok``), per refined triangle.
    topo : Topology
        Its complex.
    target : int
    max_batches : int
    max_checks : int
        Closed-ball checks (complexes built) allowed in all: bounds the time.

    Returns
    -------
    face_patch : (nf,) int64
    topology : Topology
    changes : int
        Splits plus merges made.
    """
    fp = np.asarray(face_patch, dtype=np.int64)
    if not topo.report.ok:
        return fp, topo, 0
    split = np.asarray(tree.node_split)
    area = np.asarray(tree.node_area)
    failed = np.zeros(tree.n_nodes, dtype=bool)
    changes = checks = 0
    for _ in range(int(max_batches)):
        ids = topo.patch_ids
        diff = int(target) - int(ids.size)
        if diff == 0:
            break
        if diff > 0:
            cand = ids[split[ids] & ~failed[ids]]
            cand = cand[np.lexsort((cand, -area[cand]))][:diff]
        else:
            present = np.zeros(tree.n_nodes, dtype=bool)
            present[ids] = True
            left = ids[(ids % 2 == 0) & (ids > 1)]
            cand = left[present[np.minimum(left + 1, tree.n_nodes - 1)] & ((left + 1) < tree.n_nodes)] >> 1
            cand = cand[~failed[cand]]
            cand = cand[np.lexsort((cand, area[cand]))][:-diff]
        if cand.size == 0 or checks >= max_checks:
            break
        while cand.size and checks < max_checks:
            checks += 1
            new = _split_labels(tree, fp, cand) if diff > 0 else _merge_labels(fp, cand, tree.n_nodes)
            t = antichain_topology(tree, new, True)
            if t.report.ok:
                fp, topo = new, t
                changes += int(cand.size)
                break
            bad_new = t.patch_ids[t.bad_patches]
            hit = np.isin(cand, (bad_new >> 1) if diff > 0 else bad_new)
            if cand.size == 1:
                failed[cand] = True
                break
            if hit.any() and not hit.all():
                failed[cand[hit]] = True  # these make violations: never again
                cand = cand[~hit]
            else:  # the violations come from changes together: try the first half
                cand = cand[: cand.size // 2]
    return fp, topo, changes
