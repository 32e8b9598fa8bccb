"""The bundled sample mesh is made by the project's own code."""

import numpy as np
import pytest

from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh.shapes import bumpy_torus
from fiedler.resources import resource_path, sample_mesh_path, write_sample_mesh


def test_sample_mesh_is_what_the_generator_makes(tmp_path):
    shipped = load_mesh(sample_mesh_path())
    v, f = bumpy_torus()
    assert np.array_equal(shipped.faces, f)
    assert np.allclose(shipped.vertices, v, atol=1e-6)
    again = write_sample_mesh(tmp_path / "sample.ply")
    assert again.read_bytes() == sample_mesh_path().read_bytes()


def test_unknown_resource_is_refused():
    with pytest.raises(FileNotFoundError, match="no bundled resource"):
        resource_path("nothing-here.png")
