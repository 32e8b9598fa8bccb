"""A screenshot that fails half way keeps the picture already there and leaves no temporary file."""

from __future__ import annotations

import errno

import pytest

from fiedler.core.errors import ExportError
from fiedler.core.formats import atomic


def _disk_full(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.parametrize("attribute", ["replace", "fsync"])
def test_failed_screenshot_keeps_the_old_picture(qtbot, built, tmp_path, monkeypatch, attribute):
    folder = tmp_path / "shots"
    folder.mkdir()
    path = folder / "shot.png"
    path.write_bytes(b"an earlier picture")
    view = built.sides["original"].view
    monkeypatch.setattr(atomic.os, attribute, _disk_full)
    with pytest.raises(ExportError) as caught:
        view.screenshot(path)
    assert "No space left" in str(caught.value) and "shot.png" in str(caught.value)
    assert path.read_bytes() == b"an earlier picture"
    assert [p.name for p in folder.iterdir()] == ["shot.png"]
    monkeypatch.undo()
    view.screenshot(path)
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert [p.name for p in folder.iterdir()] == ["shot.png"]
