"""The studio's Bokeh figures: the pole map, Re H(jω)L(jω), and y, u, v over time.

Each function returns the figure and the :class:`bokeh.models.ColumnDataSource`
objects the page fills; no numbers are computed here.
"""
from __future__ import annotations

import numpy as np

from ..extras import require

__all__ = ["pole_map", "frequency_figure", "response_figures", "points", "pole_ranges"]

_BLUE, _RED, _GREY, _GREEN, _ORANGE = "#1f5fa8", "#c0392b", "#7f8c8d", "#1e8449", "#d35400"


def points(values) -> dict:
    """``{"x": Re, "y": Im}`` of complex values, as lists for a ColumnDataSource."""
    z = np.asarray(list(values), dtype=complex).ravel()
    return {"x": z.real.tolist(), "y": z.imag.tolist()}


def pole_map():
    """The s-plane with the draggable poles of A1 and of the observer.

    Returns
    -------
    figure : bokeh.plotting.figure
    sources : dict of str to ColumnDataSource
        ``"poles"`` (A1, draggable), ``"observer"`` (A2, draggable), ``"loop"`` (the
        linearised error loop's eigenvalues), ``"zeros"`` (the zeros of L(s), at -α) and
        ``"effective"`` (the effective tracking poles of A0 − B(K + P0K0)ᵀ, read-only; the
        renderer is named ``"effective_poles"``).
    tool : bokeh.models.PointDrawTool
        The drag tool (no adding: poles are typed or dragged, never tapped into existence).
    """
    ColumnDataSource, HoverTool, PointDrawTool, Range1d, Span = require(
        "bokeh.models", "ColumnDataSource", "HoverTool", "PointDrawTool", "Range1d", "Span")
    figure = require("bokeh.plotting", "figure")

    sources = {key: ColumnDataSource(data={"x": [], "y": []})
               for key in ("poles", "observer", "loop", "zeros", "effective")}
    fig = figure(title="Pole map (drag a pole; conjugates follow)", height=400, sizing_mode="stretch_width",
                 x_axis_label="Re s (1/s)", y_axis_label="Im s (1/s)", tools="pan,wheel_zoom,reset",
                 x_range=Range1d(-50, 5), y_range=Range1d(-20, 20), name="polemap")
    fig.add_layout(Span(location=0, dimension="height", line_color="black", line_dash="dashed", line_width=1))
    fig.add_layout(Span(location=0, dimension="width", line_color="#bbbbbb", line_width=1))
    loop = fig.scatter("x", "y", source=sources["loop"], marker="diamond", size=9, color=_GREY,
                       legend_label="error loop")
    zeros = fig.scatter("x", "y", source=sources["zeros"], marker="circle", size=10, fill_color="white",
                        line_color=_GREEN, line_width=2, legend_label="zeros of L(s) (−α)")
    effective = fig.scatter("x", "y", source=sources["effective"], marker="triangle", size=13, fill_color="white",
                            line_color=_ORANGE, line_width=2.5, legend_label="effective A0 − B(K + P0K0)ᵀ",
                            name="effective_poles")
    poles = fig.scatter("x", "y", source=sources["poles"], marker="x", size=16, line_width=3, color=_BLUE,
                        legend_label="placed poles of A1 (K)")
    observer = fig.scatter("x", "y", source=sources["observer"], marker="circle", size=12, color=_RED,
                           fill_alpha=0.8, legend_label="observer poles (K0)")
    tool = PointDrawTool(renderers=[poles, observer], add=False, description="Drag a pole")
    fig.add_tools(tool, HoverTool(renderers=[poles, observer, loop, zeros, effective],
                                  tooltips=[("s", "@x{0.[000]} + @y{0.[000]}j")]))
    fig.toolbar.active_drag = tool
    fig.toolbar.active_tap = tool
    fig.legend.click_policy = "hide"
    fig.add_layout(fig.legend[0], "below")
    fig.legend.orientation = "horizontal"
    return fig, sources, tool


def pole_ranges(values, margin: float = 0.15) -> tuple:
    """``((x0, x1), (y0, y1))`` that show every value and the imaginary axis, with a margin."""
    z = np.asarray(list(values), dtype=complex).ravel()
    z = z[np.isfinite(z)]
    if z.size == 0:
        return (-10.0, 1.0), (-5.0, 5.0)
    x0, x1 = min(z.real.min(), 0.0), max(z.real.max(), 0.0)
    span = max(x1 - x0, 1e-9)
    half = max(np.abs(z.imag).max(), 0.25 * span)
    return (x0 - margin * span, x1 + margin * span), (-half * (1 + 2 * margin), half * (1 + 2 * margin))


def frequency_figure():
    """``Re H(jω)L(jω)`` over ω (log axis), with the zero line.

    Returns
    -------
    figure, source
        ``source`` has columns ``omega`` (rad/s) and ``re_g``.
    """
    ColumnDataSource, Span = require("bokeh.models", "ColumnDataSource", "Span")
    figure = require("bokeh.plotting", "figure")

    source = ColumnDataSource(data={"omega": [], "re_g": []})
    fig = figure(title="Re H(jω)L(jω)", height=260, sizing_mode="stretch_width", x_axis_type="log",
                 x_axis_label="ω (rad/s)", y_axis_label="Re G(jω)", tools="pan,wheel_zoom,box_zoom,reset",
                 name="frequency")
    fig.add_layout(Span(location=0, dimension="width", line_color=_RED, line_dash="dashed", line_width=1))
    fig.line("omega", "re_g", source=source, line_width=2, color=_BLUE)
    return fig, source


def response_figures():
    """``y`` with ``y_d``, ``u`` and ``v = u^(m)`` over time, on one shared time axis.

    Returns
    -------
    figures : list of 3 figures
    source : ColumnDataSource
        Columns ``t`` (s), ``y``, ``yd``, ``u``, ``v``.
    """
    ColumnDataSource = require("bokeh.models", "ColumnDataSource")
    figure = require("bokeh.plotting", "figure")

    source = ColumnDataSource(data={k: [] for k in ("t", "y", "yd", "u", "v")})
    figs = []
    for name, title in (("y", "Output y and reference y_d"), ("u", "Control input u"), ("v", "v = u^(m)")):
        shared = {"x_range": figs[0].x_range} if figs else {}
        fig = figure(title=title, height=200, sizing_mode="stretch_width", x_axis_label="t (s)",
                     tools="pan,wheel_zoom,box_zoom,reset", name=f"response_{name}", **shared)
        if name == "y":
            fig.line("t", "yd", source=source, line_dash="dashed", color=_GREY, legend_label="y_d")
            fig.line("t", "y", source=source, line_width=2, color=_BLUE, legend_label="y")
            fig.legend.location = "bottom_right"
        else:
            fig.line("t", name, source=source, line_width=1.5, color=_RED if name == "v" else _GREEN)
        figs.append(fig)
    return figs, source
