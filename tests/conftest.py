"""Shared fixtures: where the shared test meshes are, and seeded randomness."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_MESHES = Path(os.environ.get("FIEDLER_SHARED_MESHES", REPO.parent / "shared" / "meshes"))



def one_line_error(run, code: int, *words: str) -> None:
    """Exit ``code``, one line on stderr with every word in it, no traceback."""
    assert run.returncode == code, (run.returncode, run.stderr)
    assert run.stderr.count("\n") == 1 and run.stderr.endswith("\n"), run.stderr
    assert "Traceback" not in run.stderr
    for word in words:
        assert str(word) in run.stderr, (word, run.stderr)

def shared_mesh_path(kind: str, name: str) -> Path:
    """Path of a shared test mesh, skipping the test when ``../shared`` is absent.

    Under CI (``CI=true``) the shared meshes must be there, so their absence fails.
    """
    path = SHARED_MESHES / kind / name
    if not path.exists():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI needs the shared test mesh {path}, which is missing")
        pytest.skip(f"shared test mesh {path} is not available (no ../shared here)")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    """A generator seeded the same way in every test."""
    return np.random.default_rng(20260612)


@pytest.fixture
def shared_mesh():
    """Factory fixture: ``shared_mesh("real", "bunny.off")`` gives the path or skips."""
    return shared_mesh_path


@pytest.fixture(autouse=True)
def refusals_name_their_file(monkeypatch):
    """Every input the suite sees refused is refused with a message that names its file.

    Records each :class:`MeshError`, :class:`TreeFileError` and :class:`ExportError` made
    during the test and fails it when one has no file (``path``) to put in front of its
    message (in-memory inputs name what they are instead, e.g. ``pyvista.PolyData``).
    """
    from fiedler.core.errors import ExportError, MeshError, TreeFileError

    made = []
    for cls in (MeshError, TreeFileError, ExportError):
        def init(self, path, problem, _original=cls.__init__):
            _original(self, path, problem)
            made.append(self)

        monkeypatch.setattr(cls, "__init__", init)
    yield
    nameless = [str(error) for error in made if not error.path]
    assert not nameless, f"refused without naming a file: {nameless}"
