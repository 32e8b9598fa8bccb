"""Fiedler Tree Studio: multiscale surface analysis with the Fiedler tree.

The public API (like trimesh's and pyvista's)::

    import fiedler

    mesh = fiedler.load_mesh("bunny.off")
    tree = fiedler.build_tree(mesh, levels=12, seed=0)
    tree.uniform_mesh(8).save("bunny-256.ply")

is imported on first use (``import fiedler`` loads neither numpy nor any GUI library). The
package is split in four parts:

- :mod:`fiedler.core`: the GUI-free numerical core (loading, the tree, meshing, wavelets).
- :mod:`fiedler.widgets`: reusable Qt and pyvista widgets, and the GUI-free viewer model.
- :mod:`fiedler.app`: the main window, workers and the command line.
- :mod:`fiedler.resources`: the bundled sample mesh.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Levels of a tree built without ``levels=`` (``fiedler.build_tree``) or ``--levels`` (the command line).
DEFAULT_LEVELS = 10

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time each name is imported on first use
    from fiedler.api import MAX_LEVELS, Tree, adaptive_mesh, build_tree, decimate, haar, load_mesh, load_tree
    from fiedler.core.errors import ArgumentError, BuildCancelled, ExportError, FiedlerError, MeshError, TreeFileError
    from fiedler.mesh import Mesh

#: Public name -> module that defines it, imported when the name is first read.
_LAZY = {
    "load_mesh": "fiedler.api",
    "build_tree": "fiedler.api",
    "load_tree": "fiedler.api",
    "decimate": "fiedler.api",
    "adaptive_mesh": "fiedler.api",
    "haar": "fiedler.api",
    "Tree": "fiedler.api",
    "MAX_LEVELS": "fiedler.api",
    "Mesh": "fiedler.mesh",
    "FiedlerError": "fiedler.core.errors",
    "ArgumentError": "fiedler.core.errors",
    "MeshError": "fiedler.core.errors",
    "TreeFileError": "fiedler.core.errors",
    "ExportError": "fiedler.core.errors",
    "BuildCancelled": "fiedler.core.errors",
}

__all__ = [  # every name of _LAZY, and the two constants (a test keeps them equal)
    "DEFAULT_LEVELS", "MAX_LEVELS", "ArgumentError", "BuildCancelled", "ExportError", "FiedlerError", "Mesh",
    "MeshError", "Tree", "TreeFileError", "__version__", "adaptive_mesh", "build_tree", "decimate", "haar",
    "load_mesh", "load_tree",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'fiedler' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
