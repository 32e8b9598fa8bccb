"""Benchmark of the multiscale analysis: adaptive meshes, mesh independence, noise robustness.

Run as ``.venv/bin/python benchmarks/bench_analysis.py [--rebuild]``. Trees are cached
in ``benchmarks/out/`` (git-ignored); a cached tree is used only when its input vertices
are exactly those of the mesh asked for. Pass ``--rebuild`` after the builder changed.

Targets (paper, Table 1 and sections 3.2, 4.3):
- adaptive 4K (rocker-arm) and 8K (armadillo): radius ratio mean >= 0.80, >= 95 % good,
  vertex count within 1 % of the target, smaller patches where the feature measure is high;
- mesh independence, armadillo against a second meshing: >= 95 % of the area at level 6
  and >= 90 % at level 8;
- noise 0.5 x mean edge length on armadillo: level-12 mesh radius ratio mean >= 0.82,
  distance to the clean surface against Open3D QEM at the same vertex count.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _results import machine_line, write_section  # noqa: E402

from fiedler.core.analysis.adaptive import adaptive_mesh  # noqa: E402
from fiedler.core.analysis.noise import add_noise  # noqa: E402
from fiedler.core.analysis.wavelets import feature_measure, normal_analysis  # noqa: E402
from fiedler.core.dual import relax  # noqa: E402
from fiedler.core.dual.embedding import lift_to_surface  # noqa: E402
from fiedler.core.evaluation import independence, robustness  # noqa: E402
from fiedler.core.formats.loading import load_mesh  # noqa: E402
from fiedler.core.mesh.quality import mesh_quality  # noqa: E402
from fiedler.core.tree.builder import build_tree  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
MESHES = Path(os.environ.get("FIEDLER_SHARED_MESHES", REPO.parent / "shared" / "meshes")) / "real"
OUT = Path(__file__).with_name("out")
REBUILD = "--rebuild" in sys.argv[1:]
_BUILT: dict = {}  # trees built by this run


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def cached_tree(name: str, vertices: np.ndarray, faces: np.ndarray, levels: int, seed: int = 0):
    """The tree of a mesh, from ``benchmarks/out`` when a matching one was saved before."""
    from fiedler.core.errors import FiedlerError

    try:
        from fiedler.core.tree.treefile import load_tree, save_tree
    except ImportError:
        load_tree = save_tree = None
    path = OUT / f"{name}-L{levels}-s{seed}.tree.npz"
    if path in _BUILT:
        return _BUILT[path], None
    if load_tree is not None and path.exists() and not REBUILD:
        try:
            tree = load_tree(path)
            if tree.levels == levels and np.array_equal(tree.input_vertices, vertices) \
                    and np.array_equal(tree.input_faces, faces):
                log(f"{name}: cached tree {path.name}")
                return tree, None
        except FiedlerError:
            pass
    log(f"{name}: building {levels} levels on {vertices.shape[0]} vertices")
    start = time.perf_counter()
    tree = build_tree(vertices, faces, levels, seed=seed, source=name)
    seconds = time.perf_counter() - start
    log(f"{name}: built in {seconds:.1f} s")
    _BUILT[path] = tree
    if save_tree is not None:
        OUT.mkdir(exist_ok=True)
        save_tree(path, tree)
    return tree, seconds


def feature_density(tree, face_patch: np.ndarray, local: np.ndarray) -> float:
    """Mean area of the 10 % of patches with the highest feature over the mean area of the rest."""
    area = tree.face_areas()
    patch_area = np.bincount(face_patch, weights=area)
    patch_feature = np.bincount(face_patch, weights=area * local) / np.where(patch_area > 0, patch_area, 1)
    patches = np.unique(face_patch)
    order = patches[np.argsort(-patch_feature[patches], kind="stable")]
    top = order[: max(1, order.size // 10)]
    rest = order[max(1, order.size // 10):]
    return float(patch_area[top].mean() / patch_area[rest].mean())


def local_feature(tree) -> np.ndarray:
    """Per refined triangle: the feature measure of its leaf's parent (the finest detail)."""
    feature = np.nan_to_num(feature_measure(normal_analysis(tree)))
    return feature[np.asarray(tree.labels) >> 1]


def bench_adaptive(rows: list[str]) -> None:
    rows += ["## Adaptive meshing", "",
             "Area ratio: mean area of the 10 % of patches with the highest fine-scale feature measure over the "
             "mean of the others (< 1: denser at features).", "",
             "| mesh | method | target | vertices | error % | rr mean | rr min | % >= 0.5 | area ratio top 10 % | "
             "deferred / forced | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    from fiedler.core.dual.extraction import level_mesh

    for name, target, levels in (("rocker-arm", 4000, 13), ("armadillo", 8000, 14)):
        mesh = load_mesh(MESHES / f"{name}.obj")
        tree, _ = cached_tree(name, mesh.vertices, mesh.faces, levels)
        local = local_feature(tree)
        uniform_level = int(np.round(np.log2(target)))
        dual = level_mesh(tree, uniform_level)
        q = mesh_quality(dual.vertices, dual.faces)
        ratio = feature_density(tree, tree.labels_at(uniform_level), local)
        rows.append(f"| {name} | uniform level {uniform_level} | – | {dual.vertices.shape[0]} | – "
                    f"| {q['rr_mean']:.3f} | "
                    f"{q['rr_min']:.3f} | {q['rr_good_pct']:.1f} | {ratio:.2f} | – | – |")
        for by in ("feature", "quadric"):
            start = time.perf_counter()
            dual = adaptive_mesh(tree, target, by=by)
            result = dual.details
            seconds = time.perf_counter() - start
            q = mesh_quality(dual.vertices, dual.faces)
            n = dual.vertices.shape[0]
            ratio = feature_density(tree, result.face_patch, local)
            rows.append(f"| {name} | {by} | {target} | {n} | {100 * abs(n - target) / target:.2f} "
                        f"| {q['rr_mean']:.3f} | "
                        f"{q['rr_min']:.3f} | {q['rr_good_pct']:.1f} | {ratio:.2f} | "
                        f"{result.n_deferred} / {result.n_relaxed} | {seconds:.2f} |")
            log(rows[-1])
    rows.append("")


def bench_independence(rows: list[str]) -> None:
    mesh = load_mesh(MESHES / "armadillo.obj")
    tree_a, _ = cached_tree("armadillo", mesh.vertices, mesh.faces, 14)
    rows += ["## Mesh independence (armadillo)", "",
             "B is a second meshing (core.compare.second_meshing): *refine* splits a random half of the triangles at "
             "their centroids, *coarsen* is Open3D QEM to half the vertices; both then get random Delaunay flips on "
             "nearly flat quads. *relax* is *coarsen* followed by 8 rounds of tangential smoothing projected back onto "
             "the input surface with flips (an isotropic remesh: no vertex left at an input vertex). "
             "Agreement = fraction of area, mean of both directions. *direct* compares the "
             "builder's labels as they are; *matched* pairs patches one-to-one (Hungarian on overlap areas); "
             "*hierarchical* pairs the trees top-down, swapping children where that overlaps better; *outward order* "
             "is the direct agreement after relabelling both trees with core.compare.outward_child_swaps (first child "
             "= the one further from the node's sibling).", "",
             "| B | B vertices | level | patches A / B | direct | matched (Hungarian) | hierarchical | "
             "direct, outward order |",
             "|---|---|---|---|---|---|---|---|"]
    for mode in ("refine", "coarsen", "relax"):
        v2, f2 = relax.second_meshing(mesh.vertices, mesh.faces, mode=mode, seed=1)
        tree_b, _ = cached_tree(f"armadillo-{mode}", v2, f2, 10)
        for r in independence.mesh_independence(tree_a, tree_b, [4, 6, 8, 10]):
            rows.append(f"| {mode} | {v2.shape[0]} | {r['level']} | {r['patches_a']} / {r['patches_b']} | "
                        f"{100 * r['direct']:.1f} % | {100 * r['matched']:.1f} % | {100 * r['hierarchical']:.1f} % | "
                        f"{100 * r['direct_outward']:.1f} % |")
            log(rows[-1])
    rows.append("")


def bench_noise(rows: list[str]) -> None:
    mesh = load_mesh(MESHES / "armadillo.obj")
    v, f = mesh.vertices, mesh.faces
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    rows += ["## Noise robustness (armadillo)", "",
             "Noise: every vertex (region *all*) or the vertices on one side of the plane through the centroid normal "
             "to the largest principal axis (*half*) moved along a randomly turned normal (up to 22.5 degrees) by up "
             "to 0.5 mean edge lengths (seed 0). Distances to the clean surface in 1e-3 of the bounding-box "
             "diagonal; roughness = mean angle between adjacent triangle normals (degrees). The *clean* rows are the "
             "same methods on the clean input: the part of the distance and roughness due to the resolution alone.",
             "",
             "| input | mesh | vertices | rr mean | rr min | % >= 0.5 | roughness | mean distance | Hausdorff |",
             "|---|---|---|---|---|---|---|---|---|"]

    def row(region: str, label: str, r: dict) -> str:
        q, d = r["quality"], r["distance"]
        return (f"| {region} | {label} | {r['vertices']} | {q['rr_mean']:.3f} | {q['rr_min']:.3f} | "
                f"{q['rr_good_pct']:.1f} | {r['roughness']:.2f} | {1e3 * d['mean'] / diag:.3f} | "
                f"{1e3 * d['hausdorff'] / diag:.2f} |")

    clean_tree, _ = cached_tree("armadillo", v, f, 14)
    fv, ff = robustness.fiedler_level_mesh(clean_tree, 12)
    qv, qf = relax.qem_simplify(v, f, fv.shape[0])
    rows.append(row("clean", "input", robustness.measure_mesh(v, f, v, f, n_samples=50_000)))
    lv = lift_to_surface(clean_tree.vertices, clean_tree.faces, clean_tree.labels_at(12), fv)
    rows.append(row("clean", "Fiedler level 12", robustness.measure_mesh(fv, ff, v, f)))
    rows.append(row("clean", "Fiedler level 12, lifted", robustness.measure_mesh(lv, ff, v, f)))
    rows.append(row("clean", "Open3D QEM", robustness.measure_mesh(qv, qf, v, f)))
    log("\n".join(rows[-4:]))
    for region in ("all", "half"):
        noisy = add_noise(v, f, 0.5, region=region, seed=0)
        tree, _ = cached_tree(f"armadillo-noise{region}-0.5", noisy, f, 12)
        report = robustness.noise_robustness(v, f, tree, 12, n_samples=200_000)
        rows.append(row(f"noise {region}", "noisy input", report["noisy"]))
        rows.append(row(f"noise {region}", "Fiedler level 12", report["fiedler"]))
        rows.append(row(f"noise {region}", "Fiedler level 12, lifted", report["fiedler_lifted"]))
        rows.append(row(f"noise {region}", "Open3D QEM", report["qem"]))
        log("\n".join(rows[-3:]))
    rows.append("")


def main() -> None:
    start = time.perf_counter()
    rows = ["# Multiscale analysis", "", machine_line(), ""]
    bench_adaptive(rows)
    bench_independence(rows)
    bench_noise(rows)
    rows.append(f"_Total {time.perf_counter() - start:.0f} s (trees from benchmarks/out when cached)._")
    text = "\n".join(rows)
    print(text)
    write_section("analysis", text)


if __name__ == "__main__":
    main()
