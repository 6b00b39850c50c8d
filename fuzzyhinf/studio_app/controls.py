"""The studio's input controls: a log slider with a typed value, and their ranges.

A :class:`LogControl` is a slider over ``log10(value)`` (its label shows the
value itself, three significant digits) beside a text box that takes the
exact number.  Releasing the slider gives the value rounded to three
significant digits (``20``, ``0.0123``); typing gives the number as typed.
"""
from __future__ import annotations

import math
from collections.abc import Callable

from ..extras import require

__all__ = ["LogControl", "LOG_RANGES", "slider_value_text"]

#: ``(low, high)`` of each log slider (a typed value outside widens the slider).
LOG_RANGES = {"alpha": (0.1, 1e3), "lambda": (1e-6, 10.0), "gamma1": (1e-3, 1e4), "gamma2": (1e-3, 1e4)}

_FORMAT = "return Number(Math.pow(10, tick).toPrecision(3)).toString();"


def slider_value_text(position: float) -> str:
    """The value a log slider at ``position = log10(value)`` stands for, three significant digits."""
    return f"{float(f'{10.0 ** position:.3g}'):.12g}"


class LogControl:
    """A log-scale slider and a text box for one positive number.

    Parameters
    ----------
    key : str
        The state field (``"alpha"``, ``"lambda"``, ``"gamma1"``, ``"gamma2"``).
    label : str
        Shown above both (``"α (1/s)"``).
    text : str
        The value's text.
    on_value : callable(key, text)
        Called with the new text when the slider is released or a value is typed (Enter or
        leaving the box); not called when the page sets the value.
    """

    def __init__(self, key: str, label: str, text: str, on_value: Callable[[str, str], None]):
        pn = require("panel")
        CustomJSTickFormatter = require("bokeh.models", "CustomJSTickFormatter")

        low, high = LOG_RANGES[key]
        self.key, self._on_value, self._setting, self._position = key, on_value, False, None
        self.slider = pn.widgets.FloatSlider(
            label=label, start=math.log10(low), end=math.log10(high), step=0.001, value=math.log10(low),
            format=CustomJSTickFormatter(code=_FORMAT), sizing_mode="stretch_width",
            css_classes=[f"fh-slider-{key}"])
        self.text = pn.widgets.TextInput(value=text, width=100, css_classes=[f"fh-text-{key}"],
                                         description=f"{label}: type the exact value")
        self.layout = pn.Row(self.slider, self.text, sizing_mode="stretch_width", align="end")
        self.show(text)
        self.slider.param.watch(self._slider_released, "value_throttled")
        self.text.param.watch(self._typed, "value")

    def show(self, text: str) -> None:
        """Show ``text`` in the box and move the slider to it (widened when outside), silently."""
        self._setting = True
        try:
            self.text.value = text
            try:
                value = float(text)
            except ValueError:
                return
            if not (math.isfinite(value) and value > 0):
                return
            position = math.log10(value)
            if position < self.slider.start:
                self.slider.start = math.floor(position)
            if position > self.slider.end:
                self.slider.end = math.ceil(position)
            self.slider.value = self._position = position
        finally:
            self._setting = False

    def _slider_released(self, event) -> None:
        if self._setting or event.new is None:
            return
        if self._position is not None and abs(event.new - self._position) <= 0.6 * self.slider.step:
            return  # the browser snapped the value the page set to the slider's step: no move of the user's
        text = slider_value_text(event.new)
        self._setting = True
        try:
            self.text.value = text
        finally:
            self._setting = False
        self._on_value(self.key, text)

    def _typed(self, event) -> None:
        if not self._setting:
            self._on_value(self.key, event.new)
