"""Uniform meshes at several levels of one Fiedler tree (core only: numpy, scipy, pymetis).

One tree gives every resolution at once: level ``j`` has about ``2 ** j`` vertices, one per
patch. Each mesh is saved as PLY with each vertex's patch (``patch`` property and its colour).

    python examples/remesh_levels.py [OUTPUT_FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fiedler
from fiedler.resources import sample_mesh_path

LEVELS = (4, 5, 6)


def radius_ratios(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """2 r / R of every triangle (1 for an equilateral one)."""
    a, b, c = (np.linalg.norm(vertices[faces[:, i]] - vertices[faces[:, (i + 1) % 3]], axis=1) for i in range(3))
    s = (a + b + c) / 2
    area = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0))
    return 16 * area**2 / np.maximum(a * b * c * (a + b + c), 1e-300)


def main(folder: Path) -> list[Path]:
    tree = fiedler.build_tree(sample_mesh_path(), levels=max(LEVELS), seed=0)
    print(tree)
    written = []
    for level in LEVELS:
        mesh = tree.uniform_mesh(level)
        rr = radius_ratios(mesh.vertices, mesh.faces)
        assert mesh.patch is not None
        print(f"level {level}: {mesh.n_vertices} vertices, {mesh.n_faces} triangles, "
              f"radius ratio mean {rr.mean():.3f}, {np.unique(mesh.patch).size} patches")
        written.append(mesh.save(folder / f"sample-level{level}.ply"))
    return written


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd()
    for path in main(out):
        print("wrote", path)
