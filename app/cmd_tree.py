"""``fiedler build``, ``fiedler labels`` and ``fiedler info``: make, read and inspect tree files."""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

from fiedler.core.tree.builder import MAX_LEVELS, Progress, build_tree
from fiedler.core.errors import ExportError, FiedlerError
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.tree.tree import FiedlerTree
from fiedler.core.tree.treefile import load_tree, save_tree
from fiedler.core.tree.worker import SolveWorker


def register(sub: argparse._SubParsersAction) -> None:
    """Add the tree sub-commands to the ``fiedler`` parser."""
    p = sub.add_parser("build", help="build the Fiedler tree of a mesh and save it",
                       description="Build the Fiedler tree of a mesh to a number of levels and save it as a tree file.")
    p.add_argument("mesh", help="input mesh (.obj, .ply, .off, .stl)")
    p.add_argument("--levels", type=int, required=True, help=f"levels below the root (0 to {MAX_LEVELS})")
    p.add_argument("--seed", type=int, default=0, help="seed of the near-zero perturbation (default 0)")
    p.add_argument("-o", "--output", required=True, help="tree file to write (.npz)")
    p.add_argument("--json", action="store_true", help="print one JSON object with sizes and timings")
    p.set_defaults(func=_build)

    p = sub.add_parser("labels", help="write the refined mesh with each triangle's patch at a level",
                       description="Write the refined mesh as PLY with an integer face property 'patch' holding "
                                   "each triangle's heap label at the level.")
    p.add_argument("tree", help="tree file (.npz)")
    p.add_argument("--level", type=int, required=True, help="level to label at")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply keeps the 'patch' property)")
    p.set_defaults(func=_labels)

    p = sub.add_parser("info", help="summarise a tree file",
                       description="Levels, patches per level, area balance of the splits and timings of a tree.")
    p.add_argument("tree", help="tree file (.npz)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_info)


def load_tree_or_mesh(path: str, levels: int, seed: int = 0, quiet: bool = True) -> tuple[FiedlerTree, list[str]]:
    """A tree from a tree file, or built from a mesh file to ``levels`` levels.

    Returns the tree and the loader's repair messages (empty for a tree file).
    """
    if path.lower().endswith(".npz"):
        return load_tree(path), []
    mesh = load_mesh(path)
    report = None if quiet else _ProgressBar()
    tree = build_tree(mesh.vertices, mesh.faces, levels, seed=seed, progress=report, source=str(path))
    if report is not None:
        report.finish()
    return tree, list(mesh.repairs)


def check_output_folder(path: str) -> None:
    """Refuse, before any long work, an output whose folder does not exist."""
    folder = Path(path).expanduser().resolve().parent
    if not folder.is_dir():
        raise ExportError(path, f"folder {folder} does not exist")


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far plus that of its helper process, in MiB.

    The sum bounds the two processes' peak together from above (their peaks need not coincide).
    """
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    helper = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return (own + helper) / 1024.0


def _build(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    check_output_folder(args.output)
    # The helper process imports its solvers while the mesh is read.
    worker = SolveWorker.start() if args.levels >= 2 else None
    try:
        mesh = load_mesh(args.mesh)
    except BaseException:
        if worker is not None:
            worker.close()
        raise
    if not args.json:
        for line in mesh.repairs:
            print(f"fiedler build: {args.mesh}: {line}", file=sys.stderr)
    bar = None if args.json else _ProgressBar()
    tree = build_tree(mesh.vertices, mesh.faces, args.levels, seed=args.seed, progress=bar, source=str(args.mesh),
                      worker=worker)
    if bar is not None:
        bar.finish()
    build_seconds = float(np.sum(tree.level_seconds))
    save_tree(args.output, tree)
    result = {
        "input": {"V": int(tree.n_input_vertices), "F": int(len(tree.input_faces))},
        "refined": {"V": int(len(tree.vertices)), "F": int(len(tree.faces))},
        "levels": int(tree.levels),
        "seed": int(tree.seed),
        "seconds": round(time.perf_counter() - start, 4),
        "build_seconds": round(build_seconds, 4),
        "level_seconds": [round(float(s), 4) for s in tree.level_seconds],
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "repairs": list(mesh.repairs),
        "output": str(args.output),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{args.mesh}: {result['input']['V']} vertices, {result['input']['F']} triangles -> "
              f"{tree.levels} levels, refined mesh {result['refined']['V']} vertices, {result['refined']['F']} "
              f"triangles, built in {build_seconds:.2f} s; wrote {args.output}")
    return 0


def _labels(args: argparse.Namespace) -> int:
    tree = load_tree(args.tree)
    if not 0 <= args.level <= tree.levels:
        raise FiedlerError(f"{args.tree}: level {args.level} is outside the tree (levels 0 to {tree.levels})")
    patch = tree.labels_at(args.level)
    save_mesh(args.output, tree.vertices, tree.faces, face_data={"patch": patch.astype(np.int32)})
    print(f"wrote {args.output}: {len(tree.faces)} triangles in {len(tree.patches_at(args.level))} patches at level {args.level}")
    return 0


def _info(args: argparse.Namespace) -> int:
    tree = load_tree(args.tree)
    summary = tree.summary()
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{args.tree}: tree of {summary['source'] or 'a mesh'}")
    print(f"  input   {summary['input']['V']} vertices, {summary['input']['F']} triangles")
    print(f"  refined {summary['refined']['V']} vertices, {summary['refined']['F']} triangles")
    print(f"  levels  {summary['levels']} (deepest leaf at {summary['depth']}), seed {summary['seed']}, "
          f"built in {summary['seconds']:.2f} s")
    print("  level  patches  split  balance(median/min)  seconds")
    for row in summary["per_level"]:
        bal = "-" if row["balance_median"] is None else f"{row['balance_median']:.3f}/{row['balance_min']:.3f}"
        sec = "-" if row["seconds"] is None else f"{row['seconds']:.3f}"
        print(f"  {row['level']:5d}  {row['patches']:7d}  {row['split']:5d}  {bal:>19}  {sec:>7}")
    return 0


class _ProgressBar:
    """A one-line progress bar on stderr, fed with builder :class:`Progress` steps."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self.last = -1.0

    def __call__(self, step: Progress) -> None:
        if not self.tty and step.stage != "level done":
            return
        width = 30
        filled = int(round(width * step.fraction))
        text = (f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * step.fraction:5.1f}%  level {step.level + 1}"
                f"  {step.nodes_done}/{step.nodes_total} nodes  {step.elapsed:6.1f} s")
        if self.tty:
            sys.stderr.write(text)
        else:
            sys.stderr.write(text.lstrip("\r") + "\n")
        sys.stderr.flush()

    def finish(self) -> None:
        if self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()

