"""The viewer's model is GUI-free, the GUI packages select PySide6, and VTK comes from vtkmodules."""

import ast
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
GUI = {"PySide6", "PyQt5", "PyQt6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt"}


def test_viewer_model_loads_no_gui_library():
    code = ("import sys, fiedler.widgets.model.scene, fiedler.widgets.model.colors\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(GUI)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_qtpy_uses_pyside6_whatever_qt_api_says():
    env = dict(os.environ, QT_API="pyqt5")
    code = "import fiedler.app, qtpy; print(qtpy.API)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout
    assert out.strip() == "pyside6"


def test_gui_packages_import_vtk_classes_from_vtkmodules():
    wrong = []
    for folder in ("app", "widgets"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
                if isinstance(node, ast.ImportFrom) and node.module:
                    names = [node.module]
                wrong += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "vtk"]
    assert not wrong, "\n".join(wrong)


def test_the_viewer_model_side_state_and_picking_load_no_gui_library():
    code = ("import sys, fiedler.widgets.model.viewer, fiedler.widgets.model.side, fiedler.widgets.model.picking\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(GUI)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_model_fields_notify_once_and_check_their_values():
    import pytest

    from fiedler.widgets.model.viewer import ViewerModel

    model = ViewerModel()
    seen = []
    for name in ("levels", "levels_available", "noise_region", "adaptive_by", "show_axes", "dual_status"):
        getattr(model.events, name).connect(lambda value, name=name: seen.append((name, value)))
    model.update(levels=12, levels_available=3, noise_region="half", adaptive_by="quadric", show_axes=False,
                 dual_status="Improving the dual mesh…")
    model.update(levels=12, show_axes=False)  # unchanged: nothing
    assert seen == [("levels", 12), ("levels_available", 3), ("noise_region", "half"), ("adaptive_by", "quadric"),
                    ("show_axes", False), ("dual_status", "Improving the dual mesh…")]
    for name, bad in (("noise_region", "some"), ("adaptive_by", "area"), ("levels", -1)):
        with pytest.raises(ValueError):
            setattr(model, name, bad)


def test_the_model_holds_the_comparison_and_the_build_clock():
    """The comparison (objects holding arrays: a change is a new object) and the build's start
    time are the model's; nothing in Qt holds them (issue 21, model ownership)."""
    import numpy as np

    from fiedler.widgets.model.comparison import ViewAlignment
    from fiedler.widgets.model.viewer import ViewerModel

    model = ViewerModel()
    seen = []
    for name in ("comparison", "alignment", "mesh_b", "build_started", "build_step"):
        getattr(model.events, name).connect(lambda value, name=name: seen.append(name))
    assert model.comparison is None and not model.comparing_mesh and model.build_elapsed(5.0) is None
    alignment = ViewAlignment(np.eye(4), False, 1.0, 0.0, 0.0)
    model.update(alignment=alignment, mesh_b="b.ply", build_started=10.0, build_step="level 1 of 4")
    model.alignment = alignment  # the same object: nothing (an == on its matrix would raise)
    model.alignment = ViewAlignment(np.eye(4), False, 1.0, 0.0, 0.0)  # an equal but new one: a change
    assert seen == ["alignment", "mesh_b", "build_started", "build_step", "alignment"]
    assert model.comparing_mesh and model.build_elapsed(12.5) == 2.5
    model.update(mesh_b=None, build_started=None)
    assert not model.comparing_mesh and model.build_elapsed(12.5) is None


def test_a_side_shows_its_improved_dual_else_the_raw_one_and_forgets_them_with_its_tree():
    import numpy as np

    from fiedler.core.mesh.shapes import ellipsoid
    from fiedler.core.tree.builder import build_tree
    from fiedler.widgets.model.scene import LevelScene, raw_dual
    from fiedler.widgets.model.side import SideState

    tree = build_tree(*ellipsoid(1.0, 0.7, 0.5, 2), 3)
    side = SideState("original")
    assert side.shown_dual(2, 0.0) is None and side.levels_built == 0
    side.set_scene(LevelScene(tree))
    raw = raw_dual(tree, 2)
    assert raw.raw and raw.vertices.shape[0] == np.unique(tree.labels_at(2)).size  # one vertex per patch
    side.raw_duals[(2, 0.0)] = raw
    assert side.shown_dual(2, 0.0) is raw and side.shown_dual(9, 0.0) is None  # level 9 is clamped to 3
    improved = raw.__class__(**{**raw.__dict__, "raw": False})
    side.duals[(2, 0.0)] = improved
    assert side.shown_dual(2, 0.0) is improved
    side.set_scene(LevelScene(build_tree(*ellipsoid(1.0, 0.6, 0.5, 2), 3)))  # another tree
    assert side.shown_dual(2, 0.0) is None


def test_a_ray_picks_the_first_triangle_it_meets():
    import numpy as np

    from fiedler.core.mesh.shapes import icosphere
    from fiedler.widgets.model.picking import Triangles, ray_triangles

    v, f = icosphere(3)
    triangles = Triangles(v, f)
    rng = np.random.default_rng(0)
    for _ in range(20):
        target = rng.normal(size=3)
        target /= np.linalg.norm(target)
        origin = 5.0 * target
        face = ray_triangles(triangles, origin, -target)
        # the test's own answer: the front triangle whose plane the ray meets first inside it
        p = v[f]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        t = np.einsum("ij,ij->i", n, p[:, 0] - origin) / (n @ -target)
        x = origin - t[:, None] * target
        inside = np.all([np.einsum("ij,ij->i", np.cross(p[:, (k + 1) % 3] - p[:, k], x - p[:, k]), n) >= -1e-12
                         for k in range(3)], axis=0)
        expected = np.flatnonzero(inside & (t > 0))
        assert face == expected[np.argmin(t[expected])]
    assert ray_triangles(triangles, np.array([5.0, 5.0, 5.0]), np.array([1.0, 0.0, 0.0])) == -1


def test_a_tree_saved_without_timings_has_no_build_time_rather_than_nan(tmp_path):
    from fiedler.core.mesh import shapes
    from fiedler.core.tree.builder import build_tree
    from fiedler.core.tree.treefile import load_tree, save_tree
    from fiedler.widgets.model.scene import LevelScene

    v, f = shapes.torus(1.0, 0.4, 16, 8)
    built = build_tree(v, f, 3)
    assert LevelScene(built).stats(0)["build_seconds"] >= 0.0
    loaded = load_tree(save_tree(tmp_path / "t.npz", built))  # timings are stored only when asked
    assert LevelScene(loaded).stats(0)["build_seconds"] is None
