"""Design reports: one self-contained HTML page and the same content as Markdown.

:func:`write_report` checks a design (docs/equations.md §7), simulates it over the
chosen cases and writes into a folder:

* ``report.html`` — self-contained (the PNG figures are embedded as data
  URIs), opens in any browser without the folder;
* ``report.md`` — the same text, with the figures as ``figures/*.png``;
* ``figures/*.png`` — pole maps, Re G(jω), and per case the paper's
  figures: y and y_d, x̂ against x, u and u^(m), f̂ against f and ĝ against g.
"""
from __future__ import annotations

import base64
import html
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .design import Design
from .files import atomic_write_bytes, atomic_write_text
from .formatting import number_text, value_text

__all__ = ["write_report", "ReportFiles", "ReportDocument", "estimate_motion", "estimate_note", "HARDLY_MOVES",
           "sample_time_sweep", "SWEEP_MULTIPLES", "DEGRADATION"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:960px;margin:2em auto;
padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f3f3f3}pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.85em}
img{max-width:100%;border:1px solid #eee;margin:.3em 0}.pass{color:#0a0}.fail{color:#c00}
td.pass,td.fail{font-weight:bold}.verdict{font-size:1.25em;padding:.5em .8em;border-radius:4px;margin:1em 0}
.verdict.pass{background:#e7f6e7;border:1px solid #0a0}.verdict.fail{background:#fbe7e7;border:1px solid #c00}
"""

#: Table cells rendered in the verdict colours (green, red) in the HTML report.
_VERDICT_CELLS = {"PASS": "pass", "FAIL": "fail"}


@dataclass
class ReportFiles:
    """Paths written by :func:`write_report`."""

    html: Path
    markdown: Path
    figures: list = field(default_factory=list)
    #: Whether every design check of docs/equations.md §7 passed.
    check_passed: bool = True
    #: Cases whose run diverged.
    diverged: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """The checks passed and no run diverged."""
        return self.check_passed and not self.diverged


class ReportDocument:
    """Collects a report once and renders it as HTML (figures embedded) and as Markdown.

    Add parts in reading order with :meth:`h`, :meth:`p`, :meth:`pre`,
    :meth:`table` and :meth:`img` (PNG bytes); :meth:`html` gives a
    self-contained page, :meth:`markdown` the same text with the figures as
    ``figures/NAME``.  Shared by the design report and
    :mod:`fuzzyhinf.ensemble_report`, so both look alike.
    """

    def __init__(self):
        self.parts = []  # (kind, payload)

    def h(self, level, text):
        self.parts.append(("h", (level, text)))

    def p(self, text):
        self.parts.append(("p", text))

    def pre(self, text):
        self.parts.append(("pre", text))

    def table(self, head, rows):
        self.parts.append(("table", (head, rows)))

    def img(self, name, png, alt):
        self.parts.append(("img", (name, png, alt)))

    def verdict(self, passed: bool, text: str, at: int | None = None):
        """The verdict, PASS (green) or FAIL (red), and a sentence; ``at`` inserts it at that part index
        (a report puts it under its title once everything below is known)."""
        part = ("verdict", (bool(passed), text))
        self.parts.insert(len(self.parts) if at is None else at, part)

    def html(self, title: str) -> str:
        out = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
               f"<style>{_CSS}</style></head><body>"]
        for kind, x in self.parts:
            if kind == "h":
                out.append(f"<h{x[0]}>{html.escape(x[1])}</h{x[0]}>")
            elif kind == "p":
                out.append(f"<p>{html.escape(x)}</p>")
            elif kind == "pre":
                out.append(f"<pre>{html.escape(x)}</pre>")
            elif kind == "table":
                head, rows = x
                out.append("<table><tr>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in head) + "</tr>")
                out += ["<tr>" + "".join(_cell(c) for c in r) + "</tr>" for r in rows]
                out.append("</table>")
            elif kind == "verdict":
                passed, text = x
                word = "PASS" if passed else "FAIL"
                out.append(f"<p class='verdict {_VERDICT_CELLS[word]}'><strong>{word}</strong> — "
                           f"{html.escape(text)}</p>")
            elif kind == "img":
                name, png, alt = x
                data = base64.b64encode(png).decode("ascii")
                out.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(alt)}'>"
                           f"<figcaption>{html.escape(alt)}</figcaption></figure>")
        out.append("</body></html>")
        return "\n".join(out)

    def markdown(self) -> str:
        out = []
        for kind, x in self.parts:
            if kind == "h":
                out.append("#" * x[0] + " " + x[1])
            elif kind == "p":
                out.append(x)
            elif kind == "pre":
                out.append("```text\n" + x + "\n```")
            elif kind == "table":
                head, rows = x
                out.append("| " + " | ".join(map(str, head)) + " |\n|" + "---|" * len(head))
                out[-1] += "".join("\n| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows)
            elif kind == "img":
                name, _, alt = x
                out.append(f"![{alt}](figures/{name})")
            elif kind == "verdict":
                passed, text = x
                out.append(f"**Verdict: {'PASS' if passed else 'FAIL'}** — {text}")
        return "\n\n".join(out) + "\n"


def _cell(c) -> str:
    """A table cell of the HTML report; PASS and FAIL in the verdict colours."""
    text = str(c)
    style = _VERDICT_CELLS.get(text)
    return f"<td class='{style}'>{html.escape(text)}</td>" if style else f"<td>{html.escape(text)}</td>"


_number = number_text  # every number of the report: a decimal (fuzzyhinf.formatting), never p/q
_value = value_text


def _theta0(value) -> str:
    if np.ndim(value) == 0:
        return _number(value)
    v = np.asarray(value, dtype=float)
    return f"per rule, {_number(v.min())} … {_number(v.max())}"


def _footprint_text(fi) -> str:
    """``", FOU δ ∈ [0.4, 0.6]"`` / ``", FOU centre ± 0.1"`` for an interval type-2 input, else ``""``."""
    if fi.fou is None:
        return ""
    if fi.fou.kind == "width":
        return f", FOU δ ∈ [{_number(fi.fou.lower)}, {_number(fi.fou.upper)}]"
    return f", FOU centre ± {_number(fi.fou.spread)}"


def _fuzzy_partition(inputs) -> str:
    return "; ".join(f"{fi.name} ∈ [{_number(fi.lo)}, {_number(fi.hi)}], {fi.sets} sets, δ = {_number(fi.width)}"
                     f"{_footprint_text(fi)}" for fi in inputs)


def _fuzzy_system(d: Design) -> str:
    """The antecedents' type and the type reducer (docs/equations.md §3.1)."""
    if not d.interval_type2:
        return "type-1"
    if d.type_reduction == "nie_tan":
        return "interval type-2, Nie–Tan type reduction"
    return f"interval type-2, BMM type reduction, η = {_number(d.bmm_weight)}"


def _case_rows(d: Design) -> list:
    """One row per case B–J: the parameters it runs with, those the design leaves out marked "(default)"."""
    from .errors import DesignError
    from .scenarios import CASE_LETTERS, build_scenario, case_section

    rows, written = [], d.cases or {}
    for letter, (name, _) in CASE_LETTERS.items():
        if name is None:
            continue
        if letter in "IJ":  # their defaults come from the u universe and dt
            try:
                block = build_scenario(d, letter).components[0]
            except DesignError as exc:
                rows.append((f"case {letter} ({name})", f"— ({exc.expected})"))
                continue
            key = "h" if letter == "I" else "tau"
            sec, default = {key: getattr(block, key)}, key not in written.get(name, {})
        else:
            sec, default = case_section(d, name)
        text = "— (not in the design; the case has no default)" if sec is None else \
            _value(sec) + (" (default)" if default else "")
        rows.append((f"case {letter} ({name})", text))
    return rows


def _plant_rows(d: Design) -> list:
    """The plant: its model and parameters; for a plant written in the file, its f and g as written."""
    plant = d.document.get("plant", {})
    if plant.get("model") == "expression":
        control = {1: "u'", 2: "u''"}.get(d.m, f"u^({d.m})")
        return [("plant", f"written in the design file (x{d.n}' = f + g·{control} + d)"),
                ("f(x, ū)", plant.get("f", "")), ("g(x, ū)", plant.get("g", "")),
                ("plant parameters", _value(d.plant_params) if d.plant_params else "none")]
    return [("plant", f"{d.plant_model} ({_value(d.plant_params) if d.plant_params else 'default parameters'})")]


def _baseline_rows(d: Design) -> list:
    """The controller's rows of a baseline's design table (docs/equations.md §15)."""
    ctl = d.document["controller"]
    if d.kind == "pid":
        p = ctl["pid"]
        rows = [("K_P, K_I, K_D", ", ".join(_number(getattr(d.pid, k)) for k in ("kp", "ki", "kd"))),
                ("T_f (derivative filter)", f"{_number(d.pid.tf)} s")]
        if d.m:
            rows.append(("T_r (roll-off, u = u_c/(T_r s + 1)^m)", f"{_number(d.pid.tr)} s"))
        rows.append(("anti-windup", _value(p["anti_windup"]) if "anti_windup" in p else "off"))
        return rows
    if d.kind == "fl":
        return [("K = (k_n..k_1)", _value(d.K)), ("uses", "the run's own f, g and the true state x")]
    s = d.smc
    surface = _value(ctl["smc"]["poles"]) if "poles" in ctl["smc"] else "—"
    return [("sliding poles", surface), ("surface coefficients (c_1..c_(n−1))", _value(s.coefficients)),
            ("k_l, k_s, φ", f"{_number(s.k_linear)}, {_number(s.k_switch)}, {_number(s.boundary)}"),
            ("K0 realisable (model-form observer)", _value(d.observer_gain)),
            ("nominal model f0, g0", f"{d.plant_model} ({_value(s.nominal) if s.nominal else 'default parameters'})")]


def _design_rows(d: Design) -> list:
    """Rows ``[field, value]`` of the design table, every value formatted for reading."""
    if d.is_baseline:
        from .kinds import kind_facts
        rows = [("name", d.name), *_plant_rows(d), ("n, m", f"{d.n}, {d.m}"),
                ("controller", kind_facts(d.kind).sentence()), *_baseline_rows(d),
                ("dt, T", f"{_number(d.dt)} s, {_number(d.T)} s ({d.steps} RK4 steps)"),
                ("x(0)" + (", x̂(0)" if d.kind == "smc" else "") + ", ū(0)",
                 f"{_value(d.x0)}, " + (f"{_value(d.xhat0)}, " if d.kind == "smc" else "")
                 + (_value(d.u0) if d.m else "none (m = 0: no input chain, u = v)")),
                ("reference", _value(d.reference)), ("divergence bound", _number(d.divergence_bound)),
                *_case_rows(d)]
        return [list(r) for r in rows]
    rows = [
        ("name", d.name), *_plant_rows(d), ("n, m", f"{d.n}, {d.m}"),
        ("controller", d.kind), ("K = (k_n..k_1)", _value(d.K)),
        ("K0 as written", f"{_value(d.K0_written)} ({d.observer_convention} convention)"),
        ("K0 realisable", _value(d.observer_gain)), ("observer form", d.observer_form),
        ("α, L(s) = (s+α)^(n−1)", _number(d.alpha)), ("λ", _number(d.lam)), ("γ", _value(d.gamma)),
        ("compensation u_s", _value(d.compensation)),
        ("fuzzy system", _fuzzy_system(d)), ("fuzzy inputs", _fuzzy_partition(d.fuzzy_inputs)),
    ]
    if d.g_inputs:
        rows.append(("fuzzy inputs of ĝ", _fuzzy_partition(d.g_inputs)))
    rows += [
        ("rules M", str(d.rules)), ("θ_f(0), θ_g(0)", f"{_theta0(d.theta_f0)}, {_theta0(d.theta_g0)}"),
        ("M_f, M_g, ε", f"{_number(d.M_f)}, {_number(d.M_g)}, {_number(d.epsilon)}"),
        ("θ_g regressor", d.g_regressor),
    ]
    if hasattr(d, "step_projection"):
        rows.append(("projection after every step", _value(d.step_projection)))
    rows += [
        ("dt, T", f"{_number(d.dt)} s, {_number(d.T)} s ({d.steps} RK4 steps)"),
        ("x(0), x̂(0), ū(0)", f"{_value(d.x0)}, {_value(d.xhat0)}, "
                             + (_value(d.u0) if d.m else "none (m = 0: no input chain, u = v)")),
        ("reference", _value(d.reference)), ("divergence bound", _number(d.divergence_bound)),
        *_case_rows(d),
    ]
    return [list(r) for r in rows]


#: An estimate "hardly moves" when its range over the run (max − min) is at
#: most this fraction of the largest magnitude of the true function.
HARDLY_MOVES = 0.05

_METRIC_HEAD = ["case", "MSE", "MSÊ", "MSẼ", "J1", "J2", "Ts (s)"]


def _captions(result) -> dict:
    """Figure captions of a run, naming the d(t) and actuator-output panels when the run has them."""
    from .plotting import actuator_name
    d, u_plant = result.signals.get("d"), result.signals.get("u_plant")
    disturbed = d is not None and bool(np.any(np.asarray(d) != 0))
    m = result.u.shape[1]
    u = result.u[:, 0] if m else result.v  # m = 0: the law's v is u itself
    dead_zone = u_plant is not None and not np.allclose(u_plant, u)
    zoomed = result.t[-1] > 0.4  # tracking_plot's default zoom: the first 0.2 s, when the run is long enough
    return {"tracking": "output y and reference y_d" + (" over the run and over the first 0.2 s" if zoomed else "")
                        + ("; below, the disturbance d(t)" if disturbed else ""),
            "observer": "observer states x̂ against x",
            "inputs": ("controller input u" if m else "controller input u = v (m = 0)")
                      + (f", the actuator output {actuator_name(result.case)}" if dead_zone else "")
                      + (" and u^(m)" if m else ""),
            "estimates": "f̂ against f and ĝ against g along the trajectory"}


def estimate_motion(result) -> dict:
    """How much the fuzzy estimates and their consequent parameters moved in a run.

    Parameters
    ----------
    result : Result
        Needs ``f, g, fhat, ghat`` (shape (N+1,)) and ``theta_f, theta_g``
        (shape (N+1, M)).

    Returns
    -------
    dict
        For ``"f"`` and ``"g"``: ``theta_change`` = max over t and i of
        ``|θ_i(t) − θ_i(0)|``, ``theta_final_change`` = max_i
        ``|θ_i(T) − θ_i(0)|``, ``theta_scale`` = max_i ``|θ_i(0)|``,
        ``estimate_range`` = max − min of the estimate, ``true_size`` =
        max |value| of the true function, and ``hardly_moves`` =
        ``estimate_range <= HARDLY_MOVES · true_size``.
    """
    out = {}
    for name in ("f", "g"):
        theta = np.asarray(getattr(result, f"theta_{name}"), dtype=float)
        est, true = np.asarray(getattr(result, f"{name}hat")), np.asarray(getattr(result, name))
        moved = np.abs(theta - theta[0])
        size = float(np.max(np.abs(true)))
        out[name] = {"theta_change": float(moved.max()), "theta_final_change": float(moved[-1].max()),
                     "theta_scale": float(np.abs(theta[0]).max()), "estimate_range": float(np.ptp(est)),
                     "true_size": size, "hardly_moves": float(np.ptp(est)) <= HARDLY_MOVES * size}
    return out


def _theta_change_text(name: str, m: dict) -> str:
    text = f"{m['theta_change']:.3g} for θ_{name}"
    if m["theta_scale"] > 0:
        share = 100 * m["theta_change"] / m["theta_scale"]
        text += f" ({share:.3g} % of max_i |θ_{name},i(0)| = {m['theta_scale']:.3g})"
    return text


_HAT = {"f": "f̂", "g": "ĝ"}


def estimate_note(result) -> str | None:
    """A sentence for under the f̂/ĝ figure when an estimate hardly moves (None otherwise)."""
    motion = estimate_motion(result)
    still = [name for name in ("f", "g") if motion[name]["hardly_moves"]]
    if not still:
        return None
    spans = "; ".join(f"{_HAT[n]} spans {motion[n]['estimate_range']:.3g} while |{n}| reaches "
                      f"{motion[n]['true_size']:.3g}" for n in still)
    which = " and ".join(_HAT[n] for n in still)
    return (f"{which} hardly move{'s' if len(still) == 1 else ''} over the run ({spans}). "
            f"The largest change of a consequent parameter, max over t and i of |θ_i(t) − θ_i(0)|, is "
            f"{_theta_change_text('f', motion['f'])} and {_theta_change_text('g', motion['g'])}.")


class _Figures:
    """Writes figures as ``out/figures/NAME`` and adds them to the document."""

    def __init__(self, out: Path, doc: ReportDocument):
        self.out, self.doc, self.paths = out, doc, []

    def add(self, name: str, fig, alt: str) -> None:
        from .plotting import figure_png
        png = figure_png(fig)
        self.paths.append(atomic_write_bytes(self.out / "figures" / name, png))
        self.doc.img(name, png, alt)


def _checks_section(figures: _Figures, design: Design, check) -> None:
    from .check_report import format_report
    from .plotting import pole_map, re_g_plot

    doc = figures.doc
    doc.h(2, "Checks (docs/checks.md)")
    doc.table(["check", "verdict"], [
        ["H(s)L(s) strictly positive real (exact proof)", "yes" if check.spr else "NO"],
        ["A1 = A0 − B Kᵀ Hurwitz", "yes" if check.A1_hurwitz else "NO"],
        ["A2 = A0 − K0 Cᵀ Hurwitz", "yes" if check.A2_hurwitz else "NO"],
        [f"linearised error loop ({design.observer_form} form) stable", "yes" if check.error_loop_stable else "NO"],
        ["numeric sweep agrees", {True: "yes", False: "NO", None: "inconclusive"}[check.sweep_agrees]],
        ["KYP certificate", "found" if check.kyp is not None else "none"],
        ["overall", "PASS" if check.passed else "FAIL"],
    ])
    from .formatting import eigenvalues_text as format_poles

    effective = "the placed ones (no compensation term)" if check.effective_eigenvalues is None else \
        format_poles(check.effective_eigenvalues)
    doc.table(["tracking poles (1/s)", "eigenvalues"], [
        ["placed: A1 = A0 − B Kᵀ", format_poles(check.A1_eigenvalues)],
        ["effective: A0 − B(K + P0K0)ᵀ (what the law feeds back)", effective],
        ["P0K0 (realisable K0)", "—" if check.compensation_gain is None else
         ", ".join(f"{g:.6g}" for g in check.compensation_gain)],
    ])
    doc.p("What PASS proves: premises (a) and (b) of the paper's theorem, and the frozen-θ linearised loop "
          "(docs/guarantees.md); the other premises:")
    doc.table(["premise (docs/guarantees.md)", "status", "holds", "detail"],
              [[f"({p.key}) {p.premise}", p.status,
                {True: "yes", False: "WARNING" if p.warning else "no", None: "unknown"}[p.holds], p.detail]
               for p in check.premises])
    from .spr import exact_text, re_numerator_text

    pr = check.proof
    doc.p(f"Re G(jω) numerator in w = ω²: p(w) = {re_numerator_text(pr)}; p(0) = {_number(pr.value_at_zero)}; "
          f"lim ω² Re G(jω) = {_number(pr.high_frequency_limit)}; non-negative real roots: "
          f"{', '.join(exact_text(w) for w in pr.witnesses) if pr.witnesses else 'none'}.")
    doc.pre(format_report(check))
    figures.add("poles.png", pole_map(check, title=design.name),
                "Eigenvalues of A1, A2 and of the linearised error loop")
    figures.add("re_g.png", re_g_plot(check, title=design.name), "Re H(jω)L(jω) over frequency")


def _baseline_checks_section(figures: _Figures, design: Design, check) -> None:
    """The checks of a baseline (:mod:`fuzzyhinf.baseline_verification`): those of its kind, or none for pid."""
    from .baseline_verification import applicable_checks_text
    doc = figures.doc
    doc.h(2, "Checks (docs/baselines.md)")
    doc.p("The checks of docs/equations.md §7 (H(s)L(s) SPR, the KYP certificate, the adaptive law's error loop) belong to the fuzzy "
          "controllers; " + applicable_checks_text(design.kind) + ".")
    if check.items:
        doc.table(["check", "verdict", "detail"],
                  [[name, "yes" if ok else "NO", detail] for name, ok, detail in check.items]
                  + [["overall", "PASS" if check.passed else "FAIL", ""]])


def _case_title(case: str) -> str:
    from .scenarios import CASE_LETTERS
    parts = [CASE_LETTERS[c][1] for c in case.split("+") if c in CASE_LETTERS]
    return f"Case {case}: " + "; ".join(parts) if parts else f"Case {case}"


def _metric_row(case: str, s: dict) -> list:
    ts = "not settled" if s["Ts"] is None else f"{s['Ts']:.4g}"
    return [case, *("—" if s[k] is None else f"{s[k]:.4g}" for k in ("MSE", "MSEhat", "MSEtilde", "J1", "J2")), ts]


def _case_section(figures: _Figures, design: Design, case: str, seed: int, options: dict) -> list:
    """Simulate one case, add its metrics, figures and notes; return its metrics row."""
    from .plotting import run_figures, signal_units
    from .simulation import SimulationDiverged, simulate

    figures.doc.h(3, _case_title(case))
    try:
        r = simulate(design, case=case, seed=seed, **options)
    except SimulationDiverged as exc:
        figures.doc.p(f"The run diverged: {exc}")
        return [case, "diverged", "", "", "", "", ""]
    row = _metric_row(case, r.summary())
    figures.doc.table(_METRIC_HEAD, [row])
    if not design.is_baseline:  # a baseline has no fuzzy inputs
        figures.doc.table(["fuzzy input", "universe", "time outside", "largest excursion (value reached)"],
                          _universe_rows(r.universes))
    runs = run_figures(r, units=signal_units(design), title=f"{design.name}, case {case}")
    captions = _captions(r)
    for key, fig in runs.items():
        figures.add(f"case{case.replace('+', '')}_{key}.png", fig, f"Case {case}: {captions[key]}")
    note = None if design.is_baseline else estimate_note(r)
    if note:
        figures.doc.p(note)
    return row


def _universe_rows(universes: dict) -> list:
    """Per fuzzy input: its universe, the share of the run outside it, the largest excursion (premise (c))."""
    rows = []
    for name, u in universes.items():
        lo, hi = u["range"]
        beyond = "—" if u["value"] is None else f"{u['largest_excursion']:.4g} ({u['value']:.4g})"
        rows.append([name, f"[{lo:g}, {hi:g}]", f"{100 * u['fraction_outside']:.4g} %", beyond])
    return rows


#: Sample periods of the report's sweep (docs/equations.md §14), as multiples of the design's dt.
SWEEP_MULTIPLES = (1, 2, 5, 10, 20, 50)
#: Relative MSE increase against continuous control beyond which tracking counts as degraded.
DEGRADATION = 0.10


def sample_time_sweep(design: Design, case: str = "A", seed: int = 0, multiples=SWEEP_MULTIPLES,
                      **simulate_options) -> list:
    """Simulate continuous control and the sampled-data controller at several sample times (docs/equations.md §14).

    Parameters
    ----------
    design : Design
    case : str, default "A"
    seed : int, default 0
    multiples : sequence of int, default :data:`SWEEP_MULTIPLES`
        Sample times ``T_s = q · dt``; those longer than the run's horizon T
        are left out (such a controller would never sample within the run).
    **simulate_options
        Passed to :func:`fuzzyhinf.simulate` (``T``, ``compile`` ...).

    Returns
    -------
    list of dict
        The continuous run first (``"sample_time": None``), then one per q:
        ``sample_time`` (s), ``multiple`` (q), ``MSE``, ``J2``, ``Ts`` (s or
        None), ``diverged`` (bool; the metrics None), ``degraded`` (MSE more
        than :data:`DEGRADATION` above the continuous run's, or diverged).
    """
    from .design import parse_design
    from .simulation import SimulationDiverged, simulate

    continuous = design  # the reference run is continuous control, also for a design that samples
    if "sampling" in design.document.get("simulation", {}):
        document = design.to_document()
        del document["simulation"]["sampling"]
        continuous = parse_design(document, source=design.source)
    dt = simulate_options.get("dt") or design.dt
    horizon = simulate_options.get("T") or design.T
    multiples = [q for q in multiples if q * dt <= horizon * (1 + 1e-12)]

    def run(q):
        row = {"sample_time": None if q is None else q * dt, "multiple": q}
        try:
            r = simulate(continuous, case, seed=seed, sample_time=row["sample_time"],
                         **{"outputs": (), **simulate_options})  # the metrics alone
        except SimulationDiverged:
            return dict(row, MSE=None, J2=None, Ts=None, diverged=True)
        return dict(row, MSE=r.MSE, J2=r.J2, Ts=r.Ts, diverged=False)

    rows = [run(None)]
    base = rows[0]["MSE"]
    for q in multiples:
        row = run(int(q))
        row["degraded"] = row["diverged"] or (base is not None and row["MSE"] > (1 + DEGRADATION) * base)
        rows.append(row)
    rows[0]["degraded"] = False
    return rows


def sweep_table(rows: list) -> tuple:
    """The rows of :func:`sample_time_sweep` as a table and the verdict sentence.

    Returns
    -------
    header : list of str
    table : list of list of str
        One row per run: sample time T_s, MSE, J2, settling time Ts, degraded.
    verdict : str
        Up to which sample time tracking stays within :data:`DEGRADATION` of continuous control.
    """
    table = []
    for r in rows:
        ts = "continuous" if r["sample_time"] is None else f"{r['sample_time']:.4g} ({r['multiple']}·dt)"
        if r["diverged"]:
            table.append([ts, "diverged", "", "", "yes"])
            continue
        settle = "not settled" if r["Ts"] is None else f"{r['Ts']:.4g}"
        table.append([ts, f"{r['MSE']:.4g}", f"{r['J2']:.4g}", settle, "yes" if r["degraded"] else "no"])
    pct = f"{DEGRADATION * 100:g} %"
    first_bad = next((r["sample_time"] for r in rows[1:] if r["degraded"]), None)
    good = [r["sample_time"] for r in rows[1:] if first_bad is None or r["sample_time"] < first_bad]
    if first_bad is None:
        verdict = (f"Tracking stays within {pct} of continuous control at every period tried "
                   f"(up to {good[-1]:.4g} s).")
    elif good:
        verdict = (f"Tracking stays within {pct} of continuous control up to a sample time of {good[-1]:.4g} s "
                   f"and degrades from {first_bad:.4g} s on.")
    else:
        verdict = f"Tracking degrades by more than {pct} already at a sample time of {first_bad:.4g} s."
    return SWEEP_HEAD, table, verdict


#: Columns of the sample-time sweep: the sample time T_s and the settling time Ts named in full.
SWEEP_HEAD = ["sample time (s)", "MSE", "J2", "settling time (s)", "degraded"]


def _sweep_figure(rows: list, design: Design, case: str):
    """MSE, J2 and Ts against the sample time, continuous control dashed, the first degraded T_s marked."""
    from .plotting import new_figure
    fig = new_figure(6.0)
    axes = fig.subplots(3, 1, sharex=True)
    sampled = [r for r in rows[1:] if not r["diverged"]]
    first_bad = next((r["sample_time"] for r in rows[1:] if r["degraded"]), None)
    for ax, key, label in zip(axes, ("MSE", "J2", "Ts"), ("MSE", "J2", "settling time (s)")):
        pts = [(r["sample_time"], r[key]) for r in sampled if r[key] is not None]
        if pts:
            ax.plot(*zip(*pts), "o-", label="sampled-data controller")
        else:
            ax.text(0.5, 0.5, "no sampled run settled" if key == "Ts" else "every sampled run diverged",
                    transform=ax.transAxes, ha="center", va="center", color="gray")
        if rows[0][key] is not None:
            ax.axhline(rows[0][key], ls="--", color="gray", label="continuous")
        if first_bad is not None:
            ax.axvline(first_bad, color="red", ls=":", label=f"MSE > +{DEGRADATION:.0%}")
        ax.set_xscale("log")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize="small")
    axes[0].set_title(f"{design.name}, case {case}: metrics against the sample time")
    axes[-1].set_xlabel("sample time T_s (s)")
    return fig


def _sweep_section(figures: _Figures, design: Design, case: str, seed: int, options: dict) -> None:
    """The sample-time sweep (docs/equations.md §14): a table and a figure; where tracking degrades by > 10 %."""
    options = {k: v for k, v in options.items() if k != "sample_time"}
    # every period is a structure of its own: the virtual machine (same numbers) spares a compile per period
    options.setdefault("compile", False)
    rows = sample_time_sweep(design, case, seed, **options)
    doc = figures.doc
    doc.h(2, "Sample time (docs/deployment.md, sampled-data mode)")
    doc.p(f"Case {case}: continuous control against the sampled-data controller, which reads y_m and y_d with "
          f"its derivatives every sample time T_s and holds them and its v over the period (T_s = q·dt, "
          f"dt = {_number(design.dt)} s). "
          f"Degraded: MSE more than {DEGRADATION:.0%} above continuous control's, or diverged.")
    header, table, verdict = sweep_table(rows)
    doc.table(header, table)
    doc.p(verdict)
    figures.add("sample_time.png", _sweep_figure(rows, design, case), "Metrics against the sample time")


def _progress_reporter(progress):
    if callable(progress):
        return progress
    if progress:
        from .progress import ProgressBar
        return ProgressBar()
    return None


def write_report(design: Design, out_dir: str | Path, cases: Iterable[str] = ("A",), seed: int = 0,
                 *, progress: bool | Callable = True, sample_sweep: bool = True,
                 **simulate_options) -> ReportFiles:
    """Check and simulate a design and write the report into ``out_dir``.

    Parameters
    ----------
    design : Design
    out_dir : path-like
        Folder to write (created if needed).
    cases : iterable of str, default ("A",)
        Cases to simulate (letters A–G or combinations such as ``"D+F"``).
    seed : int, default 0
    progress : bool or callable, default True
        Print progress lines (elapsed time, estimate of the rest) on stderr
        before each run; or call ``progress(i, total, label)``; False: quiet.
    sample_sweep : bool, default True
        The sample-time section (:func:`sample_time_sweep` of the first
        case: MSE, J2 and Ts against T_s = dt … 50·dt, where tracking
        degrades by more than 10 % against continuous control; 7 more runs
        in CasADi's virtual machine).
    **simulate_options
        Passed to :func:`fuzzyhinf.simulate`.

    Returns
    -------
    ReportFiles
        With ``check_passed`` and the ``diverged`` cases (a caller exits 1
        unless :attr:`ReportFiles.ok`).
    """
    from .checks import check_design

    out, cases, report = Path(out_dir), tuple(cases), _progress_reporter(progress)
    figures = _Figures(out, ReportDocument())
    doc = figures.doc
    from .kinds import kind_facts

    doc.h(1, f"Design report: {design.name}")
    doc.p(f"Controller: {kind_facts(design.kind).sentence()}.")
    if design.document.get("description"):
        doc.p(design.document["description"])
    verdict_at = len(doc.parts)  # the verdict goes here once the checks and the runs are known
    doc.h(2, "Design")
    doc.table(["field", "value"], _design_rows(design))
    if design.is_baseline:  # docs/equations.md §15: no fuzzy sets, its own checks
        from .baseline_verification import baseline_checks
        check = baseline_checks(design)
        _baseline_checks_section(figures, design, check)
    else:
        from .plotting import membership_plot
        figures.add("fuzzy_sets.png", membership_plot(design), "The fuzzy sets of every input"
                    + (" (upper and lower memberships)" if design.interval_type2 else ""))
        check = check_design(design)
        _checks_section(figures, design, check)
    doc.h(2, "Simulations")
    rows = []
    sweep = bool(sample_sweep and cases)
    steps = len(cases) + sweep  # the sweep is one step of the progress line
    for i, case in enumerate(cases):
        if report:
            report(i, steps, f"{design.name} case {case}")
        rows.append(_case_section(figures, design, case, seed, simulate_options))
    doc.h(2, "Metrics")
    doc.table(_METRIC_HEAD, rows)
    doc.p(f"Seed {seed}. MSE = mean((y_d − y)²), MSÊ = mean(ê1²), MSẼ = mean(ẽ1²), J1 = ∫u² dt, "
          f"J2 = ∫(u^(m))² dt over the N+1 grid points; Ts: settling time into the ±2 % band "
          f"(docs/equations.md §9)" + ("; — : absent (the controller has no observer)"
                                       if not kind_facts(design.kind).observer else "") + ".")
    if sweep:
        if report:
            report(len(cases), steps, f"{design.name} sample-time sweep")
        _sweep_section(figures, design, cases[0], seed, simulate_options)
    if report:
        report(steps, steps, f"{design.name} done")
    diverged = [r[0] for r in rows if r[1] == "diverged"]
    doc.verdict(check.passed and not diverged, _verdict_text(check, cases, diverged), at=verdict_at)
    html_path = atomic_write_text(out / "report.html", doc.html(f"fuzzyhinf report: {design.name}"))
    md_path = atomic_write_text(out / "report.md", doc.markdown())
    return ReportFiles(html=html_path, markdown=md_path, figures=figures.paths, check_passed=check.passed,
                       diverged=diverged)


def _verdict_text(check, cases: tuple, diverged: list) -> str:
    """The sentence beside the report's PASS/FAIL: which checks failed and which runs diverged."""
    ran = f"case{'s' if len(cases) != 1 else ''} {', '.join(cases)}" if cases else "no case"
    parts = ["every design check passes" if check.passed else "design check failed: " + "; ".join(check.failures()),
             f"{ran} ran without diverging" if not diverged else f"diverged: case{'s' if len(diverged) > 1 else ''} "
             + ", ".join(diverged)]
    return "; ".join(parts) + "."
