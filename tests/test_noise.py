"""The noise model: bounded, seeded, region-limited displacement along turned normals."""

from __future__ import annotations

import numpy as np
import pytest

from fiedler.core.analysis.noise import add_noise, mean_edge_length, noise_region, principal_axis
from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.geometry import vertex_normals
from fiedler.core.mesh.shapes import ellipsoid, icosphere


@pytest.fixture
def sphere():
    return icosphere(3)


def test_vertex_normals_of_sphere(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    assert np.all(np.einsum("ij,ij->i", n, v / np.linalg.norm(v, axis=1, keepdims=True)) > 0.999)


def test_displacement_is_bounded_and_seeded(sphere):
    v, f = sphere
    h = mean_edge_length(v, f)
    a = add_noise(v, f, 0.5, seed=3)
    b = add_noise(v, f, 0.5, seed=3)
    c = add_noise(v, f, 0.5, seed=4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    step = np.linalg.norm(a - v, axis=1)
    assert step.max() <= 0.5 * h + 1e-12
    assert step.max() > 0.4 * h  # all n = 642 steps below 0.8 A: probability 0.8^n < 1e-60
    # |uniform(-A, A)| has mean A / 2 and standard deviation A / sqrt(12): the mean of n of them is
    # within 5 standard errors, a relative 5 / sqrt(3 n), but once in 1.7 million seeds
    assert np.mean(step) == pytest.approx(0.25 * h, rel=5 / np.sqrt(3 * len(v)))


def test_direction_within_the_angle_bound(sphere):
    v, f = sphere
    n = vertex_normals(v, f)
    out = add_noise(v, f, 0.3, seed=1, max_angle_deg=20.0)
    d = out - v
    length = np.linalg.norm(d, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", d, n)) / length
    assert np.degrees(np.arccos(np.clip(cos.min(), -1, 1))) <= 20.0 + 1e-6
    straight = add_noise(v, f, 0.3, seed=1, max_angle_deg=0.0) - v
    assert np.allclose(np.cross(straight, n), 0.0, atol=1e-12)


def test_zero_amount_is_identity(sphere):
    v, f = sphere
    assert np.array_equal(add_noise(v, f, 0.0), v)


def test_half_region_moves_one_side_only():
    v, f = ellipsoid(3.0, 1.0, 0.5, subdivisions=3)
    centroid, axis = principal_axis(v, f)
    assert abs(abs(axis[0]) - 1.0) < 1e-9 and axis[0] > 0
    assert np.allclose(centroid, 0.0, atol=1e-9)
    mask = noise_region(v, f, "half")
    off_plane = np.abs(v[:, 0]) > 1e-9
    assert np.array_equal(mask[off_plane], v[off_plane, 0] > 0)
    out = add_noise(v, f, 0.5, region="half", seed=2)
    moved = np.any(out != v, axis=1)
    assert not np.any(moved & ~mask)
    assert moved[mask].all()  # each vertex of the region draws a uniform(-A, A) amount: zero with probability 0
    # The same vertex gets the same noise whatever the region.
    full = add_noise(v, f, 0.5, region="all", seed=2)
    assert np.array_equal(out[mask], full[mask])


def test_bad_arguments(sphere):
    v, f = sphere
    with pytest.raises(FiedlerError, match="amount"):
        add_noise(v, f, -1.0)
    with pytest.raises(FiedlerError, match="region"):
        add_noise(v, f, 0.1, region="top")
