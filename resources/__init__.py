"""Files shipped with Fiedler Tree Studio: the sample mesh, and the accessor for them.

The sample mesh ``sample.ply`` is made by the project's own code
(:func:`fiedler.core.mesh.shapes.bumpy_torus`); ``python -m fiedler.resources`` writes
it again, and a test checks that the shipped file is what that code makes.
"""

from __future__ import annotations

from pathlib import Path

_HERE = Path(__file__).resolve().parent
SAMPLE_MESH = "sample.ply"


def resource_path(name: str) -> Path:
    """Path of a bundled file.

    Raises
    ------
    FileNotFoundError
        ``name`` is not a file shipped with the package.
    """
    path = _HERE / name
    if not path.is_file() or path.parent != _HERE:
        known = ", ".join(sorted(p.name for p in _HERE.iterdir() if p.is_file() and p.suffix != ".py"))
        raise FileNotFoundError(f"no bundled resource named {name!r} (there are: {known})")
    return path


def sample_mesh_path() -> Path:
    """Path of the bundled sample mesh (a bumpy torus, 6,144 vertices)."""
    return resource_path(SAMPLE_MESH)


def write_sample_mesh(path: Path | None = None) -> Path:
    """Generate the sample mesh with the project's code and write it (``sample.ply`` by default)."""
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import bumpy_torus

    target = _HERE / SAMPLE_MESH if path is None else Path(path)
    save_mesh(target, *bumpy_torus())
    return target
