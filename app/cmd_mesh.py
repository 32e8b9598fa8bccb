"""``fiedler remesh``, ``fiedler decimate`` and ``fiedler quality``: meshes from a tree, and their quality."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time

from fiedler.app.cmd_common import (
    ProgressBar,
    add_json,
    add_levels,
    add_seed,
    at_least,
    check_outputs,
    load_tree_or_mesh,
    print_json,
    real_between,
    step,
    tree_levels,
)
from fiedler.core.errors import FiedlerError

JSON_KEYS = ("V", "F", "rr_mean", "rr_min", "rr_good_pct", "euler", "nonmanifold_edges")
MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl")


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser] = ()) -> None:
    """Add the meshing sub-commands to the ``fiedler`` parser."""
    p = sub.add_parser("remesh", help="uniform dual mesh of one level of the tree", parents=list(parents),
                       description="Write the dual triangulation of the patches at one level of a Fiedler tree "
                                   "(a mesh input is first built to --levels levels). Where the level has a few "
                                   "closed-ball violations, the patches involved are merged with their siblings "
                                   "into their parents (reported; --no-repair keeps the plain level).")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--level", type=_level_list, required=True, metavar="J[,J...]",
                   help="tree level to mesh (2^level vertices; at least 2: the dual of fewer than 4 patches "
                        "is no surface); several, comma-separated, are meshed in parallel processes, each "
                        "to the output with -L<level> before its suffix (or {level} in -o replaced)")
    p.add_argument("--alpha", type=real_between(0.0, 1.0), default=0.0,
                   help="vertex positions: 0 centres of mass (best triangles) .. 1 quadric points (features)")
    add_levels(p)
    add_seed(p)
    p.add_argument("--clean", action=argparse.BooleanOptionalAction, default=None,
                   help="improve the triangles: edge flips and moving each vertex within its own patch (keeps "
                        "the topology; default: on for --alpha 0, off otherwise)")
    p.add_argument("--repair", action=argparse.BooleanOptionalAction, default=True,
                   help="where the level violates the closed-ball property, merge the patches involved (with "
                        "their siblings) into their parents so the mesh is a manifold (default: on)")
    p.add_argument("--strict-level", dest="repair", action="store_false",
                   help="the plain level mesh, violations and all (same as --no-repair)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply also keeps each vertex's patch)")
    add_json(p)
    p.set_defaults(func=_remesh)

    p = sub.add_parser("decimate", help="quadric-error mesh with a given number of vertices", parents=list(parents),
                       description="Merge tree patches cheapest quadric error first down to N patches and write "
                                   "the dual triangulation.")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--vertices", type=at_least(4), required=True, metavar="N", help="target number of vertices")
    p.add_argument("--alpha", type=real_between(0.0, 1.0), default=0.0,
                   help="vertex positions, 0 (centres of mass) .. 1 (quadrics)")
    add_levels(p)
    add_seed(p)
    p.add_argument("--clean", action=argparse.BooleanOptionalAction, default=None,
                   help="improve the triangles: edge flips and moving each vertex within its own patch (keeps "
                        "the topology; default: on for --alpha 0, off otherwise)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply also keeps each vertex's patch)")
    add_json(p)
    p.set_defaults(func=_decimate)

    p = sub.add_parser("quality", help="triangle quality and topology of a mesh", parents=list(parents),
                       description="Radius ratios (2 r / R), angles and topology counts of a triangle mesh as the "
                                   "file states it (non-manifold edges, duplicated and degenerate triangles "
                                   "counted, not repaired), and what loading it for the other commands repairs "
                                   "or refuses.")
    p.add_argument("mesh", help="mesh file (.obj, .ply, .off, .stl)")
    add_json(p)
    p.set_defaults(func=_quality)


def _tree(args: argparse.Namespace, levels: int, bar: ProgressBar, hi: float = 0.5):
    """The input's tree (read, or built on ``[0, hi]`` of the bar), its repairs and the seconds taken."""
    start = time.perf_counter()
    tree, repairs = load_tree_or_mesh(args.input, levels, args.seed, bar, 0.0, hi)
    return tree, repairs, time.perf_counter() - start


def _write(args: argparse.Namespace, mesh, vertices, faces) -> None:
    import numpy as np

    if not np.all(np.isfinite(vertices)):
        raise FiedlerError(f"{args.input}: the mesh made from it has non-finite vertex coordinates")
    _write_to(args.output, mesh, vertices, faces)


def _write_to(path: str, mesh, vertices, faces) -> None:
    from fiedler.core.formats.loading import save_mesh
    from fiedler.mesh import patch_properties  # the library's PLY properties: patch and its colour

    vertex_data = patch_properties(mesh.patch_ids) if path.lower().endswith(".ply") else None
    with step("writing the mesh", path):
        save_mesh(path, vertices, faces, vertex_data=vertex_data)


def _finish(args: argparse.Namespace, tree, mesh, seconds: float, extra: dict, note: str = "",
            cleaner=None, bar: ProgressBar | None = None) -> int:
    from fiedler.core.mesh.quality import mesh_quality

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
        from fiedler.core.dual.cleanup import clean_dual

        t0 = time.perf_counter()
        working = bar.working(0.7, "improving the triangles", until=0.98) if bar else contextlib.nullcontext()
        with step("cleaning the mesh", args.input), working:
            mesh, stats = (cleaner or clean_dual)(tree, mesh)
        vertices, faces = mesh.vertices, mesh.faces
        seconds += time.perf_counter() - t0
        cleaned = mesh_quality(vertices, faces)
        result["raw"] = {key: raw[key] for key in JSON_KEYS}
        result.update({key: cleaned[key] for key in JSON_KEYS})
        result.update(stats)
    result["seconds"] = seconds
    result["closed_ball"] = mesh.report.as_dict()
    result.update(extra)
    result.update(input=str(args.input), output=str(args.output))
    _write(args, mesh, vertices, faces)
    if bar is not None:
        bar.finish()
    if args.json:
        print_json(result)
    else:
        ok = "closed-ball property holds" if mesh.report.ok else f"{mesh.report.violations} closed-ball violations"
        print(f"wrote {args.output}: {result['V']} vertices, {result['F']} triangles, Euler {result['euler']}, "
              f"radius ratio mean {_fmt(result['rr_mean'])} min {_fmt(result['rr_min'])}, "
              f"{_fmt(result['rr_good_pct'], 1)} % >= 0.5; {ok}{'; ' + note if note else ''} "
              f"({seconds * 1000:.0f} ms)")
    return 0


def _fmt(value, digits: int = 3) -> str:
    return "-" if value is None or value != value else f"{value:.{digits}f}"


def _level_list(text: str) -> list[int]:
    """``6`` or ``6,8,10``: the levels to mesh (each at least 2), in order, without repeats."""
    check = at_least(2)
    levels = []
    for part in str(text).split(","):
        level = check(part.strip())
        if level not in levels:
            levels.append(level)
    if not levels:
        raise argparse.ArgumentTypeError("no level given")
    return levels


def _level_output(path: str, level: int, several: bool) -> str:
    """The output of one level: ``{level}`` in the path replaced, else -L<level> before the suffix when several."""
    from pathlib import Path

    if "{level}" in path:
        return path.replace("{level}", str(level))
    if not several:
        return path
    p = Path(path)
    return str(p.with_name(f"{p.stem}-L{level}{p.suffix}"))


def _stage_seconds(steps) -> dict:
    """Seconds per stage of the uniform pipeline (choose, embed, fit, improve)."""
    out = {"choose": 0.0, "embed": 0.0, "fit": 0.0, "improve": 0.0}
    for record in steps:
        out[record.stage] = out.get(record.stage, 0.0) + float(record.seconds)
    return out


_TREE = None  # the tree the level processes mesh (inherited when they fork)
_BAR: ProgressBar | None = None  # the terminal's bar, for one level meshed in this process


def _working(fraction: float, label: str, until: float):
    """The bar's busy step for one level meshed in this process (nothing in a level process)."""
    return _BAR.working(fraction, label, until=until) if _BAR is not None else contextlib.nullcontext()


def _remesh_level(level: int, options: dict) -> dict:
    """Mesh one level of :data:`_TREE` and write it: the level's report (its ``text`` line for the terminal)."""
    import numpy as np

    from fiedler.core.dual.uniform import finish_uniform, uniform_mesh
    from fiedler.core.mesh.quality import mesh_quality

    tree = _TREE
    start = time.perf_counter()
    with step(f"meshing level {level}", options["input"]), _working(0.5, f"meshing level {level}", 0.7):
        uniform = uniform_mesh(tree, level, repair=options["repair"], clean=False, alpha=options["alpha"])
    steps = list(uniform.details.steps)
    mesh = uniform
    raw = mesh_quality(uniform.vertices, uniform.faces)
    result = {key: raw[key] for key in JSON_KEYS}
    clean = options["clean"] if options["clean"] is not None else options["alpha"] == 0.0
    if clean and not uniform.report.ok:
        result["flips"] = 0
        result["clean_skipped"] = "the closed-ball property does not hold: the dual is left raw"
    elif clean:
        with step(f"improving the mesh of level {level}", options["input"]), \
                _working(0.7, "improving the triangles", 0.98):
            mesh, stats = finish_uniform(tree, uniform, records=steps)
        cleaned = mesh_quality(mesh.vertices, mesh.faces)
        result["raw"] = {key: raw[key] for key in JSON_KEYS}
        result.update({key: cleaned[key] for key in JSON_KEYS})
        result.update(stats)
        raw = cleaned
    seconds = time.perf_counter() - start
    result.update(boundary_edges=raw["boundary_edges"], duplicate_faces=raw["duplicate_faces"],
                  degenerate_faces=raw["degenerate_faces"], manifold=raw["manifold"])
    result["seconds"] = seconds
    result["closed_ball"] = mesh.report.as_dict()
    summary = uniform.details.summary()
    result.update(level=level, alpha=options["alpha"],
                  closed_ball_repair=dict(uniform.details.as_dict(), enabled=bool(options["repair"]),
                                          message=summary))
    result["closed_ball_repair"].pop("steps", None)
    result["steps"] = [record.as_dict() for record in steps]
    result["seconds_by_stage"] = _stage_seconds(steps)
    # the input's topology, kept or not: said plainly
    inp = tree.input_topology()
    warnings = []
    if not (raw["manifold"] and raw["nonmanifold_edges"] == 0) or raw["euler"] != inp["euler"]:
        deepest = level >= tree.depth
        warnings.append(
            f"level {level}'s mesh does not keep the input's topology (Euler characteristic {raw['euler']}, "
            f"the input's {inp['euler']}; {'manifold' if raw['manifold'] else 'not a manifold'}): "
            + (f"no repair removed its {mesh.report.violations} closed-ball violations"
               if not mesh.report.ok else "the repair changed it")
            + ("; it is the tree's deepest level, with no finer patches to repair from: build the tree with more "
               "levels (--levels)" if deepest else ""))
    result["warnings"] = warnings
    if not np.all(np.isfinite(mesh.vertices)):
        raise FiedlerError(f"{options['input']}: the mesh made from it has non-finite vertex coordinates")
    output = options["outputs"][level]
    result.update(input=str(options["input"]), output=output)
    _write_to(output, mesh, mesh.vertices, mesh.faces)
    ok = "closed-ball property holds" if mesh.report.ok else f"{mesh.report.violations} closed-ball violations"
    result["text"] = (f"wrote {output}: {result['V']} vertices, {result['F']} triangles, Euler {result['euler']}, "
                      f"radius ratio mean {_fmt(result['rr_mean'])} min {_fmt(result['rr_min'])}, "
                      f"{_fmt(result['rr_good_pct'], 1)} % >= 0.5; {ok}{'; ' + summary if summary else ''} "
                      f"({seconds * 1000:.0f} ms)")
    return result


def _level_in_process(level: int, options: dict):
    """:func:`_remesh_level` in a level process: the report, or the error's one-line message."""
    try:
        return _remesh_level(level, options), None
    except FiedlerError as error:
        return None, str(error)
    except MemoryError:
        return None, f"{options['input']}: out of memory while meshing level {level}"


def _level_processes(n_levels: int) -> int:
    """Processes for ``n_levels`` levels: one per usable CPU (as the tree build's helpers), at most one a level."""
    import os

    from fiedler.core.tree.worker import usable_cpus

    cpus = usable_cpus()
    env = os.environ.get("FIEDLER_WORKERS")
    if env is not None and env.strip().isdigit():
        cpus = int(env) + 1
    return max(1, min(int(n_levels), cpus))


def _remesh(args: argparse.Namespace) -> int:
    levels = list(args.level)
    several = len(levels) > 1
    outputs = {level: _level_output(args.output, level, several) for level in levels}
    check_outputs(list(outputs.values()), [args.input], {out: MESH_SUFFIXES for out in outputs.values()})
    global _TREE

    bar = ProgressBar.for_args(args)
    try:
        tree, repairs, load_seconds = _tree(args, tree_levels(args, max(levels)), bar)
        _refuse_triangle_soup(args, tree)
        for level in levels:
            if level > tree.levels:
                raise FiedlerError(f"{args.input}: level {level} is deeper than the tree's {tree.levels} levels")
        options = {"input": str(args.input), "repair": bool(args.repair), "alpha": float(args.alpha),
                   "clean": args.clean, "outputs": outputs}
        _TREE = tree
        start = time.perf_counter()
        processes = _level_processes(len(levels)) if several else 1
        global _BAR
        _BAR = bar if processes == 1 else None
        busy = bar.working(0.5, f"meshing levels {','.join(map(str, levels))}", until=0.98) if processes > 1 \
            else contextlib.nullcontext()
        with busy:
            if processes > 1:
                import multiprocessing

                # the levels are independent: each process meshes its own (the tree is inherited, not sent)
                with multiprocessing.get_context("fork").Pool(processes) as pool:
                    answers = pool.starmap(_level_in_process, [(level, options) for level in levels], chunksize=1)
                for _result, error in answers:
                    if error is not None:
                        raise FiedlerError(error)
                results = [r for r, _ in answers]
            else:
                results = [_remesh_level(level, options) for level in levels]
    finally:
        _BAR = None
        bar.finish()
    wall = time.perf_counter() - start
    for result in results:
        result.update(load_seconds=load_seconds, repairs=repairs)
    for result in results:
        for line in result["warnings"]:
            print(f"warning: {args.input}: {line}", file=sys.stderr)
    if args.json:
        for result in results:
            result.pop("text")
        print_json(results[0] if not several else {"levels": results, "seconds": wall, "processes": processes,
                                                     "load_seconds": load_seconds, "input": str(args.input)})
    else:
        for result in results:
            print(result.pop("text"))
        if several:
            print(f"{len(levels)} levels in {wall:.1f} s ({processes} processes)")
    return 0


def _refuse_triangle_soup(args: argparse.Namespace, tree) -> None:
    """Patches that never meet give a dual mesh with no triangles: say so instead of writing one."""
    from fiedler.core.mesh.topology import face_pairs

    if len(face_pairs(tree.input_faces, tree.n_input_vertices)[0]) == 0:
        raise FiedlerError(f"{args.input}: no two of its {len(tree.input_faces)} triangles share an edge (a triangle "
                           "soup): the patches never meet, so their dual mesh has no triangles")


def _decimate(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.input], {args.output: MESH_SUFFIXES})
    from fiedler.core.analysis.decimate import decimate

    bar = ProgressBar.for_args(args)
    try:
        tree, repairs, load_seconds = _tree(args, tree_levels(args, math.ceil(math.log2(args.vertices)) + 2), bar)
        leaves = _count_leaves(tree)
        if args.vertices > leaves:
            raise FiedlerError(f"{args.input}: the tree has only {leaves} leaf patches, fewer than the "
                               f"{args.vertices} vertices asked for; build it with more levels")
        start = time.perf_counter()
        label = f"decimating to {args.vertices} vertices"
        with step(label, args.input), bar.working(0.5, label, 0.7):
            result = decimate(tree, args.vertices, alpha=args.alpha)
        seconds = time.perf_counter() - start
        return _finish(args, tree, result, seconds, {"target": args.vertices, "alpha": args.alpha,
                                                     "min_level": result.details.min_level,
                                                     "load_seconds": load_seconds, "repairs": repairs}, bar=bar)
    finally:
        bar.finish()


def _count_leaves(tree) -> int:
    import numpy as np

    return int(len(np.unique(tree.labels)))


def _quality(args: argparse.Namespace) -> int:
    """Describe what is wrong with a mesh, also one the other commands refuse (non-manifold, ...)."""
    from fiedler.core.errors import MeshError
    from fiedler.core.formats.loading import load_mesh, read_mesh_as_is
    from fiedler.core.mesh.quality import mesh_quality

    start = time.perf_counter()
    with step("reading the mesh", args.mesh):
        raw = read_mesh_as_is(args.mesh)  # as the file states it: the counts are the file's
    with step("measuring the quality", args.mesh):
        result = mesh_quality(raw.vertices, raw.faces)
    refused, repairs = None, []
    try:
        with step("checking the mesh", args.mesh):
            repairs = list(load_mesh(args.mesh).repairs)
    except MeshError as error:
        refused = error.problem  # what the commands that need a manifold say about it
    result["seconds"] = time.perf_counter() - start
    result["repairs"] = repairs
    result["refused"] = refused
    if args.json:
        print_json(dict(result, input=str(args.mesh)))
        return 0
    nonmanifold = result["nonmanifold_edges"]
    print(f"{args.mesh}: {result['V']} vertices, {result['F']} triangles, Euler {result['euler']}, "
          f"{result['boundary_edges']} boundary edges, {nonmanifold} non-manifold "
          f"{'edge' if nonmanifold == 1 else 'edges'}, {result['components']} components")
    print(f"  {result['duplicate_faces']} duplicated and {result['degenerate_faces']} degenerate triangles, "
          f"{result['same_direction_edges']} edges with inconsistent orientation")
    print(f"  radius ratio mean {_fmt(result['rr_mean'])}, min {_fmt(result['rr_min'])}, "
          f"{_fmt(result['rr_good_pct'], 1)} % >= 0.5; smallest angle {_fmt(result['min_angle_deg'], 1)} deg")
    for line in result["repairs"]:
        print(f"  repaired on load: {line}")
    if refused:
        print(f"  the commands that need a manifold refuse it: {refused}")
    return 0
