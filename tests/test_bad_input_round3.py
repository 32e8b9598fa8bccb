"""Bad input, round 3 (issue 23): files nobody here wrote, corrupt trees, impossible command lines.

Each test is one finding of the issue, checked the way a user meets it: the ``fiedler``
program in a subprocess for command-line promises, ``fiedler.load_tree`` /
``fiedler.load_mesh`` / ``fiedler.build_tree`` for the library's.
"""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import tracemalloc
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import one_line_error
from processes import HELPER, process_pids

import fiedler
from fiedler.core.errors import MeshError, TreeFileError
from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh import shapes
from fiedler.core.mesh.geometry import face_areas
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.tree import StopReason
from fiedler.core.tree.treefile import load_tree, save_tree

FIEDLER = Path(sys.executable).with_name("fiedler")


def fiedler_cli(*args, timeout=300, env=None, **kwargs):
    run_env = dict(os.environ if env is None else env)
    run_env.pop("FIEDLER_DEBUG", None)
    return subprocess.run([str(FIEDLER), *map(str, args)], capture_output=True, text=True, env=run_env,
                          timeout=timeout, **kwargs)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("round3")


@pytest.fixture(scope="module")
def ball(work):
    """An icosphere mesh file and its 3-level tree file."""
    v, f = shapes.icosphere(2)
    mesh = work / "ball.off"
    save_mesh(mesh, v, f)
    tree = work / "ball.npz"
    save_tree(tree, build_tree(v, f, 3, seed=2, source="ball"))
    return mesh, tree


def _members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def _write_members(path: Path, members: dict[str, np.ndarray], extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in members.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asanyarray(array), allow_pickle=False)
            archive.writestr(f"{name}.npy", buffer.getvalue())
        for name, data in (extra or {}).items():
            archive.writestr(name, data)
    return path


# ------------------------------------------------------------------ 1. corrupt trees
@pytest.mark.parametrize("case", ["zero vertices", "degenerate faces"])
def test_a_tree_with_no_area_is_refused(ball, tmp_path, case):
    content = _members(ball[1])
    if case == "zero vertices":
        content["vertices"] = np.zeros_like(content["vertices"])
    else:
        # every triangle uses one vertex three times: no triangle has area, the node areas keep their
        # values (the input triangles too, so that the refined ones still match them)
        content["faces"] = np.repeat(content["faces"][:, :1], 3, axis=1)
        content["input_faces"] = np.repeat(content["input_faces"][:, :1], 3, axis=1)
    bad = _write_members(tmp_path / "bad.npz", content)
    with pytest.raises(TreeFileError, match="corrupt tree file"):
        fiedler.load_tree(bad)
    for argv in (("labels", bad, "--level", 1, "-o", tmp_path / "o.ply"),
                 ("wavelets", bad, "-o", tmp_path / "w.npz"),
                 ("remesh", bad, "--level", 2, "-o", tmp_path / "r.ply")):
        one_line_error(fiedler_cli(*argv), 1, str(bad), "corrupt tree file")
        assert not list(tmp_path.glob("[owr].*"))


def test_a_tree_whose_node_areas_are_zero_like_its_triangles_is_refused(ball, tmp_path):
    content = _members(ball[1])
    content["vertices"] = np.zeros_like(content["vertices"])
    content["node_area"] = np.zeros_like(content["node_area"])
    content["node_nodal_length"] = np.zeros_like(content["node_nodal_length"])
    with pytest.raises(TreeFileError, match="no area"):
        load_tree(_write_members(tmp_path / "bad.npz", content))


# ------------------------------------------------------------------ 2. zip bomb, 14. "24 TB"
def _bomb(path: Path, source: Path, member: str, rows: int) -> Path:
    """``source``'s tree with ``member`` replaced by ``rows`` rows of zeros, streamed (little memory)."""
    content = _members(source)
    template = content.pop(member)
    shape = (rows, *template.shape[1:])
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in content.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, array, allow_pickle=False)
            archive.writestr(f"{name}.npy", buffer.getvalue())
        with archive.open(f"{member}.npy", "w", force_zip64=True) as out:
            np.lib.format.write_array_header_1_0(out, {"descr": np.lib.format.dtype_to_descr(template.dtype),
                                                       "fortran_order": False, "shape": shape})
            chunk = bytes(1 << 22)
            left = rows * int(np.prod(shape[1:], dtype=np.int64)) * template.dtype.itemsize
            while left:
                out.write(chunk[:min(left, len(chunk))])
                left -= min(left, len(chunk))
    return path


@pytest.mark.parametrize("member", ["faces", "vertices", "labels"])
def test_a_zip_bomb_is_refused_before_it_is_unpacked(ball, tmp_path, member):
    unpacked = 400 << 20  # 400 MB of zeros pack into about 400 KB
    itemsize = 24 if member in ("faces", "vertices") else 8
    bomb = _bomb(tmp_path / "bomb.npz", ball[1], member, unpacked // itemsize)
    assert bomb.stat().st_size < 2 << 20
    tracemalloc.start()
    try:
        with pytest.raises(TreeFileError, match="corrupt tree file"):
            fiedler.load_tree(bomb)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 40 << 20, f"{peak / 2**20:.0f} MB used to refuse a {bomb.stat().st_size >> 10} KB file"


def test_a_member_claiming_24_terabytes_is_corrupt_not_out_of_memory(ball, tmp_path):
    content = _members(ball[1])
    claim = tmp_path / "claim.npz"
    with zipfile.ZipFile(claim, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, array in content.items():
            buffer = io.BytesIO()
            if name == "vertices":
                np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False,
                                                              "shape": (10**12, 3)})
                buffer.write(bytes(4096))
            else:
                np.lib.format.write_array(buffer, array, allow_pickle=False)
            archive.writestr(f"{name}.npy", buffer.getvalue())
    assert claim.stat().st_size < 16 << 10
    run = fiedler_cli("info", claim)
    one_line_error(run, 1, str(claim), "corrupt tree file", "vertices")
    assert "out of memory" not in run.stderr


# ------------------------------------------------------------------ 3. a member that is not .npy
def test_a_member_that_is_not_npy_is_refused_by_name(ball, tmp_path):
    bad = _write_members(tmp_path / "extra.npz", _members(ball[1]), {"notes.txt": b"hello"})
    with pytest.raises(TreeFileError, match="notes.txt"):
        fiedler.load_tree(bad)
    replaced = _members(ball[1])
    with zipfile.ZipFile(tmp_path / "raw.npz", "w") as archive:
        for name, array in replaced.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, array, allow_pickle=False)
            archive.writestr(f"{name}.npy", b"not an array" if name == "labels" else buffer.getvalue())
    for path, word in ((bad, "notes.txt"), (tmp_path / "raw.npz", "labels")):
        run = fiedler_cli("info", path)
        one_line_error(run, 1, str(path), "corrupt tree file", word)
        assert "AttributeError" not in run.stderr


# ------------------------------------------------------------------ 4. valid files that were refused
SQUARE = "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n"


def test_off_with_float_colours_after_the_indices(tmp_path):
    path = tmp_path / "colours.off"
    path.write_text("OFF\n5 4 0\n" + SQUARE +
                    "3 0 1 4 1.000 0.500 0.250\n3 1 2 4 0.1 0.2 0.3\n3 2 3 4 1 0 0\n3 3 0 4 0.5 0.5 0.5\n")
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])


def test_off_face_records_over_several_lines(tmp_path):
    path = tmp_path / "multiline.off"
    # libigl ships files that break a face record after its count, or between indices
    path.write_text("OFF\n5 4 0\n" + SQUARE + "3\n0 1 4\n3 1\n2 4\n3 2 3\n4\n3 3 0 4\n")
    mesh = load_mesh(path)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    path.write_text("OFF\n5 4 0\n" + SQUARE + "3\n0 1 4\n3 1\n2 4\n3 2 3\n4\n3 3 0 4\n3 0 1 2\n")
    with pytest.raises(MeshError, match="holds more data"):  # still: nothing beyond the counts
        load_mesh(path)


def _ascii_stl(name: str) -> str:
    facets = [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 1, 0), (0, 0, 1)),
              ((0, 0, 0), (0, 0, 1), (1, 0, 0)), ((1, 0, 0), (0, 0, 1), (0, 1, 0))]
    lines = [f"solid {name}"]
    for tri in facets:
        lines += ["  facet normal 0 0 0", "    outer loop"]
        lines += [f"      vertex {x} {y} {z}" for x, y, z in tri]
        lines += ["    endloop", "  endfacet"]
    return "\n".join(lines + [f"endsolid {name}", ""])


def test_ascii_stl_with_a_long_solid_name(tmp_path):
    name = "C:/Users/someone/Projects/" + "very_long_folder_name/" * 8 + "part.SLDPRT"
    assert len(name) > 64
    path = tmp_path / "long-name.stl"
    path.write_text(_ascii_stl(name))
    assert len(load_mesh(path).faces) == 4
    path.write_text(_ascii_stl("short").replace("vertex 1 0 0", "vertex 1" + "0" * 70 + " 0 0", 1))
    with pytest.raises(MeshError, match="token of"):  # the long-token guard still holds for numbers
        load_mesh(path)


def test_an_obj_with_carriage_returns_only(tmp_path):
    path = tmp_path / "cr.obj"
    path.write_bytes(b"v 0 0 0\rv 1 0 0\rv 0 1 0\rv 0 0 1\rf 1 3 2\rf 1 2 4\rf 1 4 3\rf 2 3 4\r")
    mesh = load_mesh(path)
    assert (len(mesh.vertices), len(mesh.faces)) == (4, 4)


@pytest.mark.parametrize("bad", ["f 1_0 2 3", "v 1_0 0 0"])
def test_an_underscore_is_not_part_of_a_number(tmp_path, bad):
    # Python's int() and float() read '1_0' as 10; no mesh format writes numbers that way
    lines = [f"v {k} {k * k} 1" for k in range(12)] + ["f 1 2 3", "f 2 3 4"]
    lines[1 if bad.startswith("v") else -1] = bad
    path = tmp_path / "underscore.obj"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MeshError, match="1_0"):
        load_mesh(path)


# ------------------------------------------------------------------ 5. tiny coordinates
@pytest.mark.parametrize("exponent", [-200, -300, -330])  # 6e-61, 5e-91, 5e-100
def test_a_mesh_scaled_by_a_power_of_two_gives_the_same_tree_scaled(exponent):
    v, f = shapes.ellipsoid(1.0, 0.7, 0.5, 2)
    reference = build_tree(v / 4, f, 3, seed=0)  # extent 0.5: built as it is
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning either
        tree = fiedler.build_tree((v * 2.0**exponent, f), levels=3, seed=0).core
    s = 4 * 2.0**exponent  # a power of two scales every number exactly: the same tree, bit for bit
    assert np.array_equal(tree.labels, reference.labels) and np.array_equal(tree.faces, reference.faces)
    assert np.array_equal(tree.vertices, reference.vertices * s)
    assert np.array_equal(tree.node_area, reference.node_area * (s * s))
    assert np.array_equal(tree.node_eigenvalue, reference.node_eigenvalue / (s * s), equal_nan=True)


@pytest.mark.parametrize("scale", [1e-60, 1e-80, 1e-90])
def test_tiny_coordinates_build_like_unit_ones(work, scale):
    v, f = shapes.ellipsoid(1.0, 0.7, 0.5, 2)
    reference = build_tree(v, f, 3, seed=0)
    path = work / f"tiny-{scale:g}.off"
    save_mesh(path, v * scale, f)
    out = work / f"tiny-{scale:g}.npz"
    run = fiedler_cli("build", path, "--levels", 3, "-o", out)
    assert run.returncode == 0 and run.stderr == "", run.stderr
    tree = load_tree(out)
    assert tree.depth == 3 and len(tree.patches_at(3)) == 8
    assert np.allclose(tree.vertices[: len(v)], v * scale, rtol=1e-15, atol=0)  # the file's coordinates kept
    # Not a power of two: round-off moves the near-zero pushes, each by at most 5 % of an edge along
    # the nodal line, so the root's halves may differ by that much area and no more.
    edge = float(np.mean(np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2)))
    bound = 0.05 * edge * reference.node_nodal_length[1] / reference.node_area[1]
    halves = np.sort(tree.node_area[2:4]) / tree.node_area[1]
    assert np.allclose(halves, np.sort(reference.node_area[2:4]) / reference.node_area[1], rtol=0, atol=bound)


@pytest.mark.parametrize("scale", [1e-150, 1e-200])
def test_coordinates_too_tiny_to_compute_with_are_refused_with_the_range(work, scale):
    v, f = shapes.icosphere(1)
    with pytest.raises(MeshError, match="1e-100"):
        fiedler.build_tree((v * scale, f), levels=2)
    path = work / f"tinier-{scale:g}.off"
    save_mesh(path, v * scale, f)
    one_line_error(fiedler_cli("build", path, "--levels", 2, "-o", work / "tinier.npz"), 1, str(path), "1e-100")


# ------------------------------------------------------------------ 6. impossible levels: exit 2 before any work
@pytest.mark.parametrize("argv", [
    ("remesh", "{mesh}", "--level", "25", "-o", "{out}.ply"),
    ("remesh", "{mesh}", "--levels", "3", "--level", "5", "-o", "{out}.ply"),
    ("wavelets", "{mesh}", "--levels", "3", "--level", "5", "-o", "{out}.npz"),
    ("labels", "{tree}", "--level", "21", "-o", "{out}.ply"),
    ("decimate", "{mesh}", "--levels", "3", "--vertices", "100", "-o", "{out}.ply"),
    ("adaptive", "{mesh}", "--levels", "3", "--vertices", "100", "-o", "{out}.ply"),
    ("decimate", "{mesh}", "--vertices", str(2**21), "-o", "{out}.ply"),
    ("render", "{mesh}", "--levels", "3", "--level", "5", "-o", "{out}.png"),
])
def test_impossible_levels_are_usage_errors_before_any_work(ball, tmp_path, argv):
    # The mesh named does not exist: exit 2 (not 1, "file not found") shows that the command line
    # was refused before anything was read, let alone built (today's code built 20 levels first).
    argv = [a.format(mesh=tmp_path / "missing.off", tree=ball[1], out=tmp_path / "out") for a in argv]
    run = fiedler_cli(*argv, timeout=60)
    one_line_error(run, 2)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ 7. tiny meshes, deep trees
def test_a_four_triangle_mesh_asked_for_twenty_levels_stops_where_nothing_is_left_to_split(tmp_path):
    path = tmp_path / "tetra.off"
    path.write_text("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n")
    out = tmp_path / "tetra.npz"
    run = fiedler_cli("build", path, "--levels", 20, "-o", out, "--json", timeout=120)
    assert run.returncode == 0, run.stderr
    tree = load_tree(out)
    # Every split patch covered at least 1/16 of the input triangles it touched, so a level holds
    # at most 2 * 16 patches per input triangle's worth of area, never 2^20.
    leaves = np.unique(tree.labels)
    assert len(leaves) <= 2 * 16 * 4 * 4
    assert len(tree.faces) < 20_000
    stopped = leaves[tree.node_reason[leaves] == StopReason.FINER_THAN_INPUT]
    assert len(stopped) > 0
    areas = face_areas(tree.vertices, tree.faces)
    input_areas = face_areas(tree.vertices, tree.input_faces)
    for leaf in stopped:  # each one checked against its definition, from the tree's own triangles
        mine = tree.labels == leaf
        assert areas[mine].sum() < input_areas[np.unique(tree.face_origin[mine])].sum() / 16
    info = fiedler_cli("info", out)
    assert "finer than the input" in info.stdout, info.stdout


# ------------------------------------------------------------------ 8. SIGTERM
METIS_SCRIPT = """
import os, subprocess, time, numpy as np
from fiedler.core.tree.ordering import metis_order
n = 400  # a 160K-row grid: METIS takes a second or more here
i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
k = (i * n + j).ravel()
right, down = k[(j < n - 1).ravel()], k[(i < n - 1).ravel()]
rows, cols = np.concatenate([right, down]), np.concatenate([right + 1, down + n])
start = time.perf_counter()
metis_order(rows, cols, n * n)
took = time.perf_counter() - start
# a user's kill, in the middle of one of the next METIS runs (several: on a loaded machine the
# killer's shell can start later than one run takes)
subprocess.Popen(["sh", "-c", f"sleep {0.5 * took:.2f}; kill -TERM {os.getpid()}"])
for _ in range(30):
    metis_order(rows, cols, n * n)
print("finished")
"""


def test_sigterm_during_metis_ends_the_process_as_sigterm_does():
    run = subprocess.run([sys.executable, "-c", METIS_SCRIPT], capture_output=True, text=True, timeout=300)
    assert run.returncode == -signal.SIGTERM, (run.returncode, run.stderr[-400:])
    assert "RuntimeError" not in run.stderr


def test_sigterm_during_a_build_is_a_clean_interruption(tmp_path):
    v, f = shapes.icosphere(6)  # 41K vertices to 14 levels: several seconds even on a quiet machine
    mesh = tmp_path / "ball.ply"
    save_mesh(mesh, v, f)
    out = tmp_path / "ball.npz"
    proc = subprocess.Popen([str(FIEDLER), "build", str(mesh), "--levels", "14", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # the signal lands inside the build: once its helper process runs (or after 3 s on one CPU)
    waited = time.monotonic() + 3.0
    while not process_pids(HELPER, descendants=True) and time.monotonic() < waited and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.3)
    assert proc.poll() is None, "the build ended before the signal: the case needs a longer build"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, (proc.returncode, err)
    assert err.strip().splitlines()[-1] == "fiedler build: terminated", err
    assert "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))


# ------------------------------------------------------------------ 9. quality diagnoses
def test_quality_diagnoses_a_non_manifold_mesh_with_real_counts(tmp_path):
    path = tmp_path / "broken.off"
    vertices = ["0 0 0", "1 0 0", "0 1 0", "0 -1 0", "0 0 1",  # three triangles on the edge 0-1
                "5 0 0", "6 0 0", "5 1 0",  # a triangle, and the same triangle again
                "9 0 0", "10 0 0", "11 0 0"]  # three points on a line
    faces = ["3 0 1 2", "3 1 0 3", "3 0 1 4", "3 5 6 7", "3 7 5 6", "3 8 9 10"]
    path.write_text(f"OFF\n{len(vertices)} {len(faces)} 0\n" + "\n".join(vertices + faces) + "\n")
    run = fiedler_cli("quality", path, "--json")
    assert run.returncode == 0, run.stderr
    import json

    result = json.loads(run.stdout)
    assert (result["nonmanifold_edges"], result["duplicate_faces"], result["degenerate_faces"]) == (1, 1, 1)
    assert (result["V"], result["F"], result["manifold"]) == (11, 6, False)
    assert "non-manifold" in result["refused"]  # what the commands that need a manifold would say
    text = fiedler_cli("quality", path)
    assert text.returncode == 0 and "1 non-manifold edge" in text.stdout, text.stdout


# ------------------------------------------------------------------ 10. noise
def test_noise_that_would_overflow_the_coordinates_is_refused(ball, tmp_path):
    out = tmp_path / "noisy.ply"
    run = fiedler_cli("noise", ball[0], "--amount", "1e308", "-o", out)
    one_line_error(run, 1, str(ball[0]), "1e+30")
    assert not out.exists()


# ------------------------------------------------------------------ 12. same input, same file
def test_two_builds_give_byte_identical_files_and_timings_go_to_the_report(ball, tmp_path):
    import json

    files = [tmp_path / "a.npz", tmp_path / "b.npz"]
    reports = []
    for path in files:
        run = fiedler_cli("build", ball[0], "--levels", 4, "--seed", 3, "-o", path, "--json")
        assert run.returncode == 0, run.stderr
        reports.append(json.loads(run.stdout))
    assert files[0].read_bytes() == files[1].read_bytes()
    assert len(reports[0]["level_seconds"]) == 4 and all(s >= 0 for s in reports[0]["level_seconds"])
    info = json.loads(fiedler_cli("info", files[0], "--json").stdout)
    assert info["seconds"] is None and all(row["seconds"] is None for row in info["per_level"])
    timed = tmp_path / "timed.npz"
    assert fiedler_cli("build", ball[0], "--levels", 4, "--seed", 3, "--store-timings", "-o", timed).returncode == 0
    info = json.loads(fiedler_cli("info", timed, "--json").stdout)
    assert info["seconds"] is not None and info["seconds"] >= 0
    assert all(row["seconds"] is not None for row in info["per_level"][:4])
    text = fiedler_cli("info", files[0])
    assert text.returncode == 0 and "nan" not in text.stdout.lower(), text.stdout


# ------------------------------------------------------------------ 14. smaller ones
def test_build_with_stdout_on_a_full_device_keeps_its_exit_code_honest(ball, tmp_path):
    out = tmp_path / "t.npz"
    with open("/dev/full", "w") as full:
        run = subprocess.run([str(FIEDLER), "build", str(ball[0]), "--levels", "2", "-o", str(out)],
                             stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    # the tree is written, so the command succeeded; the lost summary is said on stderr
    assert run.returncode == 0, run.stderr
    assert out.exists() and "Traceback" not in run.stderr and "stdout" in run.stderr
    with open("/dev/full", "w") as full:
        info = subprocess.run([str(FIEDLER), "info", str(out)], stdout=full, stderr=subprocess.PIPE, text=True,
                              timeout=60)
    one_line_error(info, 1, "stdout")  # info's output is its stdout: losing it is a failure


def test_build_with_an_ascii_only_stdout_and_a_non_ascii_path(ball, tmp_path):
    mesh = tmp_path / "kugel-größe.off"
    mesh.write_bytes(ball[0].read_bytes())
    out = tmp_path / "bäume.npz"
    env = dict(os.environ, PYTHONIOENCODING="ascii", LC_ALL="C")
    run = fiedler_cli("build", mesh, "--levels", 2, "-o", out, env=env)
    assert run.returncode == 0, run.stderr
    assert out.exists() and "Traceback" not in run.stderr


def test_an_output_ending_with_a_slash_is_a_usage_error(ball, tmp_path):
    out = f"{tmp_path / 'name.npz'}/"
    one_line_error(fiedler_cli("build", ball[0], "--levels", 2, "-o", out), 2, "name.npz/")
    assert not (tmp_path / "name.npz").exists()


def test_remesh_of_a_triangle_soup_is_refused_clearly(tmp_path):
    rng = np.random.default_rng(5)
    corners = rng.normal(size=(40, 3, 3))
    corners[:, :, :] += 10 * np.arange(40)[:, None, None]  # 40 triangles, no two touching
    v = corners.reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    soup = tmp_path / "soup.ply"
    save_mesh(soup, v, f)
    out = tmp_path / "soup-remesh.ply"
    run = fiedler_cli("remesh", soup, "--level", 3, "-o", out)
    one_line_error(run, 1, str(soup), "share")
    assert not out.exists()


def test_face_areas_of_the_soup_are_positive():  # the soup above is a real input, not a degenerate one
    rng = np.random.default_rng(5)
    corners = rng.normal(size=(40, 3, 3))
    v = corners.reshape(-1, 3)
    assert (face_areas(v, np.arange(len(v)).reshape(-1, 3)) > 0).all()
