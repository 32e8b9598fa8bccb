"""Tree build speed and memory on the shared meshes, beside one plain whole-mesh Fiedler solve.

Run: ``.venv/bin/python benchmarks/bench_tree.py [--quick]``. Each build runs in its own
process (``fiedler build --json``), so its peak memory is its own; the reference solve
(``splu`` of ``L - sigma M`` then ``eigsh(k=2, sigma)``) runs in another.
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
from _results import machine_line, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
MESHES = HERE.parent.parent / "shared" / "meshes" / "real"
OUT = HERE / "out"
CASES = [("rocker-arm.obj", 13), ("armadillo.obj", 15), ("igea.ply", 16)]

REFERENCE = r"""
import sys, time, json
import numpy as np, scipy.sparse as sp, scipy.sparse.linalg as spla
from fiedler.core.formats.loading import load_mesh
from fiedler.core.mesh.operators import laplacian
mesh = load_mesh(sys.argv[1])
t0 = time.perf_counter()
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="rocker-arm only")
    parser.add_argument("--repeat", type=int, default=2, help="builds per mesh and mode; the fastest is kept")
    args = parser.parse_args()
    OUT.mkdir(exist_ok=True)
    cases = CASES[:1] if args.quick else CASES
    rows, details = [], []
    for name, levels in cases:
        mesh = MESHES / name
        ref = run_json([sys.executable, "-c", REFERENCE, str(mesh)])
        tree_path = OUT / f"{Path(name).stem}-{levels}.npz"
        cmd = [sys.executable, "-m", "fiedler", "build", str(mesh), "--levels", str(levels), "-o", str(tree_path),
               "--json"]
        single = min((run_json(cmd, env={"FIEDLER_WORKERS": "0"}) for _ in range(args.repeat)),
                     key=lambda b: b["build_seconds"])
        build = min((run_json(cmd) for _ in range(args.repeat)), key=lambda b: b["build_seconds"])
        stats = tree_stats(tree_path)
        ratio = build["refined"]["F"] / build["input"]["F"]
        rows.append(
            f"| {name} | {build['input']['V']:,} | {levels} | {build['build_seconds']:.2f} | "
            f"{single['build_seconds']:.2f} | "
            f"{ref['solve']:.2f} ({ref['factor']:.2f} + {ref['eigsh']:.2f}) | "
            f"{build['build_seconds'] / ref['solve']:.1f} | {build['peak_rss_mb']:.0f} | "
            f"{build['refined']['F']:,} ({ratio:.1f}x) | {stats['disconnected']}/{stats['leaves']} | "
            f"{stats['ratio_q'][0]:.2f} / {stats['ratio_q'][1]:.2f} / {stats['ratio_q'][2]:.2f} |")
        details.append(f"- {name}, seconds per level: " + ", ".join(f"{s:.2f}" for s in build["level_seconds"]))
        details.append(f"- {name}, seconds per level, one process: "
                       + ", ".join(f"{s:.2f}" for s in single["level_seconds"]))
        print(rows[-1], flush=True)
    text = "\n".join([
        "## Tree build (issue 2)",
        "",
        machine_line(),
        "",
        "Build = fastest of two `fiedler build --json` runs, `build_seconds` (all levels, loading excluded; this",
        "virtual machine's timings vary by 10-20 % from run to run), with its helper process",
        "(half of every level's solves); one process = the same with `FIEDLER_WORKERS=0` (bit-identical tree).",
        "Peak MB = peak resident memory of the build process plus that of its helper.",
        "Reference = one plain whole-mesh Fiedler solve: `splu(L - sigma M)` then `eigsh(k=2, sigma, OPinv)`.",
        "Disconnected = leaves of the finished tree whose triangles form more than one piece.",
        "Child area ratio = smaller / larger child over all splits (5 %, median, 95 %).",
        "First version (one process, edge-split rounds without own-points-first): 2.69 / 13.98 / 44.2 s.",
        "",
        "| mesh | V | levels | build s | one process s | reference s (factor + eigsh) | build / reference | peak MB | "
        "refined F (x input) | disconnected leaves | child area ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        *details,
    ])
    write_section("tree", text)
    print(text)


if __name__ == "__main__":
    main()
