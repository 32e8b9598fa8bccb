"""``fiedler remesh``, ``fiedler decimate`` and ``fiedler quality``: meshes from a tree, and their quality."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fiedler.core.errors import FiedlerError
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh.quality import mesh_quality

JSON_KEYS = ("V", "F", "rr_mean", "rr_min", "rr_good_pct", "euler", "nonmanifold_edges")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the meshing sub-commands to the ``fiedler`` parser."""
    p = sub.add_parser("remesh", help="uniform dual mesh of one level of the tree",
                       description="Write the dual triangulation of the patches at one level of a Fiedler tree "
                                   "(a mesh input is first built to --levels levels). Where the level has a few "
                                   "closed-ball violations, the patches involved are merged with their siblings "
                                   "into their parents (reported; --no-repair keeps the plain level).")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--level", type=int, required=True, help="tree level to mesh (2^level vertices)")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="vertex positions: 0 centres of mass (best triangles) .. 1 quadric points (features)")
    p.add_argument("--levels", type=int, default=None, help="levels to build for a mesh input (default --level)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tree build for a mesh input")
    p.add_argument("--clean", action=argparse.BooleanOptionalAction, default=None,
                   help="improve the triangles: edge flips and moving each vertex within its own patch (keeps "
                        "the topology; default: on for --alpha 0, off otherwise)")
    p.add_argument("--repair", action=argparse.BooleanOptionalAction, default=True,
                   help="where the level violates the closed-ball property, merge the patches involved (with "
                        "their siblings) into their parents so the mesh is a manifold (default: on)")
    p.add_argument("--strict-level", dest="repair", action="store_false",
                   help="the plain level mesh, violations and all (same as --no-repair)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply also keeps each vertex's patch)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the mesh's statistics")
    p.set_defaults(func=_remesh)

    p = sub.add_parser("decimate", help="quadric-error mesh with a given number of vertices",
                       description="Merge tree patches cheapest quadric error first down to N patches and write "
                                   "the dual triangulation.")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--vertices", type=int, required=True, help="target number of vertices")
    p.add_argument("--alpha", type=float, default=0.0, help="vertex positions, 0 (centres of mass) .. 1 (quadrics)")
    p.add_argument("--levels", type=int, default=None,
                   help="levels to build for a mesh input (default: enough for the target)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tree build for a mesh input")
    p.add_argument("--clean", action=argparse.BooleanOptionalAction, default=None,
                   help="improve the triangles: edge flips and moving each vertex within its own patch (keeps "
                        "the topology; default: on for --alpha 0, off otherwise)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply also keeps each vertex's patch)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the mesh's statistics")
    p.set_defaults(func=_decimate)

    p = sub.add_parser("quality", help="triangle quality and topology of a mesh",
                       description="Radius ratios (2 r / R), angles and topology counts of a triangle mesh.")
    p.add_argument("mesh", help="mesh file (.obj, .ply, .off, .stl)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_quality)


def _check_alpha(alpha: float) -> float:
    if not 0.0 <= float(alpha) <= 1.0:
        raise FiedlerError(f"--alpha must be between 0 and 1, not {alpha}")
    return float(alpha)


def _tree(path: str, levels: int, seed: int):
    from fiedler.app.cmd_tree import load_tree_or_mesh

    start = time.perf_counter()
    tree, repairs = load_tree_or_mesh(path, levels, seed=seed)
    return tree, repairs, time.perf_counter() - start


def _write(path: str, mesh, vertices: np.ndarray, faces: np.ndarray) -> None:
    vertex_data = {"patch": mesh.patch_ids.astype(np.int64)} if path.lower().endswith(".ply") else None
    save_mesh(path, vertices, faces, vertex_data=vertex_data)


def _finish(args: argparse.Namespace, tree, mesh, seconds: float, extra: dict, note: str = "") -> int:
    vertices, faces = mesh.vertices, mesh.faces
    raw = mesh_quality(vertices, faces)
    result = {key: raw[key] for key in JSON_KEYS}
    result.update(boundary_edges=raw["boundary_edges"], duplicate_faces=raw["duplicate_faces"],
                  degenerate_faces=raw["degenerate_faces"], manifold=raw["manifold"])
    clean = args.clean if args.clean is not None else extra.get("alpha", 0.0) == 0.0
    if clean and not mesh.report.ok:
        result["flips"] = 0
        result["clean_skipped"] = "the closed-ball property does not hold: the dual is left raw"
    elif clean:
        from fiedler.core.dual.complex import clean_dual

        t0 = time.perf_counter()
        mesh, stats = clean_dual(tree, mesh)
        vertices, faces = mesh.vertices, mesh.faces
        seconds += time.perf_counter() - t0
        cleaned = mesh_quality(vertices, faces)
        result["raw"] = {key: raw[key] for key in JSON_KEYS}
        result.update({key: cleaned[key] for key in JSON_KEYS})
        result.update(stats)
    result["seconds"] = seconds
    result["closed_ball"] = mesh.report.as_dict()
    result.update(extra)
    _write(args.output, mesh, vertices, faces)
    if args.json:
        print(json.dumps(result))
    else:
        ok = "closed-ball property holds" if mesh.report.ok else f"{mesh.report.violations} closed-ball violations"
        print(f"wrote {args.output}: {result['V']} vertices, {result['F']} triangles, Euler {result['euler']}, "
              f"radius ratio mean {_fmt(result['rr_mean'])} min {_fmt(result['rr_min'])}, "
              f"{_fmt(result['rr_good_pct'], 1)} % >= 0.5; {ok}{'; ' + note if note else ''} "
              f"({seconds * 1000:.0f} ms)")
    return 0


def _fmt(value, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _remesh(args: argparse.Namespace) -> int:
    from fiedler.core.dual.complex import uniform_mesh

    alpha = _check_alpha(args.alpha)
    if args.level < 0:
        raise FiedlerError(f"--level must be >= 0, not {args.level}")
    levels = args.level if args.levels is None else args.levels
    tree, repairs, load_seconds = _tree(args.input, levels, args.seed)
    if args.level > tree.levels:
        raise FiedlerError(f"{args.input}: level {args.level} is deeper than the tree's {tree.levels} levels")
    start = time.perf_counter()
    # the clean-up is left to _finish, which reports the raw mesh beside the cleaned one
    uniform = uniform_mesh(tree, args.level, repair=args.repair, clean=False, alpha=alpha)
    seconds = time.perf_counter() - start
    extra = {"level": args.level, "alpha": alpha, "load_seconds": load_seconds, "repairs": repairs,
             "closed_ball_repair": dict(uniform.as_dict(), enabled=bool(args.repair), message=uniform.summary())}
    return _finish(args, tree, uniform.mesh, seconds, extra, note=uniform.summary())


def _decimate(args: argparse.Namespace) -> int:
    from fiedler.core.analysis.decimate import decimate

    alpha = _check_alpha(args.alpha)
    if args.vertices < 4:
        raise FiedlerError(f"--vertices must be at least 4, not {args.vertices}")
    levels = args.levels
    if levels is None:
        levels = int(np.ceil(np.log2(args.vertices))) + 2
    tree, repairs, load_seconds = _tree(args.input, levels, args.seed)
    start = time.perf_counter()
    result = decimate(tree, args.vertices, alpha=alpha)
    seconds = time.perf_counter() - start
    return _finish(args, tree, result.mesh, seconds, {"target": args.vertices, "alpha": alpha, "min_level": result.min_level,
                                                "load_seconds": load_seconds, "repairs": repairs})


def _quality(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    mesh = load_mesh(args.mesh)
    result = mesh_quality(mesh.vertices, mesh.faces)
    result["seconds"] = time.perf_counter() - start
    result["repairs"] = list(mesh.repairs)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{args.mesh}: {result['V']} vertices, {result['F']} triangles, Euler {result['euler']}, "
          f"{result['boundary_edges']} boundary edges, {result['nonmanifold_edges']} non-manifold edges, "
          f"{result['components']} components")
    print(f"  radius ratio mean {_fmt(result['rr_mean'])}, min {_fmt(result['rr_min'])}, "
          f"{_fmt(result['rr_good_pct'], 1)} % >= 0.5; smallest angle {_fmt(result['min_angle_deg'], 1)} deg")
    for line in result["repairs"]:
        print(f"  repaired on load: {line}")
    return 0
