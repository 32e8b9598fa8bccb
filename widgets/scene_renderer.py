"""Draw a :class:`fiedler.widgets.model.scene.LevelScene` into any pyvista plotter.

The same class fills the window's ``QtInteractor`` and the off-screen ``Plotter`` of
``fiedler render``. It owns three actors made once per tree: the refined surface (one
``(nf, 3) uint8`` cell array of colours), the nodal lines, and the dual mesh; a level
or colour change writes new values into the existing arrays instead of adding meshes.
"""

from __future__ import annotations

import numpy as np
import pyvista as pv
from vtkmodules.vtkCommonCore import vtkLookupTable
from vtkmodules.vtkRenderingAnnotation import vtkScalarBarActor
from vtkmodules.vtkRenderingCore import vtkTextActor

from fiedler.widgets.model.colors import PLAIN, colormap_table, map_values, side_colors
from fiedler.widgets.model.scene import vertex_normals

DUAL_MODES = {
    "hidden": "The dual mesh of the current level is not drawn.",
    "wireframe": "The dual mesh (one vertex per patch, one triangle where three patches meet) "
                 "drawn as lines over the surface.",
    "alone": "Only the dual mesh of the current level: the uniform remeshing the tree gives at this scale.",
}
LINE_COLOR = (0.08, 0.08, 0.1)
NEW_LINE_COLOR = (1.0, 0.95, 0.2)
PICK_COLOR = (1.0, 1.0, 1.0)
#: Colour arrays kept per tree (each nf x 3 bytes: 0.7 MB for armadillo's level 12).
COLOR_CACHE = 32
DUAL_EDGE_COLOR = (0.1, 0.2, 0.45)


def _lines_array(edges: np.ndarray) -> np.ndarray:
    """VTK cell array ``[2, a, b, 2, c, d, ...]`` of (k, 2) int64 edges."""
    if edges.size == 0:
        return np.zeros(0, dtype=np.int64)
    out = np.empty((edges.shape[0], 3), dtype=np.int64)
    out[:, 0] = 2
    out[:, 1:] = edges
    return out.ravel()


def _line_mesh(vertices: np.ndarray) -> pv.PolyData:
    """A polydata holding only points (no vertex cells) that lines can be set on."""
    mesh = pv.PolyData()
    mesh.points = np.asarray(vertices, dtype=np.float64)
    mesh.lines = _lines_array(np.zeros((0, 2), np.int64))
    return mesh


def _surface(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None) -> pv.PolyData:
    """The drawn surface: points, triangles and smooth-shading point normals, wrapping the arrays.

    Parameters
    ----------
    vertices : (nv, 3) float
    faces : (nf, 3) int
    normals : (nv, 3) float32 or None
        Point normals not split at edges (the refined mesh must stay one piece); None computes
        them here, which for a large mesh takes tens of milliseconds (workers pass them).
    """
    faces = np.asarray(faces, dtype=np.int64)
    surface = pv.PolyData.from_regular_faces(np.asarray(vertices, np.float64), faces)
    if normals is None:
        normals = vertex_normals(surface.points, faces)
    surface.point_data["Normals"] = np.asarray(normals, dtype=np.float32)
    surface.point_data.active_normals_name = "Normals"
    return surface


def _lookup_table(name: str, lo: float, hi: float) -> vtkLookupTable:
    table = colormap_table(name)
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(table.shape[0])
    for i, (r, g, b) in enumerate(table.astype(float) / 255.0):
        lut.SetTableValue(i, r, g, b, 1.0)
    lut.SetRange(lo, hi if hi > lo else lo + 1.0)
    lut.Build()
    return lut


#: Pixels the colour bar keeps free from its left side to the view's right edge (title included).
BAR_ROOM = 130


class SceneRenderer:
    """The actors of one tree in one plotter, updated in place.

    Parameters
    ----------
    plotter : pyvista.Plotter
        A ``pyvistaqt.QtInteractor`` or an off-screen ``pyvista.Plotter``.
    """

    def __init__(self, plotter: pv.Plotter) -> None:
        self.plotter = plotter
        self.scene = None
        self.level = 0
        self.mode = "patches"
        self.show_lines = True
        self.highlight_newest = False
        self.dual_mode = "hidden"
        self.shading = "smooth"
        self.show_wireframe = False
        self.wireframe_actor = None
        self.dual = None
        self.surface: pv.PolyData | None = None
        self.surface_actor = None
        self.lines: pv.PolyData | None = None
        self.lines_actor = None
        self.new_lines: pv.PolyData | None = None
        self.new_lines_actor = None
        self.picked_face: int | None = None
        self.picked_lines: pv.PolyData | None = None
        self.picked_actor = None
        self.dual_actor = None
        self.note = ""
        #: What the quality colouring says while this level has no dual mesh yet (or none can be made).
        self.dual_wait_note = ""
        self._surface_bar = None
        self._bar_key = None
        self._dual_mesh: pv.PolyData | None = None
        self._n_edges = (0, 0)
        #: Per-triangle colours already computed for this tree: (mode, level, fiedler ready) -> ...
        self._color_cache: dict = {}
        self._rgb = None
        self._bar = vtkScalarBarActor()
        self._bar.SetNumberOfLabels(5)
        self._bar.SetVerticalTitleSeparation(14)
        self._bar.SetLabelFormat("%.2g")
        self._bar.UnconstrainedFontSizeOn()
        self._bar.SetMaximumWidthInPixels(90)
        self._bar.SetMaximumHeightInPixels(320)
        self._bar.SetPosition(0.86, 0.06)
        self._bar.SetWidth(0.12)
        self._bar.SetHeight(0.42)
        for prop in (self._bar.GetTitleTextProperty(), self._bar.GetLabelTextProperty()):
            prop.SetColor(0.1, 0.1, 0.1)
            prop.SetShadow(False)
            prop.SetItalic(False)
            prop.SetFontSize(12)
        self._bar.VisibilityOff()
        # In a narrow view the bar moves left so that its title is not cut off by the right edge.
        self.plotter.render_window.AddObserver("WindowResizeEvent", lambda *_: self._place_bar())
        self._place_bar()
        self.plotter.add_actor(self._bar, reset_camera=False, name="scalar-bar", pickable=False, render=False)
        # A line of text where the scalar bar would say nothing useful (no detail at the deepest level).
        self._note = vtkTextActor()
        self._note.GetTextProperty().SetFontSize(14)
        self._note.GetTextProperty().SetColor(0.15, 0.15, 0.15)
        self._note.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        self._note.SetPosition(0.02, 0.03)
        self._note.VisibilityOff()
        self.plotter.add_actor(self._note, reset_camera=False, name="note", pickable=False, render=False)

    def _place_bar(self) -> None:
        """Keep BAR_ROOM pixels between the bar's left side and the view's right edge (its title
        is centred on the bar and wider than it)."""
        width = max(int(self.plotter.render_window.GetSize()[0]), 1)
        self._bar.SetPosition(min(0.86, max(0.5, 1.0 - BAR_ROOM / width)), 0.06)

    # ------------------------------------------------------------------ set up
    def clear(self) -> None:
        """Remove every actor of the current tree."""
        for name in ("surface", "nodal", "nodal-new", "picked", "dual", "input-wireframe"):
            self.plotter.remove_actor(name, render=False)
        self.scene = None
        self.dual = None
        self.picked_face = None
        self._color_cache = {}
        self.surface = self.lines = self.new_lines = self.picked_lines = None
        self.surface_actor = self.lines_actor = self.new_lines_actor = self.picked_actor = self.dual_actor = None
        self.wireframe_actor = None
        self._dual_mesh = None
        self._rgb = None
        self._surface_bar = None
        # pyvista keeps the last mesh and mapper it added ("for legacy behavior"): without this
        # a cleared view would hold on to the old tree's dual or lines (and their arrays).
        for attr in ("mesh", "mapper"):
            if getattr(self.plotter, attr, None) is not None:
                setattr(self.plotter, attr, None)
        self._bar.VisibilityOff()
        self.note = ""
        self._note.VisibilityOff()

    def set_scene(self, scene, level: int | None = None, reset_camera: bool = True) -> None:
        """Draw a new tree (GUI thread only).

        When a tree is already drawn (the next level of a build, a comparison's colours), its
        actors are kept and given the new tree's meshes; otherwise they are made.
        """
        keep_camera = (not reset_camera or self.scene is None) and self.surface is not None
        if self.scene is not None and self.surface_actor is not None and self.lines_actor is not None:
            self._swap_scene(scene, level)
        else:
            self._make_scene(scene, level)
        self.update()
        if self.show_wireframe:
            self.set_wireframe_visible(True)
        if reset_camera and not keep_camera:
            self.default_camera()

    def _new_surface(self, scene) -> pv.PolyData:
        surface = _surface(scene.vertices, scene.faces, getattr(scene, "point_normals", None))
        surface.cell_data["rgb"] = np.zeros((scene.faces.shape[0], 3), dtype=np.uint8)
        surface.cell_data.active_scalars_name = "rgb"
        self.surface = surface
        self._rgb = surface.GetCellData().GetArray("rgb")
        return surface

    def _swap_scene(self, scene, level: int | None) -> None:
        """Another tree in the actors already made: new meshes under the same actors (adding
        four actors through pyvista costs 15-20 ms of the GUI thread at every new level)."""
        for name in ("dual", "input-wireframe"):
            self.plotter.remove_actor(name, render=False)
        self.dual = self._dual_mesh = self.dual_actor = self.wireframe_actor = None
        self.picked_face = None
        self._color_cache = {}
        self._surface_bar = None
        same_mesh = scene.vertices is self.scene.vertices and scene.faces is self.scene.faces
        self.scene = scene
        self.level = scene.clamp(self.level if level is None else level)
        if same_mesh:  # the same refined mesh in other colours (a comparison's): nothing to upload again
            return
        self.surface_actor.mapper.dataset = self._new_surface(scene)  # pyvista's setter: its pipeline too
        for attr, actor in (("lines", self.lines_actor), ("new_lines", self.new_lines_actor),
                            ("picked_lines", self.picked_actor)):
            mesh = _line_mesh(scene.vertices)
            setattr(self, attr, mesh)
            actor.mapper.dataset = mesh
        for attr in ("mesh", "mapper"):  # pyvista's "last mesh added" must not keep an old tree
            if getattr(self.plotter, attr, None) is not None:
                setattr(self.plotter, attr, None)

    def _make_scene(self, scene, level: int | None) -> None:
        self.clear()
        self.scene = scene
        if level is not None:
            self.level = scene.clamp(level)
        else:
            self.level = scene.clamp(self.level)
        surface = self._new_surface(scene)
        self.surface_actor = self.plotter.add_mesh(
            surface, scalars="rgb", rgb=True, name="surface", show_scalar_bar=False,
            reset_camera=False, render=False, pickable=True,
        )
        self._apply_shading()
        mapper = self.surface_actor.GetMapper()
        # Push the surface back a little so lines drawn on it stay visible.
        mapper.SetResolveCoincidentTopologyToPolygonOffset()
        mapper.SetRelativeCoincidentTopologyPolygonOffsetParameters(1.5, 1.5)
        self.lines = _line_mesh(scene.vertices)
        self.lines_actor = self.plotter.add_mesh(
            self.lines, color=LINE_COLOR, line_width=2, name="nodal", reset_camera=False,
            render=False, pickable=False, lighting=False,
        )
        self.new_lines = _line_mesh(scene.vertices)
        self.new_lines_actor = self.plotter.add_mesh(
            self.new_lines, color=NEW_LINE_COLOR, line_width=5, name="nodal-new", reset_camera=False,
            render=False, pickable=False, lighting=False,
        )
        self.picked_lines = _line_mesh(scene.vertices)
        self.picked_actor = self.plotter.add_mesh(
            self.picked_lines, color=PICK_COLOR, line_width=4, name="picked", reset_camera=False,
            render=False, pickable=False, lighting=False,
        )

    def show_mesh(self, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None = None) -> None:
        """The input mesh alone, plain and smooth-shaded, while its tree is still being built
        (replaced by :meth:`set_scene`, which keeps this camera).

        Parameters
        ----------
        vertices : (nv, 3) float
        faces : (nf, 3) int
        normals : (nv, 3) float32, optional
            Smooth-shading normals (:func:`fiedler.widgets.model.scene.vertex_normals`), made on
            a worker; computed here when not given.
        """
        self.clear()
        surface = _surface(vertices, faces, normals)
        self.surface = surface
        self.surface_actor = self.plotter.add_mesh(surface, color=tuple(c / 255.0 for c in PLAIN), name="surface",
                                                   reset_camera=False, render=False, pickable=False)
        self._apply_shading()
        self.default_camera()

    def default_camera(self) -> None:
        """Look from the front, a little from the right and above, with +y up (the usual up
        axis of scanned models)."""
        if self.surface is None:
            return
        center = np.asarray(self.surface.center, dtype=np.float64)
        direction = np.array([0.45, 0.35, 1.0])
        # Plain VTK calls (what pyvista's reset_camera does, without its render).
        renderer = self.plotter.renderer
        camera = renderer.GetActiveCamera()
        camera.SetFocalPoint(*center)
        camera.SetPosition(*(center + direction))
        camera.SetViewUp(0.0, 1.0, 0.0)
        renderer.ResetCamera()
        renderer.ResetCameraClippingRange()
        renderer.camera_set = True  # else pyvista's first `plotter.camera` puts its own default view back

    # ------------------------------------------------------------------ state
    #: The viewer-model fields a renderer draws, and the setter each one calls.
    FOLLOWS = {"color_mode": "set_mode", "show_lines": "set_lines_visible", "dual_mode": "set_dual_mode",
               "shading": "set_shading", "show_wireframe": "set_wireframe_visible",
               "playing": "set_highlight_newest"}

    def follow(self, model) -> None:
        """Draw what ``model`` (a :class:`~fiedler.widgets.model.viewer.ViewerModel`) says: its
        colour mode, nodal lines, dual mode, shading, input wireframe and teaching highlight,
        taken now and on every change of them (in place, no render: the caller renders). The
        level stays the caller's, which clamps it to the levels built and follows a build."""
        for field, setter in self.FOLLOWS.items():
            method = getattr(self, setter)
            method(getattr(model, field))
            getattr(model.events, field).connect(method)

    def set_level(self, level: int) -> None:
        """Show another level: new colours and lines written in place."""
        if self.scene is None:
            return
        self.level = self.scene.clamp(level)
        self.update()

    def set_shading(self, shading: str) -> None:
        """"smooth" (interpolated point normals, the default) or "flat" (one normal per triangle)."""
        self.shading = shading
        self._apply_shading()

    def _apply_shading(self) -> None:
        if self.surface_actor is None:
            return
        prop = self.surface_actor.GetProperty()
        if self.shading == "flat":
            prop.SetInterpolationToFlat()
        else:
            prop.SetInterpolationToGouraud()

    def set_wireframe_visible(self, visible: bool) -> None:
        """The input mesh's edges over the surface (made on first use)."""
        self.show_wireframe = bool(visible)
        if self.scene is None:
            return
        if self.show_wireframe and self.wireframe_actor is None:
            tree = self.scene.tree
            faces = np.asarray(tree.input_faces, dtype=np.int64)
            edges = np.unique(np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1),
                              axis=0)
            mesh = _line_mesh(np.asarray(tree.input_vertices, dtype=np.float64))
            mesh.lines = _lines_array(edges)
            self.wireframe_actor = self.plotter.add_mesh(
                mesh, color=(0.25, 0.25, 0.3), line_width=1, name="input-wireframe", reset_camera=False,
                render=False, pickable=False, lighting=False, opacity=0.6,
            )
        if self.wireframe_actor is not None:
            self.wireframe_actor.SetVisibility(self.show_wireframe and self.surface_actor.GetVisibility())

    def view_from(self, preset: str) -> None:
        """Camera presets: "front" (along -z, +y up), "side" (along -x), "top" (along -y, +z away)."""
        if self.surface is None:
            return
        direction, up = {"front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), "side": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
                         "top": ((0.0, 1.0, 0.0), (0.0, 0.0, -1.0))}[preset]
        center = np.asarray(self.surface.center, dtype=np.float64)
        renderer = self.plotter.renderer
        camera = renderer.GetActiveCamera()
        camera.SetFocalPoint(*center)
        camera.SetPosition(*(center + np.asarray(direction)))
        camera.SetViewUp(*up)
        renderer.ResetCamera()
        renderer.ResetCameraClippingRange()
        renderer.camera_set = True

    def set_mode(self, mode: str) -> None:
        """Another colour mode: only the surface colours (and the bar) are rewritten."""
        self.mode = mode
        self.update(lines=False, outline=False)

    def set_lines_visible(self, visible: bool) -> None:
        """Nodal lines on or off: a visibility flag, no geometry rebuilt."""
        self.show_lines = bool(visible)
        self.update(colors=False, lines=False, outline=False)

    def set_highlight_newest(self, highlight: bool) -> None:
        """Teaching mode: the newest cuts drawn in yellow (the line geometry changes)."""
        self.highlight_newest = bool(highlight)
        self.update(colors=False, outline=False)

    def set_picked_face(self, face: int | None) -> None:
        """Outline the patch that holds refined triangle ``face`` (at every level shown); None clears."""
        self.picked_face = None if face is None or face < 0 else int(face)
        self.update(colors=False, lines=False)

    def set_dual_mode(self, mode: str) -> None:
        """Hidden / wireframe / alone: visibility and the dual's look only."""
        self.dual_mode = mode
        self.update(colors=False, lines=False, outline=False)

    def set_dual(self, dual) -> None:
        """Install a :class:`fiedler.widgets.model.scene.DualResult` (new actor: it changes with the level)."""
        self.plotter.remove_actor("dual", render=False)
        self.dual_actor = None
        self._dual_mesh = None
        self.dual = dual
        if dual is None or dual.faces.shape[0] == 0 or self.scene is None:
            self.update(colors=False, lines=False, outline=False)
            return
        mesh = pv.PolyData.from_regular_faces(dual.vertices, dual.faces)
        mesh.cell_data["quality_rgb"] = map_values(dual.quality, 0.0, 1.0, "quality")
        mesh.point_data["patch_rgb"] = self.scene.colors[np.clip(dual.patch_ids, 0, self.scene.colors.shape[0] - 1)]
        self._dual_mesh = mesh
        self.dual_actor = self.plotter.add_mesh(
            mesh, scalars="patch_rgb", rgb=True, name="dual", show_scalar_bar=False,
            reset_camera=False, render=False, pickable=False, show_edges=True,
            edge_color=DUAL_EDGE_COLOR, line_width=1,
        )
        self.update(colors=False, lines=False, outline=False)

    @property
    def effective_dual_mode(self) -> str:
        """The quality colouring always shows the dual mesh alone."""
        return "alone" if self.mode == "quality" else self.dual_mode

    def dual_is_current(self) -> bool:
        return self.dual is not None and self.dual.level == self.level

    # ------------------------------------------------------------------ drawing
    def render(self) -> None:
        """Render now (a screenshot alone does not re-render changed arrays)."""
        self.plotter.render()

    def update(self, colors: bool = True, lines: bool = True, outline: bool = True) -> None:
        """Write the current state into the actors (no render).

        Each part can be skipped when its inputs did not change: ``colors`` (the surface's
        per-triangle colours, for a new level or colour mode), ``lines`` (the nodal-line
        geometry of the level), ``outline`` (the picked patch). Visibility, the dual mesh's
        look and the scalar bar are always set (they are cheap).
        """
        if self.scene is None or self.surface is None:
            return
        if colors:
            self._update_colors()
        if lines:
            self._update_lines()
        if outline:
            self._update_outline()
        self._update_visibility()

    def _update_colors(self) -> None:
        scene, level, mode = self.scene, self.level, self.mode
        key = (mode, level, mode == "fiedler" and scene.fiedler_values(level) is not None)
        cached = self._color_cache.get(key)
        if cached is None:
            cached = self._colors(scene, level, mode)
            self._color_cache[key] = cached
            while len(self._color_cache) > COLOR_CACHE:
                self._color_cache.pop(next(iter(self._color_cache)))
        rgb, bar, note = cached
        array = self.surface.cell_data["rgb"]
        if rgb is None:
            array[:] = PLAIN
        else:
            array[:] = rgb
        self._rgb.Modified()
        self._surface_bar = bar
        self.note = note
        self._note.SetInput(note)

    @staticmethod
    def _colors(scene, level: int, mode: str):
        """(rgb or None for plain, scalar bar or None, note) of one level in one colour mode."""
        bar = None
        note = ""
        if mode == "patches":
            rgb = scene.patch_rgb(level)
        elif mode == "details":
            values = scene.detail_values(level)
            if np.isfinite(values).any():
                lo, hi = scene.detail_range(level)
                rgb = map_values(values, lo, hi, "details")
                bar = ("normal detail", "details", lo, hi)
            else:
                rgb = None
                note = (f"Level {level} is the deepest: its patches are not split, so they have no\n"
                        "detail coefficient (grey). Go up a level to see the detail magnitudes.")
        elif mode == "fiedler" and level >= scene.max_level:
            rgb = None
            deepest = "the deepest" if getattr(scene, "final", True) else "the deepest built so far"
            note = (f"Level {level} is {deepest}: its patches are not split (yet), so there is no\n"
                    "next cut and no Fiedler vector to show (grey). Go up a level to see it.")
        elif mode == "fiedler":
            values = scene.fiedler_values(level)
            if values is None:  # until the worker's vector arrives: the sign sides of the next split
                rgb = side_colors(scene.split_sides(level))
            else:
                rgb = map_values(0.5 * (values + 1.0), 0.0, 1.0, "fiedler")
                bar = ("Fiedler vector", "fiedler", -1.0, 1.0)
        else:
            rgb = None
        return rgb, bar, note

    def _update_lines(self) -> None:
        scene, level = self.scene, self.level
        if self.highlight_newest:
            edges = scene.nodal_edges(level - 1) if level > 0 else np.zeros((0, 2), np.int64)
            newest = scene.newest_edges(level)
        else:
            edges = scene.nodal_edges(level)
            newest = np.zeros((0, 2), np.int64)
        # The geometry of the level's lines; showing or hiding them only flips visibility.
        self.lines.lines = _lines_array(edges)
        self.new_lines.lines = _lines_array(newest)
        self._n_edges = (int(edges.shape[0]), int(newest.shape[0]))

    def _update_outline(self) -> None:
        scene = self.scene
        outline = np.zeros((0, 2), np.int64)
        if self.picked_face is not None and self.picked_face < scene.faces.shape[0]:
            outline = scene.patch_outline(self.level, self.picked_face)
        self.picked_lines.lines = _lines_array(outline)
        self.picked_actor.SetVisibility(outline.size > 0)

    def _update_visibility(self) -> None:
        mode = self.mode
        bar = self._surface_bar
        dual_mode = self.effective_dual_mode
        current = self.dual_is_current() and self.dual_actor is not None
        self.surface_actor.SetVisibility(not (dual_mode == "alone" and current))
        # Dual vertices sit at patch centroids, under a convex surface: see through it.
        see_through = dual_mode == "wireframe" and current
        self.surface_actor.GetProperty().SetOpacity(0.45 if see_through else 1.0)
        show_lines = self.show_lines and not (dual_mode == "alone" and current)
        n_edges, n_newest = getattr(self, "_n_edges", (0, 0))
        self.lines_actor.SetVisibility(show_lines and n_edges > 0)
        self.new_lines_actor.SetVisibility(show_lines and n_newest > 0)
        if self.dual_actor is not None:
            visible = current and dual_mode != "hidden"
            self.dual_actor.SetVisibility(visible)
            prop = self.dual_actor.GetProperty()
            mapper = self.dual_actor.GetMapper()
            if mode == "quality":
                mapper.SetScalarModeToUseCellFieldData()
                mapper.SelectColorArray("quality_rgb")
                mapper.ScalarVisibilityOn()
                bar = ("radius ratio", "quality", 0.0, 1.0)
            else:
                mapper.SetScalarModeToUsePointFieldData()
                mapper.SelectColorArray("patch_rgb")
                mapper.SetScalarVisibility(dual_mode == "alone")
            if dual_mode == "wireframe" and mode != "quality":
                prop.SetRepresentationToWireframe()
                prop.SetColor(*DUAL_EDGE_COLOR)
                prop.SetLineWidth(1.5)
                prop.LightingOff()
            else:
                prop.SetRepresentationToSurface()
                prop.EdgeVisibilityOn()
                prop.SetLineWidth(1.0)
                prop.LightingOn()
        note = self.note
        if mode == "quality" and not current:
            note = self.dual_wait_note or f"Computing the dual mesh of level {self.level}…"
        elif mode == "quality" and self.dual is not None and getattr(self.dual, "raw", False):
            note = "Raw dual mesh: improving it…"
        self._note.SetInput(note)
        self._note.SetVisibility(bool(note) and (self.surface_actor.GetVisibility() or mode == "quality"))
        if bar is None:
            self._bar.VisibilityOff()
        else:
            if bar != self._bar_key:  # a new lookup table only when the range changes
                title, name, lo, hi = bar
                self._bar.SetLookupTable(_lookup_table(name, lo, hi))
                self._bar.SetTitle(title)
                self._bar_key = bar
            self._bar.VisibilityOn()
