"""``fiedler render``: the viewer's pictures without a window (off-screen VTK), for figures and slides.

    fiedler render TREE_OR_MESH --level J --color patches|details|fiedler|quality|plain [--dual] -o OUT.png

A mesh is given its tree first (``--levels``, default 10 or ``J`` if deeper); a tree file (``.npz``)
is used as it is.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from fiedler.app.cmd_common import (
    ProgressBar,
    add_json,
    add_levels,
    add_seed,
    at_least,
    c_output_captured,
    check_outputs,
    load_tree_or_mesh,
    print_json,
    step,
    tree_levels,
)
from fiedler.core.errors import ExportError, FiedlerError

DEFAULT_SIZE = (1200, 900)
# Literal copy of widgets.model.scene.COLOR_MODES (the parser imports no numerics; a test keeps them equal).
COLOR_MODES = ("patches", "details", "fiedler", "quality", "plain")


def register(subparsers, parents: list[argparse.ArgumentParser] = ()) -> None:
    """Add the ``render`` sub-command."""
    parser = subparsers.add_parser(
        "render", help="render a view of a tree or mesh to a PNG, off-screen", parents=list(parents),
        description="Render the viewer's view of one level to a PNG without opening a window.")
    parser.add_argument("input", metavar="TREE_OR_MESH", help="a tree file (.npz) or a mesh (.obj .off .ply .stl)")
    parser.add_argument("--level", "-j", type=at_least(0), default=4, help="level to show (default 4)")
    parser.add_argument("--color", choices=list(COLOR_MODES), default="patches", help="colour mode")
    parser.add_argument("--dual", action="store_true", help="draw the dual mesh of the level as a wireframe")
    parser.add_argument("--no-lines", action="store_true", help="do not draw the nodal lines")
    add_levels(parser)
    add_seed(parser)
    parser.add_argument("--size", type=at_least(16), nargs=2, metavar=("W", "H"), default=DEFAULT_SIZE,
                        help="picture size in pixels (default 1200 900)")
    parser.add_argument("--azimuth", type=float, default=0.0, help="turn the camera about the view-up axis (degrees)")
    parser.add_argument("--elevation", type=float, default=0.0, help="raise the camera (degrees)")
    parser.add_argument("-o", "--output", required=True, help="PNG file to write")
    add_json(parser)
    parser.set_defaults(func=run)


def load_scene(path: str, levels: int, seed: int = 0, bar: ProgressBar | None = None):
    """A scene from a tree file, or from a mesh whose tree is built to ``levels``."""
    from fiedler.widgets.model.scene import LevelScene

    tree, _ = load_tree_or_mesh(str(path), levels, seed, bar, 0.0, 0.8)
    return LevelScene(tree)


def _quiet_vtk_without_display() -> None:
    """Without a display VTK falls back to off-screen OpenGL by itself; hide its X warning."""
    if os.environ.get("DISPLAY"):
        return
    from vtkmodules.vtkCommonCore import vtkLogger

    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)


def render_scene(scene, output: str | Path, level: int, color: str = "patches", dual: bool = False,
                 lines: bool = True, size: tuple[int, int] = DEFAULT_SIZE, azimuth: float = 0.0,
                 elevation: float = 0.0) -> Path:
    """Render one view of ``scene`` to a PNG off-screen (written atomically)."""
    import pyvista as pv

    from fiedler.widgets.mesh_view import BACKGROUND, BACKGROUND_TOP, save_screenshot
    from fiedler.widgets.model.scene import compute_dual
    from fiedler.widgets.scene_renderer import SceneRenderer

    output = Path(output)
    if output.suffix.lower() != ".png":
        raise ExportError(output, "the picture must be a .png file")
    _quiet_vtk_without_display()
    plotter = pv.Plotter(off_screen=True, window_size=[int(size[0]), int(size[1])])
    try:
        plotter.set_background(BACKGROUND, top=BACKGROUND_TOP)
        renderer = SceneRenderer(plotter)
        renderer.mode = color
        renderer.show_lines = lines
        renderer.dual_mode = "wireframe" if dual else "hidden"
        renderer.set_scene(scene, level=level)
        if dual or color == "quality":
            renderer.set_dual(compute_dual(scene.tree, renderer.level))
        plotter.reset_camera()
        plotter.camera.zoom(1.25)
        if azimuth:
            plotter.camera.azimuth = azimuth
        if elevation:
            plotter.camera.elevation = elevation
        return save_screenshot(plotter, output)
    finally:
        plotter.close()


def run(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.input], {args.output: (".png",)})
    bar = ProgressBar.for_args(args)
    try:
        scene = load_scene(args.input, tree_levels(args, max(args.level, 1)), args.seed, bar)
        if args.level > scene.max_level:
            raise FiedlerError(f"{args.input}: the tree has {scene.max_level} levels, level {args.level} does not "
                               "exist")
        bar.update(0.85, "rendering")
        with step("rendering", args.input), c_output_captured():
            path = render_scene(scene, args.output, args.level, args.color, args.dual, not args.no_lines,
                                tuple(args.size), args.azimuth, args.elevation)
        bar.update(1.0, "done")
    finally:
        bar.finish()
    if args.json:
        print_json({"input": str(args.input), "output": str(path), "level": args.level, "color": args.color,
                    "dual": bool(args.dual), "size": list(args.size)})
    else:
        print(f"wrote {path} (level {args.level}, {args.color}{', dual' if args.dual else ''})")
    return 0
