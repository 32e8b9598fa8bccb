"""The README's uniform-mesh promise, through the installed ``fiedler remesh``.

README, "Meshes from the tree": at ``--alpha 0`` the uniform meshes of closed surfaces have a
radius-ratio mean of at least 0.95 and every triangle at least 0.5 from about 128 vertices on,
with the level's 2^J vertices, manifold, the input's Euler characteristic, and every vertex on
the input. Checked on spot (closed, genus 0) at 128, 256 and 512 vertices; the quality is
recomputed from the written file with Heron's formula, not taken from the command's report.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fiedler.core.formats.loading import load_mesh


def _radius_ratio(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a = np.linalg.norm(v[f[:, 1]] - v[f[:, 2]], axis=1)
    b = np.linalg.norm(v[f[:, 2]] - v[f[:, 0]], axis=1)
    c = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)
    s = (a + b + c) / 2
    area = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0))
    inradius = area / s
    circumradius = a * b * c / (4 * area)
    return 2 * inradius / circumradius


def _euler(v: np.ndarray, f: np.ndarray) -> int:
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return len(v) - len(np.unique(edges, axis=0)) + len(f)


@pytest.mark.parametrize("level", [7, 8, 9])
def test_remesh_meets_the_readme_quality_on_a_closed_mesh(shared_mesh, tmp_path, level):
    source = shared_mesh("real", "spot.obj")
    out = tmp_path / f"spot-{level}.ply"
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(source), "--level", str(level),
                          "--levels", "9", "-o", str(out), "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    mesh = load_mesh(out)
    assert mesh.repairs == []  # written clean: nothing for the loader to fix
    v, f = mesh.vertices, mesh.faces
    rr = _radius_ratio(v, f)
    assert len(v) == 2 ** level
    assert rr.mean() >= 0.95 and rr.min() >= 0.5, (rr.mean(), rr.min())
    original = load_mesh(source)
    assert _euler(v, f) == _euler(original.vertices, original.faces) == 2
    # every vertex on the input surface: within 1e-7 of the bounding-box diagonal
    assert report["distance_max"] <= 1e-7 * np.linalg.norm(np.ptp(original.vertices, axis=0))


@pytest.mark.parametrize("name, level, genus", [("armadillo.obj", 4, 0), ("armadillo.obj", 5, 0),
                                                 ("rocker-arm.obj", 5, 1), ("rocker-arm.obj", 6, 1)])
def test_remesh_keeps_size_and_quality_at_the_coarsest_promised_levels(shared_mesh, tmp_path, name, level, genus):
    """README: every level with 2^J >= 16 (g + b + 1) has 2^J vertices (within 5 % or 4), the input's
    Euler characteristic and radius ratio mean >= 0.95, min >= 0.5; armadillo's levels 4 and 5 need
    the repair and the collapses, rocker-arm's (genus 1) the direct quality step."""
    source = shared_mesh("real", name)
    out = tmp_path / f"{level}.obj"
    run = subprocess.run([sys.executable, "-m", "fiedler", "remesh", str(source), "--level", str(level),
                          "--levels", str(level + 3), "-o", str(out), "--json"], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    mesh = load_mesh(out)
    assert mesh.repairs == []
    v, f = mesh.vertices, mesh.faces
    assert abs(len(v) - 2 ** level) <= max(4, 0.05 * 2 ** level), len(v)
    assert report["closed_ball_repair"]["vertices_given"] == len(v)
    assert _euler(v, f) == 2 - 2 * genus
    rr = _radius_ratio(v, f)
    assert rr.mean() >= 0.95 and rr.min() >= 0.5, (rr.mean(), rr.min())
    original = load_mesh(source)
    assert report["distance_max"] <= 1e-7 * np.linalg.norm(np.ptp(original.vertices, axis=0))
