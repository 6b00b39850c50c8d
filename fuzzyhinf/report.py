"""Design reports: one self-contained HTML page and the same content as Markdown.

:func:`write_report` checks a design (spec §7), simulates it over the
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
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from .design import Design, to_json_number
from .files import atomic_write_bytes, atomic_write_text

__all__ = ["write_report", "ReportFiles"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:960px;margin:2em auto;
padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f3f3f3}pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.85em}
img{max-width:100%;border:1px solid #eee;margin:.3em 0}.pass{color:#0a0}.fail{color:#c00}
"""


@dataclass
class ReportFiles:
    """Paths written by :func:`write_report`."""

    html: Path
    markdown: Path
    figures: list = field(default_factory=list)


class _Doc:
    """Collects the report once and renders it as HTML and as Markdown."""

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
                out += ["<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows]
                out.append("</table>")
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
        return "\n\n".join(out) + "\n"


def _design_rows(d: Design) -> list:
    def vec(v):
        return "(" + ", ".join(str(to_json_number(x)) for x in v) + ")"
    rows = [
        ("name", d.name), ("plant", f"{d.plant_model} {d.plant_params}"), ("n, m", f"{d.n}, {d.m}"),
        ("controller", d.kind), ("K = (k_n..k_1)", vec(d.K)),
        ("K0 as written", f"{vec(d.K0_written)} ({d.observer_convention} convention)"),
        ("K0 realisable", vec(d.observer_gain)), ("observer form", d.observer_form),
        ("α, L(s) = (s+α)^(n−1)", str(to_json_number(d.alpha))), ("λ", str(to_json_number(d.lam))),
        ("γ", vec(d.gamma)), ("compensation u_s", str(d.compensation)),
        ("fuzzy inputs", "; ".join(f"{fi.name} ∈ [{fi.lo:g}, {fi.hi:g}], {fi.sets} sets, δ = {fi.width:g}"
                                   for fi in d.fuzzy_inputs)),
        ("rules M", str(d.rules)),
        ("θ_f(0), θ_g(0)", f"{d.theta_f0 if not hasattr(d.theta_f0, 'shape') else 'per rule'}, "
                           f"{d.theta_g0 if not hasattr(d.theta_g0, 'shape') else 'per rule'}"),
        ("M_f, M_g, ε", f"{d.M_f:g}, {d.M_g:g}, {d.epsilon:g}"),
        ("dt, T", f"{d.dt:g} s, {d.T:g} s ({d.steps} RK4 steps)"),
        ("x(0), x̂(0), ū(0)", f"{list(d.x0)}, {list(d.xhat0)}, {list(d.u0)}"),
        ("reference", json.dumps(d.reference)),
    ]
    return [list(r) for r in rows]


def write_report(design: Design, out_dir: str | Path, cases: Iterable[str] = ("A",), seed: int = 0,
                 *, progress=None, **simulate_options) -> ReportFiles:
    """Check and simulate a design and write the report into ``out_dir``.

    Parameters
    ----------
    design : Design
    out_dir : path-like
        Folder to write (created if needed).
    cases : iterable of str, default ("A",)
        Cases to simulate (letters A–G or combinations such as ``"D+F"``).
    seed : int, default 0
    progress : callable, optional
        ``progress(i, total, label)`` before each run.
    **simulate_options
        Passed to :func:`fuzzyhinf.simulate`.

    Returns
    -------
    ReportFiles
    """
    from .checks import check_design
    from .commands.check_spr import format_report
    from .plotting import figure_png, pole_map, re_g_plot, run_figures
    from .simulation import SimulationDiverged, simulate

    out = Path(out_dir)
    cases = tuple(cases)
    doc = _Doc()
    figures = []

    def add_fig(name, fig, alt):
        png = figure_png(fig)
        figures.append(atomic_write_bytes(out / "figures" / name, png))
        doc.img(name, png, alt)

    check = check_design(design)
    doc.h(1, f"Design report: {design.name}")
    if design.document.get("description"):
        doc.p(design.document["description"])
    doc.h(2, "Design")
    doc.table(["field", "value"], _design_rows(design))
    doc.h(2, "Checks (spec §7)")
    v = check.to_dict()
    doc.table(["check", "verdict"], [
        ["H(s)L(s) strictly positive real (exact proof)", "yes" if check.spr else "NO"],
        ["A1 = A0 − B Kᵀ Hurwitz", "yes" if check.A1_hurwitz else "NO"],
        ["A2 = A0 − K0 Cᵀ Hurwitz", "yes" if check.A2_hurwitz else "NO"],
        [f"linearised error loop ({design.observer_form} form) stable", "yes" if check.error_loop_stable else "NO"],
        ["numeric sweep agrees", {True: "yes", False: "NO", None: "inconclusive"}[check.sweep_agrees]],
        ["KYP certificate", "found" if check.kyp is not None else "none"],
        ["overall", "PASS" if check.passed else "FAIL"],
    ])
    doc.p(f"Re G(jω) numerator in w = ω²: p(w) = {v['re_numerator_expr']}; p(0) = {v['value_at_zero']}; "
          f"lim ω² Re G(jω) = {v['high_frequency_limit']}; non-negative real roots: "
          f"{', '.join(v['witnesses']) if v['witnesses'] else 'none'}.")
    doc.pre(format_report(check))
    add_fig("poles.png", pole_map(check), "Eigenvalues of A1, A2 and of the linearised error loop")
    add_fig("re_g.png", re_g_plot(check), "Re H(jω)L(jω) over frequency")

    doc.h(2, "Simulations")
    metric_rows = []
    for i, case in enumerate(cases):
        if progress:
            progress(i, len(cases), f"{design.name} case {case}")
        doc.h(3, f"Case {case}")
        try:
            r = simulate(design, case=case, seed=seed, **simulate_options)
        except SimulationDiverged as exc:
            doc.p(f"The run diverged: {exc}")
            metric_rows.append([case, "diverged", "", "", "", "", ""])
            continue
        s = r.summary()
        ts = "not settled" if s["Ts"] is None else f"{s['Ts']:.4g}"
        row = [case, f"{s['MSE']:.4g}", f"{s['MSEhat']:.4g}", f"{s['MSEtilde']:.4g}", f"{s['J1']:.4g}",
               f"{s['J2']:.4g}", ts]
        metric_rows.append(row)
        doc.table(["case", "MSE", "MSÊ", "MSẼ", "J1", "J2", "Ts (s)"], [row])
        captions = {"tracking": "output y and reference y_d", "observer": "observer states x̂ against x",
                    "inputs": "u and u^(m)", "estimates": "f̂ against f and ĝ against g along the trajectory"}
        for key, fig in run_figures(r).items():
            add_fig(f"case{case.replace('+', '')}_{key}.png", fig, f"Case {case}: {captions[key]}")
    if progress:
        progress(len(cases), len(cases), f"{design.name} done")
    doc.h(2, "Metrics")
    doc.table(["case", "MSE", "MSÊ", "MSẼ", "J1", "J2", "Ts (s)"], metric_rows)
    doc.p(f"Seed {seed}. MSE = mean((y_d − y)²), MSÊ = mean(ê1²), MSẼ = mean(ẽ1²), J1 = ∫u² dt, "
          f"J2 = ∫(u^(m))² dt over the N+1 grid points; Ts: ±2 % band (spec §9).")
    html_path = atomic_write_text(out / "report.html", doc.html(f"fuzzyhinf report: {design.name}"))
    md_path = atomic_write_text(out / "report.md", doc.markdown())
    return ReportFiles(html=html_path, markdown=md_path, figures=figures)
