"""Every file the tool writes is written atomically: a failure leaves the old file and no temporary.

``save_mesh`` has its own test in test_mesh_io.py; these cover the other writers: tree files,
the wavelet and label exports of the viewer, and (in tests/gui/test_atomic_screenshot.py) PNG
screenshots. Each failure is injected where a full disk or a dying rename would strike: in
the middle of writing the bytes, and at the final rename.
"""

from __future__ import annotations

import errno

import numpy as np
import pytest

from fiedler.app import export
from fiedler.core.errors import ExportError
from fiedler.core.formats import atomic
from fiedler.core.mesh.shapes import icosphere
from fiedler.core.tree.builder import build_tree
from fiedler.core.tree.treefile import load_tree, save_tree
from fiedler.widgets.model.scene import LevelScene


@pytest.fixture(scope="module")
def tree():
    v, f = icosphere(2)
    return build_tree(v, f, levels=3, seed=0)


def _disk_full(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


FAILURES = {
    "rename": ("replace", _disk_full),
    "sync": ("fsync", _disk_full),
}


def _writers(tree):
    scene = LevelScene(tree)
    return {
        "tree file": ("t.npz", lambda p: save_tree(p, tree)),
        "wavelets npz": ("w.npz", lambda p: export.export_wavelets(p, scene)),
        "wavelets csv": ("w.csv", lambda p: export.export_wavelets(p, scene)),
        "patch labels": ("l.ply", lambda p: export.export_labels(p, scene, 2)),
        "tree from the viewer": ("v.npz", lambda p: export.export_tree(p, scene)),
    }


@pytest.mark.parametrize("failure", sorted(FAILURES))
@pytest.mark.parametrize("what", ["tree file", "wavelets npz", "wavelets csv", "patch labels",
                                  "tree from the viewer"])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tree, tmp_path, monkeypatch, what, failure):
    name, write = _writers(tree)[what]
    path = tmp_path / name
    path.write_bytes(b"the user's own file")
    attribute, broken = FAILURES[failure]
    monkeypatch.setattr(atomic.os, attribute, broken)
    with pytest.raises(ExportError) as caught:
        write(path)
    assert "No space left" in str(caught.value) and name in str(caught.value)
    assert path.read_bytes() == b"the user's own file"
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_a_tree_file_written_after_a_failure_is_whole(tree, tmp_path, monkeypatch):
    path = tmp_path / "t.npz"
    with monkeypatch.context() as patch:
        patch.setattr(atomic.os, "replace", _disk_full)
        with pytest.raises(ExportError):
            save_tree(path, tree)
    assert not path.exists()
    save_tree(path, tree)
    again = load_tree(path)
    assert np.array_equal(again.labels, tree.labels)
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]
