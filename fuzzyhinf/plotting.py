"""Figures of a design and of a run.

Each function takes plain objects (a :class:`~fuzzyhinf.checks.DesignCheck`
or a simulation ``Result``) and returns a :class:`matplotlib.figure.Figure`
that is not registered with pyplot: nothing here selects a backend or
keeps a global figure list, so saving figures works headless and a figure
returned as the last expression of a Jupyter cell displays (the figures
have a ``_repr_png_``).  :func:`save_figure` writes one as PNG.  matplotlib
is imported on the first figure, not with this module.

The run figures are those of the paper's Figs. 3–4: output tracking (with a
zoom on the start-up and d(t) when the case has a disturbance), observer
states, inputs ``u``, ``D(u)`` and ``u^(m)``, and the fuzzy estimates
against the true functions along the trajectory.  Axis units come from
:func:`signal_units`, which reads the units a plant was registered with
(:func:`fuzzyhinf.plants.plant_units`); a run figure finds its plant from the
``Result`` (``Result.plant_model``) when no ``units`` are given.
"""
from __future__ import annotations

import functools
import io
import sys
from pathlib import Path

import numpy as np

__all__ = ["signal_units", "pole_map", "re_g_plot", "tracking_plot", "observer_plot",
           "input_plot", "actuator_name", "estimate_plot", "run_figures", "RUN_FIGURE_OUTPUTS", "membership_plot", "save_figure",
           "figure_png", "new_figure"]

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def _unit(base: str, per_s: int) -> str:
    """``base / s^per_s`` as text (``per_s < 0`` multiplies); "–" for dimensionless."""
    power = "" if abs(per_s) == 1 else str(abs(per_s)).translate(_SUPERSCRIPT)
    if "/" in base and per_s != 0:  # a quotient such as rad/N·m: the seconds join its numerator or denominator
        num, den = base.split("/", 1)
        if per_s > 0:
            return f"{num}/({den}·s{power})"
        return f"{num}·s{power}/" + (f"({den})" if "·" in den else den)
    if per_s == 0:
        return base or "–"
    if per_s > 0:
        return f"{base or '1'}/s{power}"
    return f"{base}·s{power}" if base else f"s{power}"


def _grouped(unit: str) -> str:
    """A compound unit in parentheses (``N·m`` -> ``(N·m)``) for use after a ``/``."""
    return f"({unit})" if any(c in unit for c in "·/") else unit


def signal_units(design) -> dict:
    """Units of the signals of a design's plant, for axis labels.

    With ``[y]``, ``[u]`` the units the plant was registered with
    (:func:`fuzzyhinf.plants.plant_units`; "a.u." when it declared none): ``x_i = y^(i−1)`` in
    ``[y]/s^(i−1)``, ``u^(j)`` in ``[u]/s^j``, ``v = u^(m)`` in ``[u]/s^m``;
    ``f`` and ``d`` in ``[y]/s^n`` (they enter ``x_n'``) and ``g`` in
    ``[y]/[u]·s^(m−n)``.

    Parameters
    ----------
    design : Design or None
        Anything with ``plant_model``, ``n`` and ``m``; None gives "a.u."
        throughout (``n``, ``m`` then taken as 2 and 1 for the lists).

    Returns
    -------
    dict
        ``{"t": "s", "y", "x": [n units], "ubar": [m units], "v", "f", "g", "d"}``.
    """
    model, n, m = (None, 2, 1) if design is None else (design.plant_model, design.n, design.m)
    if model is None:
        y = u = "a.u."
    else:
        from .plants import plant_units
        y, u = plant_units(model)
    if "a.u." in (y, u):
        ratio = "a.u."
    elif y == u or not u:
        ratio = "" if y == u else y
    else:
        ratio = f"{y}/{u}" if y else f"1/{u}"
    return {"t": "s", "y": _unit(y, 0), "x": [_unit(y, i) for i in range(n)],
            "ubar": [_unit(u, j) for j in range(m)], "v": _unit(u, m), "f": _unit(y, n),
            "g": _unit(ratio, n - m), "d": _unit(y, n)}


def _units_for(result, units) -> dict:
    """``units``, else those of the result's plant (``Result.plant_model``), else "a.u." throughout."""
    if units is not None:
        return units
    n, m = result.x.shape[1], result.u.shape[1]
    model = getattr(result, "plant_model", None)
    if model is not None:
        from types import SimpleNamespace
        return signal_units(SimpleNamespace(plant_model=model, n=n, m=m))
    generic = signal_units(None)
    return {**generic, "x": ["a.u."] * n, "ubar": ["a.u."] * m}


@functools.cache
def _figure_class():
    from matplotlib.figure import Figure

    class DisplayFigure(Figure):
        """A pyplot-free Figure that Jupyter displays as PNG."""

        def _repr_png_(self):
            return _png_bytes(self, 100)

    return DisplayFigure


def _figure(height: float, width: float = 7.0):
    return _figure_class()(figsize=(width, height), layout="constrained")


def new_figure(height: float, width: float = 7.0):
    """An empty figure, width × height inches, not registered with pyplot (Jupyter displays it as PNG).

    For figures made outside this module (:mod:`fuzzyhinf.ensemble_report`) that should behave as these do.
    """
    return _figure(height, width)


def _grid(rows: int, cols: int, height: float, sharex: bool = False):
    fig = _figure(height * rows)
    return fig, fig.subplots(rows, cols, squeeze=False, sharex=sharex)


def _default_title(result) -> str:
    return f"{result.design}, case {result.case}"


# --- pole maps -----------------------------------------------------------------

#: Marker styles of the pole maps: hollow markers of different shapes and
#: sizes so that coinciding poles stay visible.
_POLE_STYLES = ({"marker": "x", "s": 60, "color": "C0", "linewidths": 1.6, "zorder": 3},
                {"marker": "o", "s": 130, "facecolors": "none", "edgecolors": "C1", "linewidths": 1.4},
                {"marker": "s", "s": 90, "facecolors": "none", "edgecolors": "C2", "linewidths": 1.4})


def _real_axis(ax, re: np.ndarray) -> None:
    """Real axis that shows every pole: symmetric-log when |Re| spans decades."""
    mags = np.abs(re[re != 0])
    lo, hi = (mags.min(), mags.max()) if mags.size else (1.0, 1.0)
    neg, pos = -re.min() if re.min() < 0 else 0.0, re.max() if re.max() > 0 else 0.0
    if hi / lo > 20:
        thresh = 10.0 ** np.round(np.log10(lo))
        ax.set_xscale("symlog", linthresh=thresh)
        ax.set_xlim(-neg * 2.5 if neg else -thresh, pos * 2.5 if pos else thresh)
        ax.set_xlabel(f"Re (1/s), symmetric log\n(linear for |Re| < {thresh:g})")
    else:
        pad = 0.12 * max(neg + pos, hi)
        ax.set_xlim(-neg - pad, pos + pad)
        ax.set_xlabel("Re (1/s)")


def _pole_axes(ax, groups, title: str) -> None:
    """Scatter ``groups = [(eigenvalues, label), ...]`` with the real axis of :func:`_real_axis`."""
    for (eigs, label), style in zip(groups, _POLE_STYLES):
        eigs = np.asarray(eigs, dtype=complex)
        ax.scatter(eigs.real, eigs.imag, label=f"{label} ({eigs.size})", **style)
    every = np.concatenate([np.asarray(e, dtype=complex) for e, _ in groups])
    _real_axis(ax, every.real)
    im = float(np.abs(every.imag).max())
    ax.set_ylim(-1.2 * im if im else -1.0, 1.2 * im if im else 1.0)
    ax.axvline(0, color="k", lw=0.8)
    ax.axvspan(0, ax.get_xlim()[1], color="r", alpha=0.06, lw=0)
    ax.set(ylabel="Im (1/s)", title=title)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)


def pole_map(check, title: str | None = None):
    """Eigenvalues of A1 (placed), of ``A0 − B(K + P0K0)ᵀ`` (effective, with compensation on) and of A2
    (left), and of the linearised error loop (right), 1/s.

    The unstable half-plane is shaded; when the real parts span more than a
    factor 20 the real axis is symmetric-log (and labelled so).
    """
    fig = _figure(4.2, width=9.0)
    axes = fig.subplots(1, 2, squeeze=False)
    left = [(check.A1_eigenvalues, "A1 = A0 − B Kᵀ (placed)")]
    effective = getattr(check, "effective_eigenvalues", None)
    if effective is not None:
        left.append((effective, "A0 − B(K + P0K0)ᵀ (effective)"))
    left.append((check.A2_eigenvalues, "A2 = A0 − K0 Cᵀ"))
    _pole_axes(axes[0, 0], left, "Tracking poles and A2" if effective is not None else "Poles of A1 and A2")
    _pole_axes(axes[0, 1], [(e, f"{form} form") for form, e in check.error_loop_eigenvalues.items()],
               "Linearised error loop")
    if title:
        fig.suptitle(title)
    return fig


def re_g_plot(check, title: str | None = None):
    """``Re H(jω)L(jω)`` over frequency (the numeric sweep), with its minimum marked."""
    sw = check.sweep
    fig, axes = _grid(1, 1, 3.4)
    ax = axes[0, 0]
    om, re = np.asarray(sw.omega), np.asarray(sw.re_g)
    keep = om > 0
    ax.semilogx(om[keep], re[keep], label="Re G(jω)")
    ax.axhline(0, color="k", lw=0.8)
    ax.plot([sw.omega_at_min], [sw.min_re_g], "rv", label=f"min {sw.min_re_g:.3g}")
    for w in check.proof.witness_omegas:
        if w > 0:
            ax.axvline(w, color="r", ls="--", lw=0.8)
    verdict = "SPR" if check.spr else "not SPR"
    ax.set(xlabel="ω (rad/s), log scale", ylabel="Re G(jω) (s)",
           title=f"{title}: H(s)L(s) {verdict}" if title else f"H(s)L(s): {verdict}")
    ax.legend(fontsize=8)
    return fig


# --- run figures ---------------------------------------------------------------

def _disturbance(result):
    d = result.signals.get("d")
    return None if d is None or not np.any(np.asarray(d) != 0) else np.asarray(d)


def _tracking_axes(ax, result, window: slice, units: dict, reference: bool = True) -> None:
    t = result.t[window]
    if reference:
        ax.plot(t, result.yd[window], "k--", lw=1, label=r"$y_d$")
    if not np.allclose(result.y_m, result.y):
        ax.plot(t, result.y_m[window], color="0.7", lw=0.5, label=r"$y_m$ (measured)")
    ax.plot(t, result.y[window], label=r"$y$")
    ax.set(xlabel=f"t ({units['t']})", ylabel=f"y, $y_d$ ({units['y']})" if reference else f"y ({units['y']})")


def tracking_plot(result, units: dict | None = None, title: str | None = None, zoom: float = 0.2):
    """Output ``y``, reference ``y_d`` (and ``y_m`` when it differs), with a start-up zoom.

    Parameters
    ----------
    result : Result
    units : dict, optional
        From :func:`signal_units`; default: the units of the result's plant.
    title : str, optional
        Figure title; default ``"<design>, case <case>"``.
    zoom : float, default 0.2
        Length of the start-up window shown beside the full run, s, scaled
        to ``y`` alone (no zoom panel when the run is shorter than twice
        this).  A disturbance
        ``d(t)`` (cases B, C) gets a panel below.
    """
    units = _units_for(result, units)
    d = _disturbance(result)
    zoomed = zoom > 0 and result.t[-1] > 2 * zoom
    layout = [["full", "zoom"] if zoomed else ["full"]]
    if d is not None:
        layout.append(["d", "d"] if zoomed else ["d"])
    fig = _figure(3.2 + (2.0 if d is not None else 0.0))
    axes = fig.subplot_mosaic(layout, width_ratios=[2, 1] if zoomed else None,
                              height_ratios=[3, 2] if d is not None else None)
    _tracking_axes(axes["full"], result, slice(None), units)
    axes["full"].legend(fontsize=8)
    if zoomed:
        window = slice(0, int(np.searchsorted(result.t, zoom)) + 1)
        _tracking_axes(axes["zoom"], result, window, units, reference=False)
        axes["zoom"].set_title(f"start-up: first {zoom:g} {units['t']}", fontsize=9)
    if d is not None:
        axes["d"].plot(result.t, d, color="C3")
        axes["d"].set(xlabel=f"t ({units['t']})", ylabel=f"d ({units['d']})")
        axes["d"].set_title("disturbance d(t) on $x_n'$", fontsize=9)
    fig.suptitle(f"{title or _default_title(result)}: tracking")
    return fig


def observer_plot(result, units: dict | None = None, title: str | None = None):
    """Observer states ``x̂_i`` against the plant states ``x_i``."""
    units = _units_for(result, units)
    n = result.x.shape[1]
    fig, axes = _grid(n, 1, 2.0, sharex=True)
    for i in range(n):
        ax = axes[i, 0]
        ax.plot(result.t, result.x[:, i], label=rf"$x_{{{i + 1}}}$")
        ax.plot(result.t, result.xhat[:, i], "--", label=rf"$\hat{{x}}_{{{i + 1}}}$")
        ax.legend(fontsize=8, loc="best")
        ax.set_ylabel(rf"$x_{{{i + 1}}}$ ({units['x'][i]})")
    axes[-1, 0].set_xlabel(f"t ({units['t']})")
    fig.suptitle(f"{title or _default_title(result)}: observer")
    return fig


def actuator_name(case, math: bool = False) -> str:
    """The actuator output of a case label, in the blocks' order (play, dead-zone, saturation, delay).

    ``"D(u)"`` (F), ``"sat(u)"`` (H), ``"w"`` (I, the play operator's
    output), ``"u(t−τ)"`` (J), ``"sat(D(w))"`` (F+H+I) ...; ``"D(u)"`` when
    the label names none of them.  ``math=True`` gives Matplotlib mathtext
    (without the ``$``).
    """
    letters = set(str(case or "").replace("+", "").upper())
    name = "w" if "I" in letters else "u"
    if "F" in letters:
        name = f"D({name})"
    if "H" in letters:
        name = (r"\mathrm{sat}" if math else "sat") + f"({name})"
    if "J" in letters:
        name += r"(t-\tau)" if math else "(t−τ)"
    return "D(u)" if name == "u" else name


def input_plot(result, units: dict | None = None, title: str | None = None):
    """Controller input ``u`` (and ``u^(j)``), the actuator output (``D(u)``, ``sat(u)``, the play's w:
    :func:`actuator_name`) when it differs, and ``v = u^(m)``; for m = 0 one panel, ``u = v``."""
    units = _units_for(result, units)
    m = result.u.shape[1]
    fig, axes = _grid(1 + m, 1, 2.2, sharex=True)
    u_plant = result.signals.get("u_plant")
    u = result.u[:, 0] if m else result.v  # m = 0: no input chain, the law's v is u (docs/equations.md §1)
    axes[0, 0].plot(result.t, u, label=r"$u = v$ (controller)" if m == 0 else r"$u$ (controller)")
    if u_plant is not None and not np.allclose(u_plant, u):
        label = f"${actuator_name(getattr(result, 'case', None), math=True)}$ (actuator output)"
        axes[0, 0].plot(result.t, u_plant, "--", label=label)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_ylabel(f"u ({units['ubar'][0] if m else units['v']})")
    if m == 0:
        axes[0, 0].set_xlabel(f"t ({units['t']})")
        fig.suptitle(f"{title or _default_title(result)}: input")
        return fig
    for j in range(1, m):
        axes[j, 0].plot(result.t, result.u[:, j])
        axes[j, 0].set_ylabel(rf"$u^{{({j})}}$ ({units['ubar'][j]})")
    axes[m, 0].plot(result.t, result.v, color="C1")
    axes[m, 0].set(xlabel=f"t ({units['t']})", ylabel=rf"$v = u^{{({m})}}$ ({units['v']})")
    fig.suptitle(f"{title or _default_title(result)}: inputs")
    return fig


def estimate_plot(result, units: dict | None = None, title: str | None = None):
    """Fuzzy estimates ``f̂``, ``ĝ`` against the true ``f``, ``g`` along the trajectory."""
    units = _units_for(result, units)
    fig, axes = _grid(2, 1, 2.4, sharex=True)
    for ax, true, est, name in ((axes[0, 0], result.f, result.fhat, "f"), (axes[1, 0], result.g, result.ghat, "g")):
        ax.plot(result.t, true, label=rf"${name}$ (true)")
        ax.plot(result.t, est, "--", label=rf"$\hat{{{name}}}$")
        ax.legend(fontsize=8)
        ax.set_ylabel(rf"${name}$, $\hat{{{name}}}$ ({units[name]})")
    axes[1, 0].set_xlabel(f"t ({units['t']})")
    # smc's f̂, ĝ are the nominal f0, g0 (docs/equations.md §15.2)
    nominal = getattr(result, "controller", "ohinf") == "smc"
    fig.suptitle(f"{title or _default_title(result)}: " + ("the nominal model f0, g0 (dashed)" if nominal
                                                           else "fuzzy estimates"))
    return fig


#: The run figures of each controller kind: pid and fl have no observer and no estimates (docs/equations.md §15).
RUN_FIGURES = {"pid": ("tracking", "inputs"), "fl": ("tracking", "inputs")}

#: What the run figures read of a Result: :func:`fuzzyhinf.simulate`'s ``outputs`` of a run made to be drawn.
RUN_FIGURE_OUTPUTS = ("y", "y_m", "yd", "x", "xhat", "u", "v", "f", "g", "fhat", "ghat", "d", "u_plant")


def run_figures(result, units: dict | None = None, title: str | None = None) -> dict:
    """The run figures, keyed ``tracking``, ``observer``, ``inputs``, ``estimates`` (pid and fl: the first
    and the third only, :data:`RUN_FIGURES`; smc's estimates are its nominal model). They read the arrays
    and signals of :data:`RUN_FIGURE_OUTPUTS`."""
    plots = {"tracking": tracking_plot, "observer": observer_plot, "inputs": input_plot, "estimates": estimate_plot}
    keys = RUN_FIGURES.get(getattr(result, "controller", "ohinf"), tuple(plots))
    return {name: plots[name](result, units=units, title=title) for name in keys}


# --- fuzzy sets ----------------------------------------------------------------

def _input_units(design, units: dict) -> list:
    """Units of the fuzzy inputs ``(x̂1..x̂n, u, ..., u^(m−1))`` of a design."""
    return list(units["x"]) + list(units["ubar"])


def membership_plot(design, title: str | None = None, points: int = 401):
    """The fuzzy sets of a design, one panel per input of f̂'s partition (and of ĝ's own).

    A type-1 set is its Gaussian; an interval type-2 set (docs/equations.md §3.1) is drawn
    as its upper membership (solid), its lower membership (dashed) and the
    footprint of uncertainty between them (shaded).  Each panel spans the
    input's universe widened by three widths on either side.  The curves are
    evaluated by :func:`fuzzyhinf.fuzzy.membership_bounds` (the expressions
    the closed loop uses).
    """
    from .fuzzy import membership_bounds, set_centres

    panels = [("", j, fi) for j, fi in enumerate(design.fuzzy_inputs)]
    if design.g_inputs is not None:
        panels += [("ĝ: ", j, fi) for j, fi in enumerate(design.g_inputs)]
    units = _input_units(design, signal_units(design))
    fig, axes = _grid(len(panels), 1, 1.7)
    for row, (prefix, j, fi) in enumerate(panels):
        ax = axes[row, 0]
        spread = fi.fou.spread if fi.fou is not None and fi.fou.kind == "mean" else 0.0
        reach = 3 * max(fi.width, fi.fou.upper if fi.fou is not None and fi.fou.kind == "width" else 0.0) + spread
        z = np.linspace(fi.lo - reach, fi.hi + reach, points)
        lower, upper = membership_bounds(fi, z)
        for k in range(len(set_centres(fi))):
            colour = f"C{k % 10}"
            ax.plot(z, upper[:, k], color=colour, lw=1.3)
            if fi.fou is not None:
                ax.plot(z, lower[:, k], color=colour, lw=1.0, ls="--")
                ax.fill_between(z, lower[:, k], upper[:, k], color=colour, alpha=0.18, lw=0)
        ax.axvspan(fi.lo, fi.hi, color="0.9", zorder=0)
        unit = units[j] if j < len(units) else ""
        ax.set(ylim=(-0.03, 1.05), ylabel="μ", xlabel=f"{prefix}{fi.name}" + (f" ({unit})" if unit else ""))
    kind = ("interval type-2 sets: upper (solid), lower (dashed) membership" if design.interval_type2
            else "type-1 fuzzy sets")
    fig.suptitle(f"{title or design.name}: {kind}; grey: the universe")
    return fig


# --- output --------------------------------------------------------------------

def _png_bytes(fig, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def figure_png(fig, dpi: int = 110) -> bytes:
    """PNG bytes of a figure (a pyplot-managed figure is closed afterwards)."""
    data = _png_bytes(fig, dpi)
    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close(fig)
    return data


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write a figure as PNG (atomically)."""
    from .files import atomic_write_bytes
    return atomic_write_bytes(path, figure_png(fig, dpi))
