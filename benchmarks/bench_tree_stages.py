"""Where a tree build's time goes: seconds per level and per stage, one process (issue 20).

Run: ``.venv/bin/python benchmarks/bench_tree_stages.py [--meshes rocker-arm.obj:13 ...] [--cuts exact symbolic]``.
Each build runs in its own process with ``FIEDLER_WORKERS=0`` and one BLAS thread (as the builder's
steps run); the builder's stages are timed by wrapping the functions that do them (timers add well
under 1 % here). Stages: dense = the batched small-patch solves (``eigen._solve_dense``), sparse = the
factorisation and subspace iteration of the large patches (``eigen._solve_sparse``; its factorisation
and Rayleigh-Ritz steps apart), solve other = the rest of ``_State.solve`` (assembly, rows, near-zero
push, the symbolic cells), cut_mesh = the refinement (``cut.cut_mesh``), topology = components and
triangle pairs after the cut, cut other = the rest of ``_State.cut`` (cotangents, relabelling, fragments).
Writes the section ``tree-stages`` of RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _results import load_average, measured_line, write_section  # noqa: E402

HERE = Path(__file__).resolve().parent
MESHES = HERE.parent.parent / "shared" / "meshes" / "real"
DEFAULT = ["rocker-arm.obj:13", "armadillo.obj:15"]
STAGES = ("dense", "sparse", "factor", "rayleigh_ritz", "solve", "cut_mesh", "topology", "cut")

PROBE = r"""
import collections, json, os, sys, time
os.environ["FIEDLER_WORKERS"] = "0"
from fiedler.core.formats.loading import load_mesh
import fiedler.core.tree.builder as B
import fiedler.core.tree.eigen as E
acc = collections.defaultdict(float)
STAGES = json.loads(sys.argv[4])
level = [0]
def timed(owner, name, tag):
    f = getattr(owner, name)
    def g(*a, **k):
        t = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[(level[0], tag)] += time.perf_counter() - t
    setattr(owner, name, g)
for owner, name, tag in [(E, "_solve_dense", "dense"), (E, "_solve_sparse", "sparse"), (E, "_GroupedLU", "factor"),
                         (E, "_rayleigh_ritz", "rayleigh_ritz"), (B, "cut_mesh", "cut_mesh"),
                         (B, "face_components", "topology"), (B, "_updated_pairs", "topology"),
                         (B._State, "solve", "solve"), (B._State, "cut", "cut")]:
    timed(owner, name, tag)
candidates = B._State.candidates
def at_level(self, lvl):
    level[0] = lvl
    return candidates(self, lvl)
B._State.candidates = at_level
mesh = load_mesh(sys.argv[1])
t0, c0 = time.perf_counter(), time.process_time()
tree = B.build_tree(mesh.vertices, mesh.faces, int(sys.argv[2]), cut=sys.argv[3])
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
levels = [{tag: acc[(i, tag)] for tag in STAGES} | {"total": float(tree.level_seconds[i])}
          for i in range(int(sys.argv[2]))]
print(json.dumps({"wall": wall, "cpu": cpu, "faces": int(len(tree.faces)), "levels": levels}))
"""


def measure(mesh: Path, levels: int, cut: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, str(mesh), str(levels), cut, json.dumps(STAGES)],
                         capture_output=True, text=True, env={**os.environ, "FIEDLER_WORKERS": "0"})
    if out.returncode != 0:
        raise SystemExit(f"stage probe failed on {mesh.name} ({cut}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(name: str, levels: int, cut: str, got: dict) -> list[str]:
    lines = [f"**{name}, {levels} levels, {cut}**: {got['wall']:.2f} s wall, {got['cpu']:.2f} s CPU, "
             f"{got['faces']:,} refined triangles.", "",
             "| level | dense | sparse (factor / RR) | solve other | cut_mesh | topology | cut other | level s |",
             "|---|---|---|---|---|---|---|---|"]
    tot = dict.fromkeys(("dense", "sparse", "factor", "rayleigh_ritz", "other", "cut_mesh", "topology", "cut_other",
                         "total"), 0.0)
    for i, lv in enumerate(got["levels"]):
        other = lv["solve"] - lv["dense"] - lv["sparse"]
        cut_other = lv["cut"] - lv["cut_mesh"] - lv["topology"]
        vals = {"dense": lv["dense"], "sparse": lv["sparse"], "factor": lv["factor"],
                "rayleigh_ritz": lv["rayleigh_ritz"], "other": other, "cut_mesh": lv["cut_mesh"],
                "topology": lv["topology"], "cut_other": cut_other, "total": lv["total"]}
        for k, v in vals.items():
            tot[k] += v
        lines.append(f"| {i} | {vals['dense']:.3f} | {vals['sparse']:.3f} ({vals['factor']:.3f} / "
                     f"{vals['rayleigh_ritz']:.3f}) | {other:.3f} | {vals['cut_mesh']:.3f} | {vals['topology']:.3f} | "
                     f"{cut_other:.3f} | {vals['total']:.3f} |")
    lines.append(f"| all | {tot['dense']:.2f} | {tot['sparse']:.2f} ({tot['factor']:.2f} / "
                 f"{tot['rayleigh_ritz']:.2f}) | "
                 f"{tot['other']:.2f} | {tot['cut_mesh']:.2f} | {tot['topology']:.2f} | {tot['cut_other']:.2f} | "
                 f"{tot['total']:.2f} |")
    return lines + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--meshes", nargs="+", default=DEFAULT, metavar="NAME:LEVELS",
                        help="meshes of ../shared/meshes/real and their levels")
    parser.add_argument("--cuts", nargs="+", default=["exact", "symbolic"], choices=("exact", "symbolic"))
    parser.add_argument("--no-write", action="store_true", help="print only, leave RESULTS.md alone")
    args = parser.parse_args()
    load_before = load_average()
    body = []
    for spec in args.meshes:
        name, levels = spec.rsplit(":", 1)
        for cut in args.cuts:
            got = measure(MESHES / name, int(levels), cut)
            body += table(name, int(levels), cut, got)
            print("\n".join(body[-(len(got["levels"]) + 6):]), flush=True)
    text = "\n".join([
        "## Tree build: seconds per level and stage (issue 20)",
        "",
        measured_line(load_before),
        "",
        "`benchmarks/bench_tree_stages.py`: one process (`FIEDLER_WORKERS=0`), one build per row group; stages as",
        "in the script's notes (sparse = factor + Rayleigh-Ritz + the LU solves and set-up between them).",
        "",
        *body,
    ])
    if not args.no_write:
        write_section("tree-stages", text)


if __name__ == "__main__":
    main()
