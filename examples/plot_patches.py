"""The patches of one level in the viewer's colours, drawn with pyvista off-screen (needs pyvista).

``tree.to_pyvista(level)`` is the refined mesh with ``cell_data["patch"]`` and
``cell_data["rgb"]``; a uniform mesh's ``to_pyvista()`` has the same per vertex.

    python examples/plot_patches.py [OUTPUT_FOLDER]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pyvista as pv
from vtkmodules.vtkCommonCore import vtkLogger

import fiedler
from fiedler.resources import sample_mesh_path

LEVEL = 6


def main(folder: Path) -> Path:
    if not os.environ.get("DISPLAY"):  # VTK renders off-screen by itself; keep its X warning quiet
        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    tree = fiedler.build_tree(sample_mesh_path(), levels=LEVEL, seed=0)
    patches = tree.to_pyvista(LEVEL)
    dual = tree.uniform_mesh(LEVEL).to_pyvista()
    plotter = pv.Plotter(off_screen=True, window_size=[800, 600])
    plotter.add_mesh(patches, scalars="rgb", rgb=True)
    plotter.add_mesh(dual.translate((0.0, 0.0, 1.5)), scalars="rgb", rgb=True, show_edges=True)
    plotter.view_isometric()
    path = folder / "sample-patches.png"
    plotter.screenshot(str(path))
    plotter.close()
    print(f"level {LEVEL}: {len(set(patches.cell_data['patch']))} patches; dual {dual.n_points} vertices")
    return path


if __name__ == "__main__":
    print("wrote", main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path.cwd()))
