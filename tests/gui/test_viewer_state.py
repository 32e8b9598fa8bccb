"""The GUI-free viewer model (fiedler.widgets.model.viewer): fields, validation, events;
tested without Qt (and shown to import none)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from fiedler.widgets.model.viewer import FIELDS, ViewerModel


def test_defaults_and_events_only_on_change():
    model = ViewerModel()
    assert model.as_dict() == FIELDS
    seen = []
    for name in FIELDS:
        getattr(model.events, name).connect(lambda value, name=name: seen.append((name, value)))
    model.level = 3
    model.level = 3
    model.color_mode = "details"
    model.dual_mode = "wireframe"
    model.alpha = 0.3000001
    model.show_lines = False
    model.picked = ("original", 17)
    model.picked = ("original", 17)
    model.update(building=True, build_progress=0.5, build_status="Building")
    assert seen == [("level", 3), ("color_mode", "details"), ("dual_mode", "wireframe"), ("alpha", 0.3),
                    ("show_lines", False), ("picked", ("original", 17)), ("building", True),
                    ("build_progress", 0.5), ("build_status", "Building")]


@pytest.mark.parametrize("field, value", [("level", -1), ("color_mode", "rainbow"), ("dual_mode", "solid"),
                                          ("alpha", 1.5), ("shading", "gouraud")])
def test_bad_values_are_refused(field, value):
    model = ViewerModel()
    with pytest.raises(ValueError):
        setattr(model, field, value)
    assert getattr(model, field) == FIELDS[field]


def test_unknown_field():
    model = ViewerModel()
    with pytest.raises(AttributeError):
        model.colour = "red"
    with pytest.raises(AttributeError):
        model.colour  # noqa: B018


def test_disconnect():
    model = ViewerModel()
    seen = []
    model.events.level.connect(seen.append)
    model.level = 1
    model.events.level.disconnect(seen.append)
    model.level = 2
    assert seen == [1]


def test_model_imports_no_gui_library():
    code = ("import sys, fiedler.widgets.model.viewer\n"
            "gui = {'PySide6', 'qtpy', 'pyvista', 'pyvistaqt', 'vtk', 'vtkmodules', 'superqt'}\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in gui))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
