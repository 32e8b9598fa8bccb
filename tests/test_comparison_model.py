"""The comparison model (two trees of one surface): numbers equal to `fiedler compare --json`,
matched colours, alignment for viewing, export. No display needed."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fiedler.core.errors import ExportError
from fiedler.core.formats.loading import load_mesh
from fiedler.core.tree.builder import build_tree
from fiedler.widgets.model import comparison as C
from fiedler.widgets.model.colors import node_colors

LEVELS = 4
GUI = {"PySide6", "PyQt5", "PyQt6", "qtpy", "pyvista", "pyvistaqt", "vtk", "vtkmodules", "superqt"}


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, FIEDLER_WORKERS="0")  # the same tree, one process less on a busy machine
    return subprocess.run([sys.executable, "-m", "fiedler", *args], capture_output=True, text=True, env=env,
                          check=True, timeout=600)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """spot.obj and its `fiedler noise` output (made by the command line)."""
    from conftest import shared_mesh_path

    spot = str(shared_mesh_path("real", "spot.obj"))
    noisy = str(tmp_path_factory.mktemp("pair") / "spot-noisy.ply")
    run_cli("noise", spot, "--amount", "0.3", "--seed", "1", "-o", noisy, "-q")
    return spot, noisy


@pytest.fixture(scope="module")
def trees(pair):
    a, b = (load_mesh(p) for p in pair)
    return build_tree(a.vertices, a.faces, LEVELS), build_tree(b.vertices, b.faces, LEVELS)


@pytest.fixture(scope="module")
def comp(pair, trees):
    return C.build_comparison(*trees, LEVELS, name_a=pair[0], name_b=pair[1])


def close(x, y) -> bool:
    if x is None or y is None:
        return x is y
    if isinstance(x, bool) or isinstance(y, bool) or isinstance(x, int) and isinstance(y, int):
        return x == y
    return x == pytest.approx(y, rel=1e-12, abs=1e-15)


# ------------------------------------------------------------------ same numbers as the command line
def test_numbers_equal_fiedler_compare_json(pair, comp):
    out = json.loads(run_cli("compare", pair[0], pair[1], "--levels", str(LEVELS), "--json", "-q").stdout)
    mine = comp.as_dict()
    assert [r["level"] for r in mine["compare"]] == [r["level"] for r in out["per_level"]] == list(range(1, LEVELS + 1))
    for theirs, ours, flat in zip(out["per_level"], mine["compare"], mine["levels"], strict=True):
        assert set(theirs) == set(ours)
        for key, value in theirs.items():
            assert close(ours[key], value), (theirs["level"], key, ours[key], value)
        for key in ("patches_a", "patches_b", "matched", "direct", "matched_ab", "matched_ba"):
            assert close(flat[key], theirs[key]), key
    for side in ("a", "b"):
        cli = out["quality"][side]
        level = cli["level"]
        ours = mine["quality"][side][str(level)]
        assert ours["fiedler_vertices"] == cli["fiedler_vertices"]
        for key, value in cli["fiedler"].items():
            assert close(ours[key], value), (side, key)
        for key, value in cli["input"].items():
            assert close(mine["quality"][f"input_{side}"][key], value), (side, "input", key)
        row = [r for r in mine["levels"] if r["level"] == level][0]
        assert close(row[f"rr_mean_{side}"], cli["fiedler"]["rr_mean"])


# ------------------------------------------------------------------ matching and colours
def test_matching_is_the_matched_ba_agreement_and_one_to_one(comp):
    for level in comp.levels:
        m = comp.match(level)
        assert m.matched_area == pytest.approx(comp.row(level)["matched_ba"], rel=1e-12)
        paired = m.partner[m.partner > 0]
        assert paired.size == np.unique(paired).size  # one-to-one
        assert np.all((m.iou >= 0) & (m.iou <= 1 + 1e-12))
        for label_b in m.patches_b[m.good]:
            label_a = m.partner_of_b(label_b)
            assert comp.partner("b", label_b, level) == label_a
            assert comp.partner("a", label_a, level) == label_b


def test_b_patches_take_their_partners_colour_or_grey(comp, trees):
    tree_a, tree_b = trees
    colors_a = node_colors(tree_a.n_nodes)
    for level in comp.levels:
        m = comp.match(level)
        faces_b = comp.face_rgb_b(level)
        labels_b = tree_b.labels_at(level)
        for label_b, partner, good in zip(m.patches_b, m.partner, m.good, strict=True):
            rgb = faces_b[labels_b == label_b]
            expected = colors_a[partner] if good else C.UNMATCHED_GREY
            assert np.all(rgb == expected), (level, label_b)
        # A keeps its own patch colours where it has a well-matched partner
        faces_a = comp.face_rgb_a(level)
        labels_a = tree_a.labels_at(level)
        for label_a in m.partner[m.good]:
            assert np.all(faces_a[labels_a == label_a] == colors_a[label_a])
    # A noisy copy of spot is matched well at these coarse levels
    assert comp.match(LEVELS).n_good >= 0.8 * comp.match(LEVELS).patches_b.size


def test_poor_overlap_is_grey_at_the_stated_threshold():
    # B patch 2 is mostly A's 2; B patch 3 is split between A's 3 and nothing else (IoU 0.4)
    area = np.ones(10)
    b = np.array([2, 2, 2, 2, 2, 3, 3, 3, 3, 3])
    a = np.array([2, 2, 2, 2, 2, 3, 3, 2, 2, 2])
    m = C.level_matching(b, a, area, 1)
    assert m.partner.tolist() == [2, 3]
    assert m.iou == pytest.approx([5 / 8, 2 / 5])
    assert C.MATCH_THRESHOLD == 0.5
    assert m.good.tolist() == [True, False]
    assert m.partner_of_b(3) == 0 and m.partner_of_a(3) == 0 and m.partner_of_a(2) == 2
    assert m.matched_area == pytest.approx(0.7)


def test_too_many_patches_gives_no_matching_and_grey():
    n = 10
    labels = np.arange(n, dtype=np.int64) + 16
    old = C.independence.MAX_MATCH_PATCHES
    try:
        C.independence.MAX_MATCH_PATCHES = 4
        m = C.level_matching(labels, labels, np.ones(n), 4)
    finally:
        C.independence.MAX_MATCH_PATCHES = old
    assert m.skipped and m.matched_area is None and not m.good.any()


# ------------------------------------------------------------------ alignment for viewing
def rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_alignment_undoes_a_rotation_scale_and_shift(trees):
    tree_a, _ = trees
    v, f = tree_a.input_vertices, tree_a.input_faces
    size = np.linalg.norm(v - v.mean(0), axis=1).max()
    for axis, angle in (((1, 2, 3), 2.0), ((0, 0, 1), np.pi), ((1, 0, 0), 0.3)):
        moved = 2.5 * v @ rotation(axis, angle).T + np.array([10.0, -4.0, 7.0])
        al = C.view_alignment(moved, f, v, f)
        assert al.needed and al.matrix.shape == (4, 4)
        assert al.scale == pytest.approx(1 / 2.5, rel=1e-9)
        back = C.apply_transform(al.matrix, moved)
        assert np.abs(back - v).max() < 1e-6 * size
        np.testing.assert_array_equal(C.view_alignment(moved, f, v, f).matrix, al.matrix)  # deterministic
        assert "aligned" in al.describe()


def test_alignment_leaves_a_copy_in_place_alone(pair, trees):
    tree_a, tree_b = trees
    al = C.view_alignment(tree_b.input_vertices, tree_b.input_faces, tree_a.input_vertices, tree_a.input_faces)
    assert not al.needed  # the noisy copy sits where spot is
    np.testing.assert_array_equal(al.matrix, np.eye(4))
    assert "no alignment" in al.describe()


def test_alignment_of_a_mirror_image_is_still_a_rotation(trees):
    tree_a, _ = trees
    v, f = tree_a.input_vertices, tree_a.input_faces
    mirrored = v * np.array([-1.0, 1.0, 1.0]) + 3.0
    al = C.view_alignment(mirrored, f[:, ::-1], v, f)
    r = al.matrix[:3, :3] / al.scale
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)


# ------------------------------------------------------------------ export
def test_export_csv_and_json(tmp_path, comp):
    csv_path = tmp_path / "cmp.csv"
    json_path = tmp_path / "cmp.json"
    assert comp.save(csv_path) == str(csv_path)
    assert comp.save(json_path) == str(json_path)
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert [int(r["level"]) for r in rows] == comp.levels
    for row, ref in zip(rows, comp.rows, strict=True):
        assert int(row["patches_a"]) == ref["patches_a"] and int(row["patches_b"]) == ref["patches_b"]
        assert float(row["matched"]) == ref["matched"] and float(row["direct"]) == ref["direct"]
        for side in ("a", "b"):
            assert f"rr_mean_{side}" in row
    assert rows[0]["rr_mean_a"] == ""  # level 1 has no dual triangles: empty, not "nan"
    data = json.loads(json_path.read_text())
    assert data["match_threshold"] == C.MATCH_THRESHOLD
    assert data["mesh_a"] == comp.name_a and data["mesh_b"] == comp.name_b
    assert [r["level"] for r in data["levels"]] == comp.levels
    assert data["levels"][0]["rr_mean_a"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cmp.csv", "cmp.json"]  # no temporary left


def test_export_to_a_missing_folder_is_a_one_line_error(tmp_path, comp):
    with pytest.raises(ExportError) as info:
        comp.save_csv(tmp_path / "nowhere" / "cmp.csv")
    assert "\n" not in str(info.value)


def test_progress_and_cancel(trees):
    seen = []
    result = C.build_comparison(*trees, 2, progress=lambda f, what: seen.append(f))
    assert result is not None and result.levels == [1, 2]
    assert seen == sorted(seen) and seen[0] == 0.0 and len(seen) > 3
    assert C.build_comparison(*trees, 2, cancel=lambda: True) is None


def test_comparison_model_loads_no_gui_library():
    code = ("import sys, fiedler.widgets.model.comparison\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(GUI)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


# ------------------------------------------------------------------ drawing with matched colours
def test_matched_scenes_colour_like_the_comparison_and_find_partners(comp, trees):
    from fiedler.widgets.model.scene import LevelScene

    scene_a, scene_b = LevelScene(trees[0]), LevelScene(trees[1])
    shown_a, shown_b = C.MatchedScene(scene_a, comp, "a"), C.MatchedScene(scene_b, comp, "b")
    level = LEVELS
    np.testing.assert_array_equal(shown_b.patch_rgb(level), comp.face_rgb_b(level))
    np.testing.assert_array_equal(shown_a.patch_rgb(level), comp.face_rgb_a(level))
    np.testing.assert_array_equal(shown_b.colors, comp.node_rgb_b(level))
    # everything else is the wrapped scene's
    assert shown_b.faces is scene_b.faces and shown_b.max_level == scene_b.max_level
    np.testing.assert_array_equal(shown_b.nodal_edges(2), scene_b.nodal_edges(2))
    m = comp.match(level)
    label_b = int(m.patches_b[m.good][0])
    face_b = int(np.flatnonzero(scene_b.labels(level) == label_b)[0])
    face_a = shown_b.partner_face(face_b, level, shown_a)
    assert scene_a.labels(level)[face_a] == m.partner_of_b(label_b)
    back = shown_a.partner_face(face_a, level, shown_b)
    assert scene_b.labels(level)[back] == label_b
    with pytest.raises(ValueError):
        C.MatchedScene(scene_a, comp, "c")


def test_a_matched_scene_shows_b_where_the_alignment_puts_it(comp, trees):
    from fiedler.widgets.model.scene import LevelScene

    scene_b = LevelScene(trees[1])
    matrix = np.diag([2.0, 2.0, 2.0, 1.0])
    matrix[:3, 3] = [1.0, 0.0, -1.0]
    shown = C.MatchedScene(scene_b, comp, "b", transform=matrix)
    np.testing.assert_allclose(shown.vertices, 2.0 * np.asarray(scene_b.vertices) + [1.0, 0.0, -1.0])
    np.testing.assert_allclose(shown.tree.vertices, shown.vertices)
    np.testing.assert_array_equal(shown.tree.labels, scene_b.tree.labels)
    assert shown.patch_info(0, 2) == scene_b.patch_info(0, 2)
    assert C.MatchedScene(scene_b, comp, "b", transform=np.eye(4)).vertices is scene_b.vertices
