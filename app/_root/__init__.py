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

import importlib

__version__ = "0.1.0"

#: Public name -> module that defines it, imported when the name is first read.
_LAZY = {
    "load_mesh": "fiedler.api",
    "build_tree": "fiedler.api",
    "load_tree": "fiedler.api",
    "decimate": "fiedler.api",
    "adaptive_mesh": "fiedler.api",
    "haar": "fiedler.api",
    "Tree": "fiedler.api",
    "Mesh": "fiedler.mesh",
    "FiedlerError": "fiedler.core.errors",
    "MeshError": "fiedler.core.errors",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'fiedler' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
