"""Issue 11: while a large mesh builds, the build's GIL must not reach the GUI thread, so the
window builds large meshes in a process of its own (``fiedler.app.build_process``). Forced
here on a small mesh (``PROCESS_MIN_FACES = 0``) and driven through the real widgets: the
tree is the one the core builds, levels appear while it builds, and Cancel (clicked) stops
the build process at once."""

from __future__ import annotations

import numpy as np
import pytest
from processes import BUILD_PROCESS, process_pids

from .conftest import click, wait_build

pytestmark = pytest.mark.gui


def build_pids() -> list[int]:
    """Pids of this process's children running ``python -m fiedler.app.build_process``."""
    return process_pids(BUILD_PROCESS)


@pytest.fixture
def in_process(monkeypatch):
    from fiedler.app import workers

    monkeypatch.setattr(workers, "PROCESS_MIN_FACES", 0)


def test_a_build_in_its_own_process_gives_the_core_tree(qtbot, window, small_mesh, in_process):
    from fiedler.core.tree.builder import build_tree

    window.levels_spin.setValue(4)
    seen = []
    window.sceneChanged.connect(lambda key: seen.append(window.sides[key].scene.max_level))
    window.buildFinished.connect(lambda key, outcome: seen.append(outcome))

    def start():
        window.set_mesh(*small_mesh, "ellipsoid")
        qtbot.waitUntil(lambda: bool(build_pids()), timeout=10000)  # the build runs in a child

    assert wait_build(qtbot, window, start=start) == "done"
    qtbot.waitUntil(lambda: not build_pids(), timeout=10000)  # and it is gone once the tree is here
    scene = window.sides["original"].scene
    assert scene.final and scene.max_level == 4
    reference = build_tree(*small_mesh, 4)
    np.testing.assert_array_equal(scene.tree.labels, reference.labels)
    np.testing.assert_array_equal(scene.tree.vertices, reference.vertices)
    # Levels were shown while the child built: a scene of a level below 4 came before the build
    # ended (the signals are queued in order, so this does not depend on how fast the child is).
    assert "done" in seen and any(level < 4 for level in seen[:seen.index("done")]), seen
    assert window.view_a.renderer.scene is scene


def test_cancel_stops_the_build_process_at_once(qtbot, window, small_mesh, in_process):
    window.levels_spin.setValue(12)
    side = window.sides["original"]

    def start():
        window.set_mesh(*small_mesh, "ellipsoid")
        qtbot.waitUntil(lambda: side.scene is not None, timeout=30000)  # level 1 is on screen
        assert build_pids()
        click(qtbot, window.progress.cancel, window.progress.cancel.rect().center())

    assert wait_build(qtbot, window, start=start) == "cancelled"
    assert not build_pids()
    built = side.scene.max_level
    assert 1 <= built < 12 and f"levels 0–{built} can be explored" in window.progress.text.text()
    assert not window.progress.running
