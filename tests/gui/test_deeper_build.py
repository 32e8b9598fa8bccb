"""Issue 21, item 12 (the rest): building deeper (5 -> 7 levels here) keeps the finished tree
on screen until the new build passes it, and says so. The Levels box and the Build button,
through real key and mouse events."""

from __future__ import annotations

import pytest
from qtpy import QtCore

from .conftest import wait_build

pytestmark = pytest.mark.gui


def test_a_deeper_build_keeps_the_levels_built_on_screen(qtbot, built):
    window = built
    side = window.sides["original"]
    assert side.scene.max_level == 5 and side.scene.final
    shown, statuses = [], []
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
    assert any("deeper (5 → 7 levels)" in s and "stay on screen" in s for s in statuses), statuses
    assert window.slider.value() <= 7
