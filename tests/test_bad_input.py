"""Bad input never crashes and never destroys data (issue 10): each finding, as a user meets it.

Command-line promises are checked by running the program (``python -m fiedler``) in a
subprocess: exit code 2 for a usage error, 1 for an error while running, one line on
stderr naming the file, no traceback, nothing written, no input overwritten.
"""

from __future__ import annotations

import contextlib
import io
import os
import resource
import signal
import subprocess
import sys
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import one_line_error, shared_mesh_path

from fiedler.core.errors import MeshError, TreeFileError
from fiedler.core.formats.atomic import STALE_SECONDS, write_atomically
from fiedler.core.formats.loading import MAX_COORDINATE, load_mesh, save_mesh
from fiedler.core.mesh import shapes
from fiedler.core.tree.builder import MAX_LEVELS, build_tree
from fiedler.core.tree.treefile import MAX_FILE_LEVELS, InvalidSeed, load_tree, save_tree

BOM = b"\xef\xbb\xbf"


def fiedler(*args, env=None, timeout=300):
    run_env = dict(os.environ if env is None else env)
    run_env.pop("FIEDLER_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "fiedler", *map(str, args)], capture_output=True, text=True,
                          env=run_env, timeout=timeout)



@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""
    def expired(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def spot() -> Path:
    return shared_mesh_path("real", "spot.obj")


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("bad_input")


@pytest.fixture(scope="module")
def small(work):
    """A small mesh, and its tree of 4 levels (16 leaves)."""
    mesh = work / "ball.off"
    save_mesh(mesh, *shapes.icosphere(3))
    tree = work / "ball.npz"
    v, f = shapes.icosphere(3)
    save_tree(tree, build_tree(v, f, 4, seed=1, source="ball"))
    return mesh, tree


# ------------------------------------------------------------------ output = input
WRITERS = [
    ("build", "{mesh}", "--levels", "2", "-o", "{same}"),
    ("labels", "{tree}", "--level", "1", "-o", "{same}"),
    ("remesh", "{mesh}", "--level", "2", "-o", "{same}"),
    ("decimate", "{tree}", "--vertices", "8", "-o", "{same}"),
    ("adaptive", "{tree}", "--vertices", "8", "-o", "{same}"),
    ("wavelets", "{tree}", "-o", "{same}"),
    ("noise", "{mesh}", "--amount", "0.1", "-o", "{same}"),
    ("render", "{tree}", "--level", "1", "-o", "{same}"),
    ("compare", "{mesh}", "{mesh}", "--levels", "2"),  # writes nothing: must still run
]


@pytest.mark.parametrize("how", ["same path", "symbolic link", "hard link"])
@pytest.mark.parametrize("argv", [w for w in WRITERS if "{same}" in w], ids=lambda a: a[0])
def test_an_output_that_is_an_input_is_refused_before_any_work(small, tmp_path, argv, how):
    mesh, tree = (tmp_path / small[0].name, tmp_path / small[1].name)
    # Not a mesh nor a tree: had the command read its input before refusing, it would exit 1 for
    # the content; exit 2 shows the refusal came before any work (no timing needed).
    mesh.write_bytes(b"this is not a mesh\n")
    tree.write_bytes(b"this is not a tree\n")
    source = mesh if argv[1] == "{mesh}" else tree
    same = source
    if how == "symbolic link":
        same = tmp_path / ("alias" + source.suffix)
        same.symlink_to(source)
    elif how == "hard link":
        same = tmp_path / ("hard" + source.suffix)
        os.link(source, same)
    before = source.read_bytes()
    run = fiedler(*[a.format(mesh=mesh, tree=tree, same=same) for a in argv])
    one_line_error(run, 2, str(same), "input")
    assert source.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------------------------ huge coordinates
def _spot_with(spot: Path, folder: Path, value: str) -> Path:
    lines = spot.read_bytes().split(b"\n")
    first = next(i for i, line in enumerate(lines) if line.startswith(b"v "))
    lines[first] = b"v " + value.encode() + b" -0.334989 -0.0832331"
    path = folder / f"spot-{value if len(value) < 20 else len(value)}.obj"
    path.write_bytes(b"\n".join(lines))
    return path


@pytest.mark.parametrize("value", ["1e308", "1e200", "1e150", "1e100", "-3e40"])
def test_huge_coordinates_are_refused_with_the_range(spot, tmp_path, value):
    path = _spot_with(spot, tmp_path, value)
    with pytest.raises(MeshError, match="coordinates range from") as caught:
        load_mesh(path)
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)
    run = fiedler("quality", path, "--json")
    one_line_error(run, 1, path, "coordinates range")
    assert run.stdout == ""
    if value == "1e308":
        for argv in (["build", path, "--levels", 3, "-o", tmp_path / "t.npz"],
                     ["noise", path, "--amount", "0.1", "-o", tmp_path / "n.obj"],
                     ["remesh", path, "--level", 3, "-o", tmp_path / "r.ply"]):
            one_line_error(fiedler(*argv), 1, path, "coordinates range")
        assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_large_but_sensible_coordinates_still_load(spot, tmp_path):
    path = _spot_with(spot, tmp_path, "1e20")
    assert load_mesh(path).vertices.max() == 1e20 < MAX_COORDINATE


def test_json_never_holds_nan(capsys):
    from fiedler.app.cmd_common import print_json

    print_json({"rr_mean": float("nan"), "inner": [float("inf"), np.float64("nan"), 1.5], "n": np.int64(3)})
    assert capsys.readouterr().out.strip() == '{"rr_mean": null, "inner": [null, null, 1.5], "n": 3}'


# ------------------------------------------------------------------ seeds
@pytest.mark.parametrize("seed", ["-5", str(2**63), str(2**64), "1.5", "x"])
def test_bad_seeds_are_usage_errors(small, tmp_path, seed):
    run = fiedler("build", small[0], "--levels", 2, "--seed", seed, "-o", tmp_path / "t.npz")
    one_line_error(run, 2, "--seed")
    assert not (tmp_path / "t.npz").exists()


@pytest.mark.parametrize("seed", [-5, 2**63, 2**64, 1.5, True, "3", None])
def test_the_library_checks_seeds_at_the_door(seed):
    v, f = shapes.icosphere(1)
    with pytest.raises(ValueError, match="seed") as caught:
        build_tree(v, f, 2, seed=seed)
    assert isinstance(caught.value, InvalidSeed)


def test_the_largest_seed_round_trips(tmp_path):
    v, f = shapes.icosphere(1)
    tree = build_tree(v, f, 2, seed=np.int64(2**63 - 1))
    assert load_tree(save_tree(tmp_path / "t.npz", tree)).seed == 2**63 - 1


# ------------------------------------------------------------------ same seed, same bytes
def test_same_seed_gives_the_same_bytes_with_and_without_the_helper(spot, tmp_path):
    paths = [tmp_path / f"{name}.npz" for name in ("a", "b", "serial")]
    env = dict(os.environ)
    env.pop("FIEDLER_WORKERS", None)
    for path in paths[:2]:
        assert fiedler("build", spot, "--levels", 7, "--seed", 11, "-o", path, env=env).returncode == 0
    serial = dict(env, FIEDLER_WORKERS="0")
    assert fiedler("build", spot, "--levels", 7, "--seed", 11, "-o", paths[2], env=serial).returncode == 0
    data = [p.read_bytes() for p in paths]
    for other, path in zip(data[1:], paths[1:], strict=True):
        assert other == data[0], path.name  # every byte: the wall-clock timings are not in the file
    assert fiedler("build", spot, "--levels", 7, "--seed", 12, "-o", tmp_path / "c.npz").returncode == 0
    assert (tmp_path / "c.npz").read_bytes() != data[0]


# ------------------------------------------------------------------ tree files with bad fields
def _rewrite(original: Path, target: Path, /, **changes) -> Path:
    with np.load(original, allow_pickle=False) as data:
        content = {name: data[name] for name in data.files}
    content.update(changes)
    buffer = io.BytesIO()
    np.savez(buffer, **content)
    target.write_bytes(buffer.getvalue())
    return target


def _shuffled(source: Path) -> np.ndarray:
    with np.load(source) as data:
        return np.random.default_rng(5).permutation(data["faces"])


def _nan_areas(source: Path) -> np.ndarray:
    with np.load(source) as data:
        area = data["node_area"].copy()
    area[5] = np.nan
    return area


BAD_FIELDS = {
    "version as text": ("version", lambda s: np.array("1")),
    "version as 2 numbers": ("version", lambda s: np.array([1, 1])),
    "version 1.5": ("version", lambda s: np.array(1.5)),
    "levels as text": ("levels", lambda s: np.array("4")),
    "levels as 2 numbers": ("levels", lambda s: np.array([4, 4])),
    "levels 4.7": ("levels", lambda s: np.array(4.7)),
    "levels 99": ("levels", lambda s: np.array(99)),
    "seed as text": ("seed", lambda s: np.array("1")),
    "seed as 2 numbers": ("seed", lambda s: np.array([1, 2])),
    "seed 2**64 - 1": ("seed", lambda s: np.array(2**64 - 1, dtype=np.uint64)),
    "seed -1": ("seed", lambda s: np.array(-1)),
    "n_input_vertices as text": ("n_input_vertices", lambda s: np.array("642")),
    "n_input_vertices as 2 numbers": ("n_input_vertices", lambda s: np.array([642, 1])),
    "n_input_vertices too many": ("n_input_vertices", lambda s: np.array(10**9)),
    "source as a number": ("source", lambda s: np.array(3)),
    "shuffled faces": ("faces", _shuffled),
    "NaN areas": ("node_area", _nan_areas),
    "unknown split kind": ("node_split_kind", lambda s: np.full(32, 7, dtype=np.int8)),
}


@pytest.mark.parametrize("case", list(BAD_FIELDS))
def test_tree_files_with_bad_fields_are_refused_naming_the_field(small, tmp_path, case):
    field, make = BAD_FIELDS[case]
    path = _rewrite(small[1], tmp_path / "bad.npz", **{field: make(small[1])})
    with pytest.raises(TreeFileError) as caught:
        load_tree(path)
    message = str(caught.value)
    assert str(path) in message and "\n" not in message
    assert (f"'{field}'" in message) or (field == "faces" and "faces" in message), message


def test_a_tree_file_with_a_bad_field_fails_cleanly_in_every_command(small, tmp_path):
    path = _rewrite(small[1], tmp_path / "bad.npz", levels=np.array("4"))
    for argv in (["info", path], ["remesh", path, "--level", 2, "-o", tmp_path / "r.ply"],
                 ["wavelets", path, "-o", tmp_path / "w.npz"]):
        one_line_error(fiedler(*argv), 1, path, "'levels'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.npz"]


def test_a_pickled_seed_is_refused_without_loading_it(small, tmp_path):
    path = _rewrite(small[1], tmp_path / "bad.npz")
    with zipfile.ZipFile(path, "a") as archive:
        buffer = io.BytesIO()
        np.lib.format.write_array(buffer, np.array([2**70], dtype=object), allow_pickle=True)
        archive.writestr("seed2.npy", buffer.getvalue())
    content = path.read_bytes()
    path.write_bytes(content)
    with pytest.raises(TreeFileError, match="'seed2'.*pickles are never loaded"):
        load_tree(path)


def test_the_file_level_limit_is_the_builders():
    assert MAX_FILE_LEVELS == MAX_LEVELS


# ------------------------------------------------------------------ not a regular file
def test_a_fifo_is_refused_and_never_hangs(tmp_path):
    for name in ("pipe.obj", "pipe.npz"):
        os.mkfifo(tmp_path / name)
    with deadline(10), pytest.raises(MeshError, match="FIFO.*not a regular file"):
        load_mesh(tmp_path / "pipe.obj")
    with deadline(10), pytest.raises(TreeFileError, match="FIFO.*not a regular file"):
        load_tree(tmp_path / "pipe.npz")
    one_line_error(fiedler("quality", tmp_path / "pipe.obj", timeout=60), 1, "pipe.obj", "not a regular file")
    one_line_error(fiedler("info", tmp_path / "pipe.npz", timeout=60), 1, "pipe.npz", "not a regular file")


def test_a_device_behind_a_link_is_refused(tmp_path):
    (tmp_path / "zero.obj").symlink_to("/dev/zero")
    (tmp_path / "zero.npz").symlink_to("/dev/zero")
    with deadline(10), pytest.raises(MeshError, match="zero.obj: is a device, not a regular file"):
        load_mesh(tmp_path / "zero.obj")
    with deadline(10), pytest.raises(TreeFileError, match="zero.npz: is a device"):
        load_tree(tmp_path / "zero.npz")
    one_line_error(fiedler("build", tmp_path / "zero.obj", "-o", tmp_path / "t.npz", timeout=60), 1, "zero.obj")


# ------------------------------------------------------------------ linear cost
def _peak_bytes(action) -> tuple[int, float]:
    tracemalloc.start()
    start = time.perf_counter()
    try:
        action()
    finally:
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return peak, seconds


def _ascii_stl(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    rows = ["solid test"]
    for a, b, c in faces:
        rows.append("facet normal 0 0 0\nouter loop")
        rows += [f"vertex {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in vertices[[a, b, c]]]
        rows.append("endloop\nendfacet")
    rows.append("endsolid test\n")
    return "\n".join(rows).encode()


def test_one_long_number_costs_no_more_than_the_file(spot, tmp_path):
    text = spot.read_bytes()
    size = len(text) + 300_000
    obj = _spot_with(spot, tmp_path, "1" + "0" * 300_000)
    peak, seconds = _peak_bytes(lambda: pytest.raises(MeshError, load_mesh, obj))
    assert peak < 40 * size  # memory linear in the file (the time is the benchmarks' business)
    mesh = load_mesh(spot)
    stl = _ascii_stl(mesh.vertices, mesh.faces)
    where = stl.index(b"vertex ") + len(b"vertex ")
    stl = stl[:where] + b"1" + b"0" * 30_000 + stl[where:]
    (tmp_path / "long.stl").write_bytes(stl)
    with pytest.raises(MeshError, match="long.stl: ASCII STL: a token of 30"):
        load_mesh(tmp_path / "long.stl")
    peak, seconds = _peak_bytes(lambda: pytest.raises(MeshError, load_mesh, tmp_path / "long.stl"))
    assert peak < 40 * len(stl)


# ------------------------------------------------------------------ silent misreads
@pytest.fixture(scope="module")
def spot_mesh(spot):
    return load_mesh(spot)


def test_binary_stl_whose_size_disagrees_with_its_count_is_refused(spot_mesh, tmp_path):
    good = tmp_path / "good.stl"
    save_mesh(good, spot_mesh.vertices, spot_mesh.faces)
    data = good.read_bytes()
    assert len(load_mesh(good).vertices) == len(spot_mesh.vertices)
    count = int.from_bytes(data[80:84], "little")
    lies = {"fewer": data[:80] + (count - 1000).to_bytes(4, "little") + data[84:],
            "padding": data + b"\x00" * 37, "more": data + data[84:84 + 50 * 3]}
    for name, content in lies.items():
        (tmp_path / f"{name}.stl").write_bytes(content)
        with pytest.raises(MeshError, match=f"{name}.stl: .*header announces"):
            load_mesh(tmp_path / f"{name}.stl")


def _ascii_ply(vertices, faces, strips: bool = False, vertex_count: int | None = None,
               face_count: int | None = None) -> bytes:
    nv = len(vertices) if vertex_count is None else vertex_count
    head = ["ply", "format ascii 1.0", f"element vertex {nv}", "property float x", "property float y",
            "property float z"]
    if strips:
        head += ["element tristrips 1", "property list int int vertex_indices"]
        flat = np.concatenate([np.append(f, -1) for f in faces])
        body = [" ".join(repr(float(x)) for x in v) for v in vertices] + [" ".join(map(str, [len(flat), *flat]))]
    else:
        head += [f"element face {len(faces) if face_count is None else face_count}",
                 "property list uchar int vertex_indices"]
        body = [" ".join(repr(float(x)) for x in v) for v in vertices] + [f"3 {a} {b} {c}" for a, b, c in faces]
    return ("\n".join(head + ["end_header"] + body) + "\n").encode()


def test_data_beyond_the_header_counts_is_refused(spot_mesh, tmp_path):
    v, f = spot_mesh.vertices, spot_mesh.faces
    cases = {
        "vertices.ply": _ascii_ply(v, f, vertex_count=len(v) - 1),
        "faces.ply": _ascii_ply(v, f, face_count=2),
    }
    save_mesh(tmp_path / "binary.ply", v, f)
    data = (tmp_path / "binary.ply").read_bytes()
    cases["binary-faces.ply"] = data.replace(f"element face {len(f)}".encode(), b"element face 2", 1)
    save_mesh(tmp_path / "good.off", v, f)
    off = (tmp_path / "good.off").read_bytes().split(b"\n")
    counts = off[1].split()
    off[1] = b" ".join([counts[0], b"2", counts[2]])
    cases["faces.off"] = b"\n".join(off)
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        # one vertex too few shifts the faces onto a coordinate: refused as it is found
        expected = "not an integer" if name == "vertices.ply" else "the (PLY|OFF) header announces .* holds more data"
        with pytest.raises(MeshError, match=f"{name}: .*{expected}"):
            load_mesh(tmp_path / name)
    one_line_error(fiedler("quality", tmp_path / "faces.off"), 1, "faces.off", "header announces")


def test_an_ascii_tristrip_ply_missing_a_coordinate_is_refused(spot_mesh, tmp_path):
    content = _ascii_ply(spot_mesh.vertices, spot_mesh.faces, strips=True)
    good = tmp_path / "strips.ply"
    good.write_bytes(content)
    assert len(load_mesh(good).faces) == len(spot_mesh.faces)
    lines = content.split(b"\n")
    at = lines.index(b"end_header") + 100
    lines[at] = b" ".join(lines[at].split()[:2])  # one coordinate gone
    bad = tmp_path / "short.ply"
    bad.write_bytes(b"\n".join(lines))
    with pytest.raises(MeshError, match="short.ply"):
        load_mesh(bad)


@pytest.mark.parametrize("fmt", ["obj", "off", "ascii.ply", "ascii.stl"])
def test_a_byte_order_mark_is_a_byte_order_mark(spot_mesh, tmp_path, fmt):
    v, f = spot_mesh.vertices, spot_mesh.faces
    if fmt == "ascii.ply":
        content = _ascii_ply(v, f)
    elif fmt == "ascii.stl":
        content = _ascii_stl(v, f)
    else:
        save_mesh(tmp_path / f"plain.{fmt}", v, f)
        content = (tmp_path / f"plain.{fmt}").read_bytes()
    if fmt == "obj":  # the finding: a vertex line right after the mark was lost, shifting every index
        content = content[content.index(b"\nv ") + 1:]
    suffix = fmt.split(".")[-1]
    plain, marked = tmp_path / f"a.{suffix}", tmp_path / f"b.{suffix}"
    plain.write_bytes(content)
    marked.write_bytes(BOM + content)
    a, b = load_mesh(plain), load_mesh(marked)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert a.repairs == b.repairs


# ------------------------------------------------------------------ out of memory
@pytest.mark.parametrize("problem", [MemoryError(), RuntimeError("SUPERLU_MALLOC fails for buf in intMalloc()")])
def test_out_of_memory_is_one_line_naming_the_file_and_the_step(small, tmp_path, monkeypatch, capsys, problem):
    import fiedler.core.tree.builder as builder
    from fiedler.app.cli import main

    def exhausted(*args, **kwargs):
        os.write(1, b"malloc fails for local dworkptr[].\n")  # SuperLU's own print, from C
        raise problem

    monkeypatch.setattr(builder, "build_tree", exhausted)
    code = main(["build", str(small[0]), "--levels", "3", "-o", str(tmp_path / "t.npz")])
    out, err = capsys.readouterr()
    assert code == 1 and err.count("\n") == 1 and "malloc fails" not in out + err
    assert f"{small[0]}: out of memory while building the tree" in err
    assert not list(tmp_path.iterdir())


def test_out_of_memory_under_a_memory_limit(tmp_path):
    """A real memory limit: the build fails in one line, SuperLU's prints never reach the user."""
    big = tmp_path / "big.ply"
    save_mesh(big, *shapes.icosphere(6))  # 82K triangles: a 12-level build needs about 230 MB more
    env = dict(os.environ, FIEDLER_WORKERS="0", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    probe = ("import fiedler.app.cli, fiedler.core.tree.builder, fiedler.core.formats.loading, scipy.sparse.linalg\n"
             "print(next(l.split()[1] for l in open('/proc/self/status') if l.startswith('VmPeak')))")
    baseline = int(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env,
                                  check=True).stdout) * 1024
    limit = baseline + 80 * 2**20

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    run = subprocess.run([sys.executable, "-m", "fiedler", "build", str(big), "--levels", "12", "-o",
                          str(tmp_path / "t.npz")], capture_output=True, text=True, env=env, preexec_fn=cap,
                         timeout=600)
    # no branch on the outcome: 80 MB cannot hold the 230 MB the build needs, so it must fail
    one_line_error(run, 1, big, "out of memory")
    assert "malloc" not in run.stderr + run.stdout
    assert not (tmp_path / "t.npz").exists()


# ------------------------------------------------------------------ smaller findings
def test_decimate_refuses_more_vertices_than_leaves_like_adaptive(small, tmp_path):
    for command in ("decimate", "adaptive"):
        out = tmp_path / f"{command}.ply"
        # the tree file has 16 leaves: more is an error while running (its depth is known once it is read) ...
        one_line_error(fiedler(command, small[1], "--vertices", 100, "-o", out), 1, small[1], "leaf patches")
        # ... more than any tree can have is a usage error, before the file is read (issue 23)
        one_line_error(fiedler(command, small[1], "--vertices", 99999999999999, "-o", out), 2, "2^20 leaf patches")
        assert not out.exists()


@pytest.mark.parametrize("level", [0, 1])
def test_remesh_refuses_levels_without_a_surface(small, tmp_path, level):
    run = fiedler("remesh", small[1], "--level", level, "-o", tmp_path / "r.ply")
    one_line_error(run, 2, "--level")
    assert not (tmp_path / "r.ply").exists()


def test_remesh_errors_name_the_input(small, tmp_path):
    one_line_error(fiedler("remesh", small[1], "--level", 9, "-o", tmp_path / "r.ply"), 1, small[1])


def test_stale_temporary_files_of_a_target_are_removed(tmp_path):
    target = tmp_path / "out.ply"
    old, fresh = tmp_path / ".out.ply.0badc0de.tmp", tmp_path / ".out.ply.12345678.tmp"
    other, unlike = tmp_path / ".other.ply.0badc0de.tmp", tmp_path / ".out.ply.keep.tmp"
    for path in (old, fresh, other, unlike):
        path.write_bytes(b"half")
    past = time.time() - STALE_SECONDS - 60
    for path in (old, other, unlike):
        os.utime(path, (past, past))
    save_mesh(target, *shapes.icosphere(1))
    assert not old.exists() and fresh.exists() and other.exists() and unlike.exists()
    write_atomically(tmp_path / "other.ply", lambda stream: stream.write(b"x"))
    assert not other.exists()
