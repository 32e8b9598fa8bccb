"""Invariants of the cotangent stiffness and lumped mass matrices."""

import numpy as np
import scipy.sparse.linalg as spla

from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import face_areas
from fiedler.core.mesh.operators import laplacian


def test_laplacian_symmetric_rows_sum_to_zero_and_psd():
    v, f = shapes.torus(1.0, 0.3, 40, 16)
    L, mass = laplacian(v, f)
    assert abs(L - L.T).max() < 1e-12
    assert np.abs(np.asarray(L.sum(axis=1))).max() < 1e-10
    smallest = spla.eigsh(L, k=1, sigma=-1e-3, which="LM", return_eigenvectors=False)
    assert smallest.min() > -1e-9


def test_lumped_mass_sums_to_area():
    v, f = shapes.icosphere(3)
    _, mass = laplacian(v, f)
    assert np.isclose(mass.sum(), face_areas(v, f).sum(), rtol=1e-12)
    assert (mass > 0).all()


def test_dirichlet_energy_of_linear_function_is_area_times_gradient():
    # On a flat mesh the cotangent Laplacian integrates |grad u|^2 exactly for linear u.
    v, f = shapes.rectangle(2.0, 1.0, 13, 7)
    L, _ = laplacian(v, f)
    u = 3.0 * v[:, 0] - 2.0 * v[:, 1]
    assert np.isclose(u @ (L @ u), 2.0 * 1.0 * (9 + 4), rtol=1e-10)


def test_block_assembly_duplicates_border_vertices():
    v, f = shapes.rectangle(1.0, 1.0, 4, 4)
    left = (v[f].mean(axis=1)[:, 0] < 0.5)
    key = np.where(left, 0, 1)[:, None] * len(v) + f
    ukey, rows = np.unique(key.ravel(), return_inverse=True)
    L, mass = laplacian(v, f, corner_rows=rows.reshape(-1, 3), n=len(ukey))
    block = ukey // len(v)
    assert abs(L[block == 0][:, block == 1]).max() == 0
    assert np.isclose(mass[block == 0].sum(), face_areas(v, f[left]).sum())
