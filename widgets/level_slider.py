"""A level slider: the levels built so far are reachable, the rest of the requested depth is shown greyed."""

from __future__ import annotations

from qtpy import QtCore, QtWidgets


class LevelSlider(QtWidgets.QWidget):
    """Slider with a "Level j / J" label and keyboard steps (arrows, Page Up/Down, Home/End).

    Signals
    -------
    levelChanged(int)
    """

    levelChanged = QtCore.Signal(int)

    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self._available = 0
        self._requested = 0
        layout = QtWidgets.QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.label = QtWidgets.QLabel("Level 0")
        self.label.setMinimumWidth(92)
        self.slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.slider.setRange(0, 0)
        self.slider.setPageStep(1)
        self.slider.setTickPosition(QtWidgets.QSlider.TickPosition.TicksBelow)
        self.slider.setTickInterval(1)
        self.slider.setFocusPolicy(QtCore.Qt.FocusPolicy.StrongFocus)
        self.setToolTip("Scale of the view: level j cuts the surface into up to 2^j patches. "
                        "Use the arrow keys to step.")
        layout.addWidget(self.label)
        layout.addWidget(self.slider, 1)
        self.slider.valueChanged.connect(self._changed)

    def value(self) -> int:
        return int(self.slider.value())

    def available(self) -> int:
        return self._available

    def set_value(self, level: int) -> None:
        self.slider.setValue(int(min(max(level, 0), self._available)))

    def set_range(self, available: int, requested: int | None = None) -> None:
        """Levels ``0..available`` can be shown; ``requested`` is the depth being built."""
        self._available = int(max(available, 0))
        self._requested = int(max(requested if requested is not None else available, self._available))
        block = self.slider.blockSignals(True)
        old = self.slider.value()
        self.slider.setRange(0, self._available)
        self.slider.setValue(min(old, self._available))
        self.slider.blockSignals(block)
        self._update_label()
        if self.slider.value() != old:
            self.levelChanged.emit(self.slider.value())

    def step(self, delta: int) -> None:
        self.set_value(self.value() + int(delta))

    def _update_label(self) -> None:
        text = f"Level {self.slider.value()} / {self._available}"
        if self._requested > self._available:
            text += f" (building {self._requested})"
        self.label.setText(text)

    def _changed(self, value: int) -> None:
        self._update_label()
        self.levelChanged.emit(int(value))
