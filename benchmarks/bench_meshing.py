"""Uniform meshes from the Fiedler tree at every level, beside pyacvd and Open3D's quadric decimation.

For each mesh, every level from the first closed-ball level (or the first level with
``2^j >= 16 (g + b + 1)``, whichever is coarser) to the deepest: the plain level dual (raw,
its closed-ball violations counted) and the mesh ``fiedler remesh`` writes (``uniform_mesh``:
violations repaired at the level's size, the in-patch clean-up and the relaxation on the input
surface), with the vertices asked for and given, radius ratio (mean / min / % >= 0.5), Euler
characteristic, manifoldness, distance to the input (mean and largest distance of the vertices
to the input surface, and the largest distance of the input's vertices to the mesh: both in
units of the input's bounding-box diagonal) and seconds; then, at the same vertex count in the
same run, pyacvd (a CVT remesher; benchmark only, skipped when it is not installed) and Open3D
QEM. A second table compares the designs of the quality step on a few levels.

Built trees are cached in ``benchmarks/out/`` (git-ignored). Usage::

    python benchmarks/bench_meshing.py [mesh ...]   # default: all meshes
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _results import machine_line, write_section  # noqa: E402

from fiedler.core.analysis.decimate import decimate  # noqa: E402
from fiedler.core.dual.cleanup import clean_dual  # noqa: E402
from fiedler.core.dual.extraction import closed_ball_levels, level_mesh  # noqa: E402
from fiedler.core.dual.surface import RelaxOptions, relax_dual  # noqa: E402
from fiedler.core.dual.uniform import uniform_mesh, within_tolerance  # noqa: E402
from fiedler.core.formats.loading import load_mesh  # noqa: E402
from fiedler.core.mesh import shapes  # noqa: E402
from fiedler.core.mesh.geometry import closest_triangles  # noqa: E402
from fiedler.core.mesh.quality import mesh_quality, topology  # noqa: E402
from fiedler.core.mesh.topology import components  # noqa: E402
from fiedler.core.tree.builder import build_tree  # noqa: E402
from fiedler.core.tree.tree import level_of  # noqa: E402
from fiedler.core.tree.treefile import load_tree, save_tree  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "real"
OUT = Path(__file__).with_name("out")
CASES = {  # name: (source, tree levels)
    "rocker-arm": ("rocker-arm.obj", 13),
    "fertility": ("fertility.off", 12),
    "armadillo": ("armadillo.obj", 14),
    "igea": ("igea.ply", 14),
    "camelhead": ("camelhead.off", 12),
    "camelhead-holes": ("camelhead.off+holes", 12),
    "sphere-5-holes": ("sphere_with_holes", 10),
    "torus-6-holes": ("torus+holes", 10),
}
DESIGN_LEVELS = {"rocker-arm": (8, 11), "armadillo": (10, 13), "camelhead-holes": (9, 11)}


def _input(name: str):
    file, _ = CASES[name]
    if file == "sphere_with_holes":
        return shapes.sphere_with_holes(5, 0.3, 5)
    if file == "torus+holes":
        v, f = shapes.torus(1.0, 0.35, 160, 60)
        ang = np.arange(6) * 2 * np.pi / 6
        return shapes.cut_holes(v, f, np.stack([1.35 * np.cos(ang), 1.35 * np.sin(ang), 0 * ang], 1), 0.2)
    if file.endswith("+holes"):
        m = load_mesh(SHARED / file.split("+")[0])
        idx = np.linspace(0, len(m.vertices) - 1, 9).astype(int)[1:-1]
        diag = float(np.ptp(m.vertices, axis=0).max())
        return shapes.cut_holes(m.vertices, m.faces, m.vertices[idx], 0.04 * diag)
    m = load_mesh(SHARED / file)
    return m.vertices, m.faces


def _tree(name: str, v, f, levels: int):
    cache = OUT / f"{name}-L{levels}.tree.npz"
    if cache.exists():
        return load_tree(cache), None
    start = time.perf_counter()
    tree = build_tree(v, f, levels, source=name)
    seconds = time.perf_counter() - start
    OUT.mkdir(exist_ok=True)
    save_tree(cache, tree)
    return tree, seconds


def boundary_loops(v, f) -> int:
    """Boundary loops of a manifold mesh."""
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    keys, counts = np.unique(e[:, 0] * len(v) + e[:, 1], return_counts=True)
    b = np.stack([keys // len(v), keys % len(v)], axis=1)[counts == 1]
    if b.size == 0:
        return 0
    comp = components(len(v), b[:, 0], b[:, 1])
    return int(np.unique(comp[np.unique(b)]).size)


class Distances:
    """Distances between a mesh and the input, in bounding-box diagonals."""

    def __init__(self, v, f):
        self.v, self.f = v, f
        self.diag = float(np.linalg.norm(np.ptp(v, axis=0)))

    def __call__(self, mv, mf):
        # Open3D's exact closest points (single precision), independent of the relaxation's projector
        d_out = np.linalg.norm(closest_triangles(mv, self.v, self.f)[1] - mv, axis=1) / self.diag
        d_in = np.linalg.norm(closest_triangles(self.v, mv, mf)[1] - self.v, axis=1) / self.diag
        return float(d_out.mean()), float(d_out.max()), float(d_in.max())


def _row(name, level, method, asked, q, dist, seconds):
    ok = q["manifold"] and q["nonmanifold_edges"] == 0
    d = f"{dist[0]:.1e} | {dist[1]:.1e} | {dist[2]:.4f}" if dist is not None else "- | - | -"
    return (f"| {name} | {level} | {method} | {asked} | {q['V']} | {q['rr_mean']:.3f} | {q['rr_min']:.3f} | "
            f"{q['rr_good_pct']:.1f} | {q['euler']} | {'yes' if ok else 'no'} | {d} | {seconds:.2f} |")


def _open3d(v, f, n_triangles):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    start = time.perf_counter()
    out = m.simplify_quadric_decimation(target_number_of_triangles=int(n_triangles))
    out.remove_unreferenced_vertices()
    seconds = time.perf_counter() - start
    return np.asarray(out.vertices), np.asarray(out.triangles).astype(np.int64), seconds


def _pyacvd(v, f, n):
    """pyacvd's clustering remesh to about ``n`` vertices (None when pyacvd is not installed)."""
    try:
        import pyacvd
        import pyvista as pv
    except ImportError:
        return None
    start = time.perf_counter()
    mesh = pv.PolyData(np.asarray(v, dtype=np.float64), np.hstack([np.full((len(f), 1), 3), f]).ravel())
    clus = pyacvd.Clustering(mesh)
    nsub = 0
    while len(v) * 4 ** nsub < 8 * n and nsub < 3:
        nsub += 1
    if nsub:
        clus.subdivide(nsub)
    clus.cluster(int(n))
    out = clus.create_mesh()
    seconds = time.perf_counter() - start
    faces = np.asarray(out.faces).reshape(-1, 4)[:, 1:].astype(np.int64)
    return np.asarray(out.points, dtype=np.float64), faces, seconds


def main(names: list[str]) -> None:
    rows, design_rows, notes, dec_rows, misses = [], [], [], [], []
    total = time.perf_counter()
    for name in names:
        v, f = _input(name)
        tree, build_seconds = _tree(name, v, f, CASES[name][1])
        inp = topology(v, f)
        b = boundary_loops(v, f)
        genus = (2 - b - inp["euler"]) // 2
        promised = math.ceil(math.log2(16 * (genus + b + 1)))
        cb = closed_ball_levels(tree)
        first = min(promised, cb.first_good_level if cb.first_good_level is not None else tree.depth)
        dist = Distances(v, f)
        t_uniform = 0.0
        for level in range(first, tree.depth + 1):
            asked = 2 ** level
            start = time.perf_counter()
            raw = level_mesh(tree, level)
            raw_seconds = time.perf_counter() - start
            ok = "closed-ball ok" if raw.report.ok else f"{raw.report.violations} violations"
            rows.append(_row(name, level, f"level dual, raw ({ok})", asked, mesh_quality(raw.vertices, raw.faces),
                             None, raw_seconds))
            start = time.perf_counter()
            u = uniform_mesh(tree, level)
            seconds = time.perf_counter() - start
            t_uniform += seconds
            q = mesh_quality(u.vertices, u.faces)
            r = u.details
            how = ("repaired: " + ", ".join(f"{k} {n}" for k, n in r.choices.items() if n)
                   + (f" from level {r.source_level}" if r.source_level not in (-1, level) else "")
                   if r.repaired else ("repair failed" if r.failed else "no repair"))
            rows.append(_row(name, level, f"**tree uniform** ({how})", asked, q, dist(u.vertices, u.faces), seconds))
            good = (q["manifold"] and q["euler"] == inp["euler"] and within_tolerance(q["V"], asked)
                    and q["rr_mean"] >= 0.95 and q["rr_min"] >= 0.5)
            if level >= promised and not good:
                misses.append(f"{name} {level} ({q['V']} V, {q['rr_mean']:.3f} / {q['rr_min']:.3f}, "
                              f"Euler {q['euler']})")
            n = q["V"]
            acvd = _pyacvd(v, f, n)
            if acvd is not None:
                av, af, a_seconds = acvd
                rows.append(_row(name, level, "pyacvd", n, mesh_quality(av, af), dist(av, af), a_seconds))
            ov, of, o_seconds = _open3d(v, f, q["F"])
            rows.append(_row(name, level, "Open3D QEM", n, mesh_quality(ov, of), dist(ov, of), o_seconds))
            print(*rows[-4:], sep="\n", flush=True)
        for level in DESIGN_LEVELS.get(name, ()):
            base = uniform_mesh(tree, level, clean=False)
            for label, options in (
                ("in-patch clean-up only (clean_dual)", None),
                ("relax: smoothing only (20 rounds, no Lloyd rounds; before)",
                 RelaxOptions(lloyd=0, iterations=20, guard=False)),
                ("relax: 15 Lloyd rounds on the input only", RelaxOptions(iterations=0)),
                ("relax: Lloyd, then smoothing without the guard", RelaxOptions(guard=False)),
                ("relax: Lloyd, then guarded ODT polish", RelaxOptions(method="odt")),
                ("relax: Lloyd, then guarded smoothing (kept)", RelaxOptions()),
            ):
                start = time.perf_counter()
                out = clean_dual(tree, base)[0]
                if options is not None:
                    out = relax_dual(tree, out, options)[0]
                seconds = time.perf_counter() - start
                design_rows.append(_row(name, level, label, 2 ** level, mesh_quality(out.vertices, out.faces),
                                        dist(out.vertices, out.faces), seconds))
                print(design_rows[-1], flush=True)
        if name in ("rocker-arm", "fertility"):
            for target in (1024, 4096):
                start = time.perf_counter()
                result = decimate(tree, target, alpha=0.0)
                full, _ = clean_dual(tree, result)
                seconds = time.perf_counter() - start
                lv = level_of(result.details.nodes)
                dec_rows.append(_row(name, f"{lv.min()}-{lv.max()}", f"decimate N={target} + clean-up", target,
                                     mesh_quality(full.vertices, full.faces), None, seconds))
        notes.append(f"- {name}: input V={inp['V']}, genus {genus}, {b} boundary loops, Euler {inp['euler']}; "
                     f"promised from level {promised}; first closed-ball plain level {cb.first_good_level}; "
                     f"uniform meshes of levels {first}-{tree.depth} in {t_uniform:.1f} s in all"
                     + (f"; tree built in {build_seconds:.1f} s" if build_seconds is not None else " (cached tree)"))
    head = ("| mesh | level | method | V asked | V | rr mean | rr min | % >= 0.5 | Euler | manifold | "
            "d mean | d max | d input max | seconds |")
    sep = "|---" * 14 + "|"
    text = "\n".join([
        "## Meshing: uniform meshes from the tree at every level, beside pyacvd and Open3D QEM",
        "",
        machine_line(),
        "",
        head, sep, *rows,
        "",
        "Distances (Open3D's closest points, single precision: about 1e-8 is zero) in units of the input's",
        "bounding-box diagonal: *d mean* / *d max* of the mesh's vertices to",
        "the input surface, *d input max* of the input's vertices to the mesh (a one-sided Hausdorff distance:",
        "what the mesh misses, e.g. the strip along a boundary that the dual stops short of). pyacvd and QEM",
        "are asked for the tree mesh's vertex count (QEM: its triangle count). *tree uniform* is what",
        "`fiedler remesh` writes: the level's closed-ball violations repaired (per violation: children,",
        "grandchildren or merge into the parents, fewest vertices changed; then split the largest or merge",
        "the smallest patches back to the level's size; a level no repair helps is made from the first finer",
        "level that repairs), the in-patch clean-up, then the relaxation on the input surface",
        "(`core/dual/surface.py`: 15 Lloyd rounds on the input, each vertex to the area-weighted centroid",
        "of the tree patches (64 per vertex) nearest it, then 10 rounds of valence flips and tangential",
        "area-weighted smoothing whose moves are undone where they leave an input point farther from the",
        "mesh than the Lloyd rounds left the farthest; every move projected back onto the input, folds",
        "undone, then a worst-triangle repair).",
        "On an open mesh that still misses 0.95 / 0.5, the boundary is rebalanced",
        "(`core/dual/rebalance.py`: over-full loops lose their shortest boundary edges and as many longest",
        "interior edges are split, under-full loops the reverse, V, Euler and loops kept), then relaxed again,",
        "kept only where the mean rises and the input distance stays within 1.1x.",
        "",
        "Levels in the promised range (2^j >= 16 (g + b + 1)) that miss a target (manifold, the input's Euler",
        "characteristic, V within 5 % or 4 of 2^j, rr mean >= 0.95, min >= 0.5): "
        + ("; ".join(misses) if misses else "none") + ".",
        "",
        "### Designs of the quality step (same repaired level, same run)",
        "",
        head, sep, *design_rows,
        "",
        "### Quadric-error meshing on the tree (`decimate`, in-patch clean-up)",
        "",
        head, sep, *dec_rows,
        "",
        *notes,
        "",
        f"_Total {time.perf_counter() - total:.0f} s (trees from benchmarks/out when cached)._",
    ])
    print(text)
    write_section("meshing", text)


if __name__ == "__main__":
    main(sys.argv[1:] or list(CASES))
