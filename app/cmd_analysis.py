"""Sub-commands of the multiscale analysis: ``adaptive``, ``wavelets``, ``noise``, ``compare``.

Inputs named ``TREE`` or ``TREE_OR_MESH`` are tree files (``.npz``, written by
``fiedler build``) or meshes, whose tree is built first (``--levels``, ``--seed``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from fiedler.core.formats.atomic import write_atomically
from fiedler.core.errors import ExportError, FiedlerError

TREE_SUFFIX = ".npz"
DEFAULT_LEVELS = 10


# ------------------------------------------------------------------ helpers
def _say(text: str) -> None:
    print(text, file=sys.stderr)


def load_mesh_arrays(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of a mesh file (repaired by the loader)."""
    from fiedler.core.formats.loading import load_mesh

    mesh = load_mesh(path)
    return mesh.vertices, mesh.faces


def load_or_build(path: str, levels: int | None, seed: int = 0, quiet: bool = False):
    """A tree from a tree file, or built from a mesh file with ``levels`` levels.

    Returns
    -------
    FiedlerTree
    """
    if Path(path).suffix.lower() == TREE_SUFFIX:
        from fiedler.core.tree.treefile import load_tree

        return load_tree(path)
    from fiedler.core.tree.builder import build_tree

    vertices, faces = load_mesh_arrays(path)
    levels = DEFAULT_LEVELS if levels is None else int(levels)
    if levels < 0:
        raise FiedlerError(f"--levels must be >= 0, not {levels}")
    if not quiet:
        _say(f"building the tree of {path} ({levels} levels)")
    return build_tree(vertices, faces, levels, seed=seed, source=str(path))


def save_mesh_output(path: str, vertices: np.ndarray, faces: np.ndarray,
                     vertex_data: dict[str, np.ndarray] | None = None) -> None:
    """Write a mesh (atomically); per-vertex properties only go into PLY files."""
    from fiedler.core.formats.loading import save_mesh

    if Path(path).suffix.lower() != ".ply":
        vertex_data = None
    save_mesh(path, vertices, faces, vertex_data=vertex_data)


def save_npz(path: str, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` to ``path`` as ``.npz`` through a temporary file and ``os.replace``."""
    target = Path(path)
    if target.suffix.lower() != ".npz":
        raise ExportError(path, "the output must be a .npz file")
    write_atomically(target, lambda stream: np.savez_compressed(stream, **arrays), path)


def _print_json(data: dict) -> None:
    print(json.dumps(data, indent=2, sort_keys=False, default=_json_default))


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _quality_brief(q: dict) -> dict:
    keys = ("rr_mean", "rr_min", "rr_good_pct", "min_angle_deg", "manifold", "components", "euler")
    return {k: q[k] for k in keys if k in q}


# ------------------------------------------------------------------ adaptive
def run_adaptive(args: argparse.Namespace) -> int:
    from fiedler.core.analysis.adaptive import adaptive_mesh
    from fiedler.core.mesh.quality import mesh_quality

    if args.vertices < 4:
        raise FiedlerError(f"--vertices must be at least 4, not {args.vertices}")
    levels = args.levels
    if levels is None:
        # Twice as many leaves as target vertices leaves room to adapt.
        levels = max(2, int(math.ceil(math.log2(args.vertices))) + 1)
    tree = load_or_build(args.input, levels, args.seed, quiet=args.json)
    result, dual = adaptive_mesh(tree, args.vertices, by=args.by, balance=not args.no_balance,
                                 min_level=args.min_level)
    save_mesh_output(args.output, dual.vertices, dual.faces, {"patch": dual.patch_ids.astype(np.int32)})
    q = mesh_quality(dual.vertices, dual.faces)
    summary = {
        "input": str(args.input), "output": str(args.output), "by": args.by,
        "target_vertices": int(args.vertices), "vertices": int(dual.vertices.shape[0]),
        "faces": int(dual.faces.shape[0]),
        "patches_per_level": {int(j): int(n) for j, n in enumerate(np.bincount(result.levels())) if n},
        "deferred_merges": result.n_deferred, "unbalanced_merges": result.n_relaxed,
        "quality": _quality_brief(q), "closed_ball": dual.report.as_dict(),
    }
    if args.json:
        _print_json(summary)
    else:
        print(f"{args.output}: {summary['vertices']} vertices (target {args.vertices}), {summary['faces']} triangles, "
              f"radius ratio mean {q['rr_mean']:.3f}, {q['rr_good_pct']:.1f} % >= 0.5")
    return 0


# ------------------------------------------------------------------ wavelets
def run_wavelets(args: argparse.Namespace) -> int:
    from fiedler.core.analysis import wavelets as W

    tree = load_or_build(args.input, args.levels, args.seed)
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
            raise FiedlerError(f"--level must be between 0 and the tree depth {coefficients.depth}, not {args.level}")
        smooth = W.smoothed(tree, coefficients, args.level)
        if args.signal == "normals":
            length = np.linalg.norm(smooth, axis=1, keepdims=True)
            smooth = np.divide(smooth, length, out=np.zeros_like(smooth), where=length > 0)
        arrays["level"] = np.array(args.level)
        arrays["smoothed_faces"] = smooth
        arrays["smoothed_vertices"] = W.faces_to_vertices(tree, smooth)
    save_npz(args.output, arrays)
    feature = arrays["feature"][coefficients.split]
    print(f"{args.output}: {int(coefficients.exists.sum())} nodes, depth {coefficients.depth}, "
          f"feature measure median {np.median(feature) if feature.size else 0:.4g}, max "
          f"{feature.max() if feature.size else 0:.4g}")
    return 0


# ------------------------------------------------------------------ noise
def run_noise(args: argparse.Namespace) -> int:
    from fiedler.core.analysis.noise import add_noise, noise_region

    vertices, faces = load_mesh_arrays(args.input)
    noisy = add_noise(vertices, faces, args.amount, region=args.region, seed=args.seed)
    save_mesh_output(args.output, noisy, faces)
    moved = int(noise_region(vertices, faces, args.region).sum())
    print(f"{args.output}: {moved} of {vertices.shape[0]} vertices moved (amount {args.amount} x mean edge length, "
          f"seed {args.seed})")
    return 0


# ------------------------------------------------------------------ compare
def run_compare(args: argparse.Namespace) -> int:
    from fiedler.core.evaluation.compare import mesh_independence
    from fiedler.core.mesh.quality import mesh_quality

    if args.levels < 1:
        raise FiedlerError(f"--levels must be >= 1, not {args.levels}")
    if (args.mesh_b is None) == (args.remesh is None):
        raise FiedlerError("give either MESH_B or --remesh MODE (a second meshing of MESH_A), not both")
    tree_a = load_or_build(args.mesh_a, args.levels, args.seed, quiet=args.json)
    if args.mesh_b is not None:
        tree_b = load_or_build(args.mesh_b, args.levels, args.seed, quiet=args.json)
    else:
        from fiedler.core.tree.builder import build_tree
        from fiedler.core.evaluation.compare import second_meshing

        v2, f2 = second_meshing(tree_a.input_vertices, tree_a.input_faces, mode=args.remesh, seed=args.seed)
        args.mesh_b = f"{args.mesh_a} ({args.remesh} remesh, seed {args.seed})"
        if not args.json:
            _say(f"building the tree of {args.mesh_b} ({args.levels} levels)")
        tree_b = build_tree(v2, f2, args.levels, seed=args.seed, source=args.mesh_b)
    trees = [tree_a, tree_b]
    depth = min(t.depth for t in trees)
    rows = mesh_independence(trees[0], trees[1], list(range(1, min(args.levels, depth) + 1)))
    quality = {}
    for name, tree in zip(("a", "b"), trees):
        level = min(args.levels, tree.depth)
        dual = _level_mesh(tree, level)
        quality[name] = {
            "input": _quality_brief(mesh_quality(tree.input_vertices, tree.input_faces)),
            "level": level, "fiedler_vertices": int(dual.vertices.shape[0]),
            "fiedler": _quality_brief(mesh_quality(dual.vertices, dual.faces)),
        }
    if args.json:
        _print_json({"mesh_a": str(args.mesh_a), "mesh_b": str(args.mesh_b), "levels": rows, "quality": quality})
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
    from fiedler.core.dual.complex import level_mesh

    return level_mesh(tree, level)


# ------------------------------------------------------------------ registration
def register(subparsers) -> None:
    """Add ``adaptive``, ``wavelets``, ``noise`` and ``compare`` to the ``fiedler`` command."""
    from fiedler.core.analysis.adaptive import METHODS
    from fiedler.core.evaluation.compare import REMESH_MODES
    from fiedler.core.analysis.noise import REGIONS

    p = subparsers.add_parser("adaptive", help="feature-sensitive or quadric-error mesh with N vertices",
                              description="Merge tree patches greedily down to N and write their dual mesh.")
    p.add_argument("input", metavar="TREE_OR_MESH", help="tree file (.npz) or mesh file")
    p.add_argument("--vertices", type=int, required=True, metavar="N", help="target vertex count")
    p.add_argument("--by", choices=METHODS, default="feature", help="merge priority (default: feature)")
    p.add_argument("--levels", type=int, default=None,
                   help="levels of the tree built from a mesh (default: ceil(log2 N) + 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the tree build")
    p.add_argument("--no-balance", action="store_true", help="allow neighbours more than one level apart")
    p.add_argument("--min-level", type=int, default=0, metavar="J",
                   help="never merge patches into nodes coarser than level J (default 0)")
    p.add_argument("-o", "--output", required=True, help="output mesh (.ply keeps the patch labels)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.set_defaults(func=run_adaptive)

    p = subparsers.add_parser("wavelets", help="Haar scaling and detail coefficients on the tree",
                              description="Haar analysis of the triangle normals or the positions.")
    p.add_argument("input", metavar="TREE", help="tree file (.npz) or mesh file")
    p.add_argument("--signal", choices=("normals", "positions"), default="normals")
    p.add_argument("--level", type=int, default=None, help="also store the signal smoothed to this level")
    p.add_argument("--levels", type=int, default=None, help=f"levels when building from a mesh ({DEFAULT_LEVELS})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz")
    p.set_defaults(func=run_wavelets)

    p = subparsers.add_parser("noise", help="add the paper's normal-perturbation noise to a mesh",
                              description="Displace vertices along randomly turned normals.")
    p.add_argument("input", metavar="MESH")
    p.add_argument("--amount", type=float, required=True, metavar="A", help="in mean edge lengths")
    p.add_argument("--region", choices=REGIONS, default="all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=run_noise)

    p = subparsers.add_parser("compare", help="mesh independence of two meshings of one surface",
                              description="Build both trees and measure how much of the area gets the same patches.")
    p.add_argument("mesh_a", metavar="MESH_A")
    p.add_argument("mesh_b", metavar="MESH_B", nargs="?", default=None,
                   help="the second meshing (or use --remesh)")
    p.add_argument("--remesh", choices=REMESH_MODES, default=None,
                   help="compare MESH_A with a second meshing of it made here instead of MESH_B")
    p.add_argument("--levels", type=int, default=8, metavar="N", help="levels to build and compare (default 8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run_compare)
