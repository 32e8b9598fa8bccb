"""Uniform meshes from the Fiedler tree at every level, beside pyacvd and Open3D's quadric decimation.

For each mesh, every level from the first closed-ball level (or the first level with
``2^j >= 16 (g + b + 1)``, whichever is coarser) to the deepest: the plain level dual (raw,
its closed-ball violations counted) and the mesh ``fiedler remesh`` writes (``uniform_mesh``:
violations repaired at the level's size, the in-patch clean-up and the relaxation on the input
surface), with the vertices asked for and given, radius ratio (mean / min / % >= 0.5), Euler
characteristic, manifoldness, distance to the input (mean and largest distance of the vertices
to the input surface, and the largest distance of the input's vertices to the mesh, both
exact in float64: both in units of the input's bounding-box diagonal) and
seconds; then, at the same vertex count in the same run, pyacvd (a CVT remesher; benchmark only,
skipped when it is not installed) and Open3D QEM. A promised level misses when it is not
manifold, changes the Euler characteristic, misses the size or the radius-ratio target, or when
its vertices are farther from the input than pyacvd's (*d max*, beyond 1e-9 round-off). A second
table compares the designs of the quality step on a few levels.

Two sets of meshes: ``CASES`` (the benchmark meshes) and ``HELD_OUT`` (meshes no test uses:
real meshes, a generated genus-3 surface, a real mesh with holes cut), each with its own table
and miss list.

Built trees are cached in ``benchmarks/out/`` (git-ignored). Usage::

    python benchmarks/bench_meshing.py               # both sets
    python benchmarks/bench_meshing.py --held-out    # the held-out set only
    python benchmarks/bench_meshing.py mesh ...      # just these meshes, from either set (section meshing-subset)
    python benchmarks/bench_meshing.py --no-designs  # without the design table
    python benchmarks/bench_meshing.py --levels 6-10 mesh ...  # only these levels (of the promised range)
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _results import machine_line, write_section  # noqa: E402

from fiedler.core.analysis.decimate import decimate  # noqa: E402
from fiedler.core.dual.cleanup import clean_dual  # noqa: E402
from fiedler.core.dual.extraction import closed_ball_levels, level_mesh  # noqa: E402
from fiedler.core.dual.surface import RelaxOptions, relax_dual  # noqa: E402
from fiedler.core.dual.uniform import DEFAULT_OPTIONS, finish_uniform, uniform_mesh, within_tolerance  # noqa: E402
from fiedler.core.errors import MeshError  # noqa: E402
from fiedler.core.formats.loading import load_mesh  # noqa: E402
from fiedler.core.mesh import shapes  # noqa: E402
from fiedler.core.mesh.geometry import closest_triangles, distances_to_mesh, largest_distance_to_mesh  # noqa: E402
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
HELD_OUT = {  # meshes that no test uses (issue 13: "open and high-genus meshes that are not in the tests")
    "bunny": ("bunny.off", 10),
    "spot": ("spot.obj", 10),
    "fandisk": ("fandisk.off", 11),
    "bumpy-cube": ("bumpy-cube.obj", 13),
    "genus3-plate": ("genus3_plate", 11),
    "bunny-holes": ("bunny.off+holes", 10),
    "camelhead-12-holes": ("camelhead.off+holes12", 12),  # issue 24: an open surface with 10+ boundary loops
    "armadillo-12-holes": ("armadillo.obj+spread12", 12),  # the same, its holes apart (no bridge one edge wide)
    "beetle": ("faulty/beetle.obj", 9),
}
ALL_CASES = {**CASES, **HELD_OUT}
ROUND_OFF = 1e-9  # distances below this many diagonals are float64 round-off: shown as 0, compared as equal
DESIGN_LEVELS = {"rocker-arm": (6, 8, 11), "armadillo": (6, 10, 13), "camelhead-holes": (7, 9, 11)}


def genus3_plate(h: float = 0.035, thickness: float = 0.08, rings: int = 7):
    """A closed genus-3 surface: an elliptical plate with three round holes, its edges rounded.

    The plate's plan is a grid triangulation (``shapes.rectangle``) cropped to the ellipse
    ``((x - 1.5) / 1.75)^2 + ((y - 0.5) / 0.6)^2 <= 1`` with three holes of radius 0.25 at
    x = 0.5, 1.5, 2.5 cut by ``shapes.cut_holes``; its boundary vertices are moved onto the exact
    ellipse and circles and the interior smoothed (5 Laplacian rounds). A top copy at
    z = +thickness and a flipped bottom copy at z = -thickness are joined along every boundary loop
    by a half tube of radius ``thickness`` (``rings`` segments), so the surface is smooth apart
    from the creases where the flat plates meet the tubes.
    """
    v, f = shapes.rectangle(3.5, 1.2, int(round(3.5 / h)), int(round(1.2 / h)))
    v[:, 0] -= 0.25
    v[:, 1] -= 0.1
    a, b, cx, cy = 1.75, 0.6, 1.5, 0.5
    mid = v[f].mean(axis=1)
    f = f[((mid[:, 0] - cx) / a) ** 2 + ((mid[:, 1] - cy) / b) ** 2 <= 1.0]
    centres = np.array([[0.5, 0.5, 0.0], [1.5, 0.5, 0.0], [2.5, 0.5, 0.0]])
    v, f = shapes.cut_holes(v, f, centres, 0.25)
    # boundary half-edges in face order (the face on their left, normals +z)
    he = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(he, axis=1)
    _, inv, counts = np.unique(key[:, 0] * len(v) + key[:, 1], return_inverse=True, return_counts=True)
    bnd = he[counts[inv] == 1]
    nxt = np.full(len(v), -1)
    nxt[bnd[:, 0]] = bnd[:, 1]
    prv = np.full(len(v), -1)
    prv[bnd[:, 1]] = bnd[:, 0]
    on = nxt >= 0
    # boundary onto the exact curves
    p = v[on, :2]
    dc = np.linalg.norm(p[:, None, :] - centres[None, :, :2], axis=2)
    hole = dc.min(axis=1) < 0.25 + 3 * h
    c = centres[dc.argmin(axis=1), :2]
    p_hole = c + 0.25 * (p - c) / dc.min(axis=1)[:, None]
    s = np.sqrt(((p[:, 0] - cx) / a) ** 2 + ((p[:, 1] - cy) / b) ** 2)
    p_out = np.array([cx, cy]) + (p - [cx, cy]) / s[:, None]
    v[on, :2] = np.where(hole[:, None], p_hole, p_out)
    # interior: uniform Laplacian smoothing in the plane
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    deg = np.bincount(e[:, 0], minlength=len(v)) + np.bincount(e[:, 1], minlength=len(v))
    for _ in range(5):
        acc = np.zeros_like(v)
        np.add.at(acc, e[:, 0], v[e[:, 1]])
        np.add.at(acc, e[:, 1], v[e[:, 0]])
        v = np.where(on[:, None], v, acc / deg[:, None])
    area = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[:, 2]
    if not (area > 0).all():
        raise RuntimeError("genus3_plate: the plan triangulation folded")
    # outward (away from the material) in-plane normal per boundary vertex
    def edge_normal(t0, t1):
        d = v[t1, :2] - v[t0, :2]
        nn = np.stack([d[:, 1], -d[:, 0]], axis=1)
        return nn / np.linalg.norm(nn, axis=1)[:, None]
    bi = np.flatnonzero(on)
    nrm = edge_normal(bi, nxt[bi]) + edge_normal(prv[bi], bi)
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    nv = len(v)
    top = v + [0.0, 0.0, thickness]
    bottom = v - [0.0, 0.0, thickness]
    verts = [top, bottom]
    base = 2 * nv
    rings_idx = [np.arange(nv)]  # ring 0 = top ids
    for k in range(1, rings):
        th = np.pi / 2 - k * np.pi / rings
        pos = v[bi].copy()
        pos[:, :2] += thickness * np.cos(th) * nrm
        pos[:, 2] = thickness * np.sin(th)
        verts.append(pos)
        ids = np.full(nv, -1)
        ids[bi] = base + np.arange(bi.size)
        base += bi.size
        rings_idx.append(ids)
    rings_idx.append(nv + np.arange(nv))  # bottom ids
    faces = [f, f[:, ::-1] + nv]
    ta, tb = bnd[:, 0], bnd[:, 1]
    for k in range(rings):
        r0, r1 = rings_idx[k], rings_idx[k + 1]
        faces.append(np.stack([r0[tb], r0[ta], r1[ta]], axis=1))
        faces.append(np.stack([r0[tb], r1[ta], r1[tb]], axis=1))
    return np.concatenate(verts), np.concatenate(faces).astype(np.int64)


def _input(name: str):
    file, _ = ALL_CASES[name]
    if file == "genus3_plate":
        return genus3_plate()
    if file.startswith("faulty/"):
        m = load_mesh(SHARED.parent / file)  # raises MeshError when the loader cannot make it manifold
        return m.vertices, m.faces
    if file == "sphere_with_holes":
        return shapes.sphere_with_holes(5, 0.3, 5)
    if file == "torus+holes":
        v, f = shapes.torus(1.0, 0.35, 160, 60)
        ang = np.arange(6) * 2 * np.pi / 6
        return shapes.cut_holes(v, f, np.stack([1.35 * np.cos(ang), 1.35 * np.sin(ang), 0 * ang], 1), 0.2)
    if file.endswith("+spread12"):
        m = load_mesh(SHARED / file.split("+")[0])
        diag = float(np.ptp(m.vertices, axis=0).max())
        return shapes.cut_holes(m.vertices, m.faces, m.vertices[_spread(m.vertices, 12)], 0.03 * diag)
    if file.endswith("+holes") or file.endswith("+holes12"):
        m = load_mesh(SHARED / file.split("+")[0])
        many = file.endswith("+holes12")  # 12 disks of 3 % of the diagonal: 14 boundary loops on camelhead
        idx = np.linspace(0, len(m.vertices) - 1, 14 if many else 9).astype(int)[1:-1]
        diag = float(np.ptp(m.vertices, axis=0).max())
        return shapes.cut_holes(m.vertices, m.faces, m.vertices[idx], (0.03 if many else 0.04) * diag)
    m = load_mesh(SHARED / file)
    return m.vertices, m.faces


def _spread(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` indices of ``points`` ((m, 3) float64) spread by farthest-point sampling from point 0, (n,) int64."""
    picked = [0]
    d = np.linalg.norm(points - points[0], axis=1)
    for _ in range(n - 1):
        picked.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(points - points[picked[-1]], axis=1))
    return np.asarray(picked, dtype=np.int64)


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
    """Distances between a mesh and the input, in bounding-box diagonals.

    Both ways exact, float64 (:func:`~fiedler.core.mesh.geometry.distances_to_mesh` and
    :func:`~fiedler.core.mesh.geometry.largest_distance_to_mesh`); Open3D's single-precision
    closest points of the mesh vertices are computed too, as a cross-check (``worst_gap``: the
    largest amount by which the exact distance exceeds Open3D's, which must stay at Open3D's precision).
    """

    worst_gap = 0.0  # over all meshes measured in this run, in diagonals

    def __init__(self, v, f):
        self.v, self.f = v, f
        self.diag = float(np.linalg.norm(np.ptp(v, axis=0)))

    def __call__(self, mv, mf):
        d_out = distances_to_mesh(mv, self.v, self.f) / self.diag
        o3d = np.linalg.norm(closest_triangles(mv, self.v, self.f)[1] - mv, axis=1) / self.diag
        Distances.worst_gap = max(Distances.worst_gap, float((d_out - o3d).max()))
        d_in = largest_distance_to_mesh(self.v, mv, mf) / self.diag
        return float(d_out.mean()), float(d_out.max()), float(d_in)


def _d(x: float) -> str:
    return f"{x:.1e}" if x >= ROUND_OFF else "0"


STAGES = ("choose", "embed", "fit", "improve")


def _stages(steps) -> str:
    """Seconds of the uniform pipeline's four stages, ``choose / embed / fit / improve``."""
    total = dict.fromkeys(STAGES, 0.0)
    for record in steps:
        total[record.stage] += record.seconds
    return " / ".join(f"{total[k]:.2f}" for k in STAGES)


def _slowest_steps(steps, n: int = 2) -> str:
    """The ``n`` slowest steps of a level, ``name seconds``."""
    top = sorted(steps, key=lambda r: -r.seconds)[:n]
    return ", ".join(f"{r.step} {r.seconds:.2f}" for r in top if r.seconds >= 0.01) or "-"


def _before() -> dict:
    """Seconds of each tree uniform level in the committed full run (the section ``meshing``), by (mesh, level)."""
    from _results import RESULTS

    out = {}
    if not RESULTS.exists():
        return out
    text = RESULTS.read_text()
    start, end = text.find("<!-- BEGIN meshing -->"), text.find("<!-- END meshing -->")
    for line in text[start:end].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 14 and cells[2].startswith("**tree uniform**"):
            try:
                out[(cells[0], int(cells[1]))] = float(cells[13])
            except ValueError:
                pass
    return out


BEFORE = {}
NO_DESIGNS = False  # --no-designs: skip the design table (a shorter run)
LEVELS = (0, 99)  # --levels LO-HI: only these levels


def _row(name, level, method, asked, q, dist, seconds, steps=None):
    ok = q["manifold"] and q["nonmanifold_edges"] == 0
    d = f"{_d(dist[0])} | {_d(dist[1])} | {dist[2]:.4f}" if dist is not None else "- | - | -"
    before = BEFORE.get((name, level)) if steps is not None else None
    extra = (f" {_stages(steps)} | {_slowest_steps(steps)} | {before:.2f} |" if before is not None else
             f" {_stages(steps)} | {_slowest_steps(steps)} | - |") if steps is not None else " - | - | - |"
    return (f"| {name} | {level} | {method} | {asked} | {q['V']} | {q['rr_mean']:.3f} | {q['rr_min']:.3f} | "
            f"{q['rr_good_pct']:.1f} | {q['euler']} | {'yes' if ok else 'no'} | {d} | {seconds:.2f} |" + extra)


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


class Set:
    """What one set of meshes (the benchmark meshes or the held-out ones) gives: rows, misses, notes."""

    def __init__(self) -> None:
        self.rows: list[str] = []
        self.design_rows: list[str] = []
        self.dec_rows: list[str] = []
        self.notes: list[str] = []
        self.misses: list[str] = []
        self.d_in: list[tuple[float, float]] = []  # (tree, pyacvd) d input max at promised levels
        self.left_out: list[str] = []
        self.seconds = 0.0
        self.stage_seconds: list[tuple] = []  # (mesh, level, tree uniform seconds, pyacvd seconds or None)


def _mesh(name: str, out: Set) -> None:
    start_mesh = time.perf_counter()
    try:
        v, f = _input(name)
    except MeshError as error:
        out.left_out.append(f"- {name} ({ALL_CASES[name][0]}) left out: `load_mesh` refuses it ({error}); "
                            "the loader offers no repair for non-manifold edges (`core/formats/repair.py` "
                            "refuses them), so it cannot be loaded into a manifold.")
        print(out.left_out[-1], flush=True)
        return
    tree, build_seconds = _tree(name, v, f, ALL_CASES[name][1])
    inp = topology(v, f)
    b = boundary_loops(v, f)
    genus = (2 * inp["components"] - b - inp["euler"]) // 2
    promised = math.ceil(math.log2(16 * (genus + b + 1)))
    cb = closed_ball_levels(tree)
    first = min(promised, cb.first_good_level if cb.first_good_level is not None else tree.depth)
    dist = Distances(v, f)
    t_uniform = 0.0
    for level in range(max(first, LEVELS[0]), min(tree.depth, LEVELS[1]) + 1):
        asked = 2 ** level
        start = time.perf_counter()
        raw = level_mesh(tree, level)
        raw_seconds = time.perf_counter() - start
        ok = "closed-ball ok" if raw.report.ok else f"{raw.report.violations} violations"
        out.rows.append(_row(name, level, f"level dual, raw ({ok})", asked, mesh_quality(raw.vertices, raw.faces),
                             None, raw_seconds))
        tree._cache.clear()  # what a lone `fiedler remesh TREE --level N` pays: no other level's work reused
        start = time.perf_counter()
        u = uniform_mesh(tree, level)
        seconds = time.perf_counter() - start
        t_uniform += seconds
        q = mesh_quality(u.vertices, u.faces)
        r = u.details
        how = ("repaired: " + ", ".join(f"{k} {n}" for k, n in r.choices.items() if n)
               + (f" from level {r.source_level}" if r.source_level not in (-1, level) else "")
               if r.repaired else ("repair failed" if r.failed else "no repair"))
        d_tree = dist(u.vertices, u.faces)
        out.rows.append(_row(name, level, f"**tree uniform** ({how})", asked, q, d_tree, seconds, r.steps))
        out.stage_seconds.append((name, level, seconds, None))
        n = q["V"]
        acvd = _pyacvd(v, f, n)
        d_acvd = None
        if acvd is not None:
            av, af, a_seconds = acvd
            d_acvd = dist(av, af)
            out.rows.append(_row(name, level, "pyacvd", n, mesh_quality(av, af), d_acvd, a_seconds))
            out.stage_seconds[-1] = (name, level, seconds, a_seconds)
        ov, of, o_seconds = _open3d(v, f, q["F"])
        out.rows.append(_row(name, level, "Open3D QEM", n, mesh_quality(ov, of), dist(ov, of), o_seconds))
        print(*out.rows[-4 if acvd is not None else -3:], sep="\n", flush=True)
        if level < promised:
            continue
        why = []
        if not (q["manifold"] and q["nonmanifold_edges"] == 0):
            why.append("not manifold")
        if q["euler"] != inp["euler"]:
            why.append(f"Euler {q['euler']}")
        if not within_tolerance(q["V"], asked):
            why.append(f"{q['V']} V")
        if q["rr_mean"] < 0.95 or q["rr_min"] < 0.5:
            why.append(f"rr {q['rr_mean']:.3f} / {q['rr_min']:.3f}")
        if d_acvd is not None:
            if max(d_tree[1], ROUND_OFF) > max(d_acvd[1], ROUND_OFF) + ROUND_OFF:
                why.append(f"d max {_d(d_tree[1])} > pyacvd {_d(d_acvd[1])}")
            out.d_in.append((d_tree[2], d_acvd[2]))
        if why:
            out.misses.append(f"{name} {level} ({', '.join(why)})")
    if name in DESIGN_LEVELS and not NO_DESIGNS:
        _designs(name, tree, dist, out)
    if name in ("rocker-arm", "fertility"):
        _decimations(name, tree, out)
    out.notes.append(f"- {name}: input V={inp['V']}, genus {genus}, {b} boundary loops, Euler {inp['euler']}; "
                     f"promised from level {promised}; first closed-ball plain level {cb.first_good_level}; "
                     f"tree depth {tree.depth}; uniform meshes of levels {first}-{tree.depth} in "
                     f"{t_uniform:.1f} s in all"
                     + (f"; tree built in {build_seconds:.1f} s" if build_seconds is not None else " (cached tree)")
                     + f"; {time.perf_counter() - start_mesh:.0f} s for the mesh with pyacvd, QEM and distances")


def _designs(name, tree, dist, out: Set) -> None:
    for level in DESIGN_LEVELS[name]:
        if not LEVELS[0] <= level <= LEVELS[1]:
            continue
        base = uniform_mesh(tree, level, clean=False)
        for label, options in (
            ("in-patch clean-up only (clean_dual)", None),
            ("relax: smoothing only (20 rounds, no Lloyd rounds; before)",
             RelaxOptions(lloyd=0, iterations=20, guard=False)),
            ("relax: 15 Lloyd rounds on the input only", RelaxOptions(iterations=0)),
            ("relax: Lloyd, then smoothing without the guard", RelaxOptions(guard=False)),
            ("relax: Lloyd, then guarded ODT polish", RelaxOptions(method="odt")),
            ("relax: Lloyd, then guarded smoothing", RelaxOptions()),
            ("finish_uniform without the coverage step: relax, then (below 0.95 / 0.5) the direct quality "
             "step on the candidates", "no-cover"),
            ("issue 24, design A (before): every candidate of the quality step projected and scored, every "
             "sweep run; the coverage step judges every candidate on all of a corner's points", "before-24"),
            ("issue 24, design B: quality step screened (4 candidates projected) and stopped below 2e-4 a "
             "sweep; coverage step: every candidate on a corner's 24 farthest-reaching points, the best confirmed",
             "no-directions"),
            ("finish_uniform (kept; design C): as B, and the coverage step judges only the 8 quality-keeping "
             "candidates stepping most towards the corner's farthest point", "all"),
            # issue 24's speed designs of 2026-12-25, measured and not kept (the seconds they save cost coverage)
            ("issue 24, not kept: C with one coverage round, not two", "cover-1"),
            ("issue 24, not kept: C with the guards on at most 4000 input vertices, not 20000", "guard-4000"),
            ("issue 24, not kept: C with the Lloyd rounds on at most 2^16 samples, not 2^18", "samples-16"),
            ("issue 24, not kept: C with 10 Lloyd rounds (7 coarse), not 15 (10)", "lloyd-10"),
            ("issue 24, not kept: C with 6 polish rounds, not 10", "polish-6"),
            ("issue 24, not kept yet: C with the boundary vertices pinned to the input's boundary curves in the "
             "relaxation (open meshes: coverage at fine levels, the rescue path at coarse ones)", "snap"),
        ):
            start = time.perf_counter()
            if isinstance(options, str):
                chosen = {"no-cover": replace(DEFAULT_OPTIONS, cover_rounds=0),
                          "before-24": replace(DEFAULT_OPTIONS, optimize_screen=0, optimize_tail=0.0, cover_screen=0,
                                               cover_directions=0),
                          "no-directions": replace(DEFAULT_OPTIONS, cover_directions=0),
                          "cover-1": replace(DEFAULT_OPTIONS, cover_rounds=1),
                          "guard-4000": replace(DEFAULT_OPTIONS, guard_points=4000),
                          "samples-16": replace(DEFAULT_OPTIONS, relax=replace(DEFAULT_OPTIONS.relax,
                                                                                max_samples=2 ** 16)),
                          "lloyd-10": replace(DEFAULT_OPTIONS, relax=replace(DEFAULT_OPTIONS.relax, lloyd=10,
                                                                              coarse_lloyd=7)),
                          "polish-6": replace(DEFAULT_OPTIONS, relax=replace(DEFAULT_OPTIONS.relax, iterations=6)),
                          "snap": replace(DEFAULT_OPTIONS, relax=replace(DEFAULT_OPTIONS.relax, snap_boundary=True)),
                          }.get(options, DEFAULT_OPTIONS)
                mesh = finish_uniform(tree, base, options=chosen)[0]
            else:
                mesh = clean_dual(tree, base)[0]
                if options is not None:
                    mesh = relax_dual(tree, mesh, options)[0]
            seconds = time.perf_counter() - start
            out.design_rows.append(_row(name, level, label, 2 ** level, mesh_quality(mesh.vertices, mesh.faces),
                                        dist(mesh.vertices, mesh.faces), seconds))
            print(out.design_rows[-1], flush=True)


def _decimations(name, tree, out: Set) -> None:
    for target in (1024, 4096):
        start = time.perf_counter()
        result = decimate(tree, target, alpha=0.0)
        full, _ = clean_dual(tree, result)
        seconds = time.perf_counter() - start
        lv = level_of(result.details.nodes)
        out.dec_rows.append(_row(name, f"{lv.min()}-{lv.max()}", f"decimate N={target} + clean-up", target,
                                 mesh_quality(full.vertices, full.faces), None, seconds))


def _miss_lines(out: Set, have_pyacvd: bool) -> list[str]:
    lines = [
        "Levels in the promised range (2^j >= 16 (g + b + 1)) that miss a target (manifold, the input's Euler",
        "characteristic, V within 5 % or 4 of 2^j, rr mean >= 0.95, min >= 0.5, *d max* no larger than",
        "pyacvd's at the same size beyond the 1e-9 round-off): "
        + ("; ".join(out.misses) if out.misses else "none") + ".",
    ]
    if not have_pyacvd:
        lines += ["", "pyacvd is not installed: the *d max* target was not tested and *d input max* not compared."]
    elif out.d_in:
        tree, acvd = np.array(out.d_in).T
        ratio = float(np.median(tree / np.maximum(acvd, ROUND_OFF)))
        at_or_below = int(np.count_nonzero(tree <= acvd + ROUND_OFF))
        met = at_or_below >= 0.8 * len(out.d_in)
        lines += ["", f"*d input max* (issue 24's target: at or below pyacvd's at >= 80 % of the promised levels): "
                      f"the tree mesh's is at or below pyacvd's at {at_or_below} of {len(out.d_in)} promised levels "
                      f"({100 * at_or_below / len(out.d_in):.0f} %, target {'met' if met else 'missed'}); "
                      f"median ratio tree / pyacvd {ratio:.2f}."]
    return lines


def _have_pyacvd() -> bool:
    try:
        import pyacvd  # noqa: F401
        import pyvista  # noqa: F401
    except ImportError:
        return False
    return True


def main(names: list[str]) -> None:
    total = time.perf_counter()
    BEFORE.update(_before())
    bench, held = Set(), Set()
    for name in names:
        _mesh(name, held if name in HELD_OUT else bench)
    have_pyacvd = _have_pyacvd()
    head = ("| mesh | level | method | V asked | V | rr mean | rr min | % >= 0.5 | Euler | manifold | "
            "d mean | d max | d input max | seconds | stages s (choose / embed / fit / improve) | slowest steps s | "
            "seconds before (issue 13 run) |")
    sep = "|---" * 17 + "|"
    subset = sorted(names) != sorted(ALL_CASES)
    not_run = ["_Not run in this invocation._"]
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else ["?"] * 3
    text = "\n".join([
        "## Meshing: uniform meshes from the tree at every level, beside pyacvd and Open3D QEM"
        + (f" (subset: {', '.join(names)})" if subset else "")
        + (f" (levels {LEVELS[0]}-{LEVELS[1]})" if LEVELS != (0, 99) else ""),
        "",
        machine_line() + f" Load average at the end {' / '.join(load)} (1 / 5 / 15 min): other jobs shared the "
        "2 cores, so the seconds are wall-clock under that load; the ratios to pyacvd are measured in the same run. "
        "Each level's *tree uniform* seconds start from an empty tree cache (since 2026-12-25): what a lone "
        "`fiedler remesh TREE --level N` pays, tree loading excluded, with no other level's work reused.",
        "",
        *_speed_lines(bench, "benchmark"),
        *_speed_lines(held, "held-out"),
        "",
        *([head, sep, *bench.rows] if bench.rows else not_run),
        "",
        "Distances in units of the input's bounding-box diagonal. *d mean* / *d max*: the mesh's vertices",
        "to the input surface, exact in float64 (`fiedler.core.mesh.geometry.distances_to_mesh`: the",
        "closest point on the 16 triangles with the nearest centroids, certain when the 16th centroid is",
        "farther than that distance plus the largest triangle's centroid-to-corner radius, otherwise four",
        "times as many, up to every triangle; checked against a brute-force search in the tests). Values",
        "below 1e-9 are round-off, shown as 0 and compared as equal; the tree mesh's vertices are",
        "projected onto the input, pyacvd's and QEM's are not. Open3D's single-precision closest points",
        f"are computed as a cross-check: the exact distance exceeded Open3D's by at most {Distances.worst_gap:.1e}",
        "in this run.",
        "*d input max*: the input's vertices to the mesh (exact, `largest_distance_to_mesh`; a one-sided",
        "Hausdorff distance: what",
        "the mesh misses, e.g. the strip along a boundary that the dual stops short of). pyacvd and QEM",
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
        *(_miss_lines(bench, have_pyacvd) if bench.rows else []),
        "",
        "### Designs of the quality step (same repaired level, same run)",
        "",
        *([head, sep, *bench.design_rows] if bench.design_rows else not_run),
        "",
        "### Quadric-error meshing on the tree (`decimate`, in-patch clean-up)",
        "",
        *([head, sep, *bench.dec_rows] if bench.dec_rows else not_run),
        "",
        *bench.notes,
        "",
        "### Held-out meshes (not in the tests)",
        "",
        "Meshes that no test uses, measured the same way: bunny, spot, fandisk and bumpy-cube from",
        "`shared/meshes/real`; *genus3-plate*, generated here (`genus3_plate`: an elliptical plate with",
        "three round holes whose edges are rounded by half tubes, closed, genus 3, creases where the flat",
        "faces meet the tubes); *bunny-holes*, bunny with 7 disks cut (`shapes.cut_holes`, like",
        "camelhead-holes; two of them merge, 6 boundary loops); and `faulty/beetle.obj` if the loader can",
        "make it manifold.",
        "",
        *([head, sep, *held.rows] if held.rows else not_run),
        "",
        *(_miss_lines(held, have_pyacvd) if held.rows else []),
        "",
        *held.left_out,
        *held.notes,
        "",
        f"_Total {time.perf_counter() - total:.0f} s (trees from benchmarks/out when cached)._",
    ])
    print(text)
    levels = f" levels {LEVELS[0]}-{LEVELS[1]}" if LEVELS != (0, 99) else ""
    write_section(f"meshing-subset {' '.join(names)}{levels}" if subset or levels else "meshing", text)


def _speed_lines(out: Set, label: str) -> list[str]:
    """Issue 24's speed targets on one set: seconds at most pyacvd's (or 0.5 s), none above 3 s."""
    rows = [r for r in out.stage_seconds if r[3] is not None]
    if not out.stage_seconds:
        return []
    met = [r for r in rows if r[2] <= max(r[3], 0.5)]
    slow = [r for r in out.stage_seconds if r[2] > 3.0]
    ratio = float(np.median([r[2] / max(r[3], 1e-9) for r in rows])) if rows else float("nan")
    worst = sorted(slow, key=lambda r: -r[2])[:4]
    return [f"- Speed ({label} meshes, {len(out.stage_seconds)} levels): `remesh`'s seconds at most pyacvd's (or "
            f"0.5 s) at {len(met)} of {len(rows)} levels; median ratio tree / pyacvd {ratio:.1f}; "
            f"{len(slow)} levels above 3 s"
            + (f" (slowest: {', '.join(f'{n} {lv} {t:.1f} s' for n, lv, t, _ in worst)})" if slow else "") + "."]


if __name__ == "__main__":
    args = sys.argv[1:]
    NO_DESIGNS = "--no-designs" in args
    if "--levels" in args:
        i = args.index("--levels")
        lo, _, hi = args[i + 1].partition("-")
        LEVELS = (int(lo), int(hi or lo))
        del args[i:i + 2]
    chosen = [a for a in args if a not in ("--held-out", "--no-designs")]
    unknown = [a for a in chosen if a not in ALL_CASES]
    if unknown:
        sys.exit(f"unknown mesh {', '.join(unknown)}; known: {', '.join(ALL_CASES)}")
    if "--held-out" in args:
        chosen += [n for n in HELD_OUT if n not in chosen]
    main(chosen or list(ALL_CASES))
