"""Issue 11, point 4: opening a small mesh or closing the comparison gives the memory back.

What the window showed before must be garbage once it is replaced: the tree, its scene, the
refined surface drawn from it and the dual meshes and Fiedler vectors computed from it on
workers (whose slots Qt keeps from C++, out of the garbage collector's sight). Checked
with weak references after ``gc.collect()``; the window is driven through File > Open mesh
(the dialog stood in for) and the Compare / Close comparison buttons, clicked.
"""

from __future__ import annotations

import gc
import weakref

import pytest
from qtpy import QtCore, QtWidgets

from fiedler.core.formats.loading import save_mesh
from fiedler.core.mesh.shapes import ellipsoid, icosphere

from .conftest import click
from .test_promises import _click_menu_item

pytestmark = pytest.mark.gui
Qt = QtCore.Qt


@pytest.fixture
def files(tmp_path):
    """A 642-vertex ellipsoid (the mesh first shown) and a 42-vertex sphere (the small one)."""
    first, small = tmp_path / "first.ply", tmp_path / "small.ply"
    save_mesh(first, *ellipsoid(1.0, 0.7, 0.5, 3))
    save_mesh(small, *icosphere(1))
    return first, small


@pytest.fixture
def open_dialog(monkeypatch):
    """File > Open mesh answers with ``open_dialog.answer`` (Qt's own dialog is what is stood in for)."""
    class Dialog:
        answer = ""

    monkeypatch.setattr(QtWidgets.QFileDialog, "getOpenFileName",
                        staticmethod(lambda *args, **kwargs: (Dialog.answer, "")))
    return Dialog


def _open_from_the_menu(qtbot, window, dialog, path) -> None:
    dialog.answer = str(path)
    with qtbot.waitSignal(window.buildFinished, timeout=60000,
                          check_params_cb=lambda key, outcome: key == "original" and outcome == "done"):
        _click_menu_item(qtbot, window, ["File", "Open mesh"])
    _settle(qtbot, window)


def _settle(qtbot, window) -> None:
    """Every job ended (builds, duals, Fiedler vectors) and their queued signals delivered."""
    qtbot.waitUntil(lambda: not window.busy() and not window._dual_timer.isActive(), timeout=60000)
    qtbot.wait(50)


def _choose(qtbot, combo, key: str) -> None:
    """Select ``key`` in a combo with the keyboard (Home, then Down until it is current)."""
    combo.setFocus()
    qtbot.keyClick(combo, Qt.Key.Key_Home)
    while combo.currentData() != key:
        qtbot.keyClick(combo, Qt.Key.Key_Down)


def _held(window, key: str) -> dict[str, weakref.ref]:
    """Weak references to what a side shows: its tree, scene, drawn surface and computed dual."""
    side = window.sides[key]
    scene = side.scene
    base = getattr(scene, "base", scene)  # the comparison shows a MatchedScene over the plain one
    refs = {"tree": weakref.ref(base.tree), "scene": weakref.ref(scene), "base scene": weakref.ref(base),
            "surface": weakref.ref(side.view.renderer.surface)}
    if side.view.renderer.dual is not None:
        refs["dual"] = weakref.ref(side.view.renderer.dual)
    return refs


def _alive(refs: dict[str, weakref.ref]) -> list[str]:
    gc.collect()
    return [name for name, ref in refs.items() if ref() is not None]


def test_opening_a_small_mesh_lets_the_previous_tree_go(qtbot, window, files, open_dialog):
    first, small = files
    window.levels_spin.setValue(4)
    _open_from_the_menu(qtbot, window, open_dialog, first)
    # The dual (wireframe) and the Fiedler colours make the window run its dual and Fiedler jobs.
    _choose(qtbot, window.dual_combo, "wireframe")
    _settle(qtbot, window)
    _choose(qtbot, window.color_combo, "fiedler")
    _settle(qtbot, window)
    assert window.view_a.renderer.dual is not None
    assert window.sides["original"].scene.fiedler_values(window.level) is not None
    held = _held(window, "original")
    window.levels_spin.setValue(2)
    _open_from_the_menu(qtbot, window, open_dialog, small)
    assert window.sides["original"].vertices.shape[0] == 42
    assert _alive(held) == []


def test_closing_the_noisy_comparison_lets_its_tree_go(qtbot, window, files, open_dialog):
    first, _small = files
    window.levels_spin.setValue(4)
    _open_from_the_menu(qtbot, window, open_dialog, first)
    _choose(qtbot, window.dual_combo, "wireframe")
    _settle(qtbot, window)
    controller = window.compare
    with qtbot.waitSignal(controller.comparisonReady, timeout=120000):
        click(qtbot, window.compare_button, window.compare_button.rect().center())
    _settle(qtbot, window)
    assert window.view_b.isVisible() and window.view_b.renderer.dual is not None
    held = _held(window, "noisy")
    comparison = weakref.ref(controller.comparison)
    with qtbot.waitSignal(controller.comparisonCleared, timeout=5000):
        click(qtbot, window.close_compare_button, window.close_compare_button.rect().center())
    _settle(qtbot, window)
    assert not window.view_b.isVisible()
    assert _alive(held) == [] and comparison() is None
    assert window.sides["noisy"].vertices is None and window.sides["noisy"].faces is None
