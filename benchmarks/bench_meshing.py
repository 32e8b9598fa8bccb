"""Uniform dual meshes from the Fiedler tree beside Open3D's quadric decimation.

For each mesh and level: the dual of the level's patches with vertices at the centres of
mass (alpha = 0), raw with its closed-ball violations counted; the repaired and cleaned mesh
of ``uniform_mesh`` (what ``fiedler remesh`` writes: patches in violations merged into their
parents, then ``clean_dual``); and Open3D's ``simplify_quadric_decimation`` to the same number
of triangles: V, F, radius
ratio (mean / min / % >= 0.5), Euler characteristic, manifoldness and seconds. Also the
time to extract one level's mesh from a built tree (cold: first call on a freshly loaded
tree, including the half-edge structure, the candidate boundaries and the all-nodes
centroids; warm: best of three later calls).

Built trees are cached in ``benchmarks/out/`` (git-ignored). Usage::

    python benchmarks/bench_meshing.py [mesh ...]   # default: all four meshes
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _results import machine_line, write_section  # noqa: E402

from fiedler.core.tree.builder import build_tree  # noqa: E402
from fiedler.core.analysis.decimate import decimate  # noqa: E402
from fiedler.core.dual.cleanup import clean_dual  # noqa: E402
from fiedler.core.dual.extraction import closed_ball_levels, level_mesh  # noqa: E402
from fiedler.core.dual.uniform import uniform_mesh  # noqa: E402
from fiedler.core.formats.loading import load_mesh  # noqa: E402
from fiedler.core.mesh.quality import mesh_quality, topology  # noqa: E402
from fiedler.core.tree.tree import level_of  # noqa: E402
from fiedler.core.tree.treefile import load_tree, save_tree  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "real"
OUT = Path(__file__).with_name("out")
CASES = {
    "rocker-arm": ("rocker-arm.obj", (11, 13)),
    "fertility": ("fertility.off", (10, 12)),
    "armadillo": ("armadillo.obj", (12, 14)),
    "igea": ("igea.ply", (14, 16)),
}


def _tree(name: str, file: str, levels: int):
    cache = OUT / f"{name}-L{levels}.tree.npz"
    mesh = load_mesh(SHARED / file)
    if cache.exists():
        return mesh, load_tree(cache), None
    start = time.perf_counter()
    tree = build_tree(mesh.vertices, mesh.faces, levels, source=str(SHARED / file))
    seconds = time.perf_counter() - start
    OUT.mkdir(exist_ok=True)
    save_tree(cache, tree)
    return mesh, tree, seconds


def _row(name, level, method, q, seconds):
    return (f"| {name} | {level} | {method} | {q['V']} | {q['F']} | {q['rr_mean']:.3f} | {q['rr_min']:.3f} | "
            f"{q['rr_good_pct']:.1f} | {q['euler']} | {'yes' if q['manifold'] and q['nonmanifold_edges'] == 0 else 'no'}"
            f" | {seconds:.3f} |")


def _open3d(vertices, faces, n_triangles):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces))
    start = time.perf_counter()
    out = m.simplify_quadric_decimation(target_number_of_triangles=int(n_triangles))
    seconds = time.perf_counter() - start
    return np.asarray(out.vertices), np.asarray(out.triangles).astype(np.int64), seconds


def main(names: list[str]) -> None:
    rows, notes, extract, dec_rows = [], [], [], []
    for name in names:
        file, levels = CASES[name]
        mesh, tree, build_seconds = _tree(name, file, max(levels))
        inp = topology(mesh.vertices, mesh.faces)
        # cold: the first call on a freshly loaded tree (half-edges, candidate boundaries, centroids)
        start = time.perf_counter()
        level_mesh(tree, levels[0])
        cold = time.perf_counter() - start
        cb = closed_ball_levels(tree)
        first_repaired, merges = None, []
        for j in range(tree.depth, -1, -1):
            u = uniform_mesh(tree, j, clean=False)
            if not u.report.ok:
                break
            first_repaired = j
            if u.details.repaired:
                merges.append(f"{j}: {u.details.merges}")
        notes.append(f"- {name}: input V={inp['V']}, euler {inp['euler']}; refined F={len(tree.faces)}; "
                     f"first closed-ball level {cb.first_good_level}; first level from which every repaired level "
                     f"mesh is closed-ball {first_repaired}"
                     + (f" (vertices lost to the repair, by level: {', '.join(reversed(merges))})" if merges else "")
                     + (f"; tree built in {build_seconds:.1f} s" if build_seconds is not None else " (cached tree)"))
        for i, level in enumerate(levels):
            warm = []
            for _ in range(3):
                start = time.perf_counter()
                dual = level_mesh(tree, level)
                warm.append(time.perf_counter() - start)
            seconds = min(warm)
            fast_start = time.perf_counter()
            level_mesh(tree, level, check_patches=False)
            fast = time.perf_counter() - fast_start
            extract.append(f"| {name} | {level} | {len(dual.vertices)} | {f'{cold * 1e3:.0f}' if i == 0 else '-'} | "
                           f"{seconds * 1e3:.0f} | {fast * 1e3:.0f} |")
            q = mesh_quality(dual.vertices, dual.faces)
            ok = "closed-ball ok" if dual.report.ok else f"{dual.report.violations} violations"
            rows.append(_row(name, level, f"level dual, raw ({ok})", q, seconds))
            start = time.perf_counter()
            uniform = uniform_mesh(tree, level)
            full_seconds = time.perf_counter() - start
            qf = mesh_quality(uniform.vertices, uniform.faces)
            repair = uniform.details
            if repair.repaired:
                what = f"repaired ({repair.replaced} patches -> {len(repair.merged_nodes)} parents)"
            elif repair.failed:
                what = f"repair failed ({uniform.report.violations} violations kept)"
            else:
                what = "no repair needed"
            stats = repair.clean_stats
            cleaned = (f" + clean-up ({stats['flips']} flips, {stats['moved']} moved, {stats['repaired']} repaired)"
                       if stats is not None else ", not cleaned")
            rows.append(_row(name, level, what + cleaned, qf, full_seconds))
            ov, of, o_seconds = _open3d(mesh.vertices, mesh.faces, q["F"])
            rows.append(_row(name, level, "Open3D QEM", mesh_quality(ov, of), o_seconds))
            print(*rows[-3:], sep="\n", flush=True)
        if name in ("rocker-arm", "fertility"):
            for target in (1024, 4096):
                for alpha in (0.0, 0.5):
                    start = time.perf_counter()
                    result = decimate(tree, target, alpha=alpha)
                    seconds = time.perf_counter() - start
                    q = mesh_quality(result.vertices, result.faces)
                    ok = "" if result.report.ok else f", {result.report.violations} violations"
                    lv = level_of(result.details.nodes)
                    dec_rows.append(_row(name, f"{lv.min()}-{lv.max()}", f"decimate N={target}, alpha={alpha}{ok}", q,
                                         seconds))
                    print(dec_rows[-1], flush=True)
                    if alpha == 0.0:
                        start = time.perf_counter()
                        full, _ = clean_dual(tree, result)
                        clean_seconds = time.perf_counter() - start
                        dec_rows.append(_row(name, f"{lv.min()}-{lv.max()}", f"decimate N={target}, alpha=0.0 + clean-up",
                                             mesh_quality(full.vertices, full.faces), seconds + clean_seconds))
                        print(dec_rows[-1], flush=True)
    text = "\n".join([
        "## Meshing: uniform dual meshes (alpha = 0) against Open3D quadric decimation",
        "",
        machine_line(),
        "",
        "| mesh | level | method | V | F | rr mean | rr min | % >= 0.5 | Euler | manifold | seconds |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Quadric-error meshing on the tree (`decimate`; levels = the range of the patches' levels; seconds",
        "include the closed-ball scan of every level, which bars violating nodes, the dual and the clean-up):",
        "",
        "| mesh | levels | method | V | F | rr mean | rr min | % >= 0.5 | Euler | manifold | seconds |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *dec_rows,
        "",
        "Rows per level: the plain level dual (`level_mesh`, raw, with its closed-ball violations); the",
        "mesh `fiedler remesh` writes (`uniform_mesh`: where the level has violations, every patch taking",
        "part in one is merged with its sibling into their parent, again further up while needed, then the",
        "clean-up; seconds = extraction + repair + clean-up); Open3D's QEM to the level's triangle count.",
        "Clean-up (`clean_dual`, opt-in in the library, default of `fiedler remesh` at alpha 0): flips, 3",
        "iterations of tangential smoothing with every vertex projected back onto its own patch (moves that",
        "would push a triangle below min(its radius ratio, 0.5) or turn it are reverted), flips, repair of",
        "the vertices of triangles still below 0.5 (best refined-triangle centroid of the patch), flips.",
        "Meshes with closed-ball violations (a failed repair) are left raw.",
        "",
        "Extraction of one level's mesh from a built tree (ms): cold = first call on a freshly loaded tree",
        "(builds the half-edge structure, the candidate patch boundaries and every node's centroid), warm =",
        "best of 3 later calls, fast = warm without the per-patch disk check.",
        "",
        "| mesh | level | V | cold | warm | fast |",
        "|---|---|---|---|---|---|",
        *extract,
        "",
        *notes,
    ])
    print(text)
    write_section("meshing", text)


if __name__ == "__main__":
    main(sys.argv[1:] or list(CASES))
