"""Tree build speed and memory on the shared meshes, beside one plain whole-mesh Fiedler solve.

Run: ``.venv/bin/python benchmarks/bench_tree.py [--quick] [--ordering]``. Each build runs in its own
process (``fiedler build --json``), so its peak memory is its own; the reference solve
(``splu`` of ``L - sigma M`` then ``eigsh(k=2, sigma)``) runs in another. ``--ordering`` instead
measures the fill-reducing orderings on every sparse matrix a build factors (section "tree-ordering").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _results import load_average, machine_line, measured_line, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
MESHES = HERE.parent.parent / "shared" / "meshes" / "real"
OUT = HERE / "out"
CASES = [("rocker-arm.obj", 13), ("armadillo.obj", 15), ("igea.ply", 16)]

REFERENCE = r"""
import sys, time, json
import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spla
from threadpoolctl import threadpool_limits
from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh.operators import laplacian
threadpool_limits(1, user_api="blas")  # as the build's steps run: two BLAS threads on ARPACK's 20-column products
mesh = load_mesh(sys.argv[1])          # cost 5-10x more on a shared 2-core machine (rocker-arm eigsh 0.05 -> 0.6 s)
t0 = time.perf_counter()
c0 = time.process_time()
L, mass = laplacian(mesh.vertices, mesh.faces)
M = sp.diags(mass).tocsc()
sigma = -1e-6 * float(np.mean(L.diagonal() / mass))
t1 = time.perf_counter()
lu = spla.splu((L - sigma * M).tocsc())
t2 = time.perf_counter()
op = spla.LinearOperator(L.shape, matvec=lu.solve, dtype=np.float64)
v0 = np.random.default_rng(0).standard_normal(L.shape[0])
w = spla.eigsh(L.tocsc(), k=2, M=M, sigma=sigma, which="LM", OPinv=op, v0=v0, return_eigenvectors=False)
t3 = time.perf_counter()
print(json.dumps({"assemble": t1 - t0, "factor": t2 - t1, "eigsh": t3 - t2, "solve": t3 - t1,
                  "cpu": time.process_time() - c0,
                  "lambda2": float(np.sort(w)[1])}))
"""


def run_json(cmd: list[str], env: dict | None = None) -> dict:
    out = subprocess.run(cmd, capture_output=True, text=True, env=None if env is None else {**os.environ, **env})
    if out.returncode != 0:
        raise SystemExit(f"benchmark step failed: {' '.join(cmd)}\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def tree_stats(path: Path) -> dict:
    from fiedler.core.mesh.topology import face_components
    from fiedler.core.tree.treefile import load_tree

    tree = load_tree(path)
    comp = face_components(tree.faces, len(tree.vertices), tree.labels)
    key = np.unique(tree.labels * len(tree.faces) + comp)
    pieces = np.bincount(key // len(tree.faces))
    leaves = np.unique(tree.labels)
    split = np.flatnonzero(tree.node_split)
    ratio = tree.node_area[2 * split + 1] / tree.node_area[2 * split]
    return {
        "leaves": int(len(leaves)),
        "disconnected": int((pieces[leaves] > 1).sum()),
        "ratio_q": np.quantile(ratio, [0.05, 0.5, 0.95]).round(3).tolist(),
        "depth": tree.depth,
    }


ORDERING = r"""
import json, os, sys, time, types
os.environ["FIEDLER_WORKERS"] = "0"  # every half-level's matrix in this process
import numpy as np, scipy.sparse as sp
import scipy.sparse.linalg as spla
import fiedler.core.tree.eigen as E
from fiedler.core.formats.loading import load_mesh
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.ordering import metis_order, nested_dissection
caught, seen = [], {}
real_nd, real_splu = E.nested_dissection, spla.splu
def nd(r, c, p, b, **kw):
    seen["graph"] = (r, c, p, b)
    seen["perm"] = real_nd(r, c, p, b, **kw)
    return seen["perm"]
def splu(K, **kw):
    perm = seen["perm"]; inv = np.empty_like(perm); inv[perm] = np.arange(len(perm))
    caught.append((seen["graph"], K[inv][:, inv].tocsc()))
    return real_splu(K, **kw)
E.SPARSE_ORDERING, E.nested_dissection, E.spla = "geometric", nd, types.SimpleNamespace(splu=splu)
mesh = load_mesh(sys.argv[1])
build_tree(mesh.vertices, mesh.faces, levels=int(sys.argv[2]), seed=0)
OPT = dict(diag_pivot_thresh=0.0, options={"SymmetricMode": True})
def run(kind, graph, K):
    r, c, p, b = graph
    t0 = time.perf_counter()
    if kind == "mmd":
        t1 = t0; lu = real_splu(K, permc_spec="MMD_AT_PLUS_A", **OPT)
    else:
        perm = nested_dissection(r, c, p, b) if kind == "geometric" else metis_order(r, c, K.shape[0])
        Kp = K[perm][:, perm].tocsc(); t1 = time.perf_counter()
        lu = real_splu(Kp, permc_spec="NATURAL", **OPT)
    t2 = time.perf_counter()
    lu.solve(np.ones((K.shape[0], 4))); t3 = time.perf_counter()
    return [t1 - t0, t2 - t1, t3 - t2, lu.L.nnz + lu.U.nnz]
out = []
for graph, K in caught:
    best = {}
    for _ in range(int(sys.argv[3])):
        for kind in ("geometric", "metis", "mmd"):
            m = run(kind, graph, K)
            if kind not in best or sum(m[:2]) + 8 * m[2] < sum(best[kind][:2]) + 8 * best[kind][2]:
                best[kind] = m
    out.append({"n": K.shape[0], "largest": int(np.bincount(graph[3]).max()), **best})
print(json.dumps(out))
"""


def ordering_section(cases: list[tuple[str, int]], repeat: int) -> str:
    """Orderings on every sparse matrix of a build: order + factor + 8 four-column solves."""
    groups = [("largest block >= 60K rows", 60000, 1 << 62), ("20K-60K", 20000, 60000), ("< 20K", 0, 20000)]
    kinds = ("geometric", "metis", "mmd")
    load_before = load_average()
    rows = []
    for name, levels in cases:
        mats = run_json([sys.executable, "-c", ORDERING, str(MESHES / name), str(levels), str(repeat)])
        root = mats[0]

        def cell(m):
            return f"{m[0]:.2f} + {m[1]:.2f} + {8 * m[2]:.2f} ({m[3] / 1e6:.1f} M)"

        rows.append(f"| {name} | root, {root['n']:,} rows | 1 | " + " | ".join(cell(root[k]) for k in kinds) + " |")
        for label, lo, hi in groups:
            sel = [m for m in mats if lo <= m["largest"] < hi]
            if not sel:
                continue
            tot = {k: np.sum([m[k] for m in sel], axis=0) for k in kinds}
            rows.append(f"| {name} | all, {label} | {len(sel)} | " + " | ".join(cell(tot[k]) for k in kinds) + " |")
        print(rows[-1], flush=True)
    return "\n".join([
        "## Tree build: fill-reducing ordering of the sparse solves (issue 12)",
        "",
        machine_line() + f" Load average before: {load_before}.",
        "",
        "Every matrix `L + delta M` a build factors (the large blocks of each half-level, one process), three",
        "orderings, each then factored by SuperLU with `SymmetricMode` and `diag_pivot_thresh=0`: the geometric",
        "nested dissection of `core/tree/ordering.py` and METIS's (`pymetis`) factored in `NATURAL` order, and",
        "SuperLU's own `MMD_AT_PLUS_A`. Seconds = ordering (with the permuted copy) + factor + 8 solves of 4",
        "columns (a build does 5-12 iterations), fastest of the repetitions; nnz(L+U) in brackets. Rows group",
        "the matrices by their largest block. The builder orders blocks of >= 60K rows with METIS and the",
        "others with MMD (`eigen.METIS_MIN_ROWS`), each group factored on its own.",
        "",
        "| mesh | matrices | count | geometric ND | METIS ND | MMD_AT_PLUS_A |",
        "|---|---|---|---|---|---|",
        *rows,
    ])


#: The symbolic / exact comparison (issue 20): the benchmark meshes and a held-out one.
CUT_CASES = [*CASES, ("fertility.off", 14)]

AGREEMENT = r"""
import json, sys
from fiedler.core.evaluation.independence import mesh_independence
from fiedler.core.tree.treefile import load_tree
base, other = load_tree(sys.argv[1]), load_tree(sys.argv[2])
rows = mesh_independence(other, base, list(range(1, min(base.depth, other.depth) + 1)))
print(json.dumps([{k: r[k] for k in ("level", "matched", "hierarchical", "direct")} for r in rows]))
"""


#: What the choices of the symbolic cut rest on (measured once, rocker-arm 13 and armadillo 15, one
#: process; `SYMBOLIC_MIN_ROWS` and `piece_fiedler(sliver=)` select the variants).
CUT_NOTES = [
    "Choices of the symbolic cut, measured (hierarchical agreement with exact seed 0 at the deepest levels):",
    "",
    "- Patches with fewer than `SYMBOLIC_MIN_ROWS` = 64 input vertices are solved on their refined triangles,",
    "  as the exact cut does. Pure symbolic (0): rocker-arm levels 9-13 99.5 / 98.2 / 94.7 / 87.3 / 76.5 % against",
    "  99.4 / 99.0 / 98.3 / 96.9 / 95.1 % between two exact seeds, and fertility's level 13 had 2 non-disk",
    "  patches (no closed-ball level, which the uniform meshes need). Threshold 16: rocker-arm 13 86.9 %;",
    "  32: 93.7 %, armadillo levels 14-15 98.8 / 98.1 % (seeds 98.9 / 98.3); 64: rocker-arm 96.7 %, armadillo",
    "  99.0 / 98.4 %; 128: rocker-arm 97.6 %.",
    "- Sliver rows (a hat whose support in the patch is a thin corner): with pure symbolic solves, 8.9 % of the",
    "  rows of a rocker-arm build hold under 1 % of their hat's mass, 3.4 % under 0.1 %, 0.12 % under 1e-6",
    "  (smallest 1.6e-13). Kept, with their exact hat integrals as lumped masses (so `sum m_i f_i` is the",
    "  integral of f and M-orthogonality to the constant makes every patch's vector change sign), mass",
    "  floored at 1e-12 of the largest. Dropping those under 0.1 % (their value: the weighted mean of their",
    "  kept neighbours) changed no agreement by more than 0.1 point; under 1 % lowered it (level 9: 99.5 ->",
    "  95.7 %). Merging was not tried: dropping at 0.1 % already shows they do not matter.",
]


def cut_section(cases: list[tuple[str, int]], repeat: int) -> str:
    """Symbolic and exact cuts, one process each: time, memory, and agreement per level."""
    load_before = load_average()
    rows, agree_rows, details = [], [], []
    verdict = []
    for name, levels in cases:
        mesh = MESHES / name
        refs = [run_json([sys.executable, "-c", REFERENCE, str(mesh)]) for _ in range(repeat)]
        ref = {"solve": min(r["solve"] for r in refs), "cpu": min(r["cpu"] for r in refs)}
        runs = {}
        for (cut, seed) in (("exact", 0), ("symbolic", 0), ("exact", 1)):
            path = OUT / f"{mesh.stem}-{levels}-{cut}-{seed}.npz"
            cmd = [sys.executable, "-m", "fiedler", "build", str(mesh), "--levels", str(levels), "--cut", cut,
                   "--seed", str(seed), "-o", str(path), "--json"]
            n = repeat if seed == 0 else 1
            got = [run_json(cmd, env={"FIEDLER_WORKERS": "0"}) for _ in range(n)]
            runs[(cut, seed)] = (min(got, key=lambda b: b["build_seconds"]), path)
            runs[(cut, seed)][0]["build_cpu_seconds"] = min(b["build_cpu_seconds"] for b in got)
        for (cut, seed), (b, _) in runs.items():
            if seed:
                continue
            rows.append(f"| {name} | {b['input_mesh']['V']:,} | {levels} | {cut} | {b['build_seconds']:.2f} | "
                        f"{ref['solve']:.2f} | {b['build_seconds'] / ref['solve']:.1f} | "
                        f"{b['build_cpu_seconds']:.2f} | {ref['cpu']:.2f} | "
                        f"{b['build_cpu_seconds'] / ref['cpu']:.1f} | "
                        f"{b['peak_rss_mb']:.0f} | {b['refined']['F']:,} |")
            details.append(f"- {name}, {cut}, seconds per level: " + ", ".join(f"{x:.2f}" for x in b["level_seconds"]))
        base = runs[("exact", 0)][1]
        seeds = run_json([sys.executable, "-c", AGREEMENT, str(base), str(runs[("exact", 1)][1])])
        sym = run_json([sys.executable, "-c", AGREEMENT, str(base), str(runs[("symbolic", 0)][1])])
        worse, short = [], 0.0
        for a, b in zip(seeds, sym, strict=True):
            def num(x):
                return "-" if x is None else f"{100 * x:.1f}"
            agree_rows.append(f"| {name} | {a['level']} | {num(b['matched'])} | {num(a['matched'])} | "
                              f"{num(b['hierarchical'])} | {num(a['hierarchical'])} |")
            key = "matched" if a["matched"] is not None and b["matched"] is not None else "hierarchical"
            if b[key] < a[key]:
                worse.append(a["level"])
                short = max(short, 100 * (a[key] - b[key]))
        verdict.append(f"- {name}: symbolic agrees with exact less than two exact seeds at levels "
                       f"{', '.join(map(str, worse))} (by at most {short:.2f} points)" if worse
                       else f"- {name}: symbolic agrees at least as well at every level")
        print(rows[-2], rows[-1], verdict[-1], sep="\n", flush=True)
    return "\n".join([
        "## Tree build: symbolic and exact cuts (issue 20)",
        "",
        measured_line(load_before),
        "",
        f"One process each (`FIEDLER_WORKERS=0`), fastest of {repeat} `fiedler build --json --cut C` runs (wall",
        "`build_seconds` and, steadier on a shared machine, the build's CPU seconds `build_cpu_seconds`), beside",
        f"the fastest of {repeat} plain whole-mesh reference solves in the same run (wall, and CPU including its",
        "assembly), with one BLAS thread as the build's steps (before 2026-12-25 the reference ran with two, and",
        "OpenBLAS's threads on ARPACK's small products made it 3-7x slower on this shared machine: rocker-arm",
        "0.53 s against 0.08 s). Agreement with the exact tree of seed 0,",
        "per level, in % of the area (`fiedler compare`'s numbers: closest-triangle transfer, both directions):",
        "matched = one-to-one patches (Hungarian; '-' above 5000 patches), hierarchical = children matched",
        "top-down. 'seeds' = the exact tree of seed 1 against seed 0, the yardstick of the default rule.",
        "",
        "| mesh | V | levels | cut | build s | reference s | build / reference | build CPU s | reference CPU s | "
        "CPU ratio | peak MB | refined F |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        *details,
        "",
        "| mesh | level | matched: symbolic | matched: seeds | hierarchical: symbolic | hierarchical: seeds |",
        "|---|---|---|---|---|---|",
        *agree_rows,
        "",
        *verdict,
        "",
        *CUT_NOTES,
    ])


def big_mesh(times: int) -> Path:
    """igea Loop-subdivided ``times`` times with Open3D (537K vertices once, 2.1M twice), cached in out/."""
    path = OUT / f"igea-loop{times}.ply"
    if not path.exists():
        import open3d as o3d

        from fiedler.core.formats.loading import load_mesh

        m = load_mesh(MESHES / "igea.ply")
        mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(m.vertices), o3d.utility.Vector3iVector(m.faces))
        mesh = mesh.subdivide_loop(number_of_iterations=times)
        o3d.io.write_triangle_mesh(str(path), mesh, write_ascii=False)
    return path


def main() -> None:
    from fiedler.core.tree.worker import helper_count, usable_cpus

    cpus = usable_cpus()

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="rocker-arm only")
    parser.add_argument("--repeat", type=int, default=2, help="builds per mesh and mode; the fastest is kept")
    parser.add_argument("--ordering", action="store_true", help="measure the sparse orderings instead")
    parser.add_argument("--cuts", action="store_true",
                        help="instead: the symbolic and exact cuts side by side (section tree-cuts)")
    parser.add_argument("--only", nargs="+", metavar="MESH",
                        help="with --cuts: only these meshes of the comparison (e.g. rocker-arm.obj armadillo.obj)")
    parser.add_argument("--big", type=int, default=0, metavar="K", choices=(1, 2),
                        help="instead: igea Loop-subdivided once (K=1, 537K vertices, 16 levels) or twice (K=2, 2.1M "
                             "vertices, 18 levels), with the default helpers only (section tree-big-K)")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    cases = CASES[:1] if args.quick else CASES
    if args.ordering:
        text = ordering_section(cases, args.repeat)
        write_section("tree-ordering", text)
        print(text)
        return
    if args.cuts:
        cut_cases = CUT_CASES[:1] if args.quick else CUT_CASES
        if args.only:
            cut_cases = [c for c in CUT_CASES if c[0] in args.only]
        text = cut_section(cut_cases, args.repeat)
        write_section("tree-cuts", text)
        print(text)
        return
    if args.big:
        cases = [(str(big_mesh(args.big)), 16 if args.big == 1 else 18)]
    load_before = load_average()
    rows, details = [], []
    for name, levels in cases:
        mesh = MESHES / name
        name = mesh.name
        ref = run_json([sys.executable, "-c", REFERENCE, str(mesh)])
        tree_path = OUT / f"{Path(name).stem}-{levels}.npz"
        cmd = [sys.executable, "-m", "fiedler", "build", str(mesh), "--levels", str(levels), "-o", str(tree_path),
               "--json"]
        single = None if args.big else min((run_json(cmd, env={"FIEDLER_WORKERS": "0"}) for _ in range(args.repeat)),
                                           key=lambda b: b["build_seconds"])
        build = min((run_json(cmd) for _ in range(args.repeat)), key=lambda b: b["build_seconds"])
        stats = tree_stats(tree_path)
        ratio = build["refined"]["F"] / build["input_mesh"]["F"]
        rows.append(
            f"| {name} | {build['input_mesh']['V']:,} | {levels} | {build['build_seconds']:.2f} | "
            f"{'-' if single is None else format(single['build_seconds'], '.2f')} | "
            f"{'-' if single is None else format(single['build_seconds'] / cpus, '.2f')} | "
            f"{ref['solve']:.2f} ({ref['factor']:.2f} + {ref['eigsh']:.2f}) | "
            f"{build['build_seconds'] / ref['solve']:.1f} | {build['peak_rss_mb']:.0f} | "
            f"{build['refined']['F']:,} ({ratio:.1f}x) | {stats['disconnected']}/{stats['leaves']} | "
            f"{stats['ratio_q'][0]:.2f} / {stats['ratio_q'][1]:.2f} / {stats['ratio_q'][2]:.2f} |")
        details.append(f"- {name}, seconds per level: " + ", ".join(f"{s:.2f}" for s in build["level_seconds"]))
        if single is not None:
            details.append(f"- {name}, seconds per level, one process: "
                           + ", ".join(f"{s:.2f}" for s in single["level_seconds"]))
        print(rows[-1], flush=True)
    text = "\n".join([
        "## Tree build (issues 2 and 12)",
        "",
        measured_line(load_before),
        "",
        f"Build = fastest of {args.repeat} `fiedler build --json` run(s), `build_seconds` (all levels, loading "
        "excluded; this",
        "virtual machine's timings vary by 10-20 % from run to run), with its default helper processes",
        f"({helper_count()} here: a level's parts shared out between the build and them); one process = the same "
        "with `FIEDLER_WORKERS=0` (bit-identical tree).",
        "Peak MB = peak resident memory of the build process plus the largest helper's peak once per helper.",
        "Reference = one plain whole-mesh Fiedler solve: `splu(L - sigma M)` then `eigsh(k=2, sigma, OPinv)`, "
        "one BLAS thread.",
        "Disconnected = leaves of the finished tree whose triangles form more than one piece.",
        "Child area ratio = smaller / larger child over all splits (5 %, median, 95 %).",
        "First version (one process, edge-split rounds without own-points-first): 2.69 / 13.98 / 44.2 s.",
        "",
        f"Perfect-split bound = one process / {cpus} CPUs: the build's time if all of its work (the cut too) were",
        "shared out evenly with no overhead, the floor of this design on this machine.",
        "",
        "| mesh | V | levels | build s | one process s | perfect-split bound s | reference s (factor + eigsh) | "
        "build / reference | peak MB | refined F (x input) | disconnected leaves | child area ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        *details,
    ])
    if args.big:
        text = text.replace("## Tree build (issues 2 and 12)", "## Tree build on big meshes (issue 12)", 1)
    write_section(f"tree-big-{args.big}" if args.big else "tree", text)
    print(text)


if __name__ == "__main__":
    main()
