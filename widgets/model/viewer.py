"""The viewer's state as a plain Python object with change notifications (no Qt, no VTK).

In the manner of napari's ``ViewerModel``: every field of :class:`ViewerModel` has an event,
``model.events.<field>``, emitted with the new value when (and only when) the value changes.
The window binds each widget to the fields it shows and edits, and the renderers subscribe
to the fields they draw; no state is read back from a widget. Tested without Qt.

    model = ViewerModel()
    model.events.level.connect(lambda level: print("level", level))
    model.level = 3        # prints "level 3"
    model.level = 3        # unchanged: nothing emitted
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fiedler.widgets.model.scene import COLOR_MODES

#: Dual-mesh display modes, in menu order, with the sentence a tooltip shows for each.
DUAL_MODES = {
    "hidden": "The dual mesh of the current level is not drawn.",
    "wireframe": "The dual mesh (one vertex per patch, one triangle where three patches meet) "
                 "drawn as lines over the surface.",
    "alone": "Only the dual mesh of the current level: the uniform remeshing the tree gives at this scale.",
}
SHADINGS = ("smooth", "flat")
NOISE_REGIONS = ("all", "half")
ADAPTIVE_BY = ("feature", "quadric")

#: Every field with its default value.
FIELDS: dict[str, Any] = {
    "source": "",               # the open file (or a name for arrays given directly)
    "level": 0,                 # level shown in every view
    "color_mode": "patches",    # a key of COLOR_MODES
    "dual_mode": "hidden",      # a key of DUAL_MODES
    "alpha": 0.0,               # dual embedding, 0 (centroids) .. 1 (quadric points), steps of 0.1
    "show_lines": True,         # nodal lines
    "shading": "smooth",        # "smooth" or "flat"
    "show_wireframe": False,    # the input mesh's edges
    "playing": False,           # teaching mode stepping through the levels
    "picked": None,             # (side, refined triangle) of the last click, or None
    "comparing": False,         # the noisy copy is shown beside the original
    "building": False,          # a tree build runs
    "build_progress": None,     # fraction 0..1 of the running build, 1.0 when done, None otherwise
    "build_status": "No build running",  # the last word about the build
    "levels": 8,                # the depth the next build asks for (the Levels box)
    "levels_available": 0,      # deepest level that can be shown (built) on the sides shown
    "levels_requested": 0,      # depth the running builds are going to (>= levels_available)
    "noise_amount": 0.5,        # the noisy copy: largest displacement in mean edge lengths
    "noise_region": "all",      # "all" or "half"
    "noise_seed": 0,
    "adaptive_target": 200,     # adaptive mesh: vertices asked
    "adaptive_by": "feature",   # "feature" or "quadric"
    "show_axes": True,          # orientation axes in the corner of each view
    "dual_status": "",          # what dual-mesh work runs ("improving the dual mesh…"), "" when none
    "dual_progress": None,      # its fraction 0..1, or None while the core reports none
    "build_started": None,      # time.monotonic() when the running build started, None when none runs
    "build_step": "",           # the running build's current step ("level 3 of 8 · 12 / 16 nodes")
    "comparison": None,         # the Comparison of the two sides shown (matched patches, agreement), or None
    "alignment": None,          # how a second mesh is placed for viewing (ViewAlignment), None for a noisy copy
    "mesh_b": None,             # path of the second mesh compared, from Compare with mesh… to the comparison's end
}

#: Fields holding objects (arrays inside): a change is a different object, not an unequal one.
BY_IDENTITY = ("comparison", "alignment")


class Signal:
    """A list of callbacks called in order with the emitted value."""

    def __init__(self) -> None:
        self._slots: list[Callable[..., Any]] = []

    def connect(self, slot: Callable[..., Any]) -> Callable[..., Any]:
        """Call ``slot(value)`` on every emission; returns ``slot`` (usable as a decorator)."""
        self._slots.append(slot)
        return slot

    def disconnect(self, slot: Callable[..., Any]) -> None:
        self._slots.remove(slot)

    def emit(self, *args: Any) -> None:
        for slot in list(self._slots):
            slot(*args)


class Events:
    """One :class:`Signal` per field of the model, as attributes."""

    def __init__(self, names) -> None:
        for name in names:
            setattr(self, name, Signal())


def _check(name: str, value: Any) -> Any:
    if name == "level":
        value = int(value)
        if value < 0:
            raise ValueError(f"level must be at least 0, not {value}")
    elif name == "color_mode":
        if value not in COLOR_MODES:
            raise ValueError(f"unknown colour mode {value!r}")
    elif name == "dual_mode":
        if value not in DUAL_MODES:
            raise ValueError(f"unknown dual mode {value!r}")
    elif name in ("levels", "levels_available", "levels_requested", "noise_seed", "adaptive_target"):
        value = int(value)
        if value < 0:
            raise ValueError(f"{name} must be at least 0, not {value}")
    elif name == "noise_amount":
        value = float(value)
    elif name == "noise_region":
        if value not in NOISE_REGIONS:
            raise ValueError(f"unknown noise region {value!r}")
    elif name == "adaptive_by":
        if value not in ADAPTIVE_BY:
            raise ValueError(f"unknown adaptive driver {value!r}")
    elif name == "shading":
        if value not in SHADINGS:
            raise ValueError(f"unknown shading {value!r}")
    elif name == "alpha":
        value = round(float(value), 1)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"alpha must be between 0 and 1, not {value}")
    elif name in ("show_lines", "show_wireframe", "playing", "comparing", "building", "show_axes"):
        value = bool(value)
    elif name in ("build_progress", "dual_progress"):
        value = None if value is None else min(max(float(value), 0.0), 1.0)
    elif name == "picked":
        value = None if value is None else (str(value[0]), int(value[1]))
    elif name in ("source", "build_status", "dual_status", "build_step"):
        value = str(value)
    elif name == "build_started":
        value = None if value is None else float(value)
    elif name == "mesh_b":
        value = None if value is None else str(value)
    return value


class ViewerModel:
    """The state of the viewer; see :data:`FIELDS`. Setting a field to a new value emits
    ``events.<field>(value)``; setting it to its current value emits nothing."""

    def __init__(self, **values: Any) -> None:
        object.__setattr__(self, "_values", dict(FIELDS))
        object.__setattr__(self, "events", Events(FIELDS))
        for name, value in values.items():
            setattr(self, name, value)

    def __getattr__(self, name: str) -> Any:
        values = self.__dict__.get("_values", {})
        if name in values:
            return values[name]
        raise AttributeError(f"{type(self).__name__} has no field {name!r}")

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in FIELDS:
            raise AttributeError(f"{type(self).__name__} has no field {name!r}")
        value = _check(name, value)
        if name in BY_IDENTITY:
            if self._values[name] is value:
                return
        elif self._values[name] == value and type(self._values[name]) is type(value):
            return
        self._values[name] = value
        getattr(self.events, name).emit(value)

    def update(self, **values: Any) -> None:
        """Set several fields (each emits its own event, in the order given)."""
        for name, value in values.items():
            setattr(self, name, value)

    def build_elapsed(self, now: float) -> float | None:
        """Seconds the running build has taken at ``now`` (a ``time.monotonic()`` reading), or None."""
        return None if self.build_started is None else now - self.build_started

    @property
    def comparing_mesh(self) -> bool:
        """Whether the second side is another mesh (A / B), not a noisy copy."""
        return self.mesh_b is not None

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)
