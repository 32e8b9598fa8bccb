"""Measurements of the paper's claims: mesh independence (3.2) and noise robustness (4.3).

Mesh independence. For two meshings A and B of one surface, every refined triangle of
A's tree gets the level-``j`` label of the closest refined triangle of B's tree (closest
point to its centroid, exact on B's triangles). Two agreements are reported, as the
fraction of A's area:

* ``direct``: A's label equals the transferred B label;
* ``matched``: each patch of A is paired with at most one patch of B (Hungarian method
  on the overlap-area matrix, maximising the matched area) and the overlap of the pairs
  is counted. It forgives siblings that swapped order between the meshings.

Besides, ``hierarchical`` pairs the two trees top-down, deciding at every matched node
whether B's two children are in A's order or swapped (whichever overlaps more); it is a
matching that respects the tree, between the two others. ``direct_outward`` is the
direct agreement after both trees were relabelled with a geometric child order
(:func:`outward_child_swaps`), a candidate canonical order for the builder.

Noise robustness. Distances between a mesh and the clean surface are measured from
dense samples of the mesh to the clean triangles (exact closest points), and back for
the Hausdorff distance.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix

from fiedler.core.mesh.arrays import unique_ints
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.operators import face_areas
from fiedler.core.tree.tree import FiedlerTree, ancestor_at, level_of

__all__ = [
    "closest_triangles",
    "transfer_faces",
    "direct_agreement",
    "matched_agreement",
    "hierarchical_agreement",
    "mesh_independence",
    "sample_surface",
    "surface_distance",
    "qem_simplify",
    "normal_roughness",
    "measure_mesh",
    "fiedler_level_mesh",
    "noise_robustness",
    "delaunay_flips",
    "second_meshing",
    "relax_on_surface",
    "axis_child_swaps",
    "outward_child_swaps",
    "reorder_labels",
]

MAX_MATCH_PATCHES = 5000  # a dense overlap matrix of 5000 x 5000 is 200 MB
REMESH_MODES = ("refine", "coarsen", "relax")


# ------------------------------------------------------------------ closest points
def _scene(vertices: np.ndarray, faces: np.ndarray):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)))
    return scene


def closest_triangles(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Closest point on a triangle mesh to every query point.

    Parameters
    ----------
    points : (n, 3) float64
    vertices : (nv, 3) float64
    faces : (nf, 3) int64

    Returns
    -------
    triangle : (n,) int64
        Index of the closest triangle.
    closest : (n, 3) float64
        The closest point (single precision accuracy).
    """
    import open3d as o3d

    if np.asarray(faces).shape[0] == 0:
        raise FiedlerError("cannot find closest points on a mesh without triangles")
    scene = _scene(vertices, faces)
    query = o3d.core.Tensor(np.ascontiguousarray(points, dtype=np.float32))
    answer = scene.compute_closest_points(query, nthreads=1)
    return answer["primitive_ids"].numpy().astype(np.int64), answer["points"].numpy().astype(np.float64)


def transfer_faces(tree_a: FiedlerTree, tree_b: FiedlerTree) -> np.ndarray:
    """For every refined triangle of A, the closest refined triangle of B (to its centroid).

    Returns
    -------
    (nf_a,) int64
    """
    centroids = np.asarray(tree_a.vertices)[np.asarray(tree_a.faces)].mean(axis=1)
    return closest_triangles(centroids, tree_b.vertices, tree_b.faces)[0]


# ------------------------------------------------------------------ agreements
def direct_agreement(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray) -> float:
    """Area fraction where the two labellings are equal."""
    area = np.asarray(area, dtype=np.float64)
    return float(area[np.asarray(labels_a) == np.asarray(labels_b)].sum() / area.sum())


def _overlap(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray):
    ua, ia = np.unique(labels_a, return_inverse=True)
    ub, ib = np.unique(labels_b, return_inverse=True)
    matrix = coo_matrix((area, (ia.ravel(), ib.ravel())), shape=(ua.size, ub.size)).tocsr()
    return ua, ub, matrix


def matched_agreement(labels_a: np.ndarray, labels_b: np.ndarray, area: np.ndarray) -> float:
    """Area fraction covered by one-to-one matched patch pairs (Hungarian on the overlaps).

    Parameters
    ----------
    labels_a, labels_b : (n,) int64
        Two labellings of the same triangles.
    area : (n,) float64
        Triangle areas.
    """
    area = np.asarray(area, dtype=np.float64)
    ua, ub, matrix = _overlap(labels_a, labels_b, area)
    if max(ua.size, ub.size) > MAX_MATCH_PATCHES:
        raise FiedlerError(f"too many patches ({max(ua.size, ub.size)}) for a one-to-one matching")
    dense = matrix.toarray()
    rows, cols = linear_sum_assignment(dense, maximize=True)
    return float(dense[rows, cols].sum() / area.sum())


def hierarchical_agreement(labels_a_leaf: np.ndarray, labels_b_leaf: np.ndarray, area: np.ndarray,
                           levels: int) -> np.ndarray:
    """Tree-respecting agreement at every level 0..``levels``.

    Parameters
    ----------
    labels_a_leaf : (n,) int64
        Leaf label of A on every triangle.
    labels_b_leaf : (n,) int64
        Leaf label of B transferred onto the same triangles.
    area : (n,) float64
    levels : int

    Returns
    -------
    (levels + 1,) float64
        At level ``j``, the area fraction where A's label equals B's label after B's
        children were swapped wherever that overlaps A better (decided top-down).
    """
    area = np.asarray(area, dtype=np.float64)
    total = area.sum()
    la = np.asarray(labels_a_leaf, dtype=np.int64)
    lb = np.asarray(labels_b_leaf, dtype=np.int64)
    depth_b = level_of(lb)
    translated = np.ones_like(lb)  # B's label at the current level, written in A's numbering
    out = np.zeros(levels + 1)
    out[0] = 1.0
    a_level = np.asarray(la, dtype=np.int64)
    for level in range(1, levels + 1):
        a_j = a_level >> np.maximum(level_of(a_level) - level, 0)
        deeper = depth_b >= level
        bit = (lb >> np.maximum(depth_b - level, 0)) & 1
        b_parent = lb >> np.maximum(depth_b - level + 1, 0)
        straight = 2 * translated + bit
        swapped = 2 * translated + (1 - bit)
        # Per B parent: area agreeing with A when kept straight, and when swapped.
        key = np.where(deeper, b_parent, 0)
        n = int(key.max()) + 1 if key.size else 1
        keep = np.bincount(key, weights=area * (deeper & (a_j == straight)), minlength=n)
        swap = np.bincount(key, weights=area * (deeper & (a_j == swapped)), minlength=n)
        choose_swap = swap > keep
        translated = np.where(deeper, np.where(choose_swap[key], swapped, straight), translated)
        out[level] = area[a_j == translated].sum() / total
    return out


def mesh_independence(tree_a: FiedlerTree, tree_b: FiedlerTree, levels: list[int] | None = None) -> list[dict]:
    """Agreement of two trees of one surface, level by level, in both directions.

    Parameters
    ----------
    tree_a, tree_b : FiedlerTree
        Trees of two meshings of the same surface (same coordinates).
    levels : list of int, optional
        Levels to compare; default ``1 .. min(depth_a, depth_b)``.

    Returns
    -------
    list of dict
        One dict per level: ``level``, ``patches_a``, ``patches_b``, and for each of
        ``direct``, ``matched``, ``hierarchical``, ``direct_outward`` the mean of the two
        directions (A's area with B's labels carried over, and the reverse), plus
        ``*_ab`` and ``*_ba``. ``matched`` is None at levels with more than
        ``MAX_MATCH_PATCHES`` patches.
    """
    depth = min(tree_a.depth, tree_b.depth)
    levels = list(range(1, depth + 1)) if levels is None else [int(j) for j in levels]
    outward = {id(t): reorder_labels(t.labels, outward_child_swaps(t)) for t in (tree_a, tree_b)}
    sides = []
    for x, y in ((tree_a, tree_b), (tree_b, tree_a)):
        nearest = transfer_faces(x, y)
        area = x.face_areas()
        hier = hierarchical_agreement(x.labels, np.asarray(y.labels)[nearest], area, max(levels + [0]))
        sides.append((x, y, nearest, area, hier))

    rows = []
    for level in levels:
        row = {"level": level, "patches_a": int(tree_a.patches_at(level).size),
               "patches_b": int(tree_b.patches_at(level).size)}
        for tag, (x, y, nearest, area, hier) in zip(("ab", "ba"), sides):
            own = x.labels_at(level)
            other = y.labels_at(level)[nearest]
            row[f"direct_{tag}"] = direct_agreement(own, other, area)
            try:
                row[f"matched_{tag}"] = matched_agreement(own, other, area)
            except FiedlerError:
                row[f"matched_{tag}"] = None  # too many patches for a dense assignment
            row[f"hierarchical_{tag}"] = float(hier[level])
            row[f"direct_outward_{tag}"] = direct_agreement(
                ancestor_at(outward[id(x)], level), ancestor_at(outward[id(y)], level)[nearest], area)
        for name in ("direct", "matched", "hierarchical", "direct_outward"):
            pair = (row[f"{name}_ab"], row[f"{name}_ba"])
            row[name] = None if None in pair else 0.5 * (pair[0] + pair[1])
        rows.append(row)
    return rows


# ------------------------------------------------------------------ distances
def sample_surface(vertices: np.ndarray, faces: np.ndarray, n_samples: int, seed: int = 0) -> np.ndarray:
    """The vertices plus ``n_samples`` points uniform by area on the triangles.

    Returns
    -------
    (nv + n_samples, 3) float64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    area = face_areas(v, f)
    if n_samples <= 0 or area.sum() <= 0:
        return v.copy()
    tri = rng.choice(f.shape[0], size=n_samples, p=area / area.sum())
    r1, r2 = rng.random(n_samples), rng.random(n_samples)
    flip = r1 + r2 > 1
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    p = v[f[tri, 0]] + r1[:, None] * (v[f[tri, 1]] - v[f[tri, 0]]) + r2[:, None] * (v[f[tri, 2]] - v[f[tri, 0]])
    return np.concatenate([v, p])


def surface_distance(vertices: np.ndarray, faces: np.ndarray, clean_vertices: np.ndarray, clean_faces: np.ndarray,
                     n_samples: int = 200_000, seed: int = 0) -> dict:
    """Distance between a mesh and a reference (clean) surface.

    Returns
    -------
    dict
        ``mean``, ``rms`` and ``max`` of the distance from samples of the mesh to the
        clean surface; ``max_back`` from samples of the clean surface to the mesh;
        ``hausdorff`` = max of both; ``diagonal`` of the clean bounding box (all lengths
        in the mesh's units).
    """
    samples = sample_surface(vertices, faces, n_samples, seed)
    closest = closest_triangles(samples, clean_vertices, clean_faces)[1]
    d = np.linalg.norm(samples - closest, axis=1)
    back = sample_surface(clean_vertices, clean_faces, n_samples, seed + 1)
    d_back = np.linalg.norm(back - closest_triangles(back, vertices, faces)[1], axis=1)
    cv = np.asarray(clean_vertices, dtype=np.float64)
    return {"mean": float(d.mean()), "rms": float(np.sqrt(np.mean(d ** 2))), "max": float(d.max()),
            "max_back": float(d_back.max()), "hausdorff": float(max(d.max(), d_back.max())),
            "diagonal": float(np.linalg.norm(cv.max(axis=0) - cv.min(axis=0)))}


def qem_simplify(vertices: np.ndarray, faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Open3D's quadric-error decimation to about ``n_vertices`` vertices.

    The triangle target keeps the input's triangles-per-vertex ratio; one correction
    step brings the vertex count closer.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    import open3d as o3d

    v = np.array(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    ratio = f.shape[0] / max(v.shape[0], 1)
    target = int(round(ratio * n_vertices))
    out = None
    for _ in range(3):
        out = mesh.simplify_quadric_decimation(target_number_of_triangles=max(target, 4))
        out.remove_unreferenced_vertices()
        got = len(out.vertices)
        if got == 0 or abs(got - n_vertices) <= 0.005 * n_vertices:
            break
        target = int(round(target * n_vertices / got))
    return np.asarray(out.vertices, dtype=np.float64), np.asarray(out.triangles, dtype=np.int64)


def normal_roughness(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean angle between the normals of triangles sharing an edge, in degrees.

    A smooth mesh of a smooth surface has a small value that grows slowly as the mesh
    gets coarser; noise left in a mesh raises it at any resolution.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(f.shape[0]), 3)
    key = edges[:, 0] * np.int64(v.shape[0]) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    key, owner = key[order], owner[order]
    pair = np.flatnonzero(key[1:] == key[:-1])
    if pair.size == 0:
        return 0.0
    cos = np.einsum("ij,ij->i", n[owner[pair]], n[owner[pair + 1]])
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


def measure_mesh(vertices: np.ndarray, faces: np.ndarray, clean_vertices: np.ndarray, clean_faces: np.ndarray,
                 n_samples: int = 200_000, seed: int = 0) -> dict:
    """Size, quality, roughness and distance to a clean surface of one mesh.

    Returns
    -------
    dict
        ``vertices``, ``faces``, ``quality`` (:func:`fiedler.core.mesh.quality.mesh_quality`),
        ``roughness`` (:func:`normal_roughness`, degrees) and ``distance``
        (:func:`surface_distance` to the clean surface).
    """
    from fiedler.core.mesh.quality import mesh_quality

    return {"vertices": int(np.asarray(vertices).shape[0]), "faces": int(np.asarray(faces).shape[0]),
            "quality": mesh_quality(vertices, faces), "roughness": normal_roughness(vertices, faces),
            "distance": surface_distance(vertices, faces, clean_vertices, clean_faces, n_samples, seed)}


def fiedler_level_mesh(tree: FiedlerTree, level: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of the uniform dual mesh of ``tree`` at ``level``."""
    from fiedler.core.dual.complex import level_mesh

    dual = level_mesh(tree, level)
    return dual.vertices, dual.faces


def noise_robustness(clean_vertices: np.ndarray, clean_faces: np.ndarray, noisy_tree: FiedlerTree, level: int,
                     n_samples: int = 200_000, seed: int = 0) -> dict:
    """The level-``level`` Fiedler mesh of a noisy input beside Open3D QEM of the same input.

    Parameters
    ----------
    clean_vertices, clean_faces
        The clean surface.
    noisy_tree : FiedlerTree
        Tree of the noisy mesh (its input vertices are the noisy ones).
    level : int

    Returns
    -------
    dict
        ``fiedler`` (centroid embedding), ``fiedler_lifted`` (the same mesh with its
        vertices lifted onto a quadratic fitted to each patch,
        :func:`fiedler.core.dual.embedding.lift_to_surface`) and ``qem`` (QEM to the Fiedler
        mesh's vertex count), each a :func:`measure_mesh` dict; ``noisy`` the same for
        the noisy input itself; ``level``.
    """
    fv, ff = fiedler_level_mesh(noisy_tree, level)
    from fiedler.core.dual.embedding import lift_to_surface

    lv = lift_to_surface(noisy_tree.vertices, noisy_tree.faces, noisy_tree.labels_at(level), fv)
    qv, qf = qem_simplify(noisy_tree.input_vertices, noisy_tree.input_faces, fv.shape[0])
    out = {"level": int(level)}
    for name, (v, f) in (("fiedler", (fv, ff)), ("fiedler_lifted", (lv, ff)), ("qem", (qv, qf)),
                         ("noisy", (noisy_tree.input_vertices, noisy_tree.input_faces))):
        out[name] = measure_mesh(v, f, clean_vertices, clean_faces, n_samples, seed)
    return out


# ------------------------------------------------------------------ a second meshing
def _halfedges(faces: np.ndarray, nv: int):
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    c = faces[:, [2, 0, 1]].ravel()
    face = np.repeat(np.arange(faces.shape[0]), 3)
    return a, b, c, face, a * nv + b


def _angle(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Angle at ``p`` of the triangles ``(p, q, r)``."""
    u, w = q - p, r - p
    return np.arctan2(np.linalg.norm(np.cross(u, w), axis=1), np.einsum("ij,ij->i", u, w))


def delaunay_flips(vertices: np.ndarray, faces: np.ndarray, seed: int = 0, tolerance: float = 0.05,
                   max_rounds: int = 50) -> tuple[np.ndarray, int]:
    """Random Delaunay-improving edge flips that keep the surface where it is.

    An interior edge ``ab`` between ``(a, b, c1)`` and ``(b, a, c2)`` is flipped to
    ``c1 c2`` when its opposite angles sum to more than pi, the lines ``ab`` and ``c1c2``
    are closer than ``tolerance`` times the mean edge length (the quad is nearly flat,
    so the surface barely moves), both new triangles face the old normals and the edge
    ``c1 c2`` does not exist yet. Each round flips a random independent set of such edges
    (no triangle in two flips; seeded).

    Returns
    -------
    faces : (m, 3) int64
        Same count as the input, oriented the same way.
    n_flips : int
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    nv = v.shape[0]
    rng = np.random.default_rng(seed)
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    h = float(np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1).mean())
    total = 0
    for _ in range(max_rounds):
        a, b, c, face, key = _halfedges(f, nv)
        order = np.argsort(key)
        sorted_key = key[order]
        twin_key = b * nv + a
        pos = np.searchsorted(sorted_key, twin_key)
        pos = np.minimum(pos, sorted_key.size - 1)
        has_twin = sorted_key[pos] == twin_key
        # Each edge once (a < b), manifold edges only (one half-edge each way).
        first = np.searchsorted(sorted_key, key)
        counts = np.bincount(first, minlength=key.size)
        single = (counts[first] == 1) & (counts[pos] == 1)
        cand = np.flatnonzero(has_twin & (a < b) & single)
        if cand.size == 0:
            break
        twin = order[pos[cand]]
        ea, eb, c1, c2 = a[cand], b[cand], c[cand], c[twin]
        t1, t2 = face[cand], face[twin]
        ok = c1 != c2
        pa, pb, p1, p2 = v[ea], v[eb], v[c1], v[c2]
        ok &= _angle(p1, pa, pb) + _angle(p2, pb, pa) > np.pi + 1e-9
        cross = np.cross(pb - pa, p2 - p1)
        cn = np.linalg.norm(cross, axis=1)
        gap = np.abs(np.einsum("ij,ij->i", cross, p1 - pa)) / np.where(cn > 0, cn, 1.0)
        ok &= (cn > 0) & (gap < tolerance * h)
        n_old = np.cross(pb - pa, p1 - pa) + np.cross(pa - pb, p2 - pb)
        n_new1 = np.cross(pa - p1, p2 - p1)
        n_new2 = np.cross(pb - p2, p1 - p2)
        ok &= (np.einsum("ij,ij->i", n_new1, n_old) > 0) & (np.einsum("ij,ij->i", n_new2, n_old) > 0)
        new_key = np.minimum(c1, c2) * nv + np.maximum(c1, c2)
        undirected = unique_ints(np.minimum(a, b) * nv + np.maximum(a, b))
        ok &= ~np.isin(new_key, undirected)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            break
        priority = rng.random(idx.size)
        best = np.full(f.shape[0], -1.0)
        np.maximum.at(best, t1[idx], priority)
        np.maximum.at(best, t2[idx], priority)
        chosen = idx[(best[t1[idx]] == priority) & (best[t2[idx]] == priority)]
        _, first = np.unique(new_key[chosen], return_index=True)
        chosen = chosen[np.sort(first)]
        f[t1[chosen]] = np.stack([c1[chosen], ea[chosen], c2[chosen]], axis=1)
        f[t2[chosen]] = np.stack([c2[chosen], eb[chosen], c1[chosen]], axis=1)
        total += int(chosen.size)
    return f, total


def second_meshing(vertices: np.ndarray, faces: np.ndarray, mode: str = "refine", seed: int = 0,
                   fraction: float = 0.5, tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A different meshing of the same surface, for the mesh-independence benchmark.

    ``mode="refine"`` (about double the vertices): a random (seeded) ``fraction`` of the
    triangles gets a new vertex at its centroid (split in three), then
    :func:`delaunay_flips` reconnects the mesh. Every new vertex lies exactly on the
    input surface and flips only act on nearly flat quads, so the surface is the same to
    within ``tolerance`` mean edge lengths while the connectivity and the sampling differ
    everywhere (irregular vertex density, other edges).

    ``mode="coarsen"`` (about half the vertices): Open3D's quadric decimation to half
    the vertex count, then the same flips. The vertices move off the input surface by a
    small fraction of an edge (QEM places them on the local planes).

    ``mode="relax"`` (about half the vertices): "coarsen", then
    :func:`relax_on_surface`: no vertex stays where an input vertex was, the sampling is
    even, and every vertex lies on the input surface. The hardest of the three, closest
    to an independent isotropic remesh.

    Both "refine" and "coarsen" keep most vertices at (or next to) input vertices, so
    they test the independence from the connectivity more than from the sampling.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    rng = np.random.default_rng(seed)
    if mode == "refine":
        pick = rng.random(f.shape[0]) < float(fraction)
        chosen = f[pick]
        centre = np.arange(v.shape[0], v.shape[0] + chosen.shape[0])
        new_v = np.concatenate([v, v[chosen].mean(axis=1)])
        a, b, c = chosen[:, 0], chosen[:, 1], chosen[:, 2]
        new_f = np.concatenate([f[~pick], np.stack([a, b, centre], 1), np.stack([b, c, centre], 1),
                                np.stack([c, a, centre], 1)])
    elif mode in ("coarsen", "relax"):
        new_v, new_f = qem_simplify(v, f, max(v.shape[0] // 2, 4))
    else:
        raise FiedlerError(f"unknown remeshing mode {mode!r}; choose one of {', '.join(REMESH_MODES)}")
    new_f, _ = delaunay_flips(new_v, new_f, seed=seed, tolerance=tolerance)
    if mode == "relax":
        new_v, new_f = relax_on_surface(new_v, new_f, v, f, seed=seed, tolerance=tolerance)
    return new_v, new_f


def relax_on_surface(vertices: np.ndarray, faces: np.ndarray, surface_vertices: np.ndarray,
                     surface_faces: np.ndarray, iterations: int = 8, step: float = 0.6, seed: int = 0,
                     tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Tangential smoothing of a mesh kept on a reference surface, with Delaunay flips.

    Each iteration moves every interior vertex ``step`` of the way to the mean of its
    neighbours, tangentially (the normal part of the move is dropped), projects it back
    to the closest point of the reference surface, then flips edges
    (:func:`delaunay_flips`). Boundary vertices stay. The vertices end at new places on
    the surface, spread evenly: a simple isotropic remesh.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    from scipy.sparse import csr_matrix

    from fiedler.core.analysis.noise import vertex_normals

    v = np.array(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.int64)
    n = v.shape[0]
    for it in range(int(iterations)):
        edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        directed, count = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
        boundary = np.zeros(n, dtype=bool)
        boundary[directed[count == 1].ravel()] = True
        pairs = np.concatenate([directed, directed[:, ::-1]])
        adjacency = csr_matrix((np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        degree = np.asarray(adjacency.sum(axis=1)).ravel()
        mean = (adjacency @ v) / np.maximum(degree, 1)[:, None]
        normal = vertex_normals(v, f)
        move = mean - v
        move -= np.einsum("ij,ij->i", move, normal)[:, None] * normal
        move[boundary | (degree == 0)] = 0.0
        v = closest_triangles(v + step * move, surface_vertices, surface_faces)[1]
        f, _ = delaunay_flips(v, f, seed=seed + it + 1, tolerance=tolerance)
    return v, f


# ------------------------------------------------------------------ a canonical child order
def axis_child_swaps(tree: FiedlerTree) -> np.ndarray:
    """Which split nodes to swap so that children come in a geometric, mesh-independent order.

    The first child of a node is the one whose centre of mass lies further along the
    node's largest principal axis (area-weighted covariance of its triangle centroids,
    signed so that its largest component is positive). Unlike "larger area first",
    this does not flip when the two children have nearly equal areas, which Fiedler
    cuts make common.

    Returns
    -------
    (n_nodes,) bool
        True where the children ``2k`` and ``2k+1`` should trade labels.
    """
    from fiedler.core.analysis.wavelets import patch_structure

    s = patch_structure(tree)
    v = np.asarray(tree.vertices, dtype=np.float64)
    f = np.asarray(tree.faces, dtype=np.int64)
    area = tree.face_areas()
    c = v[f].mean(axis=1)
    labels = np.asarray(tree.labels, dtype=np.int64)
    first = np.stack([np.bincount(labels, weights=area * c[:, i], minlength=s.n_nodes) for i in range(3)], axis=1)
    rows, cols = np.triu_indices(3)
    second = np.stack([np.bincount(labels, weights=area * c[:, i] * c[:, j], minlength=s.n_nodes)
                       for i, j in zip(rows, cols)], axis=1)
    for level in range(s.depth - 1, -1, -1):
        lo, hi = 1 << level, min(1 << (level + 1), s.n_nodes)
        nodes = lo + np.flatnonzero(s.split[lo:hi])
        for child in (2 * nodes, 2 * nodes + 1):
            inside = child < s.n_nodes
            first[nodes[inside]] += first[child[inside]]
            second[nodes[inside]] += second[child[inside]]
    swap = np.zeros(s.n_nodes, dtype=bool)
    nodes = np.flatnonzero(s.split)
    nodes = nodes[2 * nodes + 1 < s.n_nodes]
    if nodes.size == 0:
        return swap
    a = s.area[nodes][:, None]
    mean = first[nodes] / a
    cov = np.zeros((nodes.size, 3, 3))
    cov[:, rows, cols] = second[nodes] / a
    cov[:, cols, rows] = second[nodes] / a
    cov -= mean[:, :, None] * mean[:, None, :]
    axis = np.linalg.eigh(cov)[1][:, :, -1]
    sign = np.sign(axis[np.arange(nodes.size), np.argmax(np.abs(axis), axis=1)])
    axis *= np.where(sign == 0, 1.0, sign)[:, None]

    def along(child: np.ndarray) -> np.ndarray:
        ca = s.area[child]
        centre = first[child] / np.where(ca > 0, ca, 1.0)[:, None]
        return np.where(ca > 0, np.einsum("ij,ij->i", centre - mean, axis), -np.inf)

    swap[nodes] = along(2 * nodes + 1) > along(2 * nodes)
    return swap


def reorder_labels(labels: np.ndarray, swap: np.ndarray) -> np.ndarray:
    """Leaf labels after trading the children of every node where ``swap`` is True.

    Parameters
    ----------
    labels : (nf,) int64
        Leaf label of every triangle.
    swap : (n_nodes,) bool

    Returns
    -------
    (nf,) int64
        Labels of the same tree with the new child order (same levels).
    """
    labels = np.asarray(labels, dtype=np.int64)
    depth = level_of(labels)
    out = np.ones_like(labels)
    for level in range(1, int(depth.max()) + 1 if labels.size else 1):
        deeper = depth >= level
        old_parent = labels >> np.maximum(depth - level + 1, 0)
        bit = (labels >> np.maximum(depth - level, 0)) & 1
        flip = swap[np.where(deeper, old_parent, 0)]
        out = np.where(deeper, 2 * out + (bit ^ flip), out)
    return out


def outward_child_swaps(tree: FiedlerTree) -> np.ndarray:
    """Child order by distance from the sibling: the first child is the outer one.

    For a node ``k`` with sibling ``s``, the first child of ``k`` is the one whose centre
    of mass is further from the centre of mass of ``s``; the root's children follow
    :func:`axis_child_swaps`. Both children of a Fiedler cut usually lie at clearly
    different distances from the neighbouring patch, so the order rarely depends on the
    meshing (measured in ``benchmarks/bench_analysis.py``).

    Returns
    -------
    (n_nodes,) bool
        True where the children ``2k`` and ``2k+1`` should trade labels.
    """
    from fiedler.core.analysis.wavelets import patch_structure, position_analysis

    s = patch_structure(tree)
    swap = axis_child_swaps(tree)
    centre = position_analysis(tree, s).scaling
    nodes = np.flatnonzero(s.split)
    nodes = nodes[(nodes > 1) & (2 * nodes + 1 < s.n_nodes)]
    sibling = nodes ^ 1
    usable = s.exists[sibling]
    nodes, sibling = nodes[usable], sibling[usable]
    d_first = np.linalg.norm(centre[2 * nodes] - centre[sibling], axis=1)
    d_second = np.linalg.norm(centre[2 * nodes + 1] - centre[sibling], axis=1)
    swap[nodes] = np.nan_to_num(d_second, nan=-np.inf) > np.nan_to_num(d_first, nan=-np.inf)
    return swap
