"""A finished tree continues to more levels (iter_build's ``resume``): the same tree, array by
array, as one built to that depth at once (issue 21, item 12: building deeper starts again)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fiedler.core.errors import FiedlerError
from fiedler.core.mesh.shapes import ellipsoid, sphere_with_holes, torus
from fiedler.core.tree.builder import build_tree, iter_build


def run(gen):
    """Drain a build generator; its tree."""
    try:
        while True:
            next(gen)
    except StopIteration as stop:
        return stop.value


def differences(a, b) -> list[str]:
    """Fields of two trees that differ (timings apart: they are measured, not computed)."""
    out = []
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == "level_seconds":
            continue
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or x.dtype != y.dtype or not np.array_equal(x, y, equal_nan=x.dtype.kind == "f"):
                out.append(field.name)
        elif x != y:
            out.append(field.name)
    return out


@pytest.mark.parametrize("mesh, first, levels", [
    (ellipsoid(1.0, 0.7, 0.5, 3), 3, 6),           # closed
    (sphere_with_holes(3, 0.3, 3), 2, 6),          # open: three boundary loops
    (torus(1.0, 0.35, 32, 12), 0, 5),              # from the root alone
    ((ellipsoid(1.0, 0.7, 0.5, 2)[0] * 1e-70, ellipsoid(1.0, 0.7, 0.5, 2)[1]), 2, 4),  # scaled to build
])
def test_a_continued_tree_is_the_tree_built_at_once(mesh, first, levels):
    vertices, faces = mesh
    at_once = build_tree(vertices, faces, levels, seed=5)
    shallow = build_tree(vertices, faces, first, seed=5)
    steps = []
    gen = iter_build(vertices, faces, levels, seed=5, resume=shallow)
    try:
        while True:
            steps.append(next(gen))
    except StopIteration as stop:
        continued = stop.value
    assert differences(at_once, continued) == []
    assert at_once.levels == continued.levels == levels
    assert min(step.level for step in steps) == first  # no level below the shallow tree's is redone
    # each finished level's snapshot is the tree built to that depth
    snap = next(step.tree for step in steps if step.stage == "level done" and step.level == first)
    assert differences(build_tree(vertices, faces, first + 1, seed=5), snap) == []


def test_what_cannot_be_continued_says_why():
    v, f = ellipsoid(1.0, 0.7, 0.5, 2)
    tree = build_tree(v, f, 2, seed=1)
    for kwargs, words in (({"seed": 2}, "seed 1"), ({"cut": "symbolic"}, "exact cut")):
        with pytest.raises(FiedlerError, match=words):
            run(iter_build(v, f, 4, resume=tree, **kwargs))
    with pytest.raises(FiedlerError, match="not a tree of this mesh"):
        run(iter_build(v * 2.0, f, 4, seed=1, resume=tree))
    with pytest.raises(FiedlerError, match="more than"):
        run(iter_build(v, f, 1, seed=1, resume=tree))


def test_the_viewers_build_in_a_child_process_continues_too():
    """The viewer builds big meshes in a child process (fiedler.app.build_process): the tree to
    continue goes there with the mesh, and only the new levels are worked on."""
    from fiedler.app.workers import BuildJob

    v, f = ellipsoid(1.0, 0.7, 0.5, 3)
    job = BuildJob(v, f, 5, 0, "e", in_process=True, resume=build_tree(v, f, 3, source="e"))
    gen, levels = job.run(), []
    try:
        while True:
            levels.append(next(gen).level)
    except StopIteration as stop:
        scene = stop.value
    finally:
        job.close()
    assert min(levels) == 3
    assert differences(build_tree(v, f, 5, source="e"), scene.tree) == []
