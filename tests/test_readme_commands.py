"""Every command line of the README's "Command line" section, run as the installed program.

The cases are read from README.md itself (so a new documented command is run without editing
this file, and a documented form that stops working fails): each line is expanded into one run
per alternative (``patches|details|...``), ``TREE_OR_MESH`` is given once as a tree file and once
as a mesh, optional parts (``[--json]``) are given in the first run and left out in the second (optional
choices such as ``[--region all|half]`` are given in every run, one alternative each).
Every run is ``.venv/bin/fiedler`` (the console script the README names) in a subprocess; it must
exit 0 with no traceback, and its output file and printed result are checked against properties
computed here another way (vertex counts, Euler characteristic, label ranges, which vertices
noise moved, radius ratio by Heron's formula, PNG size). No run has a DISPLAY, so the render
cases check that ``fiedler render`` needs none.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fiedler.core.formats.loading import load_mesh, save_mesh
from fiedler.core.mesh import shapes

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
SCRIPT = Path(sys.executable).with_name("fiedler")

# small inputs: an ellipsoid with distinct semi-axes (its largest principal axis is x, so the
# "half" noise region is the x > 0 or the x < 0 half), and a coarser meshing of the same surface
AXES = (2.0, 1.0, 0.7)
TREE_LEVELS = 5
VALUES = {  # (option before the placeholder, placeholder) -> value; None: any option
    ("--levels", "N"): "4", ("--vertices", "N"): "30", ("--seed", "S"): "3", ("--level", "J"): "3",
    ("--alpha", "A"): "0.5", ("--amount", "A"): "0.3",
}


def readme_command_lines() -> list[str]:
    """The ``fiedler ...`` lines of the README's "Command line" section, comments stripped."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Command line", 1)[1].split("\n## ", 1)[0]
    lines = [line.strip().split("   #")[0].split(" # ")[0].strip() for line in section.splitlines()
             if line.startswith("    fiedler ")]
    assert len(lines) >= 12, lines  # the README lists a dozen forms; an empty parse must not pass
    return lines


def _choices(token: str) -> list[str]:
    return token.split("|") if "|" in token else [token]


def expand(line: str) -> list[tuple[str, list[str]]]:
    """The runs of one README line: (id, argv template with placeholders filled except files)."""
    optional = re.findall(r"\[([^\]]+)\]", line)
    plain = re.sub(r"\s*\[[^\]]+\]", "", line).split()
    alternatives = [len(_choices(t)) for t in " ".join([*plain, *optional]).split() if "|" in t]
    runs = max([*alternatives, 2 if "TREE_OR_MESH" in line else 1, 2 if optional and len(plain) > 2 else 1])
    out = []
    for k in range(runs):
        tokens = list(plain)
        for group in optional:  # a choice is always given (each alternative once), a plain option every other run
            if k % 2 == 0 or "|" in group:
                tokens += group.split()
        argv = []
        for i, token in enumerate(tokens[1:]):
            previous = tokens[i]
            options = _choices(token)
            value = options[k % len(options)]
            if value == "TREE_OR_MESH":
                value = "TREE.npz" if k % 2 == 0 else "MESH"
            argv.append(VALUES.get((previous, value), value))
        out.append((f"{' '.join(argv)}", argv))
    return out


CASES = [pytest.param(argv, id=name) for line in readme_command_lines() for name, argv in expand(line)]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("readme")
    v, f = shapes.ellipsoid(*AXES, subdivisions=3)
    save_mesh(folder / "mesh.ply", v, f)
    save_mesh(folder / "mesh_b.obj", *shapes.ellipsoid(*AXES, subdivisions=2))
    run = fiedler("build", folder / "mesh.ply", "--levels", TREE_LEVELS, "--seed", 0, "-o", folder / "tree.npz")
    assert run.returncode == 0, run.stderr
    return folder


# Every run is without a display, as on a headless server ("fiedler render needs no display"):
# scripts/test.sh runs the suite under Xvfb, so DISPLAY is taken out of the environment here.
NO_DISPLAY = ("DISPLAY", "WAYLAND_DISPLAY", "XAUTHORITY")


def fiedler(*args, cwd=None):
    env = dict(os.environ)
    for name in ("FIEDLER_DEBUG", "FIEDLER_WORKERS", *NO_DISPLAY):
        env.pop(name, None)
    return subprocess.run([str(SCRIPT), *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=300)


def test_the_installed_program_is_the_one_the_readme_names():
    assert SCRIPT.is_file() and os.access(SCRIPT, os.X_OK), f"{SCRIPT} is not installed (pip install -e .)"
    assert shutil.which("fiedler", path=str(SCRIPT.parent)) == str(SCRIPT)


def test_the_expansion_covers_the_forms_the_readme_shows():
    ids = {" ".join(argv) for line in readme_command_lines() for _, argv in expand(line)}
    for needle in ("wavelets TREE --signal positions", "decimate MESH --vertices 30", "--region half",
                   "--color details", "--color patches", "--by quadric", "adaptive MESH", "remesh MESH",
                   "compare MESH_A MESH_B", "--remesh relax"):
        assert any(needle in i for i in ids), (needle, sorted(ids))


def _euler(faces: np.ndarray, n_vertices: int) -> int:
    edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
                      axis=0)
    return n_vertices - len(edges) + len(faces)


def _heron_radius_ratio(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b, c = (np.linalg.norm(v[f[:, i]] - v[f[:, (i + 1) % 3]], axis=1) for i in range(3))
    s = (a + b + c) / 2
    area2 = s * (s - a) * (s - b) * (s - c)  # Heron: area squared
    return 16 * area2 / (a * b * c * (a + b + c))  # 2 r / R with r = A / s and R = abc / 4A


def _png_size(path: Path) -> tuple[int, int, int]:
    """Width, height and number of distinct colours, read with VTK's PNG reader."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    reader = vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    pixels = vtk_to_numpy(image.GetPointData().GetScalars())
    return w, h, len(np.unique(pixels.reshape(len(pixels), -1), axis=0))


@pytest.mark.parametrize("template", CASES)
def test_readme_command_runs_as_the_installed_program(inputs, tmp_path, template):
    files = {"MESH": inputs / "mesh.ply", "MESH_A": inputs / "mesh.ply", "MESH_B": inputs / "mesh_b.obj",
             "TREE": inputs / "tree.npz", "TREE.npz": inputs / "tree.npz"}
    outputs = {"TREE.npz": tmp_path / "out.npz", "OUT.ply": tmp_path / "out.ply", "OUT": tmp_path / "out.ply",
               "OUT.npz": tmp_path / "out.npz", "OUT.png": tmp_path / "out.png"}
    argv = []
    for i, token in enumerate(template):
        after_o = i > 0 and template[i - 1] == "-o"
        argv.append(str(outputs[token] if after_o else files.get(token, token)))
    command, source = template[0], files.get(template[1])
    output = outputs.get(template[template.index("-o") + 1]) if "-o" in template else None
    run = fiedler(*argv, cwd=tmp_path)
    assert run.returncode == 0, (argv, run.stderr)
    assert "Traceback" not in run.stderr and "error" not in run.stderr.lower(), run.stderr
    assert run.stdout.strip(), "every command says what it did"
    result = None
    if "--json" in template:
        assert run.stdout.count("\n") == 1, run.stdout
        result = json.loads(run.stdout)
    option = {template[i]: template[i + 1] for i in range(len(template) - 1) if template[i].startswith("--")}
    mesh_in = load_mesh(inputs / "mesh.ply")
    n_in = len(mesh_in.vertices)

    if command == "build":
        from fiedler.core.tree.treefile import load_tree

        tree = load_tree(output)
        assert tree.levels == int(option["--levels"]) and tree.seed == int(option.get("--seed", 0))
        assert tree.n_input_vertices == n_in and tree.labels_at(tree.levels).max() < 2 ** (tree.levels + 1)
        if result is not None:
            assert result["levels"] == tree.levels and result["input_mesh"]["V"] == n_in
    elif command == "info":
        if result is not None:
            assert result["levels"] == TREE_LEVELS and result["input_mesh"] == {"V": n_in, "F": len(mesh_in.faces)}
            # a closed surface splits at every level: 2^j patches at level j
            assert [row["patches"] for row in result["per_level"]] == [2 ** j for j in range(TREE_LEVELS + 1)]
        else:
            assert f"levels  {TREE_LEVELS} " in run.stdout and f"input   {n_in} vertices" in run.stdout
    elif command == "labels":
        level = int(option["--level"])
        labelled = load_mesh(output)
        patch = labelled.face_data["patch"]
        assert set(np.unique(patch).tolist()) == set(range(2 ** level, 2 ** (level + 1)))
        # the exact cut keeps the surface: same area as the input, closed (Euler 2)
        area = lambda m: 0.5 * np.linalg.norm(np.cross(m.vertices[m.faces[:, 1]] - m.vertices[m.faces[:, 0]],  # noqa: E731
                                                       m.vertices[m.faces[:, 2]] - m.vertices[m.faces[:, 0]]),
                                              axis=1).sum()
        assert area(labelled) == pytest.approx(area(mesh_in), rel=1e-9)
        assert _euler(labelled.faces, len(labelled.vertices)) == 2
        if "--csv" in option:  # one row per input triangle, each holding a patch of the level
            rows = (tmp_path / option["--csv"]).read_text().splitlines()
            assert rows[0] == "input_face,patch" and len(rows) == len(mesh_in.faces) + 1
            assert {int(r.split(",")[1]) for r in rows[1:]} == set(range(2 ** level, 2 ** (level + 1)))
    elif command in ("remesh", "decimate", "adaptive"):
        made = load_mesh(output)
        expected = 2 ** int(option["--level"]) if command == "remesh" else int(option["--vertices"])
        assert len(made.vertices) == expected  # one vertex per patch; decimation stops at N patches
        assert _euler(made.faces, len(made.vertices)) == 2 and len(made.faces) == 2 * expected - 4
        if result is not None:
            assert result["V"] == expected
            assert command == "adaptive" or result["manifold"] is True
    elif command == "quality":
        rr = _heron_radius_ratio(mesh_in.vertices, mesh_in.faces)
        if result is not None:
            assert (result["V"], result["F"], result["euler"]) == (n_in, len(mesh_in.faces), 2)
            assert result["rr_mean"] == pytest.approx(rr.mean(), rel=1e-9)
            assert result["rr_min"] == pytest.approx(rr.min(), rel=1e-9)
        else:
            assert f"{n_in} vertices, {len(mesh_in.faces)} triangles, Euler 2" in run.stdout
            assert f"radius ratio mean {rr.mean():.3f}, min {rr.min():.3f}" in run.stdout
    elif command == "wavelets":
        with np.load(output, allow_pickle=False) as data:
            assert str(data["signal"]) == option["--signal"] and int(data["depth"]) == TREE_LEVELS
            exists, split = data["exists"], data["split"]
            # a complete binary tree of TREE_LEVELS levels (closed surface: every node splits)
            assert exists.sum() == 2 ** (TREE_LEVELS + 1) - 1 and split.sum() == 2 ** TREE_LEVELS - 1
            assert np.all(np.isfinite(data["detail"][split])) and np.any(data["detail"][split] != 0)
            if "--level" in option:
                from fiedler.core.tree.treefile import load_tree

                refined = len(load_tree(inputs / "tree.npz").vertices)  # one value per refined vertex
                assert data["smoothed_vertices"].shape == (refined, 3) and int(data["level"]) == int(option["--level"])
                if option["--signal"] == "normals":
                    assert np.allclose(np.linalg.norm(data["smoothed_faces"], axis=1), 1.0)
    elif command == "noise":
        noisy = load_mesh(output)
        np.testing.assert_array_equal(noisy.faces, mesh_in.faces)
        moved = np.any(noisy.vertices != mesh_in.vertices, axis=1)
        if option.get("--region", "all") == "all":
            assert moved.all()
        else:  # the half on one side of the plane through the centre, across the longest axis (x)
            x = mesh_in.vertices[:, 0]
            assert np.array_equal(moved, x > 0) or np.array_equal(moved, x < 0), (moved.sum(), (x > 0).sum())
        assert f"{moved.sum()} of {n_in} vertices moved" in run.stdout
    elif command == "compare":
        levels = int(option["--levels"])
        if result is not None:
            assert [row["level"] for row in result["per_level"]] == list(range(1, levels + 1))
            for row in result["per_level"]:
                assert row["patches_a"] == row["patches_b"] == 2 ** row["level"]
                assert 0.0 <= row["direct"] <= 1.0
        else:
            table = [line for line in run.stdout.splitlines() if re.match(r"\| \d+ \|", line)]
            assert [int(line.split("|")[1]) for line in table] == list(range(1, levels + 1))
    elif command == "render":
        from fiedler.app.cmd_render import DEFAULT_SIZE

        # run without DISPLAY (see fiedler() above): the promise is a figure on a headless machine
        w, h, colours = _png_size(output)
        assert (w, h) == DEFAULT_SIZE
        if option["--color"] == "patches":  # at least one colour per patch of the level
            assert colours >= 2 ** int(option["--level"])
        assert colours > 8  # shaded, not a blank frame
    else:
        pytest.fail(f"the README documents 'fiedler {command}', which this test does not check yet")
    if output is not None:
        assert output.is_file()
        leftovers = [p.name for p in tmp_path.iterdir() if p != output and p.name != option.get("--csv")]
        assert leftovers == [], leftovers  # an atomic write leaves no temporary file behind
    assert source is None or source.is_file()
