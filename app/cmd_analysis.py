"""Sub-commands of the multiscale analysis: ``adaptive``, ``wavelets``, ``noise``, ``compare``.

Inputs named ``TREE`` or ``TREE_OR_MESH`` are tree files (``.npz``, written by
``fiedler build``) or meshes, whose tree is built first (``--levels``, ``--seed``).
"""

from __future__ import annotations

import argparse
import math

from fiedler.app.cmd_common import (
    DEFAULT_LEVELS,
    ProgressBar,
    add_json,
    add_levels,
    add_seed,
    at_least,
    build,
    check_outputs,
    load_tree_or_mesh,
    print_json,
    real_between,
    step,
    tree_levels,
)
from fiedler.core.errors import FiedlerError

TREE_SUFFIX = ".npz"
MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl")
# Literal copies (the parser imports no numerics); tests/test_cli.py keeps them equal to the core's.
METHODS = ("feature", "quadric")
REMESH_MODES = ("refine", "coarsen", "relax")
REGIONS = ("all", "half")


# ------------------------------------------------------------------ helpers
def load_mesh_arrays(path: str):
    """Vertices and faces of a mesh file (repaired by the loader)."""
    from fiedler.core.formats.loading import load_mesh

    with step("reading the mesh", path):
        mesh = load_mesh(path)
    return mesh.vertices, mesh.faces


def load_or_build(path: str, levels: int | None, seed: int = 0, quiet: bool = False):
    """A tree from a tree file, or built from a mesh file with ``levels`` levels (default 10)."""
    levels = DEFAULT_LEVELS if levels is None else int(levels)
    return load_tree_or_mesh(path, levels, seed, ProgressBar(not quiet))[0]


def save_mesh_output(path: str, vertices, faces, vertex_data=None) -> None:
    """Write a mesh (atomically); per-vertex properties only go into PLY files."""
    from fiedler.core.formats.loading import save_mesh

    if not path.lower().endswith(".ply"):
        vertex_data = None
    with step("writing the mesh", path):
        save_mesh(path, vertices, faces, vertex_data=vertex_data)


def save_npz(path: str, arrays: dict) -> None:
    """Write ``arrays`` to ``path`` as ``.npz`` through a temporary file and ``os.replace``."""
    import numpy as np

    from fiedler.core.errors import ExportError
    from fiedler.core.formats.atomic import write_atomically

    if not path.lower().endswith(".npz"):
        raise ExportError(path, "the output must be a .npz file")
    with step("writing the coefficients", path):
        write_atomically(path, lambda stream: np.savez_compressed(stream, **arrays), path)


def _quality_brief(q: dict) -> dict:
    keys = ("rr_mean", "rr_min", "rr_good_pct", "min_angle_deg", "manifold", "components", "euler")
    return {k: q[k] for k in keys if k in q}


def _tree(args: argparse.Namespace, path: str, levels: int, bar: ProgressBar, lo: float = 0.0, hi: float = 1.0):
    return load_tree_or_mesh(path, levels, args.seed, bar, lo, hi)[0]


def _leaves(tree) -> int:
    import numpy as np

    return int(len(np.unique(tree.labels)))


# ------------------------------------------------------------------ adaptive
def run_adaptive(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.input], {args.output: MESH_SUFFIXES})
    import numpy as np

    from fiedler.app.export import manifold_adaptive_mesh
    from fiedler.core.mesh.quality import mesh_quality

    # Twice as many leaves as target vertices leaves room to adapt.
    bar = ProgressBar.for_args(args)
    try:
        tree = _tree(args, args.input, tree_levels(args, math.ceil(math.log2(args.vertices)) + 1), bar)
    finally:
        bar.finish()
    leaves = _leaves(tree)
    if args.vertices > leaves:
        raise FiedlerError(f"{args.input}: the tree has only {leaves} leaf patches, fewer than the {args.vertices} "
                           "vertices asked for; build it with more levels")
    with step(f"meshing to {args.vertices} vertices", args.input):
        # repaired like `remesh`, or a one-line error giving the non-manifold edges: never written silently
        dual, repair_note = manifold_adaptive_mesh(tree, args.vertices, by=args.by, balance=not args.no_balance,
                                                   min_level=args.min_level)
    result = dual.details
    from fiedler.mesh import patch_properties  # the library's PLY properties: patch and its colour

    save_mesh_output(args.output, dual.vertices, dual.faces, patch_properties(dual.patch_ids))
    q = mesh_quality(dual.vertices, dual.faces)
    summary = {
        "input": str(args.input), "output": str(args.output), "by": args.by,
        "target": int(args.vertices), "V": int(dual.vertices.shape[0]), "F": int(dual.faces.shape[0]),
        **_quality_brief(q),
        "patches_per_level": {int(j): int(n) for j, n in enumerate(np.bincount(result.levels())) if n},
        "deferred_merges": result.n_deferred, "unbalanced_merges": result.n_relaxed,
        "closed_ball": dual.report.as_dict(), "closed_ball_repair": repair_note,
    }
    if args.json:
        print_json(summary)
    else:
        print(f"{args.output}: {summary['V']} vertices (target {args.vertices}), {summary['F']} triangles, "
              f"radius ratio mean {q['rr_mean']:.3f}, {q['rr_good_pct']:.1f} % >= 0.5"
              f"{'; ' + repair_note if repair_note else ''}")
    return 0


# ------------------------------------------------------------------ wavelets
def run_wavelets(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.input], {args.output: (".npz",)})
    import numpy as np

    from fiedler.core.analysis import wavelets as W

    bar = ProgressBar.for_args(args)
    try:
        tree = _tree(args, args.input, tree_levels(args, args.level or 0), bar)
    finally:
        bar.finish()
    with step("computing the wavelets", args.input):
        structure = W.patch_structure(tree)
        if args.signal == "normals":
            coefficients = W.normal_analysis(tree, structure)
        else:
            coefficients = W.position_analysis(tree, structure)
    arrays = {
        "signal": np.array(args.signal),
        "scaling": coefficients.scaling,
        "detail": coefficients.detail,
        "feature": W.feature_measure(coefficients),
        "area": coefficients.area,
        "exists": coefficients.exists,
        "split": coefficients.split,
        "depth": np.array(coefficients.depth),
    }
    if args.level is not None:
        if not 0 <= args.level <= coefficients.depth:
            raise FiedlerError(f"{args.input}: --level must be between 0 and the tree depth {coefficients.depth}, "
                               f"not {args.level}")
        smooth = W.smoothed(tree, coefficients, args.level)
        if args.signal == "normals":
            length = np.linalg.norm(smooth, axis=1, keepdims=True)
            smooth = np.divide(smooth, length, out=np.zeros_like(smooth), where=length > 0)
        arrays["level"] = np.array(args.level)
        arrays["smoothed_faces"] = smooth
        arrays["smoothed_vertices"] = W.faces_to_vertices(tree, smooth)
    save_npz(args.output, arrays)
    feature = arrays["feature"][coefficients.split]
    median = float(np.median(feature)) if feature.size else 0.0
    top = float(feature.max()) if feature.size else 0.0
    if args.json:
        print_json({"input": str(args.input), "output": str(args.output), "signal": args.signal,
                    "nodes": int(coefficients.exists.sum()), "depth": int(coefficients.depth),
                    "feature_median": median, "feature_max": top, "level": args.level})
    else:
        print(f"{args.output}: {int(coefficients.exists.sum())} nodes, depth {coefficients.depth}, "
              f"feature measure median {median:.4g}, max {top:.4g}")
    return 0


# ------------------------------------------------------------------ noise
def run_noise(args: argparse.Namespace) -> int:
    check_outputs([args.output], [args.input], {args.output: MESH_SUFFIXES})
    from fiedler.core.analysis.noise import add_noise, noise_region

    vertices, faces = load_mesh_arrays(args.input)
    with step("adding noise", args.input):
        noisy = add_noise(vertices, faces, args.amount, region=args.region, seed=args.seed)
        moved = int(noise_region(vertices, faces, args.region).sum())
    _check_noisy(args, noisy)
    save_mesh_output(args.output, noisy, faces)
    if args.json:
        print_json({"input": str(args.input), "output": str(args.output), "moved": moved,
                    "V": int(vertices.shape[0]), "F": int(faces.shape[0]), "amount": args.amount,
                    "region": args.region, "seed": args.seed})
    else:
        print(f"{args.output}: {moved} of {vertices.shape[0]} vertices moved (amount {args.amount} x mean edge "
              f"length, seed {args.seed})")
    return 0


def _check_noisy(args: argparse.Namespace, noisy) -> None:
    """Refuse noise that moves coordinates beyond what any command reads back (the loader's range)."""
    import numpy as np

    from fiedler.core.formats.loading import MAX_COORDINATE

    with np.errstate(all="ignore"):
        largest = float(np.max(np.abs(noisy))) if noisy.size else 0.0
    if not largest <= MAX_COORDINATE:
        raise FiedlerError(f"{args.input}: noise of amount {args.amount:g} moves coordinates to {largest:.3g}, beyond "
                           f"+-{MAX_COORDINATE:.0e}, which no command reads back; use a smaller --amount")


# ------------------------------------------------------------------ compare
def run_compare(args: argparse.Namespace) -> int:
    from fiedler.app.cmd_common import UsageError

    if (args.mesh_b is None) == (args.remesh is None):
        raise UsageError("give either MESH_B or --remesh MODE (a second meshing of MESH_A), not both")
    from fiedler.core.evaluation.independence import mesh_independence
    from fiedler.core.mesh.quality import mesh_quality

    levels = tree_levels(args)
    if levels < 1:
        raise UsageError(f"--levels must be at least 1 to compare, not {levels}")
    bar = ProgressBar.for_args(args)
    try:
        tree_a = _tree(args, args.mesh_a, levels, bar, 0.0, 0.4)
        if args.mesh_b is not None:
            tree_b = _tree(args, args.mesh_b, levels, bar, 0.4, 0.8)
        else:
            from fiedler.core.dual.relax import second_meshing

            bar.update(0.4, f"{args.remesh} remesh of {args.mesh_a}")
            with step(f"making the {args.remesh} remesh", args.mesh_a):
                v2, f2 = second_meshing(tree_a.input_vertices, tree_a.input_faces, mode=args.remesh,
                                        seed=args.seed)
            args.mesh_b = f"{args.mesh_a} ({args.remesh} remesh, seed {args.seed})"
            tree_b = build(v2, f2, levels, args.seed, args.mesh_b, bar, 0.45, 0.8)
        trees = [tree_a, tree_b]
        depth = min(t.depth for t in trees)
        bar.update(0.8, "matching the patches")
        with step("comparing the trees", args.mesh_a):
            rows = mesh_independence(trees[0], trees[1], list(range(1, min(levels, depth) + 1)))
        quality = {}
        for k, (name, tree) in enumerate(zip(("a", "b"), trees, strict=True)):
            bar.update(0.9 + 0.05 * k, f"level mesh of {name.upper()}")
            level = min(levels, tree.depth)
            dual = _level_mesh(tree, level)
            quality[name] = {
                "input": _quality_brief(mesh_quality(tree.input_vertices, tree.input_faces)),
                "level": level, "fiedler_vertices": int(dual.vertices.shape[0]),
                "fiedler": _quality_brief(mesh_quality(dual.vertices, dual.faces)),
            }
    finally:
        bar.finish()
    if args.json:
        print_json({"mesh_a": str(args.mesh_a), "mesh_b": str(args.mesh_b), "levels": int(levels), "seed": args.seed,
                    "per_level": rows, "quality": quality})
        return 0
    print("| level | patches A | patches B | direct | matched | hierarchical | direct, outward order |")
    print("|---|---|---|---|---|---|---|")

    def pct(value) -> str:
        return "–" if value is None else f"{100 * value:.1f} %"

    for r in rows:
        print(f"| {r['level']} | {r['patches_a']} | {r['patches_b']} | {pct(r['direct'])} | {pct(r['matched'])} | "
              f"{pct(r['hierarchical'])} | {pct(r['direct_outward'])} |")
    for name, path in (("a", args.mesh_a), ("b", args.mesh_b)):
        q = quality[name]
        print(f"{path}: level-{q['level']} mesh, {q['fiedler_vertices']} vertices, radius ratio mean "
              f"{q['fiedler']['rr_mean']:.3f}, {q['fiedler']['rr_good_pct']:.1f} % >= 0.5 "
              f"(input {q['input']['rr_mean']:.3f})")
    return 0


def _level_mesh(tree, level: int):
    from fiedler.core.dual.extraction import level_mesh

    return level_mesh(tree, level)


# ------------------------------------------------------------------ registration
def register(subparsers, parents: list[argparse.ArgumentParser] = ()) -> None:
    """Add ``adaptive``, ``wavelets``, ``noise`` and ``compare`` to the ``fiedler`` command."""
    parents = list(parents)
    p = subparsers.add_parser("adaptive", help="feature-sensitive or quadric-error mesh with N vertices",
                              parents=parents,
                              description="Merge tree patches greedily down to N and write their dual mesh.")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh file")
    p.add_argument("--vertices", type=at_least(4), required=True, metavar="N", help="target vertex count")
    p.add_argument("--by", choices=METHODS, default="feature", help="merge priority (default: feature)")
    add_levels(p)
    add_seed(p)
    p.add_argument("--no-balance", action="store_true", help="allow neighbours more than one level apart")
    p.add_argument("--min-level", type=at_least(0), default=0, metavar="J",
                   help="never merge patches into nodes coarser than level J (default 0)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply keeps the patch labels)")
    add_json(p)
    p.set_defaults(func=run_adaptive)

    p = subparsers.add_parser("wavelets", help="Haar scaling and detail coefficients on the tree", parents=parents,
                              description="Haar analysis of the triangle normals or the positions.")
    p.add_argument("input", metavar="TREE", help="tree file (.npz) or mesh file")
    p.add_argument("--signal", choices=("normals", "positions"), default="normals")
    p.add_argument("--level", type=at_least(0), default=None, help="also store the signal smoothed to this level")
    add_levels(p)
    add_seed(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz")
    add_json(p)
    p.set_defaults(func=run_wavelets)

    p = subparsers.add_parser("noise", help="add the paper's normal-perturbation noise to a mesh", parents=parents,
                              description="Displace vertices along randomly turned normals.")
    p.add_argument("input", metavar="MESH")
    p.add_argument("--amount", type=real_between(0.0), required=True, metavar="A", help="in mean edge lengths")
    p.add_argument("--region", choices=REGIONS, default="all")
    add_seed(p, "seed of the noise")
    p.add_argument("-o", "--output", required=True)
    add_json(p)
    p.set_defaults(func=run_noise)

    p = subparsers.add_parser("compare", help="mesh independence of two meshings of one surface", parents=parents,
                              description="Build both trees and measure how much of the area gets the same patches.")
    p.add_argument("mesh_a", metavar="MESH_A")
    p.add_argument("mesh_b", metavar="MESH_B", nargs="?", default=None,
                   help="the second meshing (or use --remesh)")
    p.add_argument("--remesh", choices=REMESH_MODES, default=None,
                   help="compare MESH_A with a second meshing of it made here instead of MESH_B")
    add_levels(p)
    add_seed(p)
    add_json(p)
    p.set_defaults(func=run_compare)
