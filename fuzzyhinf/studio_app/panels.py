"""The panels of the studio page: controls, pole map, verdict and run.

Each panel owns its widgets and figures and knows how to show what the page
gives it; the page (:class:`~fuzzyhinf.studio_app.page.StudioPage`) owns the
state and decides what to show when.  The HTML of the verdict and of the
run is built off the page's event loop (:meth:`VerdictPanel.exact_html`,
:meth:`RunPanel.view`: plain functions of their inputs).
"""
from __future__ import annotations

import html
from functools import partial

import numpy as np

from ..extras import require
from ..formatting import eigenvalue_pairs_text, flag_text, metric_text
from . import analysis, figures
from .controls import LogControl
from .state import CASE_LETTERS

pn = require("panel", feature="the studio")

__all__ = ["ControlsPanel", "PoleMapPanel", "VerdictPanel", "RunPanel", "title_html", "CASE_NAMES",
           "CONTROLLER_LABELS"]

CASE_NAMES = {"A": "ideal", "B": "sine disturbance", "C": "pulse disturbance", "D": "measurement noise",
              "E": "data loss", "F": "dead-zone", "G": "sensitivity (×0.9)", "H": "saturation",
              "I": "backlash", "J": "input delay"}
CONTROLLER_LABELS = {"proposed": "OH∞IAZTSFC (proposed)", "competitor": "OIAFTSFC (competitor)", "pid": "PID",
                     "smc": "SMC", "fl": "FL (bound)"}
#: What each button's controller knows of the plant (:data:`fuzzyhinf.kinds.KIND_FACTS`), shown beside the buttons.
_KNOWS = "".join(f"<li><b>{label}</b>: {facts}</li>" for label, facts in (
    ("OH∞IAZTSFC, OIAFTSFC", "know nothing of the plant (they learn f and g)"), ("PID", "knows nothing of the plant"),
    ("SMC", "knows the nominal model"), ("FL", "knows the exact model and the true state: the bound, not realisable")))

_CSS = """
.fh-verdict p, .fh-metrics p {margin: 0.2em 0;}
.fh-spr {font-size: 1.4em; font-weight: bold;}
.fh-yes {color: #1e8449;} .fh-no {color: #c0392b;} .fh-pending {color: #7f8c8d;}
.fh-message {color: #922b21; background: #fdedec; border-left: 4px solid #c0392b; padding: 4px 8px; margin: 4px 0;}
.fh-metrics table {border-collapse: collapse; font-size: 1.05em;}
.fh-metrics th, .fh-metrics td {border-bottom: 1px solid #ddd; padding: 2px 10px; text-align: left;}
.fh-metrics td {font-family: monospace;}
.fh-command code {font-size: 0.85em; word-break: break-all;}
.fh-warning {color: #7e5109; background: #fef5e7; border-left: 4px solid #e67e22; padding: 2px 8px;}
"""


def _esc(value) -> str:
    return html.escape(str(value), quote=True)


def title_html(design, source: str) -> str:
    """The page's title: the base design, its plant and its path as given (``source``)."""
    d = design
    return (f"<h2>fuzzyhinf studio — {_esc(d.name)}</h2><p>Plant <b>{_esc(d.plant_model)}</b> "
            f"(n = {d.n}, m = {d.m}), {d.rules} rules, {_esc(d.observer_form)}-form observer, "
            f"T = {d.T:g} s, dt = {d.dt:g} s; base design: <code>{_esc(source)}</code></p>")


class ControlsPanel:
    """The left column: poles, the log controls, case, controller, Save/Load, messages, the command.

    Parameters
    ----------
    state : StudioState
        The values the log controls start from.
    on_poles : callable(field, event)
        A pole list was typed (``field`` ``"poles"`` or ``"observer_poles"``).
    on_number : callable(key, text)
        A log control's value was given.
    on_choice : callable(field, event)
        The case or the controller was chosen (``field`` ``"case"`` or ``"controller"``).
    on_load : callable(event)
        A design file was chosen for Load.
    save_file : callable() -> file-like
        The file Save downloads.
    on_sample_time : callable(event), optional
        A sample time was typed (the box is shown only with it).
    """

    def __init__(self, state, on_poles, on_number, on_choice, on_load, save_file, on_sample_time=None):
        self.poles_text = pn.widgets.TextInput(label="Poles of A1 (give K)", css_classes=["fh-text-poles"],
                                               sizing_mode="stretch_width")
        self.observer_text = pn.widgets.TextInput(label="Observer poles (give K0)",
                                                  css_classes=["fh-text-observer_poles"], sizing_mode="stretch_width")
        self.poles_text.param.watch(partial(on_poles, "poles"), "value")
        self.observer_text.param.watch(partial(on_poles, "observer_poles"), "value")
        self.logs = {
            "alpha": LogControl("alpha", "α of L(s) = (s+α)^(n−1) (1/s)", state.alpha, on_number),
            "lambda": LogControl("lambda", "λ (H∞ term u_h = −ẽ1/λ)", state.lam, on_number),
            "gamma1": LogControl("gamma1", "γ1 (θ_f law)", state.gamma[0], on_number),
            "gamma2": LogControl("gamma2", "γ2 (θ_g law)", state.gamma[1], on_number),
        }
        self.case_select = pn.widgets.Select(label="Case (docs/simulation.md)", css_classes=["fh-case"],
                                             options={f"{c}: {CASE_NAMES[c]}": c for c in CASE_LETTERS})
        self.case_select.param.watch(partial(on_choice, "case"), "value")
        self.sample_time_text = pn.widgets.TextInput(
            label="Sample time (s), empty = continuous", placeholder="continuous", css_classes=["fh-text-sample_time"],
            description="Run the sampled-data controller (docs/deployment.md) and check its loop over one period "
                        "(docs/guarantees.md): an integer multiple of dt", sizing_mode="stretch_width")
        if on_sample_time is not None:
            self.sample_time_text.param.watch(on_sample_time, "value")
        self.controller_choice = pn.widgets.RadioButtonGroup(
            label="Controller", options={v: k for k, v in CONTROLLER_LABELS.items()}, css_classes=["fh-controller"])
        self.controller_choice.param.watch(partial(on_choice, "controller"), "value")
        self.save_button = pn.widgets.FileDownload(callback=save_file, filename="design.json",
                                                   label="Save design", color="primary", embed=False,
                                                   css_classes=["fh-save"])
        self.load_input = pn.widgets.FileInput(accept=".json", multiple=False, css_classes=["fh-load"])
        self.load_input.param.watch(on_load, "value")
        self.messages = pn.pane.HTML("", sizing_mode="stretch_width", stylesheets=[_CSS])
        self.command = pn.pane.HTML("", sizing_mode="stretch_width", stylesheets=[_CSS])
        self.layout = pn.Column(
            self.poles_text, self.observer_text, *(c.layout for c in self.logs.values()), self.case_select,
            *([self.sample_time_text] if on_sample_time is not None else []),
            pn.pane.HTML("<b>Controller</b>"), self.controller_choice,
            pn.pane.HTML(f'<ul class="fh-knows" style="margin:0;font-size:0.85em">{_KNOWS}</ul>'),
            pn.Row(self.save_button, pn.Column(pn.pane.HTML("<b>Load design</b>"), self.load_input)),
            self.messages, self.command, width=380)

    def show(self, state, input_errors: dict, competitor_only: bool) -> None:
        """Put ``state`` into the controls, except those holding a refused value (``input_errors``)."""
        if "poles" not in input_errors:
            self.poles_text.value = ", ".join(state.poles)
        if "observer_poles" not in input_errors:
            self.observer_text.value = ", ".join(state.observer_poles)
        for key, text in (("alpha", state.alpha), ("lambda", state.lam), ("gamma1", state.gamma[0]),
                          ("gamma2", state.gamma[1])):
            if key not in input_errors:
                self.logs[key].show(text)
        self.case_select.value = state.case
        if "sample_time" not in input_errors:
            self.sample_time_text.value = state.sample_time
        self.controller_choice.value = state.controller
        self.controller_choice.disabled = competitor_only

    def show_messages(self, items) -> None:
        """The messages (notes, refused inputs, the placement error), one box each."""
        self.messages.object = "".join(f'<div class="fh-message">{_esc(m)}</div>' for m in items)

    def show_placed(self, placed, file_name: str) -> None:
        """A placed design: Save enabled (as ``file_name``) and the equivalent command."""
        self.save_button.disabled = False
        self.save_button.filename = file_name
        cmd = " ".join(["fuzzyhinf", *placed.command])
        self.command.object = (f'<div class="fh-command">Equivalent command (writes the same file as Save):<br>'
                               f"<code>{_esc(cmd)}</code></div>")

    def show_invalid(self) -> None:
        """No placed design: nothing to save, no command."""
        self.save_button.disabled = True
        self.command.object = ""


class PoleMapPanel:
    """The s-plane with the draggable poles (:func:`fuzzyhinf.studio_app.figures.pole_map`).

    Parameters
    ----------
    on_drag : callable(which, attr, old, new)
        Bokeh's callback when the ``"poles"`` or ``"observer"`` points changed.
    """

    def __init__(self, on_drag):
        self.figure, self.sources, _ = figures.pole_map()
        for key in ("poles", "observer"):
            self.sources[key].on_change("data", partial(on_drag, key))

    def show(self, state, n: int, loop=None, alpha=None, origin: str = "typed", effective=None) -> None:
        """A1's and the observer's poles, the error loop's eigenvalues, the zeros of L(s) (at −α, for n ≥ 2)
        and the effective tracking poles (``effective``, read-only; none without u_s).

        The view follows the points, except after a drag that kept every point in view.
        """
        values = {}
        for key, field in (("poles", "poles"), ("observer", "observer_poles")):
            try:
                values[key] = [complex(p) for p in getattr(state, field)]
            except ValueError:
                values[key] = []
        values["loop"] = [] if loop is None else list(loop)
        values["zeros"] = [] if alpha is None or n < 2 else [complex(-float(alpha), 0.0)]
        values["effective"] = [] if effective is None else list(effective)
        for key, vals in values.items():
            self.sources[key].data = figures.points(vals)
        everything = [z for vals in values.values() for z in vals]
        (x0, x1), (y0, y1) = figures.pole_ranges(everything)
        xr, yr = self.figure.x_range, self.figure.y_range
        outside = any(not (xr.start <= z.real <= xr.end and yr.start <= z.imag <= yr.end) for z in everything)
        if origin != "drag" or outside:
            xr.start, xr.end, yr.start, yr.end = x0, x1, y0, y1

    def dragged(self, which: str, data: dict, current: list):
        """The poles after a drag of the ``which`` points to ``data``, or None when none moved, or
        ``current`` itself when a point was deleted (Backspace: the map must put it back).

        Conjugates follow, real poles stay real, values are rounded to the zoom.
        """
        xs, ys = list(data.get("x", [])), list(data.get("y", []))
        self.sources[which].selected.indices = []
        if len(xs) != len(current) or len(ys) != len(current):
            return current
        moved = [i for i in range(len(current)) if complex(xs[i], ys[i]) != current[i]]
        if not moved:
            return None
        x0, x1 = self.figure.x_range.start, self.figure.x_range.end
        step = 10.0 ** (np.floor(np.log10(max(abs(x1 - x0), 1e-12))) - 2)
        new = list(current)
        for i in moved:
            z = complex(round(xs[i] / step) * step, round(ys[i] / step) * step if current[i].imag else 0.0)
            if current[i].imag:
                partner = min((j for j in range(len(current)) if j != i),
                              key=lambda j: abs(current[j] - current[i].conjugate()), default=None)
                if partner is not None:
                    new[partner] = z.conjugate()
            new[i] = z
        return new


class VerdictPanel:
    """The verdict of the checks (numeric at once, then the exact proof and the KYP margin) and Re G(jω)."""

    def __init__(self):
        self.pane = pn.pane.HTML("", sizing_mode="stretch_width", height=320, stylesheets=[_CSS])
        self.freq_fig, self.freq_source = figures.frequency_figure()

    def show(self, text: str) -> None:
        self.pane.object = text

    def show_invalid(self, query: str) -> None:
        self.pane.object = (f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="invalid">'
                            f'<p class="fh-spr fh-pending">No verdict: the design cannot be placed</p></div>')
        self.freq_source.data = {"omega": [], "re_g": []}

    def show_quick(self, quick, query: str) -> None:
        """The cheap checks (:func:`fuzzyhinf.studio_app.analysis.quick_check`), saying the proof is running."""
        verdict = quick.sweep.verdict
        spr = "SPR: yes" if verdict else ("SPR: no" if verdict is False else "SPR: inconclusive")
        flag = "yes" if verdict else ("no" if verdict is False else "unknown")
        form = quick.observer_form
        self.pane.object = (
            f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="numeric" data-spr="{flag}">'
            f'<p class="fh-spr fh-pending">{spr}</p>'
            f"<p><i>numeric frequency sweep; the exact proof (docs/checks.md) is running…</i></p>"
            f"<p>A1 Hurwitz: {flag_text(quick.A1_hurwitz)} · A2 Hurwitz: {flag_text(quick.A2_hurwitz)}</p>"
            f"<p>Re G(jω) numerator: (exact proof running…)</p><p>KYP margin: (running…)</p>"
            f"<p>Error loop ({_esc(form)} form): {'stable' if quick.error_loop_stable else 'UNSTABLE'}; "
            f"eigenvalues {_esc(eigenvalue_pairs_text(quick.error_loop_eigenvalues))}</p>"
            f"{self.tracking_html(quick.A1_eigenvalues, quick.effective_eigenvalues, quick.compensation_gain)}"
            f"{self.sampled_html(quick.sampled, quick.sampled_error)}</div>")
        omega, re_g = analysis.frequency_curve(quick.sweep)
        self.freq_source.data = {"omega": omega.tolist(), "re_g": re_g.tolist()}

    @staticmethod
    def exact_html(query: str, check, kyp, kyp_done: bool) -> str:
        """The verdict pane of the exact checks (built on the worker: sympy's printing takes a while)."""
        proof, spr = check.proof, check.spr
        shown = proof.to_dict()
        if not spr:
            kyp_text = "none (not SPR)"
        elif not kyp_done:
            kyp_text = "(the LMI is being solved…)"
        elif kyp is not None:
            kyp_text = f"{metric_text(kyp.margin)} (P > 0, A2ᵀP + PA2 < 0, P B_c = C)"
        else:
            kyp_text = "no certificate found (the exact proof decides)"
        reasons = "".join(f"<p class=\"fh-no\">{_esc(r)}</p>" for r in proof.reasons)
        form = check.error_loop_form
        loop = check.error_loop_eigenvalues.get(form, [])
        return (
            f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="exact" data-spr="{flag_text(spr)}" '
            f'data-kyp="{"done" if kyp_done else "pending"}">'
            f'<p class="fh-spr {"fh-yes" if spr else "fh-no"}">SPR: {flag_text(spr)}</p>'
            f"<p><i>exact proof (docs/checks.md; sympy, rationals); H(s)L(s) = "
            f"({_esc(shown['numerator_expr'])}) / ({_esc(shown['denominator_expr'])})</i></p>"
            f"<p>A1 Hurwitz: {flag_text(check.A1_hurwitz)} · A2 Hurwitz: {flag_text(check.A2_hurwitz)}</p>"
            f"<p>Re G(jω) numerator: p(w) = {_esc(proof.re_numerator_expr)}, w = ω²</p>{reasons}"
            f"<p>KYP margin: {_esc(kyp_text)}</p>"
            f"<p>Error loop ({_esc(form)} form): {'stable' if check.error_loop_stable else 'UNSTABLE'}; "
            f"eigenvalues {_esc(eigenvalue_pairs_text(loop))}</p>"
            f"{VerdictPanel.tracking_html(check.A1_eigenvalues, check.effective_eigenvalues, check.compensation_gain)}"
            f"{VerdictPanel.sampled_html(*VerdictPanel._sampled_of(check))}"
            f"{VerdictPanel.warnings_html(check.warnings())}</div>")

    @staticmethod
    def tracking_html(placed, effective, gain) -> str:
        """The tracking poles: placed (A1) and effective (``A0 − B(K + P0K0)ᵀ``, docs/equations.md §4) with P0K0."""
        text = f"Tracking poles: placed (A1) {eigenvalue_pairs_text(placed)}; "
        if effective is None:
            text += "effective: the placed ones (no compensation term u_s)"
        else:
            text += (f"effective (A0 − B(K + P0K0)ᵀ, u_s on) {eigenvalue_pairs_text(effective)}, "
                     f"P0K0 = ({', '.join(metric_text(float(g)) for g in gain)})")
        return f'<p class="fh-poles">{_esc(text)}</p>'

    @staticmethod
    def sampled_html(sampled, error) -> str:
        """The sampled-data verdict (:func:`fuzzyhinf.sampled_check.check_sampled_loop`); nothing when continuous."""
        if error is not None:
            return f'<p class="fh-sampled" data-sampled="error">Sampled-data check: cannot be computed: {_esc(error)}</p>'
        if sampled is None:
            return ""
        stable = sampled.stable
        return (f'<p class="fh-sampled {"fh-yes" if stable else "fh-no"}" data-sampled="{"stable" if stable else "unstable"}" '
                f'data-radius="{sampled.spectral_radius!r}">Sampled-data loop at T_s = {sampled.sample_time:g} s '
                f"({sampled.substeps} RK4 substeps, linearised, θ = θ*): spectral radius "
                f"{sampled.spectral_radius:.6g}, {'stable' if stable else 'UNSTABLE'}</p>")

    @staticmethod
    def _sampled_of(check) -> tuple:
        """``(sampled, error)`` of an exact check: its own sampled check, or why there is none."""
        if check.sampled is not None or check.design.sample_period is None:
            return check.sampled, None
        return analysis.sampled_check(check.design)

    @staticmethod
    def warnings_html(warnings) -> str:
        """The theorem's premises estimated to fail (:meth:`fuzzyhinf.checks.DesignCheck.warnings`): warnings."""
        return "".join(f'<p class="fh-warning">Warning (a premise estimate, not a failed check): {_esc(w)}</p>'
                       for w in warnings)


class RunPanel:
    """The metrics of the run and y, u, v over time."""

    def __init__(self):
        self.pane = pn.pane.HTML("", sizing_mode="stretch_width", height=215, stylesheets=[_CSS])
        self.figures, self.source = figures.response_figures()

    def show(self, html_text: str, data: dict) -> None:
        self.pane.object = html_text
        self.source.data = data

    def show_invalid(self, query: str) -> None:
        self.pane.object = (f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="invalid">'
                            f"<p>No run: the design cannot be placed</p></div>")
        self.source.data = {k: [] for k in ("t", "y", "yd", "u", "v")}

    def show_failure(self, query: str, message: str) -> None:
        self.pane.object = (f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="failed">'
                            f'<p class="fh-no"><b>{_esc(message)}</b></p></div>')
        self.source.data = {k: [] for k in ("t", "y", "yd", "u", "v")}

    @staticmethod
    def view(query: str, result, seconds: float, kind: str) -> tuple:
        """The metrics pane and the y, u, v data of a run (built on the worker); ``kind`` the design's."""
        def shown(attr):
            value = getattr(result, attr)
            return "— (no observer)" if value is None and attr != "Ts" else metric_text(value)
        rows = "".join(f"<tr><th>{_esc(label)}</th><td class=\"fh-metric-{attr}\">{_esc(shown(attr))}</td></tr>"
                       for label, attr in analysis.METRIC_ROWS)
        from ..kinds import BASELINE_KINDS, kind_facts
        # docs/equations.md §15: what it knows; the checks shown are the placed design's
        baseline = kind in BASELINE_KINDS
        who = (kind_facts(kind).sentence() + " (the verdict is the placed fuzzy design's; a baseline has its own "
               "checks, docs/baselines.md)") if baseline else \
            CONTROLLER_LABELS["competitor" if kind == "oiaftsfc" else "proposed"]
        letter = result.case.split("+")[0]
        text = (
            f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="run">'
            f"<p><b>Case {_esc(result.case)}</b> ({_esc(CASE_NAMES.get(letter, ''))}), {_esc(who)}, "
            f"seed 0: {result.t.size - 1} RK4 steps of {result.dt:g} s, "
            f"{'continuous control' if result.sample_time is None else f'sampled every {result.sample_time:g} s'}, "
            f"{_esc(result.backend)}, "
            f"{1000 * seconds:.0f} ms</p><table>{rows}</table>"
            f"<p>Ts: 2 % settling time, s; J1 = ∫u² dt, J2 = ∫v² dt</p></div>")
        cut = analysis.decimate(result.t.size)
        index = np.r_[np.arange(result.t.size)[cut], result.t.size - 1]
        index = np.unique(index)
        u = result.u[index, 0] if result.u.shape[1] else result.v[index]  # m = 0: u is the law's v
        return text, {"t": result.t[index], "y": result.y[index], "yd": result.yd[index], "u": u,
                      "v": result.v[index]}
