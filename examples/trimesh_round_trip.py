"""A trimesh mesh in, its Fiedler tree, and a uniform mesh back out as trimesh (needs trimesh).

The patch of every vertex travels with the mesh: ``vertex_attributes["patch"]`` and the
vertex colours are the viewer's patch colours.

    python examples/trimesh_round_trip.py [OUTPUT_FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

import fiedler
from fiedler.resources import sample_mesh_path


def main(folder: Path) -> Path:
    source = trimesh.load_mesh(sample_mesh_path(), process=False)  # any mesh trimesh reads or makes
    assert isinstance(source, trimesh.Trimesh)
    print(f"trimesh in: {len(source.vertices)} vertices, watertight {source.is_watertight}")
    tree = fiedler.build_tree(source, levels=6, seed=0)
    out = tree.uniform_mesh(6).to_trimesh()
    patch = np.asarray(out.vertex_attributes["patch"])
    print(f"trimesh out: {len(out.vertices)} vertices, {len(out.faces)} triangles, "
          f"watertight {out.is_watertight}, Euler {out.euler_number}, patches {patch.min()}..{patch.max()}")
    again = fiedler.build_tree(out, levels=2, seed=0)  # and the result goes back in
    print(f"tree of the result: {again.faces.shape[0]} refined triangles")
    path = folder / "sample-trimesh.ply"
    out.export(path)
    return path


if __name__ == "__main__":
    print("wrote", main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd()))
