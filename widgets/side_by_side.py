"""One PNG of two 3D views side by side (the comparison's picture export)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from qtpy import QtCore, QtGui

from fiedler.core.errors import ExportError
from fiedler.core.formats.atomic import write_atomically

#: Pixels of white between the two pictures.
GAP = 6


def side_by_side(images: list[np.ndarray], gap: int = GAP) -> np.ndarray:
    """(h, w, 3) uint8: the images (each (h_i, w_i, 3 or 4) uint8) left to right, top-aligned on white."""
    images = [np.asarray(im, dtype=np.uint8)[..., :3] for im in images]
    height = max(im.shape[0] for im in images)
    width = sum(im.shape[1] for im in images) + gap * (len(images) - 1)
    out = np.full((height, width, 3), 255, dtype=np.uint8)
    x = 0
    for im in images:
        out[: im.shape[0], x: x + im.shape[1]] = im
        x += im.shape[1] + gap
    return out


def png_data(image: np.ndarray, captions: list[tuple[int, str]] = ()) -> bytes:
    """PNG encoding (through QImage) of an (h, w, 3) uint8 image whose first row is the top one,
    with each ``(x, text)`` of ``captions`` written at the top left of x on a white box."""
    image = np.ascontiguousarray(image[..., :3], dtype=np.uint8)
    height, width, _ = image.shape
    qimage = QtGui.QImage(image.data, width, height, 3 * width, QtGui.QImage.Format.Format_RGB888).copy()
    if captions:
        painter = QtGui.QPainter(qimage)
        font = painter.font()
        font.setPixelSize(15)
        font.setBold(True)
        painter.setFont(font)
        metrics = QtGui.QFontMetrics(font)
        for x, text in captions:
            box = metrics.boundingRect(text).adjusted(-6, -4, 6, 4)
            box.moveTo(x + 6, 6)
            painter.fillRect(box, QtGui.QColor(255, 255, 255, 230))
            painter.setPen(QtGui.QColor(20, 20, 20))
            painter.drawText(box, int(QtCore.Qt.AlignmentFlag.AlignCenter), text)
        painter.end()
    buffer = QtCore.QBuffer()
    buffer.open(QtCore.QIODevice.OpenModeFlag.WriteOnly)
    if not qimage.save(buffer, "PNG"):
        raise ValueError("the PNG encoder failed")
    return bytes(buffer.data())


def save_side_by_side(plotters, path: str | os.PathLike, captions: list[str] | None = None) -> Path:
    """Render every plotter and write their pictures, left to right, as one PNG (atomically);
    ``captions`` (one per plotter, e.g. "A · bunny.ply · level 6") are written on each picture.

    Raises
    ------
    ExportError
        Not a ``.png`` name, the folder cannot be written, or a view cannot be captured.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ExportError(path, f"the side-by-side picture is a PNG, not {path.suffix or 'no extension'}")
    try:
        images = []
        for plotter in plotters:
            plotter.render()
            images.append(np.asarray(plotter.screenshot(None, return_img=True), dtype=np.uint8))
        placed = []
        x = 0
        for image, text in zip(images, captions or [], strict=False):
            placed.append((x, text))
            x += image.shape[1] + GAP
        if not captions:
            placed = []
        data = png_data(side_by_side(images), placed)
    except Exception as error:
        raise ExportError(path, f"cannot make the picture ({error})") from error
    write_atomically(path, lambda stream: stream.write(data))
    return path
