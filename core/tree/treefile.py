"""Save and load Fiedler trees as versioned ``.npz`` files.

A tree file is a NumPy ``.npz`` archive (no pickles) holding the refined mesh, the
finest label of every triangle and the per-node arrays, plus a ``format`` marker
and a ``version`` number. Files are written atomically: a temporary file in the
same folder is renamed into place, so an interrupted save never leaves a
half-written tree behind.
"""

from __future__ import annotations

import os
import zipfile
from zlib import error as zlib_error
from pathlib import Path

import numpy as np

from fiedler.core.formats.atomic import write_atomically
from fiedler.core.errors import TreeFileError
from fiedler.core.tree.tree import FiedlerTree, level_of

FORMAT = "fiedler-tree"
VERSION = 1

_ARRAYS = {
    # name: (dtype kind, ndim)
    "vertices": ("f", 2),
    "faces": ("i", 2),
    "labels": ("i", 1),
    "input_faces": ("i", 2),
    "node_area": ("f", 1),
    "node_eigenvalue": ("f", 1),
    "node_nodal_length": ("f", 1),
    "node_split": ("b", 1),
    "node_split_kind": ("i", 1),
    "node_reason": ("i", 1),
    "level_seconds": ("f", 1),
}


def save_tree(path: str | os.PathLike, tree: FiedlerTree) -> Path:
    """Write ``tree`` to ``path`` (``.npz``), atomically.

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    ExportError
        The folder does not exist or cannot be written.
    """
    path = Path(path)
    arrays = {name: getattr(tree, name) for name in _ARRAYS}
    meta = {
        "format": np.array(FORMAT),
        "version": np.array(VERSION),
        "levels": np.array(tree.levels),
        "seed": np.array(tree.seed),
        "n_input_vertices": np.array(tree.n_input_vertices),
        "source": np.array(tree.source),
    }
    write_atomically(path, lambda stream: np.savez_compressed(stream, **meta, **arrays))
    return path


def load_tree(path: str | os.PathLike) -> FiedlerTree:
    """Read a tree written by :func:`save_tree`.

    Raises
    ------
    TreeFileError
        The file is missing, not an ``.npz`` archive, not a Fiedler tree, of a
        newer version, or its arrays are inconsistent.
    """
    path = Path(path)
    if not path.exists():
        raise TreeFileError(path, "no such file")
    if path.is_dir():
        raise TreeFileError(path, "is a folder, not a tree file")
    try:
        with open(path, "rb") as handle:
            if handle.read(4) != b"PK\x03\x04":
                raise TreeFileError(path, "not a Fiedler tree file (not an .npz archive)")
            handle.seek(0)
            with np.load(handle, allow_pickle=False) as data:
                content = {name: data[name] for name in data.files}
    except TreeFileError:
        raise
    except OSError as error:
        raise TreeFileError(path, f"cannot read the file: {error.strerror or _short(error)}") from None
    except (ValueError, zipfile.BadZipFile, EOFError, KeyError, zlib_error) as error:
        raise TreeFileError(path, f"not a Fiedler tree file or damaged ({_short(error)})") from None
    if "format" not in content or str(content["format"]) != FORMAT:
        raise TreeFileError(path, "not a Fiedler tree file (no 'fiedler-tree' marker)")
    version = int(content.get("version", -1))
    if version != VERSION:
        raise TreeFileError(path, f"tree file version {version} is not supported (this program reads version {VERSION})")
    missing = [name for name in (*_ARRAYS, "levels") if name not in content]
    if missing:
        raise TreeFileError(path, f"corrupt tree file: missing {', '.join(missing)}")
    for name, (kind, ndim) in _ARRAYS.items():
        array = content[name]
        if array.ndim != ndim or (array.size and array.dtype.kind not in (kind, "u" if kind == "i" else kind)):
            raise TreeFileError(path, f"corrupt tree file: '{name}' has the wrong shape or type")
    levels = int(content["levels"])
    _check_consistent(path, content, levels)
    return FiedlerTree(
        **{name: content[name] for name in _ARRAYS},
        levels=levels,
        seed=int(content.get("seed", 0)),
        source=str(content.get("source", "")),
        n_input_vertices=int(content.get("n_input_vertices", 0)),
    )


def _check_consistent(path: Path, c: dict, levels: int) -> None:
    """Shapes and index ranges that every valid tree satisfies."""
    nv = len(c["vertices"])
    nf = len(c["faces"])
    n_nodes = 1 << (levels + 1) if 0 <= levels < 40 else -1
    problems = []
    if c["vertices"].shape[1:] != (3,) or c["faces"].shape[1:] != (3,) or c["input_faces"].shape[1:] != (3,):
        problems.append("mesh arrays are not (n, 3)")
    elif nf and (c["faces"].min() < 0 or c["faces"].max() >= nv):
        problems.append("a triangle refers to a missing vertex")
    elif not np.isfinite(c["vertices"]).all():
        problems.append("non-finite vertex coordinates")
    if len(c["labels"]) != nf:
        problems.append("one label per triangle is needed")
    for name in ("node_area", "node_eigenvalue", "node_nodal_length", "node_split", "node_split_kind", "node_reason"):
        if len(c[name]) != n_nodes:
            problems.append(f"'{name}' does not match {levels} levels")
            break
    if not problems and nf:
        lab = c["labels"]
        if lab.min() < 1 or int(level_of(lab).max()) > levels:
            problems.append("labels outside the tree")
    if len(c["level_seconds"]) != levels:
        problems.append("'level_seconds' does not match the levels")
    if problems:
        raise TreeFileError(path, "corrupt tree file: " + "; ".join(problems))


def _short(error: BaseException) -> str:
    return str(error).splitlines()[0][:120] if str(error) else type(error).__name__
