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


def test_the_sample_generator_uses_no_c_library_trigonometry(monkeypatch, tmp_path):
    """The bytes of the sample are the same on every CPU (issue 23, item 13): the generator uses
    only IEEE 754 arithmetic, whose rounding is the same everywhere, not libm's sin/cos/atan2,
    whose last bit differs between CPUs (an AMD EPYC disagreed with the shipped file at byte 1770)."""
    import math

    def refused(*args, **kwargs):
        raise AssertionError("the sample generator called a C-library transcendental function")

    for name in ("sin", "cos", "tan", "arctan2", "arctan", "arcsin", "arccos", "exp", "log", "power"):
        monkeypatch.setattr(np, name, refused)
    for name in ("sin", "cos", "atan2"):
        monkeypatch.setattr(math, name, refused)
    again = write_sample_mesh(tmp_path / "sample.ply")
    assert again.read_bytes() == sample_mesh_path().read_bytes()


def test_turn_cos_sin_is_within_one_unit_in_the_last_place():
    from fiedler.core.mesh.shapes import turn_cos_sin

    pi = np.longdouble("3.14159265358979323846264338327950288")
    for n in (7, 48, 128, 1000):
        k = np.arange(-2 * n, 2 * n)
        cos, sin = turn_cos_sin(k, n)
        angle = 2 * pi * k.astype(np.longdouble) / n  # 64-bit mantissa: an independent reference
        assert np.abs(cos - np.cos(angle)).max() <= np.spacing(1.0)
        assert np.abs(sin - np.sin(angle)).max() <= np.spacing(1.0)
        assert np.array_equal(cos[k % n == 0], np.ones(4)) and np.array_equal(sin[k % n == 0], np.zeros(4))
