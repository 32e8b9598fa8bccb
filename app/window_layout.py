"""The main window's layout: its views, Controls and Statistics panels, menus and status line.

Widgets only: what they show and edit is bound to the viewer model by
:class:`fiedler.app.main_window.MainWindow`, which calls :func:`build_ui` once.
"""

from __future__ import annotations

from qtpy import QtCore, QtGui, QtWidgets

from fiedler.widgets.histogram import Histogram
from fiedler.widgets.level_slider import LevelSlider
from fiedler.widgets.mesh_view import MeshView
from fiedler.widgets.model.scene import COLOR_LABELS, COLOR_MODES
from fiedler.widgets.model.viewer import DUAL_MODES
from fiedler.widgets.progress import BuildProgress
from fiedler.widgets.stats_panel import PatchInfo, StatsPanel

APP_NAME = "Fiedler Tree Studio"
PAPER_CITATION = ("M. Berger, L. G. Nonato, V. Pascucci, C. T. Silva: <i>Fiedler Trees for Multiscale Surface "
                  "Analysis</i>. Computers &amp; Graphics 34(3), 2010 (Shape Modeling International 2010).")
MESH_FILTER = "Meshes (*.obj *.off *.ply *.stl);;All files (*)"
TREE_FILTER = "Fiedler trees (*.npz)"
DEFAULT_LEVELS = 8
#: Below this window width both panels share one column (as tabs), so the 3D view keeps most of it.
COMPACT_WIDTH = 1200
PLAY_INTERVAL_MS = 900
#: While a tree builds, the view follows the newest level up to this one (a readable picture).
FOLLOW_LEVELS = 6
#: The deepest tree the viewer builds: beyond it the patches are a few triangles each and the
#: scene of a large mesh no longer fits in memory (``fiedler build`` goes further).
MAX_VIEWER_LEVELS = 16
#: What the Levels box accepts (the core's limit), so that asking for more gets an answer.
MAX_LEVELS_ACCEPTED = 20
#: Side panels are never narrower than this, and take at most PANEL_SHARE of the window each.
PANEL_MIN_WIDTH = 230
PANEL_MAX_WIDTH = 380
PANEL_SHARE = 0.24


def build_ui(window) -> None:
    """Build the window's views, panels, menus and status line (no state: the window binds them)."""
    window.resize(1400, 860)
    window.view_a = MeshView("Original")
    window.view_b = MeshView("Noisy copy")
    window.view_b.hide()
    window.view_a.setToolTip("Drag to rotate, scroll to zoom, click a patch to see its numbers.")
    window.splitter = QtWidgets.QSplitter(QtCore.Qt.Orientation.Horizontal)
    window.splitter.addWidget(window.view_a)
    window.splitter.addWidget(window.view_b)
    window.setCentralWidget(window.splitter)
    window.view_a.facePicked.connect(lambda face: window._face_picked("original", face))
    window.view_b.facePicked.connect(lambda face: window._face_picked("noisy", face))

    build_controls(window)
    build_stats(window)
    build_menus(window)
    window.statusBar().showMessage("Open a mesh (File > Open, or drop a file here).")
    # "Improving the dual mesh…" and its bar, at the right of the status line while it runs.
    window.dual_status = QtWidgets.QLabel()
    window.dual_bar = QtWidgets.QProgressBar()
    window.dual_bar.setMaximumWidth(160)
    window.dual_bar.setMaximumHeight(14)
    window.dual_bar.setTextVisible(False)
    for widget in (window.dual_status, window.dual_bar):
        widget.hide()
        window.statusBar().addPermanentWidget(widget)

def group(title: str, tip: str) -> tuple[QtWidgets.QGroupBox, QtWidgets.QFormLayout]:
    box = QtWidgets.QGroupBox(title)
    box.setToolTip(tip)
    form = QtWidgets.QFormLayout(box)
    form.setFieldGrowthPolicy(QtWidgets.QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
    return box, form

def build_controls(window) -> None:
    panel = QtWidgets.QWidget()
    column = QtWidgets.QVBoxLayout(panel)

    # --- build
    box, form = group("Tree", "The Fiedler tree cuts the surface in two along the zero set of its "
                                    "Fiedler vector, then cuts each half again, level after level.")
    window.levels_spin = QtWidgets.QSpinBox()
    window.levels_spin.setRange(1, MAX_LEVELS_ACCEPTED)
    window.levels_spin.setValue(window.model.levels)
    window.levels_spin.setToolTip("How many times every patch is cut in two (level j has up to 2^j patches); "
                                f"the viewer builds at most {MAX_VIEWER_LEVELS}.")
    window.levels_note = QtWidgets.QLabel()
    window.levels_note.setWordWrap(True)
    window.levels_note.setStyleSheet("color: #a33;")
    window.levels_note.hide()
    window.build_button = QtWidgets.QPushButton("Build tree")
    window.build_button.setToolTip("Build the tree of the loaded mesh with this many levels (in the background).")
    window.build_button.clicked.connect(lambda: window.start_build("original"))
    row = QtWidgets.QHBoxLayout()
    row.addWidget(window.levels_spin)
    row.addWidget(window.build_button, 1)
    form.addRow("Levels", row)
    form.addRow(window.levels_note)
    window.progress = BuildProgress()
    window.progress.cancelRequested.connect(window.cancel_builds)
    form.addRow(window.progress)
    column.addWidget(box)

    # --- explore
    box, form = group("View", "What the 3D view shows.")
    window.slider = LevelSlider()
    form.addRow(window.slider)
    window.play_button = QtWidgets.QPushButton("▶ Play")
    window.play_button.setCheckable(True)
    window.play_button.setToolTip("Teaching mode: step through the levels one by one; the newest cuts "
                                "are drawn in yellow.")
    form.addRow(window.play_button)
    window.color_combo = QtWidgets.QComboBox()
    for key, label in COLOR_LABELS.items():
        window.color_combo.addItem(label, key)
        window.color_combo.setItemData(window.color_combo.count() - 1, COLOR_MODES[key],
                                     QtCore.Qt.ItemDataRole.ToolTipRole)
    window.color_combo.setCurrentIndex(list(COLOR_MODES).index(window.mode))
    window.color_combo.setToolTip(COLOR_MODES[window.mode])
    form.addRow("Colour by", window.color_combo)
    window.lines_check = QtWidgets.QCheckBox("Nodal lines")
    window.lines_check.setChecked(True)
    window.lines_check.setToolTip("Draw the patch boundaries: the zero sets of the Fiedler vectors that cut them.")
    form.addRow(window.lines_check)
    window.dual_combo = QtWidgets.QComboBox()
    for key in DUAL_MODES:
        window.dual_combo.addItem({"hidden": "Hidden", "wireframe": "Wireframe over surface",
                                 "alone": "Dual mesh alone"}[key], key)
        window.dual_combo.setItemData(window.dual_combo.count() - 1, DUAL_MODES[key],
                                    QtCore.Qt.ItemDataRole.ToolTipRole)
    window.dual_combo.setToolTip("The dual mesh: one vertex per patch, one triangle where three patches meet.")
    form.addRow("Dual mesh", window.dual_combo)
    window.alpha_slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
    window.alpha_slider.setRange(0, 10)
    window.alpha_slider.setPageStep(1)
    window.alpha_label = QtWidgets.QLabel("α = 0.0")
    window.alpha_slider.setToolTip("Embedding of the dual vertices: 0 puts them at the patch centres of mass "
                                 "(best triangles), 1 at the quadric-error points (sharpest features).")
    row = QtWidgets.QHBoxLayout()
    row.addWidget(window.alpha_slider, 1)
    row.addWidget(window.alpha_label)
    form.addRow("Embedding", row)
    column.addWidget(box)

    # --- noise
    box, form = group("Original vs noisy", "Add noise to a copy of the mesh, build its tree too, and "
                                                  "compare both side by side with linked cameras.")
    window.noise_amount = QtWidgets.QDoubleSpinBox()
    window.noise_amount.setRange(0.0, 5.0)
    window.noise_amount.setSingleStep(0.1)
    window.noise_amount.setValue(0.5)
    window.noise_amount.setToolTip("Largest displacement, in mean edge lengths.")
    window.noise_region = QtWidgets.QComboBox()
    window.noise_region.addItems(["all", "half"])
    window.noise_region.setToolTip("Noise on the whole surface, or on one half only.")
    window.noise_seed = QtWidgets.QSpinBox()
    window.noise_seed.setRange(0, 2 ** 31 - 1)
    window.noise_seed.setToolTip("Seed of the noise: the same seed gives the same noisy mesh.")
    form.addRow("Amount", window.noise_amount)
    form.addRow("Region", window.noise_region)
    form.addRow("Seed", window.noise_seed)
    window.compare_button = QtWidgets.QPushButton("Compare with noisy copy")
    window.compare_button.setToolTip("Make the noisy copy, build its tree and show it beside the original.")
    window.compare_button.clicked.connect(lambda: window.start_comparison())
    window.close_compare_button = QtWidgets.QPushButton("Close comparison")
    window.close_compare_button.clicked.connect(window.close_comparison)
    row = QtWidgets.QHBoxLayout()
    row.addWidget(window.compare_button, 1)
    row.addWidget(window.close_compare_button)
    form.addRow(row)
    column.addWidget(box)

    # --- adaptive
    box, form = group("Adaptive mesh", "A mesh denser where the surface has features: patches of "
                                             "different levels, merged where the surface is flat.")
    window.adaptive_target = QtWidgets.QSpinBox()
    window.adaptive_target.setRange(4, 10 ** 7)
    window.adaptive_target.setValue(200)
    window.adaptive_target.setToolTip("Number of vertices of the adaptive mesh (one per patch).")
    window.adaptive_by = QtWidgets.QComboBox()
    window.adaptive_by.addItem("feature (normal details)", "feature")
    window.adaptive_by.addItem("quadric error", "quadric")
    window.adaptive_by.setToolTip("Merge first where the normals vary least (feature) or where the patch is "
                                "flattest (quadric error).")
    form.addRow("Vertices", window.adaptive_target)
    form.addRow("Driven by", window.adaptive_by)
    window.adaptive_preview = QtWidgets.QPushButton("Preview")
    window.adaptive_preview.setToolTip("Compute the adaptive mesh and show it in the view.")
    window.adaptive_preview.clicked.connect(lambda: window.preview_adaptive())
    window.adaptive_export = QtWidgets.QPushButton("Export…")
    window.adaptive_export.clicked.connect(lambda: window._ask_export("adaptive"))
    row = QtWidgets.QHBoxLayout()
    row.addWidget(window.adaptive_preview, 1)
    row.addWidget(window.adaptive_export)
    form.addRow(row)
    column.addWidget(box)
    column.addStretch(1)

    scroll = QtWidgets.QScrollArea()
    scroll.setWidget(panel)
    scroll.setWidgetResizable(True)
    scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAsNeeded)  # never cut off
    scroll.setMinimumWidth(PANEL_MIN_WIDTH)
    window.controls_dock = add_dock(window, "Controls", "controls", scroll, QtCore.Qt.DockWidgetArea.LeftDockWidgetArea)

def add_dock(window, title: str, name: str, widget: QtWidgets.QWidget,
              area: QtCore.Qt.DockWidgetArea) -> QtWidgets.QDockWidget:
    """A movable, floatable, closable dock holding ``widget``; ``name`` keys the saved layout.

    Closable, so that its View menu entry (``toggleViewAction``, which Qt greys out for a
    dock that cannot be closed) hides and shows it.
    """
    dock = QtWidgets.QDockWidget(title)
    dock.setObjectName(name)
    dock.setWidget(widget)
    dock.setFeatures(QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetMovable
                     | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetFloatable
                     | QtWidgets.QDockWidget.DockWidgetFeature.DockWidgetClosable)
    window.addDockWidget(area, dock)
    return dock

def build_stats(window) -> None:
    panel = QtWidgets.QWidget()
    column = QtWidgets.QVBoxLayout(panel)
    title = QtWidgets.QLabel("<b>Statistics</b>")
    column.addWidget(title)
    window.stats = StatsPanel()
    column.addWidget(window.stats)
    column.addWidget(QtWidgets.QLabel("<b>Dual triangle quality</b> (radius ratio)"))
    window.histogram = Histogram()
    column.addWidget(window.histogram)
    window.dual_note = QtWidgets.QLabel()
    window.dual_note.setWordWrap(True)
    window.dual_note.setStyleSheet("color: #444;")
    window.dual_note.setToolTip("The dual mesh shown is the one `fiedler remesh` writes: where the patches of a "
                              "level break the closed-ball property, they are merged into their parents (or "
                              "replaced by their children) so the mesh stays a manifold with the input's genus.")
    column.addWidget(window.dual_note)
    column.addWidget(QtWidgets.QLabel("<b>Picked patch</b>"))
    window.patch_info = PatchInfo()
    column.addWidget(window.patch_info)
    column.addStretch(1)
    scroll = QtWidgets.QScrollArea()  # a short window scrolls the numbers instead of cutting them off
    scroll.setWidget(panel)
    scroll.setWidgetResizable(True)
    scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAsNeeded)  # never cut off
    scroll.setMinimumWidth(PANEL_MIN_WIDTH)
    window.stats_dock = add_dock(window, "Statistics", "statistics", scroll,
                                     QtCore.Qt.DockWidgetArea.RightDockWidgetArea)

def build_menus(window) -> None:
    bar = window.menuBar()
    file_menu = window.file_menu = bar.addMenu("&File")
    window.open_action = file_menu.addAction("&Open mesh…", window._ask_open_mesh, QtGui.QKeySequence.StandardKey.Open)
    window.open_tree_action = file_menu.addAction("Open &tree…", window._ask_open_tree)
    window.recent_menu = file_menu.addMenu("Open &recent")
    file_menu.addAction("Open &sample", window.open_sample)
    file_menu.addSeparator()
    window.save_tree_action = file_menu.addAction("&Save tree…", lambda: window._ask_export("tree"),
                                                QtGui.QKeySequence.StandardKey.Save)
    export_menu = window.export_menu = file_menu.addMenu("&Export")
    window.export_actions = {
        "dual": export_menu.addAction("&Dual mesh of this level…", lambda: window._ask_export("dual")),
        "adaptive": export_menu.addAction("&Adaptive mesh…", lambda: window._ask_export("adaptive")),
        "labels": export_menu.addAction("Patch &labels…", lambda: window._ask_export("labels")),
        "wavelets": export_menu.addAction("&Wavelet coefficients…", lambda: window._ask_export("wavelets")),
        "screenshot": export_menu.addAction("&Screenshot…", lambda: window._ask_export("screenshot"),
                                            QtGui.QKeySequence("F12")),
    }
    window.export_actions["screenshot"].setToolTip("A PNG of the views as you see them: while comparing, both "
                                                   "side by side, each named with its file and level.")
    file_menu.addSeparator()
    file_menu.addAction("&Quit", window.close, QtGui.QKeySequence.StandardKey.Quit)
    view_menu = bar.addMenu("&View")
    view_menu.addAction("&Reset camera", window.reset_camera, "R")
    previous = view_menu.addAction("&Previous level", lambda: window.slider.step(-1), "[")
    following = view_menu.addAction("&Next level", lambda: window.slider.step(1), "]")
    previous.setShortcutContext(QtCore.Qt.ShortcutContext.ApplicationShortcut)
    following.setShortcutContext(QtCore.Qt.ShortcutContext.ApplicationShortcut)
    view_menu.addSeparator()
    for dock, keys in ((window.controls_dock, "Ctrl+1"), (window.stats_dock, "Ctrl+2")):
        action = dock.toggleViewAction()
        action.setShortcut(QtGui.QKeySequence(keys))
        action.setShortcutContext(QtCore.Qt.ShortcutContext.ApplicationShortcut)
        view_menu.addAction(action)
    window.controls_action = window.controls_dock.toggleViewAction()
    window.stats_action = window.stats_dock.toggleViewAction()
    view_menu.addSeparator()
    window.flat_action = view_menu.addAction("&Flat shading")
    window.flat_action.setCheckable(True)
    window.flat_action.setShortcut(QtGui.QKeySequence("F"))
    window.flat_action.toggled.connect(lambda on: setattr(window.model, "shading", "flat" if on else "smooth"))
    window.wireframe_action = view_menu.addAction("Input mesh &wireframe")
    window.wireframe_action.setCheckable(True)
    window.wireframe_action.setShortcut(QtGui.QKeySequence("W"))
    window.wireframe_action.toggled.connect(lambda on: setattr(window.model, "show_wireframe", on))
    window.axes_action = view_menu.addAction("Orientation &axes")
    window.axes_action.setCheckable(True)
    window.axes_action.setChecked(True)
    window.axes_action.setShortcut(QtGui.QKeySequence("A"))
    window.axes_action.setToolTip("The x (red), y (green), z (blue) axes in the lower left corner of each view.")
    presets = view_menu.addMenu("View &from")
    window.preset_actions = {}
    for name, key in (("front", "1"), ("side", "2"), ("top", "3")):
        action = presets.addAction(name.capitalize(), lambda n=name: window.view_from(n), QtGui.QKeySequence(key))
        window.preset_actions[name] = action
    help_menu = bar.addMenu("&Help")
    help_menu.addAction("What am I looking at?", window._show_help)
    window.shortcuts_action = help_menu.addAction("&Keyboard shortcuts", window._show_shortcuts,
                                                QtGui.QKeySequence("F1"))
    window.about_action = help_menu.addAction("&About", window._show_about)
    window._rebuild_recent_menu()


def fit_panels(window) -> None:
    """Side panels give way on a small window: one tabbed column below COMPACT_WIDTH, each
    panel at most PANEL_SHARE of the width, so the 3D view keeps most of the window."""
    width = window.width()
    compact = width < COMPACT_WIDTH
    docks = (window.controls_dock, window.stats_dock)
    if any(d.isFloating() for d in docks):
        return
    if compact != getattr(window, "_compact", None):
        window._compact = compact
        if compact:
            window.tabifyDockWidget(window.controls_dock, window.stats_dock)
            window.controls_dock.raise_()
        else:
            window.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, window.stats_dock)
    share = int(min(max(PANEL_SHARE * width, PANEL_MIN_WIDTH), PANEL_MAX_WIDTH))
    shown = [d for d in docks if d.isVisible()]
    if shown:
        window.resizeDocks(shown, [share] * len(shown), QtCore.Qt.Orientation.Horizontal)
