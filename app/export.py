"""Writing the viewer's outputs, every file atomically (temp file in the folder + ``os.replace``).

Meshes go through :func:`fiedler.core.formats.loading.save_mesh` (PLY, OBJ, OFF, STL), tree
files through :func:`fiedler.core.tree.treefile.save_tree`; patch labels (CSV) and wavelet
coefficients (NPZ / CSV) are written here. Errors are raised as ExportError.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from fiedler.core.errors import ExportError, FiedlerError
from fiedler.core.formats import loading as mesh_io
from fiedler.core.formats.atomic import write_atomically as core_write_atomically
from fiedler.core.tree import treefile
from fiedler.core.tree.tree import level_of
from fiedler.widgets.model.scene import LevelScene

MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl")
LABEL_SUFFIXES = (".ply", ".csv")
WAVELET_SUFFIXES = (".npz", ".csv")


def write_atomically(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file renamed into place."""
    path = Path(path)
    core_write_atomically(path, lambda stream: stream.write(data))
    return path


def manifold_adaptive_mesh(tree, n_vertices: int, by: str = "feature", balance: bool = True,
                           min_level: int = 0, max_rounds: int = 8):
    """:func:`fiedler.core.analysis.adaptive.adaptive_mesh`, repaired the way ``fiedler remesh``
    repairs a level, and refused rather than returned non-manifold.

    The adaptive antichain's closed-ball violations (the cause of its non-manifold edges) are
    removed by :func:`fiedler.core.dual.repair.repair_antichain` (violating patches replaced by
    their children or merged into their parents, cheapest first). Shared by the viewer's
    preview and export and by ``fiedler adaptive``.

    Returns
    -------
    (MeshResult, str)
        The mesh (``details`` is the :class:`~fiedler.core.analysis.adaptive.AdaptiveResult` of
        the repaired antichain) and a one-line note of the repair ("" when none was needed).

    Raises
    ------
    FiedlerError
        When the mesh still has non-manifold edges (or is otherwise not a manifold): one line
        giving the count.
    """
    from dataclasses import replace

    from fiedler.core.analysis.adaptive import adaptive_mesh
    from fiedler.core.dual.extraction import antichain_mesh, antichain_topology
    from fiedler.core.dual.repair import repair_antichain
    from fiedler.core.dual.result import MeshResult
    from fiedler.core.mesh.quality import mesh_quality

    mesh = adaptive_mesh(tree, int(n_vertices), by=by, balance=balance, min_level=min_level)
    note = ""
    if not mesh.report.ok:
        details = mesh.details
        before = int(mesh.vertices.shape[0])
        violations = int(mesh.report.violations)
        topology = antichain_topology(tree, details.face_patch, True)
        outcome = repair_antichain(tree, details.face_patch, topology, max_rounds=max_rounds)
        if outcome.topology.report.ok:
            fixed = antichain_mesh(tree, outcome.face_patch)
            fp = np.asarray(outcome.face_patch, dtype=np.int64)
            details = replace(details, face_patch=fp, patches=np.unique(fp))
            mesh = MeshResult.from_dual(fixed, kind="adaptive", target=int(n_vertices), details=details)
            note = (f"repaired: {violations} closed-ball violations removed by refining or merging the patches "
                    f"involved ({before} -> {mesh.vertices.shape[0]} vertices)")
    quality = mesh_quality(mesh.vertices, mesh.faces)
    if not quality["manifold"]:
        problems = [f"{quality['nonmanifold_edges']} non-manifold edges"]
        for key, what in (("duplicate_faces", "duplicate triangles"), ("degenerate_faces", "degenerate triangles")):
            if quality.get(key):
                problems.append(f"{quality[key]} {what}")
        raise FiedlerError(f"the adaptive mesh of {int(n_vertices)} vertices is not a manifold "
                           f"({', '.join(problems)}) even after repairing its closed-ball violations; "
                           "not written (try another vertex count)")
    return mesh, note


def _suffix(path: str | os.PathLike, allowed: tuple[str, ...], what: str) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in allowed:
        raise ExportError(path, f"{what} can be saved as {', '.join(allowed)}, not {suffix or 'no extension'}")
    return suffix


def export_mesh(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
                face_data: dict[str, np.ndarray] | None = None) -> Path:
    """Save a triangle mesh (PLY/OBJ/OFF/STL by extension)."""
    _suffix(path, MESH_SUFFIXES, "a mesh")
    mesh_io.save_mesh(path, vertices, faces, face_data=face_data)
    return Path(path)


def export_dual(path: str | os.PathLike, tree, level: int, alpha: float = 0.0) -> Path:
    """Compute the dual mesh of ``level`` (the one ``fiedler remesh`` writes) and save it."""
    from fiedler.widgets.model.scene import compute_dual

    dual = compute_dual(tree, level, alpha)
    return export_mesh(path, dual.vertices, dual.faces)


def export_labels(path: str | os.PathLike, scene: LevelScene, level: int) -> Path:
    """Per-triangle patch labels of the refined mesh at ``level``.

    ``.ply``: the refined mesh with an int face property ``patch`` and the patch colours as
    uchar ``red``, ``green``, ``blue``;
    ``.csv``: one row ``face,patch`` per *input* triangle (the patch holding most of its area,
    :meth:`fiedler.core.tree.tree.FiedlerTree.input_labels`), so that the table lines up with the
    file the user opened.
    """
    suffix = _suffix(path, LABEL_SUFFIXES, "patch labels")
    labels = np.asarray(scene.labels(level), dtype=np.int64)
    if suffix == ".ply":
        # The viewer's patch colours as per-face red/green/blue, which MeshLab, pyvista and
        # trimesh show (they drop an unknown integer property like ``patch``).
        rgb = np.asarray(scene.patch_rgb(level), dtype=np.uint8)
        return export_mesh(path, scene.vertices, scene.faces,
                           face_data={"patch": labels.astype(np.int32), "red": rgb[:, 0], "green": rgb[:, 1],
                                      "blue": rgb[:, 2]})
    try:
        labels = np.asarray(scene.tree.input_labels(level), dtype=np.int64)
    except ValueError as error:  # a tree file written before face_origin was stored
        raise ExportError(path, str(error)) from error
    buffer = io.StringIO()
    buffer.write("face,patch\n")
    np.savetxt(buffer, np.stack([np.arange(labels.size), labels], axis=1), fmt="%d", delimiter=",")
    return write_atomically(path, buffer.getvalue().encode())


def wavelet_table(scene: LevelScene) -> dict[str, np.ndarray]:
    """Haar coefficients of the normals for every node of the tree.

    Returns
    -------
    dict
        ``label`` (k,) int64, ``level`` (k,) int64, ``area`` (k,) float64,
        ``scaling`` (k, 3) float64, ``detail`` (k, 3) float64 (NaN for leaves),
        ``feature`` (k,) float64 = ``||detail||``.
    """
    coefficients = scene.coefficients()
    exists = np.asarray(coefficients.exists, dtype=bool)
    labels = np.flatnonzero(exists).astype(np.int64)
    labels = labels[labels >= 1]
    return {
        "label": labels,
        "level": level_of(labels),
        "area": np.asarray(coefficients.area, np.float64)[labels],
        "scaling": np.asarray(coefficients.scaling, np.float64).reshape(exists.size, -1)[labels],
        "detail": np.asarray(coefficients.detail, np.float64).reshape(exists.size, -1)[labels],
        "feature": np.asarray(scene.feature(), np.float64)[labels],
    }


def export_wavelets(path: str | os.PathLike, scene: LevelScene) -> Path:
    """Wavelet coefficients of the normals: ``.npz`` (arrays of :func:`wavelet_table`) or ``.csv``."""
    suffix = _suffix(path, WAVELET_SUFFIXES, "wavelet coefficients")
    table = wavelet_table(scene)
    buffer = io.BytesIO()
    if suffix == ".npz":
        np.savez_compressed(buffer, **table)
        return write_atomically(path, buffer.getvalue())
    rows = np.column_stack([table["label"], table["level"], table["area"], table["scaling"],
                            table["detail"], table["feature"]])
    header = "label,level,area,c_x,c_y,c_z,d_x,d_y,d_z,feature"
    text = io.StringIO()
    np.savetxt(text, rows, delimiter=",", header=header, comments="",
               fmt=["%d", "%d"] + ["%.17g"] * (rows.shape[1] - 2))
    return write_atomically(path, text.getvalue().encode())


def export_tree(path: str | os.PathLike, scene: LevelScene) -> Path:
    """Save the tree file (``.npz``, :func:`fiedler.core.tree.treefile.save_tree`)."""
    return treefile.save_tree(path, scene.tree)
