"""``fiedler build``, ``fiedler labels`` and ``fiedler info``: make, read and inspect tree files."""

from __future__ import annotations

import argparse
import resource
import sys
import time

from fiedler.app.cmd_common import (
    DEFAULT_LEVELS,
    ProgressBar,
    add_json,
    add_seed,
    at_least,
    build,
    c_output_captured,
    check_outputs,
    levels_type,
    print_json,
    step,
)
from fiedler.core.errors import FiedlerError


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser] = ()) -> None:
    """Add the tree sub-commands to the ``fiedler`` parser."""
    p = sub.add_parser("build", help="build the Fiedler tree of a mesh and save it", parents=list(parents),
                       description="Build the Fiedler tree of a mesh to a number of levels and save it as a tree file.")
    p.add_argument("mesh", help="input mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--levels", type=levels_type, default=DEFAULT_LEVELS, metavar="N",
                   help=f"levels below the root (0 to 20, default {DEFAULT_LEVELS})")
    add_seed(p, "seed of the near-zero perturbation")
    p.add_argument("--cut", choices=("exact", "symbolic"), default=None,
                   help="solve every patch on the refined mesh (exact, the paper's method) or on the input's "
                        "hat functions restricted to the patch (symbolic); default exact")
    p.add_argument("-o", "--output", required=True, help="tree file to write (.npz)")
    p.add_argument("--store-timings", action="store_true",
                   help="also store the seconds of every level in the tree file (then two builds of the same "
                        "input no longer give identical files; --json reports them either way)")
    add_json(p)
    p.set_defaults(func=_build)

    p = sub.add_parser("labels", help="write the refined mesh with each triangle's patch at a level",
                       parents=list(parents),
                       description="Write the refined mesh as PLY with an integer face property 'patch' holding "
                                   "each triangle's heap label at the level, and its colour (the viewer's) as "
                                   "uchar 'red', 'green', 'blue'; --csv also writes one row per input triangle.")
    p.add_argument("tree", help="tree file (.npz)")
    p.add_argument("--level", type=at_least(0), required=True, help="level to label at")
    p.add_argument("-o", "--output", required=True,
                   help="output mesh (.ply keeps the 'patch' and colour properties)")
    p.add_argument("--csv", default=None, metavar="FILE.csv",
                   help="also write 'input_face,patch' for every triangle of the input mesh (the patch holding "
                        "most of its area)")
    add_json(p)
    p.set_defaults(func=_labels)

    p = sub.add_parser("info", help="summarise a tree file", parents=list(parents),
                       description="Levels, patches per level, area balance of the splits and timings of a tree.")
    p.add_argument("tree", help="tree file (.npz)")
    add_json(p)
    p.set_defaults(func=_info)


def peak_rss_mb(helpers: int = 1) -> float:
    """Peak resident memory of this process so far plus that of its helper processes, in MiB.

    The system gives the largest helper's peak only, so that peak counts ``helpers``
    times: the sum bounds the processes' peak together from above (their peaks need
    not coincide).
    """
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    helper = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (own + max(1, helpers) * helper) / 1024.0


def _build(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.mesh], {args.output: (".npz",)})
    from fiedler.core.formats.loading import load_mesh
    from fiedler.core.tree.treefile import save_tree
    from fiedler.core.tree.worker import SolvePool

    start = time.perf_counter()
    # The helper processes import their solvers while the mesh is read.
    with c_output_captured():
        worker = SolvePool.start() if args.levels >= 2 else None
    try:
        with step("reading the mesh", args.mesh):
            mesh = load_mesh(args.mesh)
    except BaseException:
        if worker is not None:
            worker.close()
        raise
    if not args.json and not args.quiet:
        for line in mesh.repairs:
            print(f"fiedler build: {args.mesh}: {line}", file=sys.stderr)
    bar = ProgressBar.for_args(args)
    cpu = time.process_time()
    try:
        tree = build(mesh.vertices, mesh.faces, args.levels, args.seed, args.mesh, bar, worker=worker, cut=args.cut)
    finally:
        bar.finish()
    build_seconds = float(sum(float(s) for s in tree.level_seconds))
    build_cpu = time.process_time() - cpu  # this process only (not its helpers): steady on a loaded machine
    with step("writing the tree file", args.output):
        save_tree(args.output, tree, timings=args.store_timings)
    result = {
        "input": str(args.mesh),
        "source": str(tree.source),
        "input_mesh": {"V": int(tree.n_input_vertices), "F": int(len(tree.input_faces))},
        "refined": {"V": int(len(tree.vertices)), "F": int(len(tree.faces))},
        "levels": int(tree.levels),
        "seed": int(tree.seed),
        "cut": tree.cut,
        "seconds": round(time.perf_counter() - start, 4),
        "build_seconds": round(build_seconds, 4),
        "build_cpu_seconds": round(build_cpu, 4),
        "level_seconds": [round(float(s), 4) for s in tree.level_seconds],
        "peak_rss_mb": round(peak_rss_mb(len(worker.workers) if worker is not None else 0), 1),
        "repairs": list(mesh.repairs),
        "output": str(args.output),
    }
    if args.json:
        print_json(result)
    else:
        print(f"{args.mesh}: {result['input_mesh']['V']} vertices, {result['input_mesh']['F']} triangles -> "
              f"{tree.levels} levels, refined mesh {result['refined']['V']} vertices, {result['refined']['F']} "
              f"triangles, built in {build_seconds:.2f} s; wrote {args.output}")
    return 0


def _labels(args: argparse.Namespace) -> int:
    check_outputs([args.output, args.csv], [args.tree], {args.csv: (".csv",)} if args.csv else None)
    import numpy as np

    from fiedler.core.formats.atomic import write_atomically
    from fiedler.core.formats.loading import save_mesh
    from fiedler.core.tree.treefile import load_tree
    from fiedler.mesh import patch_properties

    with step("reading the tree file", args.tree):
        tree = load_tree(args.tree)
    if not 0 <= args.level <= tree.levels:
        raise FiedlerError(f"{args.tree}: level {args.level} is outside the tree (levels 0 to {tree.levels})")
    patch = tree.labels_at(args.level)
    input_patch = None
    if args.csv:
        with step("labelling the input triangles", args.tree):
            try:
                input_patch = tree.input_labels(args.level)
            except ValueError as error:
                raise FiedlerError(f"{args.tree}: {error}") from None
    with step("writing the labelled mesh", args.output):  # patch and its colour, as the library writes them
        save_mesh(args.output, tree.vertices, tree.faces, face_data=patch_properties(patch))
    if input_patch is not None:
        rows = np.stack([np.arange(input_patch.size), input_patch], axis=1)
        text = "input_face,patch\n" + "".join(f"{i},{k}\n" for i, k in rows.tolist())
        with step("writing the input triangles' labels", args.csv):
            write_atomically(args.csv, lambda stream: stream.write(text.encode()), args.csv)
    patches = len(tree.patches_at(args.level))
    if args.json:
        print_json({"input": str(args.tree), "source": str(tree.source), "output": str(args.output),
                    "csv": None if args.csv is None else str(args.csv), "level": args.level,
                    "input_mesh": {"V": int(tree.n_input_vertices), "F": int(len(tree.input_faces))},
                    "refined": {"V": int(len(tree.vertices)), "F": int(len(tree.faces))}, "patches": patches})
    else:
        extra = f"; wrote {args.csv}: {len(tree.input_faces)} input triangles" if args.csv else ""
        print(f"wrote {args.output}: {len(tree.faces)} triangles in {patches} patches at level {args.level}{extra}")
    return 0


def _info(args: argparse.Namespace) -> int:
    from fiedler.core.tree.treefile import load_tree

    with step("reading the tree file", args.tree):
        tree = load_tree(args.tree)
    summary = tree.summary()
    summary["leaf_reasons"] = _leaf_reasons(tree)
    if args.json:
        summary["input_mesh"] = summary.pop("input")
        print_json({"input": str(args.tree), **summary})
        return 0
    print(f"{args.tree}: tree of {summary['source'] or 'a mesh'}")
    print(f"  input   {summary['input']['V']} vertices, {summary['input']['F']} triangles")
    print(f"  refined {summary['refined']['V']} vertices, {summary['refined']['F']} triangles")
    timed = summary["seconds"] is not None and summary["seconds"] == summary["seconds"]
    built = f"built in {summary['seconds']:.2f} s" if timed else "timings not stored (fiedler build --store-timings)"
    print(f"  levels  {summary['levels']} (deepest leaf at {summary['depth']}), seed {summary['seed']}, {built}")
    print("  level  patches  split  balance(median/min)  seconds")
    for row in summary["per_level"]:
        bal = "-" if row["balance_median"] is None else f"{row['balance_median']:.3f}/{row['balance_min']:.3f}"
        sec = "-" if row["seconds"] is None or row["seconds"] != row["seconds"] else f"{row['seconds']:.3f}"
        print(f"  {row['level']:5d}  {row['patches']:7d}  {row['split']:5d}  {bal:>19}  {sec:>7}")
    early = {name: n for name, n in summary["leaf_reasons"].items() if name != "max_level"}
    if early:
        print("  leaves not split further: " + ", ".join(f"{n} {_REASON_TEXT.get(name, name)}"
                                                        for name, n in early.items()))
    return 0


_REASON_TEXT = {
    "too_few_triangles": "with too few triangles",
    "no_sign_change": "whose Fiedler vector kept one sign",
    "solver_failed": "whose solve failed",
    "empty_side": "with an empty side",
    "cancelled": "not reached (cancelled)",
    "finer_than_input": "finer than the input (under 1/16 of the input triangles they touch: nothing left to "
                        "split meaningfully)",
}


def _leaf_reasons(tree) -> dict[str, int]:
    """How many leaves stopped for each reason (``max_level``: the requested depth was reached)."""
    import numpy as np

    from fiedler.core.tree.tree import StopReason

    leaves = np.unique(tree.labels)
    reasons = np.asarray(tree.node_reason)[leaves]
    return {StopReason(int(r)).name.lower(): int(n) for r, n in zip(*np.unique(reasons, return_counts=True),
                                                                    strict=True) if int(r) != 0}
