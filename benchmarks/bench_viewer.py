"""Viewer redraw time of one level-slider step on armadillo at level 12 (target < 100 ms).

A step writes the new per-triangle colours and nodal lines into the existing actors
and renders (no mesh is re-added). Measured with the window's own drawing code
(:class:`fiedler.widgets.scene_renderer.SceneRenderer`) in an off-screen plotter,
and also in a ``pyvistaqt.QtInteractor`` when a display is available (run under
``xvfb-run`` for that). The 12-level armadillo tree is built once and cached in
``benchmarks/out/armadillo-L12.npz``.

    .venv/bin/python benchmarks/bench_viewer.py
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
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.formats.loading import load_mesh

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


def main() -> None:
    import pyvista as pv

    from fiedler.widgets.model.scene import LevelScene

    tree, build_seconds = armadillo_tree()
    start = time.perf_counter()
    scene = LevelScene(tree)
    scene_seconds = time.perf_counter() - start
    results = {}
    plotter = pv.Plotter(off_screen=True, window_size=list(SIZE))
    plotter.render_window.SetMultiSamples(0)
    try:
        results["off-screen Plotter"] = measure(plotter, scene)
    finally:
        plotter.close()
    if os.environ.get("DISPLAY"):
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
    text = "\n".join(lines) + "\n"
    print(text)
    write_section("viewer", text)


if __name__ == "__main__":
    main()
