"""Topology checks shared by the core tests (plain numpy, no project code)."""

from __future__ import annotations

import numpy as np


def edge_valence(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e, 2) and how many triangles contain each."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges, counts


def oriented_consistently(faces: np.ndarray) -> bool:
    """True when no directed edge appears twice (neighbours traverse shared edges oppositely)."""
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, counts = np.unique(d, axis=0, return_counts=True)
    return bool((counts == 1).all())


def euler_characteristic(faces: np.ndarray) -> int:
    edges, _ = edge_valence(faces)
    return int(len(np.unique(faces)) - len(edges) + len(faces))


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    p = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def straddling_triangles(v, f, corner, active, res) -> tuple[int, int]:
    """Refined triangles of a cut whose parent's function takes both signs on their corners.

    Returns their number and the number of new triangles of active parents.
    """
    new = np.arange(res.n_kept, len(res.faces))
    par = res.parent[new]
    keep = active[par]
    new, par = new[keep], par[keep]
    P = v[f[par]]
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    n = np.cross(e1, e2)
    nn = (n * n).sum(axis=1)
    values = []
    for c in range(3):
        x = res.vertices[res.faces[new, c]] - P[:, 0]
        b1 = (np.cross(x, e2) * n).sum(axis=1) / nn
        b2 = (np.cross(e1, x) * n).sum(axis=1) / nn
        values.append((1 - b1 - b2) * corner[par, 0] + b1 * corner[par, 1] + b2 * corner[par, 2])
    values = np.stack(values, axis=1)
    tol = 1e-9 * np.abs(corner[par]).max(axis=1)
    return int(((values.min(axis=1) < -tol) & (values.max(axis=1) > tol)).sum()), len(new)


#: PLY type names -> numpy little-endian dtypes.
_PLY_DTYPES = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
               "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1", "int16": "<i2", "uint16": "<u2",
               "int32": "<i4", "uint32": "<u4", "float32": "<f4", "float64": "<f8"}


def binary_ply_elements(data: bytes) -> dict[str, np.ndarray]:
    """The elements of a binary little-endian PLY of triangles, as numpy record arrays.

    An independent reader for tests (not the project's): face index lists must all hold
    three indices, which the project's writer guarantees for triangle meshes.
    """
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[1] == "format binary_little_endian 1.0", header[1]
    elements: list[tuple[str, int, list]] = []
    for line in header:
        words = line.split()
        if words[0] == "element":
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and words[1] == "list":
            elements[-1][2].extend([(f"{words[4]}_n", _PLY_DTYPES[words[2]]), (words[4], _PLY_DTYPES[words[3]], 3)])
        elif words[0] == "property":
            elements[-1][2].append((words[2], _PLY_DTYPES[words[1]]))
    out, pos = {}, end
    for name, count, fields in elements:
        dtype = np.dtype(fields)
        out[name] = np.frombuffer(data, dtype=dtype, count=count, offset=pos)
        pos += dtype.itemsize * count
    assert pos == len(data), "bytes left after the last element"
    return out
