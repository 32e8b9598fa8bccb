"""Seeded fuzzing of every mesh reader (issue 10): truncations, byte flips, header lies, huge numbers.

Every mutant must either load correctly (finite coordinates in range, valid triangles) or be
refused with one :class:`MeshError` line naming the file; never another exception, never a
hang. Formats whose header counts the data (PLY, OFF, binary STL) must refuse a lie about
the counts and a truncation that cuts data. Most mutants run in-process (fast); a handful go
through the installed command line. Bounded run time: a few hundred mutants in seconds.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fiedler.core.errors import MeshError
from fiedler.core.formats.loading import MAX_COORDINATE, load_mesh, read_mesh_as_is, save_mesh
from fiedler.core.mesh import shapes

SEED = 20261215
MUTANTS_PER_BASE = 45
SECONDS_PER_LOAD = 5


def _ascii_ply(v, f, strips=False) -> bytes:
    head = ["ply", "format ascii 1.0", "comment fuzz base", f"element vertex {len(v)}", "property float x",
            "property float y", "property float z"]
    rows = [" ".join(f"{x:.6f}" for x in p) for p in v]
    if strips:
        flat = np.concatenate([np.append(t, -1) for t in f])
        head += ["element tristrips 1", "property list int int vertex_indices"]
        rows.append(" ".join(map(str, [len(flat), *flat])))
    else:
        head += [f"element face {len(f)}", "property list uchar int vertex_indices"]
        rows += [f"3 {a} {b} {c}" for a, b, c in f]
    return ("\n".join(head + ["end_header"] + rows) + "\n").encode()


def _ascii_stl(v, f) -> bytes:
    rows = ["solid fuzz"]
    for t in f:
        rows.append(" facet normal 0 0 0\n  outer loop")
        rows += [f"   vertex {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v[t]]
        rows.append("  endloop\n endfacet")
    return ("\n".join(rows + ["endsolid fuzz"]) + "\n").encode()


def _big_endian_ply(v, f) -> bytes:
    head = (f"ply\nformat binary_big_endian 1.0\nelement vertex {len(v)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    faces = np.zeros(len(f), dtype=[("n", "u1"), ("i", ">i4", (3,))])
    faces["n"], faces["i"] = 3, f
    return head + v.astype(">f8").tobytes() + faces.tobytes()


@pytest.fixture(scope="module")
def bases(tmp_path_factory) -> dict[str, tuple[Path, bool]]:
    """name -> (file, whether its header counts the data)."""
    folder = tmp_path_factory.mktemp("fuzz_bases")
    v, f = shapes.icosphere(2)
    out = {}
    for name in ("mesh.obj", "mesh.off", "binary.ply", "binary.stl"):
        save_mesh(folder / name, v, f)
        out[name] = (folder / name, not name.endswith(".obj"))
    extra = {"ascii.ply": _ascii_ply(v, f), "strips.ply": _ascii_ply(v, f, strips=True),
             "ascii.stl": _ascii_stl(v, f), "big-endian.ply": _big_endian_ply(v, f)}
    for name, content in extra.items():
        (folder / name).write_bytes(content)
        out[name] = (folder / name, name.endswith(".ply"))
    for path, _ in out.values():
        mesh = load_mesh(path)
        assert len(mesh.faces) == len(f), path  # every base loads whole
    return out


HUGE = [b"1e308", b"-1e308", b"1e400", b"nan", b"inf", b"9" * 80, b"1" + b"0" * 5000, b"4294967296", b"-1",
        b"99999999999999999999", b"1e-400", b"0x10"]
NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _mutate(data: bytes, rng: np.random.Generator, header_end: int) -> tuple[str, bytes]:
    """One mutant of ``data`` and the kind of mutation."""
    kind = rng.choice(["truncate", "flip", "header lie", "huge number", "drop line", "duplicate", "insert", "bom"],
                      p=[0.2, 0.2, 0.15, 0.2, 0.08, 0.07, 0.05, 0.05])
    n = len(data)
    if kind == "truncate":
        return kind, data[:int(rng.integers(0, n))]
    if kind == "flip":
        out = bytearray(data)
        for at in rng.integers(0, n, size=int(rng.integers(1, 6))):
            out[at] = int(rng.integers(0, 256))
        return kind, bytes(out)
    if kind in ("header lie", "huge number"):
        region = data[:max(header_end, 200)] if kind == "header lie" else data
        numbers = list(NUMBER.finditer(region))
        if not numbers:
            return "truncate", data[: n // 2]
        m = numbers[int(rng.integers(0, len(numbers)))]
        if kind == "header lie":
            value = int(float(m.group()))
            new = str(max(0, value + int(rng.choice([-7, -1, 1, 2, 1000, -value, 10**12])))).encode()
        else:
            new = HUGE[int(rng.integers(0, len(HUGE)))]
        return kind, data[:m.start()] + new + data[m.end():]
    if kind == "drop line":
        lines = data.split(b"\n")
        del lines[int(rng.integers(0, len(lines)))]
        return kind, b"\n".join(lines)
    if kind == "duplicate":
        a = int(rng.integers(0, n))
        b = min(n, a + int(rng.integers(1, 400)))
        return kind, data[:b] + data[a:b] + data[b:]
    if kind == "insert":
        at = int(rng.integers(0, n))
        return kind, data[:at] + rng.bytes(int(rng.integers(1, 40))) + data[at:]
    return kind, b"\xef\xbb\xbf" + data


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def _header_end(data: bytes, name: str) -> int:
    if name.endswith(".ply"):
        at = data.find(b"end_header")
        return at + 11 if at >= 0 else 200
    if name.endswith(".off"):
        return 60
    return 84 if name == "binary.stl" else 0


def _check_loaded(mesh, path: Path) -> None:
    assert len(mesh.faces) > 0, path
    assert np.isfinite(mesh.vertices).all() and np.abs(mesh.vertices).max() <= MAX_COORDINATE
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)


def test_every_reader_survives_its_mutants(bases, tmp_path):
    rng = np.random.default_rng(SEED)
    previous = signal.signal(signal.SIGALRM, _alarm)
    outcomes: dict[str, int] = {}
    try:
        for name, (base, counted) in sorted(bases.items()):
            data = base.read_bytes()
            end = _header_end(data, name)
            for i in range(MUTANTS_PER_BASE):
                kind, mutant = _mutate(data, rng, end)
                path = tmp_path / f"m{i:03d}-{name}"
                path.write_bytes(mutant)
                signal.alarm(SECONDS_PER_LOAD)
                try:
                    mesh = load_mesh(path)
                except MeshError as error:
                    text = str(error)
                    assert text.startswith(str(path)) and "\n" not in text, (kind, text)
                    outcomes["refused"] = outcomes.get("refused", 0) + 1
                except _Hang:
                    pytest.fail(f"{name}: {kind} mutant {i} took more than {SECONDS_PER_LOAD} s")
                except Exception as error:  # noqa: BLE001 - the point of the test
                    pytest.fail(f"{name}: {kind} mutant {i}: {type(error).__name__}: {error}")
                else:
                    _check_loaded(mesh, path)
                    cut = kind == "truncate" and mutant.strip() != data.strip() and len(mutant) < len(data.rstrip())
                    if counted and cut and len(data) - len(mutant) > 1:
                        pytest.fail(f"{name}: a truncated file (mutant {i}) loaded {len(mesh.faces)} triangles")
                    outcomes["loaded"] = outcomes.get("loaded", 0) + 1
                finally:
                    signal.alarm(0)
                path.unlink()
    finally:
        signal.signal(signal.SIGALRM, previous)
    total = sum(outcomes.values())
    assert total == MUTANTS_PER_BASE * len(bases) >= 300
    assert outcomes.get("refused", 0) > total // 3  # every load is bounded by SECONDS_PER_LOAD above


def test_header_lies_are_never_silent(bases, tmp_path):
    """A count in a header changed by a little: the file is refused, never read short."""
    v, f = shapes.icosphere(2)
    for name in ("mesh.off", "binary.ply", "ascii.ply", "big-endian.ply", "strips.ply"):
        data = bases[name][0].read_bytes()
        if name.endswith(".off"):
            lies = [(f"\n{len(v)} {len(f)} ", f"\n{len(v) + dv} {len(f) + df} ")
                    for dv, df in ((0, -1), (0, 1), (-1, 0), (1, 0))]
        else:
            lies = [(f"element vertex {len(v)}\n", f"element vertex {len(v) + d}\n") for d in (-1, 1)]
            if name != "strips.ply":
                lies += [(f"element face {len(f)}\n", f"element face {len(f) + d}\n") for d in (-1, 1)]
        for old, new in lies:
            assert old.encode() in data, (name, old)
            path = tmp_path / f"lie-{name}"
            path.write_bytes(data.replace(old.encode(), new.encode(), 1))
            with pytest.raises(MeshError, match=re.escape(str(path))):
                load_mesh(path)
    data = bases["binary.stl"][0].read_bytes()
    for count in (len(f) - 1, len(f) + 1, 0):
        path = tmp_path / "lie.stl"
        path.write_bytes(data[:80] + count.to_bytes(4, "little") + data[84:])
        with pytest.raises(MeshError, match="lie.stl"):
            load_mesh(path)


def test_a_handful_of_mutants_through_the_command_line(bases, tmp_path):
    rng = np.random.default_rng(SEED + 1)
    for name, (base, _) in sorted(bases.items()):
        data = base.read_bytes()
        kind, mutant = _mutate(data, rng, _header_end(data, name))
        path = tmp_path / f"cli-{name}"
        path.write_bytes(mutant)
        # The branch each mutant must take is stated before the program runs: `quality` reads a file
        # as it is, so it succeeds exactly when the reader (in this process) reads it, with its counts.
        try:
            expected = read_mesh_as_is(path)
        except MeshError:
            expected = None
        run = subprocess.run([sys.executable, "-m", "fiedler", "quality", str(path), "--json"], capture_output=True,
                             text=True, timeout=60)
        assert "Traceback" not in run.stderr, (name, kind, run.stderr)
        if expected is not None:
            assert run.returncode == 0, (name, kind, run.stderr)
            result = json.loads(run.stdout)
            assert (result["V"], result["F"]) == (len(expected.vertices), len(expected.faces)), (name, kind)
        else:
            assert run.returncode == 1 and run.stderr.count("\n") == 1 and str(path) in run.stderr, (kind, run.stderr)
