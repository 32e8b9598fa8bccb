"""Issue 21, item 12 (the rest): building deeper (5 -> 7 levels here) continues the finished
tree from its last level (the tree built at once, array by array), keeps it on screen until the
new build passes it, and says so. The Levels box and the Build button, through real key and
mouse events."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtCore

from .conftest import wait_build

pytestmark = pytest.mark.gui


def test_a_deeper_build_keeps_the_levels_built_on_screen(qtbot, built):
    window = built
    side = window.sides["original"]
    assert side.scene.max_level == 5 and side.scene.final
    shown, statuses, steps = [], [], []
    window.model.events.build_step.connect(steps.append)
    window.sceneChanged.connect(lambda key: shown.append(window.sides[key].scene.max_level))
    window.model.events.build_status.connect(statuses.append)
    window.model.events.levels_available.connect(lambda n: shown.append(n))
    spin = window.levels_spin
    spin.setFocus()
    spin.selectAll()
    qtbot.keyClicks(spin, "7")
    assert window.model.levels == 7
    outcome = wait_build(qtbot, window, timeout=120000,
                         start=lambda: qtbot.mouseClick(window.build_button, QtCore.Qt.MouseButton.LeftButton))
    assert outcome == "done" and not window.dialogs, window.dialogs
    assert side.scene.max_level == 7 and side.scene.final
    assert shown and min(shown) >= 5, shown  # never back to a shallower tree while building
    assert any("deeper (5 → 7 levels, continuing from level 5)" in s and "stay on screen" in s
               for s in statuses), statuses
    # continued, not started again: the first level worked on is the sixth (level 5 -> 6)
    levels_worked = {int(s.split()[1]) for s in steps if s.startswith("level ")}
    assert levels_worked and min(levels_worked) == 6, steps
    assert "continued from the 5 built" in window.sides["original"].status
    import dataclasses

    from fiedler.core.tree.builder import build_tree

    at_once = build_tree(np.asarray(side.vertices), np.asarray(side.faces), 7, source=side.source)
    for field in dataclasses.fields(at_once):
        if field.name != "level_seconds":  # measured, not computed
            ours, theirs = getattr(side.scene.tree, field.name), getattr(at_once, field.name)
            assert (np.array_equal(ours, theirs, equal_nan=ours.dtype.kind == "f")
                    if isinstance(theirs, np.ndarray) else ours == theirs), field.name
    assert window.slider.value() <= 7
