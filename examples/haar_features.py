"""Haar wavelets on the Fiedler tree: where the surface has features (core only).

The detail coefficient of a node measures how much a signal differs between its two
children; large details of the normals mark creases and bumps. Any signal works: here the
normals, and a per-input-vertex signal (the height) given at the input mesh's vertices.

    python examples/haar_features.py [OUTPUT_FOLDER]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fiedler
from fiedler.core.analysis.wavelets import feature_measure
from fiedler.resources import sample_mesh_path

LEVEL = 6


def main(folder: Path) -> Path:
    tree = fiedler.build_tree(sample_mesh_path(), levels=8, seed=0)
    normals = tree.haar("normals")
    feature = feature_measure(normals)
    nodes = tree.nodes_at(LEVEL)
    top = nodes[np.argsort(feature[nodes])[::-1][:5]]
    print(f"most featured patches of level {LEVEL}:",
          ", ".join(f"{k} (feature {feature[k]:.3f}, area {tree.area(k):.3f})" for k in top))

    height = tree.input_vertices[:, 2]  # one value per input vertex
    details = tree.haar(height, where="input_vertices").detail
    root = 1
    print(f"height: scaling at the root {tree.haar(height).scaling[root]:.4f}, "
          f"largest detail {np.nanmax(np.abs(details)):.4f}")

    # one label per input triangle, for a classifier, a CSV or a texture
    labels = tree.input_labels(LEVEL)
    is_top = np.isin(labels, top)
    print(f"{np.count_nonzero(is_top)} of {labels.size} input triangles lie in those patches")
    out = folder / "sample-features.ply"
    mesh = fiedler.Mesh(tree.input_vertices, tree.input_faces, patch=labels, patch_on="face")
    return mesh.save(out, face_data={"featured": is_top.astype(np.uint8)})


if __name__ == "__main__":
    print("wrote", main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd()))
