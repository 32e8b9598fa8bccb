"""Viewer redraw time of one level-slider step on armadillo at level 12 (target < 100 ms).

A step writes the new per-triangle colours and nodal lines into the existing actors
and renders (no mesh is re-added). Measured with the window's own drawing code
(:class:`fiedler.widgets.scene_renderer.SceneRenderer`) in an off-screen plotter,
and also in a ``pyvistaqt.QtInteractor`` when a display is available (run under
``xvfb-run`` for that). The 12-level armadillo tree is built once and cached in
``benchmarks/out/armadillo-L12.npz``.

    .venv/bin/python benchmarks/bench_viewer.py
    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_viewer.py --igea

``--igea`` measures only the responsiveness of the real window on igea's 12-level tree (level
step, nodal lines, colour modes, a pick) beside a bare redraw of the same view, issue 21's target
(its own section of RESULTS.md).

``--dual`` measures issue 24's viewer target: with the dual mesh shown alone, how long after a
level is chosen (an arrow key on the slider, a level not seen before) the raw dual and then the
improved dual of armadillo's 12-level tree are on screen (its own section, ``viewer-dual``).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _results import machine_line, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
MESH = Path(os.environ.get("FIEDLER_SHARED_MESHES", HERE.parents[1] / "shared" / "meshes")) / "real" / "armadillo.obj"
CACHE = HERE / "out" / "armadillo-L12.npz"
LEVELS = 12
SIZE = (1000, 800)


def armadillo_tree():
    from fiedler.core.tree.treefile import load_tree, save_tree

    if CACHE.exists():
        return load_tree(CACHE), None
    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.tree.builder import build_tree

    mesh = load_mesh(MESH)
    start = time.perf_counter()
    tree = build_tree(mesh.vertices, mesh.faces, LEVELS, source=str(MESH))
    seconds = time.perf_counter() - start
    CACHE.parent.mkdir(exist_ok=True)
    save_tree(CACHE, tree)
    return tree, seconds


def steps(renderer, render, mode: str) -> tuple[list[float], list[float]]:
    """Seconds of every slider step 12 -> 11 -> ... -> 0 -> ... -> 12 in one colour mode:
    (array updates alone, updates + render)."""
    renderer.set_mode(mode)
    renderer.set_level(LEVELS)
    render()
    path = list(range(LEVELS - 1, -1, -1)) + list(range(1, LEVELS + 1))
    update, total = [], []
    for level in path:
        start = time.perf_counter()
        renderer.set_level(level)
        middle = time.perf_counter()
        render()
        end = time.perf_counter()
        update.append(middle - start)
        total.append(end - start)
    return update, total


def measure(plotter, scene) -> dict[str, tuple[list[float], list[float]]]:
    from fiedler.widgets.scene_renderer import SceneRenderer

    renderer = SceneRenderer(plotter)
    renderer.set_scene(scene, level=LEVELS)
    plotter.reset_camera()
    render = plotter.render_window.Render  # Plotter.render() skips off-screen plotters never shown
    render()
    out = {}
    for mode in ("patches", "details", "fiedler", "plain"):
        out[mode] = steps(renderer, render, mode)
    return out


def gl_renderer() -> str:
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=[64, 64])
    try:
        plotter.render_window.Render()
        caps = plotter.render_window.ReportCapabilities()
    finally:
        plotter.close()
    for line in caps.splitlines():
        if "renderer string" in line:
            return line.split(":", 1)[1].strip()
    return "unknown"


# ---------------------------------------------------------------------------- the real window
def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _tree_rss_mb() -> float:
    """Resident MB of this process and all its descendants (the build process and its
    helpers), from /proc."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as stat:
                    ppid = int(stat.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    total, stack = 0.0, [os.getpid()]
    while stack:
        pid = stack.pop()
        total += _rss_mb(pid)
        stack.extend(children.get(pid, []))
    return total


class FrameClock:
    """Time from an input event to the next frame VTK finishes drawing in a view."""

    def __init__(self, app, plotter) -> None:
        self.app = app
        self.frames: list[float] = []
        plotter.render_window.AddObserver("EndEvent", lambda *_: self.frames.append(time.perf_counter()))

    def time(self, send, timeout: float = 30.0) -> float:
        """Seconds from ``send()`` (an input event) to the end of the last frame it caused."""
        self.app.processEvents()
        start = time.perf_counter()
        self.frames.clear()
        send()
        deadline = start + timeout
        last = None
        # The frame caused by the event, then whatever follows until the queue is idle for 30 ms.
        while time.perf_counter() < deadline:
            self.app.processEvents()
            if self.frames and self.frames[-1] != last:
                last = self.frames[-1]
                quiet = time.perf_counter()
            if last is not None and time.perf_counter() - quiet > 0.03:
                break
            if last is None and time.perf_counter() - start > 5.0:
                print("  (no frame within 5 s of the event)", flush=True)
                break
            time.sleep(0.001)
        return (last if last is not None else time.perf_counter()) - start


class Heartbeat:
    """A 10 ms QTimer on the GUI thread; the longest gap between two ticks is the longest block."""

    def __init__(self, QtCore) -> None:
        self.ticks: list[float] = []
        self.timer = QtCore.QTimer()
        self.timer.setInterval(10)
        self.timer.timeout.connect(lambda: self.ticks.append(time.perf_counter()))

    def start(self) -> None:
        self.ticks = [time.perf_counter()]
        self.timer.start()

    def stop(self) -> float:
        self.timer.stop()
        gaps = [b - a for a, b in zip(self.ticks, self.ticks[1:], strict=False)]
        return max(gaps) if gaps else float("nan")

    def longest(self) -> tuple[float, float]:
        """(start, end) of the longest gap of the last run."""
        pairs = list(zip(self.ticks, self.ticks[1:], strict=False))
        return max(pairs, key=lambda p: p[1] - p[0]) if pairs else (0.0, 0.0)


class RenderLog:
    """Start and end of every frame VTK draws in the given plotters (StartEvent / EndEvent)."""

    def __init__(self, *plotters) -> None:
        self.frames: list[list[float]] = []
        for plotter in plotters:
            window = plotter.render_window
            window.AddObserver("StartEvent", lambda *_: self.frames.append([time.perf_counter(), None]))
            window.AddObserver("EndEvent", lambda *_: self._end())

    def _end(self) -> None:
        if self.frames and self.frames[-1][1] is None:
            self.frames[-1][1] = time.perf_counter()

    def within(self, start: float, end: float) -> list[float]:
        """Seconds of every frame drawn between ``start`` and ``end``."""
        return [b - a for a, b in self.frames if b is not None and a >= start - 1e-3 and b <= end + 1e-3]


def bare_redraw(plotter, repeats: int = 5) -> float:
    """Median seconds of one ``Render()`` of what a view shows now (the software renderer's floor)."""
    render = plotter.render_window.Render
    render()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        render()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def block_note(beat: Heartbeat, renders: RenderLog, plotter) -> str:
    """The longest GUI-thread block, the frames drawn inside it, and a bare redraw of the scene shown."""
    start, end = beat.longest()
    frames = renders.within(start, end)
    drawn = ", ".join(f"{f * 1000:.0f}" for f in frames) or "none"
    return (f"longest GUI-thread block {(end - start) * 1000:.0f} ms (10 ms QTimer heartbeat), holding "
            f"{len(frames)} render(s) of {drawn} ms; a bare redraw of the final scene takes "
            f"{bare_redraw(plotter) * 1000:.0f} ms")


def _shown_window():
    """The real main window at 1400x860, shown, and a function that waits until it is idle."""
    import tempfile

    from qtpy import QtWidgets

    from fiedler.app.main_window import MainWindow
    from fiedler.app.settings import Settings

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
    folder = tempfile.mkdtemp()
    window = MainWindow(Settings(Path(folder) / "viewer.ini"))
    window.resize(1400, 860)
    window.show()
    window.activateWindow()
    for _ in range(20):
        app.processEvents()
        time.sleep(0.01)

    def wait_idle(timeout=300.0):
        end = time.perf_counter() + timeout
        while (window.busy() or window._dual_timer.isActive()) and time.perf_counter() < end:
            app.processEvents()
            time.sleep(0.005)
        app.processEvents()

    return app, window, folder, wait_idle


def window_benchmark(repeats: int = 10) -> list[str]:
    """Input event -> rendered frame in the real MainWindow on armadillo level 12 (tree file)."""

    from qtpy import QtCore
    from qtpy.QtTest import QTest


    Qt = QtCore.Qt
    app, window, _folder, wait_idle = _shown_window()

    rows: list[tuple[str, list[float]]] = []
    notes: list[str] = []
    try:
        armadillo_tree()  # make sure the cache exists
        window.open_tree(str(CACHE))
        wait_idle()
        view = window.view_a
        clock = FrameClock(app, view.plotter)
        slider = window.slider.slider
        slider.setFocus()
        QTest.keyClick(slider, Qt.Key.Key_End)
        wait_idle()
        render = view.plotter.render_window.Render
        bare = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            render()
            bare.append(time.perf_counter() - t0)
        rows.append(("bare redraw (render_window.Render)", bare))
        print(f"  bare redraw: median {statistics.median(bare) * 1000:.0f} ms", flush=True)

        def measure(name, send, reset=None):
            times = []
            for _ in range(repeats):
                times.append(clock.time(send))
                wait_idle()
                if reset is not None:
                    reset()
                    wait_idle()
            rows.append((name, times))
            print(f"  {name}: median {statistics.median(times) * 1000:.0f} ms", flush=True)

        measure("nodal lines on/off (click)",
                lambda: QTest.mouseClick(window.lines_check, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                                                QtCore.QPoint(8, window.lines_check.height() // 2)))
        measure("reset camera (R)", lambda: QTest.keyClick(window, Qt.Key.Key_R))
        def combo_step(combo, mode: str, name: str) -> None:
            """Time one key on ``combo`` from the entry next to ``mode`` onto it, ``repeats`` times."""
            times = []
            for _ in range(repeats):
                target = combo.findData(mode)
                start_index = target - 1 if target > 0 else target + 1
                combo.setCurrentIndex(start_index)
                wait_idle()
                key = Qt.Key.Key_Down if target > start_index else Qt.Key.Key_Up
                combo.setFocus()
                times.append(clock.time(lambda key=key: QTest.keyClick(combo, key)))
                wait_idle()
            rows.append((name, times))
            print(f"  {name}: median {statistics.median(times) * 1000:.0f} ms", flush=True)

        combo = window.color_combo
        for mode in ("details", "fiedler", "plain", "patches"):
            combo_step(combo, mode, f"colour mode -> {mode} (key on the combo)")
        combo.setCurrentIndex(combo.findData("patches"))
        wait_idle()
        dual = window.dual_combo
        for mode in ("wireframe", "alone", "hidden"):
            combo_step(dual, mode, f"dual mode -> {mode} (key on the combo, dual cached)")
        dual.setCurrentIndex(dual.findData("hidden"))
        wait_idle()
        slider.setFocus()
        times = []
        for i in range(2 * repeats):
            key = Qt.Key.Key_Left if i % 2 == 0 else Qt.Key.Key_Right
            times.append(clock.time(lambda key=key: QTest.keyClick(slider, key)))
            wait_idle()
        rows.append(("slider step 12 <-> 11, patches (arrow key)", times))
        notes.append(f"RSS with armadillo's 12-level tree shown: {_tree_rss_mb():.0f} MB")

        # GUI thread while a tree builds (heartbeat), armadillo from the mesh.
        from fiedler.core.formats.loading import load_mesh

        beat = Heartbeat(QtCore)
        renders = RenderLog(window.view_a.plotter, window.view_b.plotter)
        mesh = load_mesh(MESH)
        window.levels_spin.setValue(LEVELS)
        beat.start()
        t0 = time.perf_counter()
        window.set_mesh(mesh.vertices, mesh.faces, str(MESH))
        wait_idle(600)
        beat.stop()
        notes.append(f"armadillo build of {LEVELS} levels in the window: {time.perf_counter() - t0:.1f} s, "
                     + block_note(beat, renders, view.plotter))
        notes.append(f"RSS after armadillo's build: {_tree_rss_mb():.0f} MB")

        # igea: time to the first picture (the input mesh), to level 0/1, and memory.
        igea = MESH.parent / "igea.ply"
        if igea.exists():
            from fiedler.core.mesh.shapes import icosphere

            # The reference: the same window with a small mesh, before igea is opened.
            window.levels_spin.setValue(3)
            window.set_mesh(*icosphere(3), "small sphere")
            wait_idle()
            rss_small = _tree_rss_mb()
            renderer = view.renderer
            window.levels_spin.setValue(LEVELS)
            beat.start()
            t0 = time.perf_counter()
            window.open_mesh(str(igea))
            first = level1 = None
            end = t0 + 600
            while time.perf_counter() < end:
                app.processEvents()
                now = time.perf_counter()
                if first is None and renderer.surface is not None and renderer.scene is None and clock.frames \
                        and clock.frames[-1] > t0:
                    first = now - t0
                side = window.sides["original"]
                if level1 is None and side.source == str(igea) and side.scene is not None \
                        and side.scene.max_level >= 1:
                    level1 = now - t0
                if not window.busy() and first is not None:
                    break
                time.sleep(0.002)
            beat.stop()
            built = time.perf_counter() - t0
            wait_idle()
            rss_built = _tree_rss_mb()
            notes.append(f"igea (134K vertices): input mesh on screen {first:.1f} s after open_mesh, level 1 at "
                         f"{level1:.1f} s, {LEVELS} levels built at {built:.1f} s; "
                         + block_note(beat, renders, view.plotter))
            notes.append(f"RSS of the viewer and its helper: {rss_small:.0f} MB with a small mesh, "
                         f"{rss_built:.0f} MB with igea's {LEVELS} levels")
            # The noisy comparison: Compare with noisy copy, clicked; then Close comparison.
            controller = window.compare
            ready = []
            controller.comparisonReady.connect(lambda: ready.append(True))
            left, none = Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier
            peak = [0.0]

            def sample_peak() -> None:
                peak[0] = max(peak[0], _tree_rss_mb())

            sampler = QtCore.QTimer()
            sampler.setInterval(500)
            sampler.timeout.connect(sample_peak)
            sampler.start()
            t0 = time.perf_counter()
            QTest.mouseClick(window.compare_button, left, none, window.compare_button.rect().center())
            end = t0 + 900
            while not ready and time.perf_counter() < end:
                app.processEvents()
                time.sleep(0.005)
            wait_idle()
            sampler.stop()
            rss_compared = _tree_rss_mb()
            notes.append(f"igea beside its noisy copy (amount {window.noise_amount.value():g}, {LEVELS} levels each, "
                         f"compared in {time.perf_counter() - t0:.1f} s): {rss_compared:.0f} MB "
                         f"(peak while it built {max(peak[0], rss_compared):.0f} MB; target < 3 GB)")
            QTest.mouseClick(window.close_compare_button, left, none, window.close_compare_button.rect().center())
            wait_idle()
            notes.append(f"RSS after closing the comparison: {_tree_rss_mb():.0f} MB (was {rss_compared:.0f} MB; "
                         f"igea alone {rss_built:.0f} MB)")
            window.levels_spin.setValue(3)
            window.set_mesh(*icosphere(3), "small sphere")
            wait_idle()
            notes.append(f"RSS after opening a small mesh: {_tree_rss_mb():.0f} MB (was {rss_built:.0f} MB; "
                         f"{rss_small:.0f} MB with the small mesh before igea)")
    finally:
        window.close()
        app.processEvents()
    lines = ["| interaction (armadillo, level 12) | median ms | max ms | target |", "|---|---|---|---|"]
    for name, times in rows:
        target = "< 100" if name.startswith("slider") else ("floor" if name.startswith("bare") else "< 150")
        med = statistics.median(times) * 1000
        ok = target == "floor" or med < float(target[2:])
        lines.append(f"| {name} | {med:.0f} | {max(times) * 1000:.0f} | {target}{'' if ok else ' (missed)'} |")
    return lines + [""] + [f"- {note}" for note in notes]


def main() -> None:
    import pyvista as pv

    from fiedler.widgets.model.scene import LevelScene

    tree, build_seconds = armadillo_tree()
    start = time.perf_counter()
    scene = LevelScene(tree)
    scene_seconds = time.perf_counter() - start
    results = {}
    if os.environ.get("BENCH_WINDOW_ONLY"):
        print("\n".join(window_benchmark()))
        return
    plotter = pv.Plotter(off_screen=True, window_size=list(SIZE))
    plotter.render_window.SetMultiSamples(0)
    try:
        results["off-screen Plotter"] = measure(plotter, scene)
    finally:
        plotter.close()
    window_lines = []
    if os.environ.get("DISPLAY"):
        window_lines = window_benchmark()
        from pyvistaqt import QtInteractor
        from qtpy import QtWidgets

        app = QtWidgets.QApplication.instance() or QtWidgets.QApplication([])
        window = QtWidgets.QMainWindow()
        from fiedler.widgets.mesh_view import MULTI_SAMPLES

        interactor = QtInteractor(window, multi_samples=MULTI_SAMPLES)
        window.setCentralWidget(interactor)
        window.resize(*SIZE)
        window.show()
        app.processEvents()
        try:
            results["QtInteractor (window)"] = measure(interactor, scene)
        finally:
            interactor.close()
            window.close()

    lines = [
        "## Viewer: level-slider step on armadillo, level 12",
        "",
        machine_line(),
        "",
        f"Refined mesh: {tree.vertices.shape[0]:,} vertices, {tree.faces.shape[0]:,} triangles; "
        f"{tree.levels} levels; window {SIZE[0]}x{SIZE[1]}; scene preparation (worker) {scene_seconds * 1000:.0f} ms"
        + (f"; tree build {build_seconds:.1f} s" if build_seconds else " (tree from cache)") + ".",
        "Each step writes colours and nodal lines in place, then renders; 24 steps per mode (12 -> 0 -> 12). "
        f"OpenGL: {gl_renderer()}; no multisampling. 'update' is the viewer's own work, 'step' adds the "
        "OpenGL render.",
        "",
        "| view | colour mode | update median / max (ms) | step median / max (ms) | step < 100 ms |",
        "|---|---|---|---|---|",
    ]
    for view, modes in results.items():
        for mode, (update, total) in modes.items():
            u_med, u_max = statistics.median(update) * 1000, max(update) * 1000
            med, worst = statistics.median(total) * 1000, max(total) * 1000
            lines.append(f"| {view} | {mode} | {u_med:.1f} / {u_max:.1f} | {med:.1f} / {worst:.1f} | "
                         f"{'yes' if med < 100 else 'no'} |")
    if window_lines:
        lines += ["", "### The real window: input event to rendered frame", "",
                  "QTest events on the real widgets of `MainWindow` (open a 12-level armadillo tree file, level 12), "
                  "timed from the event to the end of the last frame it caused (a VTK `EndEvent` observer), "
                  "10 repeats or more; 'bare redraw' is one `Render()` of the same view, the software renderer's "
                  "floor.", ""] + window_lines
    text = "\n".join(lines) + "\n"
    print(text)
    write_section("viewer", text)


# ---------------------------------------------------------------------------- igea responsiveness
IGEA = MESH.parent / "igea.ply"
IGEA_CACHE = HERE / "out" / "igea-L12.npz"
#: Issue 21: each interaction within one bare redraw of the same view + this many seconds.
BUDGET = 0.100


def igea_tree() -> float | None:
    """Build (once) and cache igea's 12-level tree; returns the build seconds (None: cached)."""
    if IGEA_CACHE.exists():
        return None
    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import save_tree

    mesh = load_mesh(IGEA)
    start = time.perf_counter()
    tree = build_tree(mesh.vertices, mesh.faces, LEVELS, source=str(IGEA))
    seconds = time.perf_counter() - start
    IGEA_CACHE.parent.mkdir(exist_ok=True)
    save_tree(IGEA_CACHE, tree)
    return seconds


def igea_benchmark(repeats: int = 8) -> str:
    """Input event -> last frame in the real window on igea's 12-level tree, beside a bare redraw
    of the same view in the same run: level step, nodal lines, colour modes, a pick."""

    from qtpy import QtCore
    from qtpy.QtTest import QTest


    Qt = QtCore.Qt
    build_seconds = igea_tree()
    load = os.getloadavg()
    app, window, _folder, wait_idle = _shown_window()

    rows: list[tuple[str, list[float]]] = []
    try:
        window.open_tree(str(IGEA_CACHE))
        wait_idle()
        view = window.view_a
        clock = FrameClock(app, view.plotter)
        slider = window.slider.slider
        slider.setFocus()
        QTest.keyClick(slider, Qt.Key.Key_End)
        QTest.keyClick(slider, Qt.Key.Key_Left)  # level 11: every mode has something to show
        wait_idle()
        render = view.plotter.render_window.Render
        bare = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            render()
            bare.append(time.perf_counter() - t0)
        rows.append(("bare redraw (render_window.Render)", bare))

        def measure(name, send):
            times = []
            for _ in range(repeats):
                times.append(clock.time(send))
                wait_idle()
            rows.append((name, times))
            print(f"  {name}: median {statistics.median(times) * 1000:.0f} ms", flush=True)

        slider.setFocus()
        steps = iter(range(10 ** 6))
        measure("level step 11 <-> 10 (arrow key)",
                lambda: QTest.keyClick(slider, Qt.Key.Key_Left if next(steps) % 2 == 0 else Qt.Key.Key_Right))
        measure("nodal lines on/off (click)",
                lambda: QTest.mouseClick(window.lines_check, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                                         QtCore.QPoint(8, window.lines_check.height() // 2)))
        combo = window.color_combo
        for mode in ("details", "fiedler", "patches"):
            times = []
            for _ in range(repeats):
                target = combo.findData(mode)
                combo.setCurrentIndex(target - 1 if target > 0 else target + 1)
                wait_idle()
                combo.setFocus()
                key = Qt.Key.Key_Down if combo.currentIndex() < target else Qt.Key.Key_Up
                times.append(clock.time(lambda key=key: QTest.keyClick(combo, key)))
                wait_idle()
            rows.append((f"colour mode -> {mode} (key on the combo)", times))
        interactor = view.plotter.interactor
        centre = interactor.rect().center()
        offsets = iter(range(10 ** 6))

        def pick():
            k = next(offsets) % 4
            QTest.mouseClick(interactor, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier,
                             centre + QtCore.QPoint(12 * (k - 2), 8 * (k % 2)))
        measure("pick a patch (click in the view)", pick)
        tree = window.sides["original"].scene.tree
        size = f"{tree.vertices.shape[0]:,} vertices, {tree.faces.shape[0]:,} refined triangles"
    finally:
        window.shutdown()
        window.close()
    floor = statistics.median(rows[0][1])
    lines = [
        "## Viewer responsiveness on igea (issue 21)",
        "",
        machine_line(),
        "",
        f"igea's {LEVELS}-level tree ({size}; "
        + (f"built in {build_seconds:.1f} s" if build_seconds else "from the cache") + ") in the real "
        f"`MainWindow` at 1400x860, OpenGL {gl_renderer()}; QTest events on the real widgets, timed from the "
        "event to the end of the last frame it caused; "
        f"{repeats} repeats each. Load average before the run: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} "
        "(2 cores shared with other jobs). Target: median within one bare redraw of the same view (same run) "
        f"+ {BUDGET * 1000:.0f} ms = {(floor + BUDGET) * 1000:.0f} ms.",
        "",
        "| interaction (igea, level 11) | median ms | max ms | median - bare redraw | within bare + 100 ms |",
        "|---|---|---|---|---|",
    ]
    for name, times in rows:
        med, worst = statistics.median(times), max(times)
        within = "floor" if name.startswith("bare") else ("yes" if med <= floor + BUDGET else "**no**")
        lines.append(f"| {name} | {med * 1000:.0f} | {worst * 1000:.0f} | {(med - floor) * 1000:+.0f} | {within} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- dual on screen
#: Issue 24: the improved dual of any level up to 12 of armadillo on screen within this many seconds.
DUAL_BUDGET = 1.0


def dual_benchmark() -> str:
    """Arrow key on the level slider -> raw dual drawn -> improved dual drawn, every level 0..12 of
    armadillo's 12-level tree in the real window, dual mode "alone", each level seen for the first time."""
    from qtpy import QtCore
    from qtpy.QtTest import QTest

    Qt = QtCore.Qt
    armadillo_tree()
    load = os.getloadavg()
    app, window, _folder, wait_idle = _shown_window()
    rows: list[tuple[int, float, float, int]] = []
    try:
        window.open_tree(str(CACHE))
        wait_idle()
        slider = window.slider.slider
        slider.setFocus()
        QTest.keyClick(slider, Qt.Key.Key_Home)
        wait_idle()
        combo = window.dual_combo
        combo.setFocus()
        while combo.currentData() != "alone":  # key presses on the combo, as a user chooses
            QTest.keyClick(combo, Qt.Key.Key_Down)
        wait_idle()
        view = window.view_a
        frames: list[float] = []
        view.plotter.render_window.AddObserver("EndEvent", lambda *_: frames.append(time.perf_counter()))
        ready: list[float] = []
        window.dualReady.connect(lambda _key: ready.append(time.perf_counter()))
        for level in range(1, LEVELS + 1):
            slider.setFocus()
            frames.clear()
            ready.clear()
            start = time.perf_counter()
            # the window's own event loop runs until the improved dual is drawn (as in the app: a
            # polling loop of processEvents and sleeps would take the GIL from the worker 1000 times a second)
            loop = QtCore.QEventLoop()
            window.dualReady.connect(loop.quit)
            QtCore.QTimer.singleShot(120000, loop.quit)
            QTest.keyClick(slider, Qt.Key.Key_Right)
            if not ready:
                loop.exec()
            window.dualReady.disconnect(loop.quit)
            first = (frames[0] - start) if frames else float("nan")
            improved = (ready[0] - start) if ready else float("nan")
            dual = window.duals.current_dual("original")
            rows.append((level, first, improved, 0 if dual is None else len(dual.vertices)))
            print(f"  level {level}: first frame {first * 1000:.0f} ms, improved dual {improved * 1000:.0f} ms",
                  flush=True)
            wait_idle()
    finally:
        window.shutdown()
        window.close()
    met = sum(1 for _, _, improved, _ in rows if improved <= DUAL_BUDGET)
    lines = [
        "## Viewer: the improved dual mesh on screen (issue 24)",
        "",
        machine_line(),
        "",
        f"armadillo's {LEVELS}-level tree in the real `MainWindow` at 1400x860 (OpenGL {gl_renderer()}), the dual "
        "mesh shown alone (chosen by keys on its combo box); each level chosen by an arrow key on the slider, "
        "the first time it is seen (no cache), timed from the key event to the first frame (the patches and the "
        "raw dual) and to the frame of the improved dual (`dualReady`). Load average before the run: "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}. Target: the improved dual within {DUAL_BUDGET:.0f} s "
        f"at every level; met at {met} of {len(rows)}.",
        "",
        "| level | dual vertices | first frame ms | improved dual on screen ms | within 1 s |",
        "|---|---|---|---|---|",
    ]
    for level, first, improved, nv in rows:
        lines.append(f"| {level} | {nv:,} | {first * 1000:.0f} | {improved * 1000:.0f} | "
                     f"{'yes' if improved <= DUAL_BUDGET else '**no**'} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if "--dual" in sys.argv:
        text = dual_benchmark()
        print(text)
        write_section("viewer-dual", text)
    elif "--igea" in sys.argv:
        text = igea_benchmark()
        print(text)
        write_section("viewer-igea", text)
    else:
        main()
