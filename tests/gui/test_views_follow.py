"""The dual mesh on both sides of a comparison, jobs that end before their slots are connected,
linked cameras that follow either view, and the progressive dual (issue 21, items 1-3; issue 24's
viewer part). Driven by real input events on the real widgets; what is drawn is read back from the
frame buffer without rendering again."""

from __future__ import annotations

import numpy as np
import pytest
from qtpy import QtCore

from .conftest import wait_build

pytestmark = pytest.mark.gui

LEFT = QtCore.Qt.MouseButton.LeftButton
NONE = QtCore.Qt.KeyboardModifier.NoModifier


def drawn_frame(view) -> np.ndarray:
    """The frame a view last drew, read back from its render window without rendering it again."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    grab = vtkWindowToImageFilter()
    grab.SetInput(view.plotter.render_window)
    grab.ShouldRerenderOff()
    grab.ReadFrontBufferOff()
    grab.Update()
    image = grab.GetOutput()
    w, h, _ = image.GetDimensions()
    return vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, -1).copy()


def choose_dual(qtbot, window, mode: str) -> None:
    """Choose a dual mode with the keyboard on the Dual mesh combo box (no popup)."""
    from fiedler.widgets.model.viewer import DUAL_MODES

    combo = window.dual_combo
    combo.setFocus()
    target = list(DUAL_MODES).index(mode)
    while combo.currentIndex() != target:
        key = QtCore.Qt.Key.Key_Down if combo.currentIndex() < target else QtCore.Qt.Key.Key_Up
        qtbot.keyClick(combo, key)
    assert window.model.dual_mode == mode


def dual_shown(window, key: str) -> bool:
    side = window.sides[key]
    renderer = side.view.renderer
    return (side.scene is not None and renderer.dual is not None and renderer.dual_actor is not None
            and renderer.dual.level == side.scene.clamp(window.level) and not getattr(renderer.dual, "raw", False))


# ------------------------------------------------------------------ item 1
@pytest.fixture
def quick_duals(monkeypatch):
    """Dual-mesh jobs end inside ``worker.start()``, before it returns, as a quick job can on a
    loaded machine (the worker thread runs before the GUI thread connects anything more)."""
    from superqt.utils._qthreading import WorkerBase

    original = WorkerBase.start

    def start(worker):
        func = getattr(worker, "_func", None)
        if "dual" not in getattr(func, "__name__", ""):
            return original(worker)
        worker._worker_set.add(worker)
        worker._finished.connect(worker._set_discard)
        worker.run()

    monkeypatch.setattr(WorkerBase, "start", start)


def test_a_dual_job_that_ends_before_start_returns_is_not_lost(qtbot, built, quick_duals):
    """A worker whose job ends before ``start()`` returns (a cached or tiny level on a loaded
    machine) still clears the side's dual worker: the next level gets its dual too."""
    window = built
    choose_dual(qtbot, window, "wireframe")
    for level in (2, 3, 2):
        window.slider.setFocus()
        while window.slider.value() != level:
            key = QtCore.Qt.Key.Key_Right if window.slider.value() < level else QtCore.Qt.Key.Key_Left
            qtbot.keyClick(window.slider.slider, key)
        qtbot.waitUntil(lambda: dual_shown(window, "original"), timeout=60000)
        assert window.sides["original"].dual_worker is None
    assert not window.busy()


def test_an_arrow_key_starts_the_levels_dual_jobs_before_its_frame_is_drawn(qtbot, built, monkeypatch):
    """Issue 24: a level chosen by a key gets its raw and improved dual jobs from the key event
    itself, before the level's frame is drawn (no timer in between); each job runs once and the
    improved mesh is shown once."""
    window = built
    choose_dual(qtbot, window, "alone")
    qtbot.waitUntil(lambda: dual_shown(window, "original") and not window.busy(), timeout=60000)
    events: list[str] = []
    real_start = window._start

    def start(func, *args, **kwargs):
        events.append(func.__name__)
        return real_start(func, *args, **kwargs)

    monkeypatch.setattr(window, "_start", start)
    window.view_a.plotter.render_window.AddObserver("EndEvent", lambda *_: events.append("frame"))
    shown: list[str] = []
    window.dualReady.connect(shown.append)
    window.slider.slider.setFocus()
    level = window.slider.value() - 1
    qtbot.keyClick(window.slider.slider, QtCore.Qt.Key.Key_Left)
    assert window.level == level
    qtbot.waitUntil(lambda: dual_shown(window, "original") and not window.busy(), timeout=60000)
    jobs = [e for e in events if e != "frame"]
    assert sorted(jobs) == ["dual_job", "raw_dual_job"]  # once each
    assert "frame" in events and events.index("frame") > max(events.index(j) for j in jobs)
    assert shown == ["original"]
    assert window.current_dual().level == level


def test_the_second_mesh_of_compare_gets_its_dual(qtbot, window, tmp_path, monkeypatch, quick_duals):
    """File > Compare with mesh… with the dual drawn: the right view gets its dual and its
    "Dual V / F", at this level and after a level change."""
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.widgets.stats_panel import StatsPanel

    from .test_comparison import compare_by_shortcut

    v, f = ellipsoid(1.0, 0.7, 0.5, 3)
    turn = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    save_mesh(str(tmp_path / "a.ply"), v, f)
    save_mesh(str(tmp_path / "turned.ply"), 3.0 * v @ turn.T + [5.0, 0.0, 0.0], f)
    window.levels_spin.setValue(4)
    assert wait_build(qtbot, window, start=lambda: window.open_mesh(str(tmp_path / "a.ply"))) == "done"
    choose_dual(qtbot, window, "wireframe")
    qtbot.waitUntil(lambda: dual_shown(window, "original"), timeout=60000)
    compare_by_shortcut(qtbot, window, window.compare, monkeypatch, tmp_path / "turned.ply")
    for level in (window.level, 2):
        window.model.level = level
        qtbot.waitUntil(lambda: dual_shown(window, "noisy") and dual_shown(window, "original"), timeout=60000)
        qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
        stats: StatsPanel = window.stats
        assert stats.cells[("dual", 1)].text() != "–"
        dual = window.sides["noisy"].view.renderer.dual
        assert stats.cells[("dual", 1)].text() == f"{dual.vertices.shape[0]:,} / {dual.faces.shape[0]:,}"
        # drawn where B is drawn (B's own coordinates, moved for viewing like its surface)
        surface = window.view_b.renderer.surface
        lo, hi = np.asarray(surface.bounds).reshape(3, 2).T
        points = np.asarray(window.view_b.renderer._dual_mesh.points)
        size = np.linalg.norm(hi - lo)
        assert (points >= lo - 0.05 * size).all() and (points <= hi + 0.05 * size).all()


# ------------------------------------------------------------------ item 2
def drag(qtbot, widget, start: QtCore.QPoint, end: QtCore.QPoint, steps: int = 6) -> None:
    """A real left-button drag through VTK's interactor (press, moves, release)."""
    from qtpy import QtGui, QtWidgets

    def send(kind, pos, buttons):
        local = QtCore.QPointF(pos)
        event = QtGui.QMouseEvent(kind, local, widget.mapToGlobal(local), LEFT, buttons, NONE)
        QtWidgets.QApplication.sendEvent(widget, event)

    send(QtCore.QEvent.Type.MouseButtonPress, start, LEFT)
    for k in range(1, steps + 1):
        send(QtCore.QEvent.Type.MouseMove, start + (end - start) * (k / steps), LEFT)
        qtbot.wait(10)
    send(QtCore.QEvent.Type.MouseButtonRelease, end, QtCore.Qt.MouseButton.NoButton)


@pytest.mark.parametrize("dragged", ["view_b", "view_a"])
def test_linked_cameras_follow_either_view(qtbot, built, dragged):
    """Noisy copy: a drag in either view redraws the other with the moved camera (the frame
    it shows changes, read back without rendering)."""
    window = built
    with qtbot.waitSignal(window.buildFinished, timeout=120000,
                          check_params_cb=lambda key, outcome: key == "noisy"):
        qtbot.mouseClick(window.compare_button, LEFT)
    qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
    qtbot.wait(100)
    moved = getattr(window, dragged)
    other = window.view_a if dragged == "view_b" else window.view_b
    assert moved.plotter.renderer.camera is other.plotter.renderer.camera
    before = drawn_frame(other)
    widget = moved.plotter.interactor
    centre = widget.rect().center()
    drag(qtbot, widget, centre, centre + QtCore.QPoint(120, 40))
    qtbot.waitUntil(lambda: np.abs(drawn_frame(other).astype(int) - before).sum() > 0, timeout=3000)
    # ... and the other view's frame is the one the shared camera gives (a fresh render of it)
    after = drawn_frame(other)
    other.plotter.render()
    np.testing.assert_array_equal(drawn_frame(other), after)


# ------------------------------------------------------------------ item 3 (and issue 24's viewer part)
def radius_ratios(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """2 r_in / r_circ of every triangle, from the side lengths (the test's own formula)."""
    p = vertices[faces]
    a = np.linalg.norm(p[:, 1] - p[:, 2], axis=1)
    b = np.linalg.norm(p[:, 2] - p[:, 0], axis=1)
    c = np.linalg.norm(p[:, 0] - p[:, 1], axis=1)
    s = 0.5 * (a + b + c)
    return np.clip(8.0 * (s - a) * (s - b) * (s - c) / (a * b * c), 0.0, 1.0)


def choose_colour(qtbot, window, mode: str) -> None:
    from fiedler.widgets.model.scene import COLOR_MODES

    combo = window.color_combo
    combo.setFocus()
    target = list(COLOR_MODES).index(mode)
    while combo.currentIndex() != target:
        key = QtCore.Qt.Key.Key_Down if combo.currentIndex() < target else QtCore.Qt.Key.Key_Up
        qtbot.keyClick(combo, key)
    assert window.model.color_mode == mode


def test_quality_shows_the_raw_dual_at_once_then_the_improved_one(qtbot, built, monkeypatch):
    """Dual mesh quality at a level not seen before: a word at once ("Computing the dual mesh…"),
    the raw dual as soon as it is made, "Improving … dual mesh…" with a bar in the status line,
    and the improved mesh in its place when ready; never an empty colour bar without a word."""
    import threading

    from fiedler.app import workers
    from fiedler.widgets.model.colors import map_values

    window = built
    raw_go, improved_go = threading.Event(), threading.Event()
    real_raw, real_dual = workers.raw_dual_job, workers.dual_job

    def raw_dual_job(*args):
        raw_go.wait(30)
        return real_raw(*args)

    def dual_job(scene, level, alpha=0.0, progress=None):
        progress(0.25)
        improved_go.wait(30)
        return real_dual(scene, level, alpha)

    monkeypatch.setattr(workers, "raw_dual_job", raw_dual_job)
    monkeypatch.setattr(workers, "dual_job", dual_job)
    renderer = window.view_a.renderer
    try:
        choose_colour(qtbot, window, "quality")
        qtbot.waitUntil(lambda: window.dual_status.isVisible(), timeout=3000)
        assert "Improving the dual mesh" in window.dual_status.text() and window.dual_bar.isVisible()
        qtbot.waitUntil(lambda: window.dual_bar.maximum() == 1000 and window.dual_bar.value() == 250, timeout=3000)
        # nothing to colour yet: the view says what it waits for
        assert renderer._note.GetVisibility() and "Computing the dual mesh" in renderer._note.GetInput()
        raw_go.set()
        qtbot.waitUntil(lambda: renderer.dual is not None and renderer.dual.raw, timeout=5000)
        assert renderer.dual_actor.GetVisibility() and renderer._bar.GetVisibility()
        assert "improving" in renderer._note.GetInput()
        mesh = renderer._dual_mesh
        np.testing.assert_array_equal(np.asarray(mesh.cell_data["quality_rgb"]),
                                      map_values(radius_ratios(np.asarray(mesh.points, float),
                                                               renderer.dual.faces), 0.0, 1.0, "quality"))
        assert window.dual_status.isVisible()  # still improving
        improved_go.set()
        qtbot.waitUntil(lambda: renderer.dual is not None and not renderer.dual.raw, timeout=60000)
        qtbot.waitUntil(lambda: not window.dual_status.isVisible() and not window.dual_bar.isVisible(), timeout=3000)
        assert renderer.dual_actor.GetVisibility() and renderer._bar.GetVisibility()
        assert not renderer._note.GetVisibility()
    finally:
        raw_go.set()
        improved_go.set()
        qtbot.waitUntil(lambda: not window.busy(), timeout=60000)
