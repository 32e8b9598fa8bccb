"""A dual mesh that cannot be made is reported once, and the window stays usable."""

from __future__ import annotations

import pytest

from fiedler.app import workers

pytestmark = pytest.mark.gui


@pytest.mark.worker_error
def test_dual_failure_shown_once(qtbot, built, monkeypatch):
    def broken(scene, level, alpha=0.0, progress=None):
        raise ValueError("no dual today")

    monkeypatch.setattr(workers, "dual_job", broken)
    built.slider.set_value(2)
    with qtbot.waitSignal(built.jobFinished, timeout=10000,
                          check_params_cb=lambda what: what == "Computing the dual mesh"):
        built.set_dual_mode("wireframe")
    qtbot.waitUntil(lambda: not built.busy(), timeout=10000)
    assert sum("no dual today" in text for _, text in built.dialogs) == 1
    built.set_dual_mode("alone")
    built.set_dual_mode("wireframe")
    qtbot.wait(400)
    qtbot.waitUntil(lambda: not built.busy(), timeout=10000)
    assert sum("no dual today" in text for _, text in built.dialogs) == 1
    built.slider.set_value(3)  # the view still follows the slider
    assert built.view_a.renderer.level == 3
