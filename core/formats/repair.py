"""Validation and safe repairs of a triangle mesh as read from a file.

:func:`validate` refuses what cannot be a surface (no faces, non-finite
coordinates, indices out of range). :func:`repair` then applies the safe
repairs in this order, each reported as a one-line message:

1. merge vertices with exactly equal coordinates (``-0.0`` equals ``0.0``);
2. drop faces with a repeated vertex index and faces of exactly zero area
   (the cross product of two edges is exactly zero: collinear corners);
3. drop duplicated faces (the same three vertices, in any order), keeping the first;
4. drop vertices no face refers to;
5. refuse non-manifold edges (shared by more than two triangles);
6. split non-manifold vertices: a vertex whose triangles form several fans gets
   one copy per fan (the first fan keeps the vertex, copies are appended);
7. orient every face-connected component consistently (refusing a
   non-orientable one), flipping the minority of its faces.

Vertex order and face order of the input are kept, apart from what is
dropped (and the appended vertex copies of step 6).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from fiedler.core.errors import MeshError
from fiedler.core.mesh.geometry import face_cross
from fiedler.core.mesh.topology import components, edge_keys

__all__ = ["RepairResult", "validate", "repair", "edge_topology", "unique_rows"]


@dataclass
class RepairResult:
    """A repaired mesh and what was done to it.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Consistently oriented triangles of a manifold surface (with boundary).
    face_index : (m,) int64
        Index of each output face in the input ``faces``.
    repairs : list[str]
        One line per repair done, then info lines (components, boundary loops).
    n_components : int
        Face-connected components.
    n_boundary_loops : int
        Closed loops of boundary edges.
    n_flipped : int
        Faces whose orientation was reversed.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_index: np.ndarray
    repairs: list[str] = field(default_factory=list)
    n_components: int = 0
    n_boundary_loops: int = 0
    n_flipped: int = 0


def _plural(n: int, word: str, plural: str | None = None) -> str:
    return f"{n} {word if n == 1 else (plural or word + 's')}"


#: Smallest extent (largest side of the bounding box of the triangles' vertices) accepted. The
#: tree is built at unit size, but areas, eigenvalues and quadrics are kept in the file's units:
#: squares of 1e-100 are still ordinary numbers, cubes and eigenvalues (about 1/area) not far below.
MIN_EXTENT = 1e-100


def validate(vertices: np.ndarray, faces: np.ndarray, path: str, index_base: int = 0,
             face_source: np.ndarray | None = None, n_polygons: int | None = None) -> None:
    """Refuse a mesh that has no faces, non-finite coordinates or out-of-range indices.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    path : str
        File named in the error messages.
    index_base : int
        1 when the file counts vertices from 1 (OBJ), else 0: messages quote indices as in the file.
    face_source : (m,) int64, optional
        File face of each triangle, for messages (default: the triangle itself).
    n_polygons : int, optional
        Number of faces in the file.

    Raises
    ------
    MeshError
    """
    n = len(vertices)
    if len(faces) == 0:
        what = f"{_plural(n, 'vertex', 'vertices')} but no faces" if n else "no vertices and no faces"
        raise MeshError(path, f"no faces: the file has {what} (a point cloud is not a surface)")
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        coords = ", ".join(repr(float(x)) for x in vertices[bad[0]])
        kind = "NaN" if np.isnan(vertices[bad[0]]).any() else "infinite"
        more = f" ({len(bad) - 1} more vertices are not finite either)" if len(bad) > 1 else ""
        raise MeshError(path, f"vertex {bad[0] + 1} (counting from 1) of {n} has a {kind} coordinate "
                              f"({coords}){more}")
    out = (faces < 0) | (faces >= n)
    if out.any():
        tri = int(np.flatnonzero(out.any(axis=1))[0])
        index = int(faces[tri][out[tri]][0])
        source = int(face_source[tri]) if face_source is not None else tri
        total = n_polygons if n_polygons is not None else len(faces)
        shown = index + index_base if -(2**61) < index else 0
        raise MeshError(path, f"face {source + 1} (counting from 1) of {total} refers to vertex index {shown}, "
                              f"out of range: the file has {_plural(n, 'vertex', 'vertices')} "
                              f"(indices from {index_base} to {n - 1 + index_base})")
    used = vertices[np.unique(faces)]
    extent = float(np.ptp(used, axis=0).max())
    if extent < MIN_EXTENT:
        raise MeshError(path, f"the mesh spans only {extent:.3g} (the largest side of its bounding box); meshes "
                              f"smaller than {MIN_EXTENT:.0e} are refused (areas would underflow): scale it to a "
                              "sensible unit")


def edge_topology(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected edge of every half-edge, and how many faces share each edge.

    Half-edge ``h = k * m + f`` goes from corner ``k`` of face ``f`` to corner ``(k + 1) % 3``.

    Parameters
    ----------
    faces : (m, 3) int64
    n_vertices : int

    Returns
    -------
    edge_of : (3m,) int64
        Undirected edge of each half-edge.
    counts : (e,) int64
        Number of half-edges on each undirected edge.
    order : (3m,) int64
        Half-edges sorted by edge (stable).
    """
    tails = faces.T.reshape(-1)
    heads = np.roll(faces, -1, axis=1).T.reshape(-1)
    key = edge_keys(tails, heads, n_vertices)
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    new = np.ones(len(key), dtype=bool)
    new[1:] = sorted_key[1:] != sorted_key[:-1]
    edge_of = np.empty(len(key), dtype=np.int64)
    edge_of[order] = np.cumsum(new) - 1
    counts = np.diff(np.append(np.flatnonzero(new), len(key)))
    return edge_of, counts, order


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows, numbering the groups in order of first occurrence.

    Parameters
    ----------
    rows : (k, d) array

    Returns
    -------
    first : (g,) int64
        Index of the first row of each group, increasing.
    group : (k,) int64
        Group of each row.
    """
    k = len(rows)
    if k == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.lexsort(rows.T[::-1])  # stable: equal rows stay in input order
    sorted_rows = rows[order]
    new = np.ones(k, dtype=bool)
    new[1:] = np.any(sorted_rows[1:] != sorted_rows[:-1], axis=1)
    run = np.cumsum(new) - 1
    first_of_run = order[new]  # the first occurrence, thanks to the stable sort
    # renumber the runs by first occurrence
    by_first = np.argsort(first_of_run, kind="stable")
    rank = np.empty_like(by_first)
    rank[by_first] = np.arange(len(by_first))
    group = np.empty(k, dtype=np.int64)
    group[order] = rank[run]
    return first_of_run[by_first], group


def repair(vertices: np.ndarray, faces: np.ndarray, path: str) -> RepairResult:
    """Apply the safe repairs (see the module docstring) to a validated mesh.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
        Indices in range (see :func:`validate`).
    path : str

    Returns
    -------
    RepairResult

    Raises
    ------
    MeshError
        No face left, non-manifold edges, or a non-orientable component.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    repairs: list[str] = []
    face_index = np.arange(len(faces), dtype=np.int64)

    # 1. exactly duplicated vertices
    first, group = unique_rows(vertices + 0.0)
    if len(first) < len(vertices):
        faces = group[faces]
        vertices = vertices[first]
        repairs.append(f"merged {_plural(len(group) - len(first), 'duplicated vertex', 'duplicated vertices')} "
                       "(exactly equal coordinates)")

    # 2. zero-area faces
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if repeated.any():
        repairs.append(f"dropped {_plural(int(repeated.sum()), 'face')} with a repeated vertex (zero area)")
        faces, face_index = faces[~repeated], face_index[~repeated]
    with np.errstate(all="ignore"):  # huge coordinates may overflow: not zero area then
        flat = np.all(face_cross(vertices, faces) == 0.0, axis=1)
    if flat.any():
        repairs.append(f"dropped {_plural(int(flat.sum()), 'zero-area face')} (collinear corners)")
        faces, face_index = faces[~flat], face_index[~flat]

    # 3. duplicated faces
    keep, _ = unique_rows(np.sort(faces, axis=1))
    if len(keep) < len(faces):
        repairs.append(f"dropped {_plural(len(faces) - len(keep), 'duplicated face')} (same three vertices)")
        faces, face_index = faces[keep], face_index[keep]

    # 4. unreferenced vertices
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.reshape(-1)] = True
    if not used.all():
        repairs.append(f"dropped {_plural(int((~used).sum()), 'unreferenced vertex', 'unreferenced vertices')}")
        new_id = np.cumsum(used) - 1
        faces = new_id[faces]
        vertices = vertices[used]
    if len(faces) == 0:
        raise MeshError(path, "no faces left after repairs (every face had zero area or was a duplicate)")

    # 5. non-manifold edges
    n, m = len(vertices), len(faces)
    edge_of, counts, order = edge_topology(faces, n)
    if np.any(counts > 2):
        bad = int(np.count_nonzero(counts > 2))
        raise MeshError(path, f"{_plural(bad, 'non-manifold edge')} (shared by more than two triangles): "
                              "the Fiedler tree needs a manifold surface")
    # the two half-edges of every interior edge are consecutive in `order`
    sorted_edges = edge_of[order]
    pair_start = np.flatnonzero(counts[sorted_edges] == 2)
    pair_start = pair_start[::2]
    h1, h2 = order[pair_start], order[pair_start + 1]
    corner_vertex = faces.T.reshape(-1)  # corner c = k * m + f, like half-edges

    def next_corner(c: np.ndarray) -> np.ndarray:
        return ((c // m + 1) % 3) * m + c % m

    same_dir = corner_vertex[h1] == corner_vertex[h2]

    # 6. non-manifold vertices: corners of one vertex joined across shared edges form its fans
    a = np.concatenate([h1, next_corner(h1)])
    b = np.concatenate([np.where(same_dir, h2, next_corner(h2)), np.where(same_dir, next_corner(h2), h2)])
    fan = components(3 * m, a, b)
    n_fans = int(fan.max()) + 1
    if n_fans > n:
        fan_vertex = np.empty(n_fans, dtype=np.int64)
        fan_vertex[fan] = corner_vertex
        fan_first = np.full(n_fans, 3 * m, dtype=np.int64)
        np.minimum.at(fan_first, fan, np.arange(3 * m, dtype=np.int64))
        by_vertex = np.lexsort((fan_first, fan_vertex))
        is_first = np.ones(n_fans, dtype=bool)
        is_first[1:] = fan_vertex[by_vertex[1:]] != fan_vertex[by_vertex[:-1]]
        new_id = np.empty(n_fans, dtype=np.int64)
        new_id[by_vertex[is_first]] = fan_vertex[by_vertex[is_first]]
        extra = by_vertex[~is_first]
        new_id[extra] = n + np.arange(len(extra))
        n_split = len(np.unique(fan_vertex[extra]))
        vertices = np.concatenate([vertices, vertices[fan_vertex[extra]]])
        faces = new_id[fan].reshape(3, m).T.copy()
        corner_vertex = faces.T.reshape(-1)
        repairs.append(f"split {_plural(n_split, 'non-manifold vertex', 'non-manifold vertices')} "
                       f"(several fans of triangles meeting at one point) by adding "
                       f"{_plural(len(extra), 'vertex copy', 'vertex copies')}")
        n = len(vertices)

    # 7. components and orientation
    f1, f2 = h1 % m, h2 % m
    face_graph = sp.coo_matrix((np.ones(len(f1), dtype=np.int8), (f1, f2)), shape=(m, m)).tocsr()
    component = components(m, f1, f2)
    n_components = int(component.max()) + 1
    parity = _orientation_parity(face_graph, component, n_components, f1, f2, same_dir)
    wrong = (parity[f1] ^ parity[f2]) != same_dir
    if wrong.any():
        bad = np.unique(component[f1[wrong]])
        sizes = np.bincount(component, minlength=n_components)[bad]
        raise MeshError(path, f"non-orientable surface ({_plural(len(bad), 'component')} like a Moebius strip, "
                              f"{', '.join(str(s) for s in sizes[:5])} triangles): "
                              "the Fiedler tree needs an orientable surface")
    ones = np.bincount(component, weights=parity, minlength=n_components)
    sizes = np.bincount(component, minlength=n_components)
    flip_ones = ones[component] * 2 <= sizes[component]
    flip = np.where(flip_ones, parity == 1, parity == 0)
    n_flipped = int(flip.sum())
    if n_flipped:
        faces[flip] = faces[flip][:, [0, 2, 1]]
        repairs.append(f"flipped {_plural(n_flipped, 'face')} to make the orientation consistent")

    # boundary loops: after step 6 the boundary edges form disjoint cycles
    boundary = counts[edge_of] == 1
    tails = faces.T.reshape(-1)[boundary]
    heads = np.roll(faces, -1, axis=1).T.reshape(-1)[boundary]
    n_loops = 0
    if len(tails):
        loop = components(n, tails, heads)
        n_loops = len(np.unique(loop[tails]))
    if n_components > 1:
        repairs.append(f"{n_components} connected components")
    if n_loops:
        repairs.append(f"open surface: {_plural(n_loops, 'boundary loop')}")
    return RepairResult(vertices, faces, face_index, repairs, int(n_components), n_loops, n_flipped)


def _orientation_parity(face_graph: sp.csr_matrix, component: np.ndarray, n_components: int,
                        f1: np.ndarray, f2: np.ndarray, same_dir: np.ndarray) -> np.ndarray:
    """Per face, 1 if it must be flipped relative to the first face of its component.

    A breadth-first forest (one search from a virtual root linked to the first
    face of every component) gives a parent per face; the flip parity to the
    root is then accumulated by pointer jumping, in ``log2(depth)`` vectorised steps.
    """
    m = face_graph.shape[0]
    roots = np.full(n_components, m, dtype=np.int64)
    np.minimum.at(roots, component, np.arange(m, dtype=np.int64))
    links = sp.coo_matrix((np.ones(n_components, dtype=np.int8), (np.full(n_components, m), roots)),
                          shape=(m + 1, m + 1))
    graph = sp.bmat([[face_graph, None], [None, sp.csr_matrix((1, 1), dtype=np.int8)]]).tocsr() + links.tocsr()
    _, pred = breadth_first_order(graph, m, directed=False, return_predecessors=True)
    parent = pred[:m].astype(np.int64)
    # relative parity on the tree edge (parent, f): look the pair up among the interior edges
    keys = edge_keys(f1, f2, m + 1)  # the interior edges as pairs of faces
    sort = np.argsort(keys, kind="stable")
    tree_key = edge_keys(parent, np.arange(m), m + 1)
    at = np.clip(np.searchsorted(keys[sort], tree_key), 0, max(len(keys) - 1, 0))
    parity = np.zeros(m + 1, dtype=np.int64)
    if len(keys):
        parity[:m] = np.where(parent == m, 0, same_dir[sort][at].astype(np.int64))
    up = np.append(parent, m)
    while np.any(up != m):
        parity = parity ^ parity[up]
        up = up[up]
    return parity[:m]
