"""A 3D view of one tree: a ``pyvistaqt.QtInteractor`` with a title, picking and camera links."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pyvistaqt import QtInteractor
from qtpy import QtCore, QtWidgets
from vtkmodules.vtkRenderingCore import vtkCamera, vtkCoordinate

from fiedler.core.errors import ExportError
from fiedler.core.formats.atomic import write_atomically
from fiedler.widgets.model.picking import Triangles, ray_triangles
from fiedler.widgets.model.scene import LevelScene
from fiedler.widgets.scene_renderer import SceneRenderer

#: MSAA samples of the 3D views: 0 by default, since with software OpenGL (Mesa llvmpipe)
#: 4x multisampling makes every redraw about four times slower.
MULTI_SAMPLES = int(os.environ.get("FIEDLER_MULTI_SAMPLES", "0"))
BACKGROUND = "#f4f4f2"
BACKGROUND_TOP = "#ffffff"


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of an (h, w, 3 or 4) uint8 image whose first row is the top one."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter

    image = np.ascontiguousarray(image[::-1])  # VTK images start at the bottom row
    height, width, channels = image.shape
    data = vtkImageData()
    data.SetDimensions(width, height, 1)
    array = numpy_to_vtk(image.reshape(-1, channels), deep=True)
    data.GetPointData().SetScalars(array)
    writer = vtkPNGWriter()
    writer.SetWriteToMemory(True)
    writer.SetInputData(data)
    writer.Write()
    return vtk_to_numpy(writer.GetResult()).tobytes()


def save_screenshot(plotter, path: str | os.PathLike) -> Path:
    """Render ``plotter`` and write a PNG through the one atomic writer
    (:func:`fiedler.core.formats.atomic.write_atomically`: same permissions as every export).

    Raises
    ------
    ExportError
        When the folder cannot be written.
    """
    path = Path(path)
    plotter.render()
    try:
        image = plotter.screenshot(None, return_img=True)
        data = png_bytes(np.asarray(image, dtype=np.uint8))
    except Exception as error:
        raise ExportError(path, f"cannot make the screenshot ({error})") from error
    write_atomically(path, lambda stream: stream.write(data))
    return path


class MeshView(QtWidgets.QWidget):
    """One tree drawn in an embedded VTK window.

    Signals
    -------
    facePicked(int)
        Index of the refined triangle under a click (not emitted for drags).
    """

    facePicked = QtCore.Signal(int)

    def __init__(self, title: str = "", parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(2)
        self.title = QtWidgets.QLabel(title)
        self.title.setStyleSheet("font-weight: 600; padding: 2px 4px;")
        # A long title must not make the view wider than the window allows (it is clipped).
        self.title.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)
        self.title.setMinimumWidth(40)
        layout.addWidget(self.title)
        # No auto-update timer: pyvistaqt's default re-renders every 200 ms, which with software
        # OpenGL (a frame of a deep level takes 0.1-0.15 s) keeps the GUI thread busy more than
        # half the time. The view renders when something changed (and VTK's interactor on drags).
        self.plotter = QtInteractor(self, multi_samples=MULTI_SAMPLES, auto_update=False)
        self.plotter.set_background(BACKGROUND, top=BACKGROUND_TOP)
        layout.addWidget(self.plotter.interactor, 1)
        self.renderer = SceneRenderer(self.plotter)
        # Orientation axes in the lower left corner (x red, y green, z blue).
        self.axes = self.plotter.add_axes(interactive=False, line_width=2, labels_off=False)
        self._triangle_cache = None
        self._press: tuple[int, int] | None = None
        self.plotter.iren.add_observer("LeftButtonPressEvent", self._on_press)
        # Before the interactor style's own handler (priority 0), which renders the view once as
        # the drag ends: a click's pick is drawn by that same frame instead of one more.
        # (on the style: pyvista's own release handling lives there, the interactor swallows releases)
        self.plotter.iren.style.AddObserver("LeftButtonReleaseEvent", self._on_release, 10.0)
        self._linked: list[MeshView] = []
        self._camera_observer = None  # (camera, observer id) while linked
        self._frames = 0  # frames drawn so far
        self._style_renders = False  # a release is being handled: the style draws the next frame
        self._drawn_observer = self.plotter.render_window.AddObserver("EndEvent", self._drawn)
        self._camera_drawn = 0  # the camera's modification time in the last frame drawn
        self._in_render = False
        self._rendering = False
        self._closed = False

    # ------------------------------------------------------------------ content
    def set_axes_visible(self, visible: bool) -> None:
        """Show or hide the orientation axes (View > Orientation axes)."""
        self.axes.SetVisibility(bool(visible))
        self.render()

    def axes_visible(self) -> bool:
        return bool(self.axes.GetVisibility())

    def set_title(self, text: str) -> None:
        self.title.setText(text)

    def set_scene(self, scene, level: int | None = None, reset_camera: bool = True) -> None:
        had_surface = self.renderer.surface is not None  # a scene, or the input mesh drawn while building
        had_scene = self.renderer.scene is not None
        reset = (reset_camera and had_scene) or not had_surface
        self.renderer.set_scene(scene, level=level, reset_camera=reset)
        if reset:
            self.plotter.camera.zoom(1.25)
        self.render()

    def show_mesh(self, vertices, faces, normals=None) -> None:
        """Draw the input mesh at once (plain, shaded) until its first tree level arrives
        (``normals``: its (nv, 3) point normals when a worker made them)."""
        self.renderer.show_mesh(vertices, faces, normals)
        self.plotter.camera.zoom(1.25)
        self.render()

    def clear(self) -> None:
        self.renderer.clear()
        self.render()

    def render(self) -> None:
        """Render now, if the view is on screen (a hidden view is drawn when it is shown; during a
        click's release the interactor style draws the next frame itself)."""
        if not self._closed and self.isVisible() and not self._style_renders:
            self._in_render = True
            try:
                self.plotter.render()
            finally:
                self._in_render = False

    # ------------------------------------------------------------------ picking
    # pyvista passes the observers the interactor *style*, which has no event position:
    # read it from the render window interactor itself (see the viewer platform facts).
    def _event_position(self) -> tuple[int, int]:
        x, y = self.plotter.iren.interactor.GetEventPosition()
        return int(x), int(y)

    def _on_press(self, _style, _event) -> None:
        self._press = self._event_position()

    def _on_release(self, _style, _event) -> None:
        if self._press is None:
            return
        x, y = self._event_position()
        x0, y0 = self._press
        self._press = None
        if abs(x - x0) + abs(y - y0) <= 3:
            frames = self._frames
            self._style_renders = True  # the style's handler, next, renders the pick's outline
            try:
                self.pick_at(x, y)
            finally:
                self._style_renders = False
            # ... and if it did not (another style), the view is drawn once the event is done
            QtCore.QTimer.singleShot(0, lambda: self._frames == frames and self.render())

    def pick_at(self, x: int, y: int) -> int:
        """Pick the refined triangle at display position (x, y); emits facePicked. Returns -1 on a miss.

        The ray through the pixel is intersected with every triangle of the surface at once
        (:func:`ray_triangles`, a few tens of ms on igea's 509K triangles, where VTK's cell picker
        took 0.6 s testing them one by one)."""
        actor = self.renderer.surface_actor
        surface = self.renderer.surface
        if actor is None or not actor.GetVisibility() or surface is None:
            return -1
        renderer = self.plotter.renderer
        ends = []
        for depth in (0.0, 1.0):
            renderer.SetDisplayPoint(float(x), float(y), depth)
            renderer.DisplayToWorld()
            point = np.asarray(renderer.GetWorldPoint(), dtype=np.float64)
            ends.append(point[:3] / point[3])
        cell = ray_triangles(self._triangles(surface), ends[0], ends[1] - ends[0])
        if cell >= 0:
            self.facePicked.emit(cell)
        return cell

    def _triangles(self, surface) -> Triangles:
        """The surface's triangles prepared for picks, kept while the surface's points are."""
        key = (id(surface), surface.n_cells, surface.GetPoints().GetMTime())
        if self._triangle_cache is None or self._triangle_cache[0] != key:
            scene = self.renderer.scene
            if type(scene) is LevelScene and surface.n_points == scene.vertices.shape[0]:
                triangles = scene.pick_triangles()  # made on the worker that made the scene
            else:
                triangles = Triangles(surface.points, surface.regular_faces)
            self._triangle_cache = (key, triangles)
        return self._triangle_cache[1]

    def display_position(self, point: np.ndarray) -> tuple[int, int]:
        """Display coordinates of a world point (for tests and tools)."""
        coordinate = vtkCoordinate()
        coordinate.SetCoordinateSystemToWorld()
        coordinate.SetValue(*map(float, point))
        x, y = coordinate.GetComputedDisplayValue(self.plotter.renderer)
        return int(x), int(y)

    # ------------------------------------------------------------------ cameras
    def link_camera(self, other: MeshView) -> None:
        """Share this view's camera with ``other``: moving either moves both.

        The shared camera is watched once; when it changes (a drag or a zoom in any of the
        views, a preset), every linked view that has not drawn it since is rendered once,
        when the event loop is next free: the view being dragged draws itself, the others
        follow."""
        other.plotter.renderer.camera = self.plotter.renderer.camera
        if other not in self._linked:
            self._linked.append(other)
        if self not in other._linked:
            other._linked.append(self)
        camera = self.plotter.renderer.camera
        for view in (self, other):
            view._watch_camera(camera)
        other.render()

    def _watch_camera(self, camera) -> None:
        if self._camera_observer is not None:
            self._camera_observer[0].RemoveObserver(self._camera_observer[1])
        self._camera_observer = (camera, camera.AddObserver("ModifiedEvent", self._camera_moved))

    def _drawn(self, *_args) -> None:
        """A frame was drawn: remember which state of the camera it shows."""
        self._frames += 1
        self._camera_drawn = self.plotter.renderer.GetActiveCamera().GetMTime()

    def camera_is_drawn(self) -> bool:
        """Whether the last frame of this view shows its camera as it is now."""
        return self._camera_drawn >= self.plotter.renderer.GetActiveCamera().GetMTime()

    def unlink_cameras(self) -> None:
        """Give every linked view a camera of its own again."""
        camera = self.plotter.renderer.camera
        for view in [self, *self._linked]:
            if view._camera_observer is not None:
                view._camera_observer[0].RemoveObserver(view._camera_observer[1])
                view._camera_observer = None
        for other in self._linked:
            if self in other._linked:
                other._linked.remove(self)
            if not other._closed:
                copy = vtkCamera()
                copy.DeepCopy(camera)
                other.plotter.renderer.SetActiveCamera(copy)
        self._linked = []

    def _camera_moved(self, *_args) -> None:
        # One camera change is several Modified events (position, focal point, up, clipping):
        # the linked views are rendered once, when the event loop is next free. A render's own
        # clipping-range update is not a move.
        if self._rendering or any(view._in_render for view in [self, *self._linked]):
            return
        self._rendering = True
        QtCore.QTimer.singleShot(0, self._render_linked)

    def _render_linked(self) -> None:
        self._rendering = False
        stale = [view for view in [self, *self._linked] if not view._closed and not view.camera_is_drawn()]
        for view in stale:
            view.render()

    # ------------------------------------------------------------------ output
    def screenshot(self, path: str | os.PathLike) -> Path:
        return save_screenshot(self.plotter, path)

    def close_view(self) -> None:
        """Close the VTK window (call before the widget goes away)."""
        if self._closed:
            return
        self.unlink_cameras()
        self._closed = True
        self.renderer.clear()
        self.plotter.close()
