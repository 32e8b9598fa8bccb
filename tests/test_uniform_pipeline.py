"""The uniform-mesh pipeline as named stages: records, progress, options, the cheap raw dual."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fiedler.core.dual.uniform import (
    DEFAULT_OPTIONS,
    QualityPolicy,
    StepRecord,
    UniformOptions,
    raw_dual,
    uniform_mesh,
)
from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import radius_ratio
from fiedler.core.tree.builder import build_tree

STAGES = ("choose", "embed", "fit", "improve")


@pytest.fixture(scope="module")
def holed_tree():
    v, f = shapes.sphere_with_holes(3, 0.35, 3)
    return build_tree(v, f, 7)


def test_the_records_follow_the_four_stages_and_describe_the_mesh(holed_tree):
    calls = []
    u = uniform_mesh(holed_tree, 6, progress=lambda fraction, message: calls.append((fraction, message)))
    steps = u.details.steps
    assert steps and all(isinstance(r, StepRecord) for r in steps)
    order = [STAGES.index(r.stage) for r in steps]
    assert order == sorted(order) and order[0] == 0 and order[-1] == 3
    kept = [r for r in steps if r.stage == "improve" and r.kept and r.vertices]
    last = kept[-1]  # the last kept improve step made the mesh returned
    rr = radius_ratio(u.vertices, u.faces)
    assert last.vertices == len(u.vertices) and last.rr_mean == pytest.approx(rr.mean())
    assert all(r.seconds >= 0 for r in steps) and all(r.note for r in steps if not r.ran)
    assert [r.as_dict()["stage"] for r in steps] == [r.stage for r in steps]
    fractions = [c[0] for c in calls]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert all(isinstance(c[1], str) and c[1] for c in calls)


def test_raw_dual_is_the_first_three_stages(holed_tree):
    raw = raw_dual(holed_tree, 6)
    plain = uniform_mesh(holed_tree, 6, clean=False)
    assert np.array_equal(raw.vertices, plain.vertices) and np.array_equal(raw.faces, plain.faces)
    assert {r.stage for r in raw.details.steps} <= {"choose", "embed", "fit"}
    assert raw.details.clean_stats is None


def test_uniform_meshes_are_deterministic_and_the_options_are_frozen(holed_tree):
    a = uniform_mesh(holed_tree, 5)
    b = uniform_mesh(holed_tree, 5)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_OPTIONS.cover_rounds = 0  # type: ignore[misc]
    # one options object: switching the coverage step off is one field, and the records say so
    c = uniform_mesh(holed_tree, 5, options=UniformOptions(cover_rounds=0))
    (cover,) = [r for r in c.details.steps if r.step == "cover"]
    assert not cover.ran and "no rounds" in cover.note


def test_the_policy_decides_meets_better_and_choice():
    policy = QualityPolicy((0.95, 0.5))
    good, weak = np.array([0.8, 0.8, 0.6]), np.array([0.99, 0.99, 0.4])
    assert not policy.meets(np.array([0.96, 0.4])) and policy.meets(np.array([0.96, 0.95]))
    assert policy.better(good, weak, floor=0.5) and not policy.better(weak, good, floor=0.5)
    assert policy.better(weak, good, floor=0.3)  # both above the floor: the higher mean wins


@pytest.mark.parametrize("level", [2, 4, 6])
def test_the_input_gap_measured_from_the_guard_points_is_the_exact_largest_distance(holed_tree, level):
    """``_Context.gap`` (the guard points' bound, then only the input vertices it cannot rule out)
    equals the exact largest distance of every input vertex to the mesh, bit for bit."""
    from fiedler.core.dual.uniform import _context, _Log
    from fiedler.core.mesh.geometry import largest_distance_to_mesh

    mesh = raw_dual(holed_tree, level)
    options = dataclasses.replace(DEFAULT_OPTIONS, guard_points=97, small_guard_points=31)
    ctx = _context(holed_tree, options, 0.0, _Log(), mesh.vertices.shape[0])
    assert 1 < ctx.watch.shape[0] < holed_tree.input_vertices.shape[0]
    exact = largest_distance_to_mesh(holed_tree.input_vertices, mesh.vertices, mesh.faces)
    assert ctx.gap(mesh) == exact


def test_below_the_promised_size_only_the_relaxation_and_the_direct_step_run(holed_tree):
    """16 (g + b + 1) = 64 on a sphere with 3 holes; a 16-vertex level skips (and records) the other rescues."""
    from fiedler.core.dual.uniform import promised_size

    assert promised_size(holed_tree) == 64
    mesh = uniform_mesh(holed_tree, 4)
    steps = {s.step: s for s in mesh.details.steps if s.stage == "improve"}
    for name in ("relax (smoothing only)", "rebalance"):
        assert not steps[name].ran and "promised" in steps[name].note
    assert steps["relax"].ran


def test_the_smoothing_only_rescue_runs_only_where_no_candidate_meets_the_target(holed_tree):
    """Level 6 of the sphere with 3 holes: the relaxation misses 0.95 / 0.5, the direct step on it meets
    it, so the smoothing-only relaxation and its direct step are recorded as skipped, not run."""
    steps = {s.step: s for s in uniform_mesh(holed_tree, 6).details.steps if s.stage == "improve"}
    relax, direct = steps["relax"], steps["direct"]
    assert relax.ran and not (relax.rr_mean >= 0.95 and relax.rr_min >= 0.5)
    assert direct.ran and direct.rr_mean >= 0.95 and direct.rr_min >= 0.5
    for name in ("relax (smoothing only)", "direct (smoothing only)"):
        assert not steps[name].ran and "meets the target" in steps[name].note


def test_a_few_bad_triangles_are_repaired_where_they_are(holed_tree):
    """A mesh that meets the mean radius ratio asked for but has a sliver: the direct step moves only
    vertices within ``local_rings`` rings of the triangles below the smallest asked for, and meets the
    target (asked for here as mean 0.94, smallest 0.5: this small mesh's mean is 0.956)."""
    from fiedler.core.dual.complex import DualMesh
    from fiedler.core.dual.uniform import Candidate, _context, _direct_step, _Log

    good = uniform_mesh(holed_tree, 7)
    rr = radius_ratio(good.vertices, good.faces)
    options = dataclasses.replace(DEFAULT_OPTIONS, quality_target=(0.94, 0.5))
    ctx = _context(holed_tree, options, 0.0, _Log(), good.vertices.shape[0])
    x = good.vertices.copy()
    a, b = good.faces[int(np.argmax(rr))][:2]
    x[a] = ctx.project((x[a] + 0.75 * (x[b] - x[a]))[None])[0]  # a sliver next to b
    bad = radius_ratio(x, good.faces)
    assert bad.mean() >= 0.94 and bad.min() < 0.5
    mesh = DualMesh(vertices=x, faces=good.faces, patch_ids=good.patch_ids, report=good.report)
    out = _direct_step(ctx, Candidate(mesh, bad, {}))
    assert "local" in ctx.log.records[-1].note
    assert out.rr.mean() >= 0.94 and out.rr.min() >= 0.5
    near = np.zeros(len(x), dtype=bool)
    near[good.faces[bad < 0.5].ravel()] = True
    for _ring in range(options.local_rings):  # the vertices of every triangle that touches the set
        near[good.faces[near[good.faces].any(axis=1)].ravel()] = True
    moved = np.flatnonzero(np.any(out.mesh.vertices != x, axis=1))
    assert moved.size and near[moved].all() and not near.all()
