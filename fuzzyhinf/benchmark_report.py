"""The tables and the HTML report of a benchmark (docs/equations.md §15.4): :func:`write_benchmark_report`.

One table per case (controller, what it knows, MSE, MSÊ, J1, J2, Ts, max|u|, max|v|; the winner of
each metric among the realisable controllers marked ★, fl labelled the bound), the tunings (start and
best objective on one scale, trials, the note of a tuning that kept its start), per case the y(t) and
u(t) of every controller on one axis each, and with robustness runs the probability of violation of
each controller (bars of p̂ and the Clopper–Pearson bound).  The figure functions return pyplot-free
figures (they display in Jupyter; notebook 09 uses them).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import atomic_write_text
from .formatting import short_text

__all__ = ["case_table", "tuning_table", "robustness_table", "response_figure", "robustness_figure",
           "format_tables", "table_text", "benchmark_report_html", "write_benchmark_report", "WINNER_MARK"]

WINNER_MARK = " ★"
"""Appended to the winning value of a metric (among the realisable controllers)."""

_METRIC_HEAD = {"MSE": "MSE", "MSEhat": "MSÊ", "J1": "J1", "J2": "J2", "Ts": "Ts", "max_abs_u": "max|u|",
                "max_abs_v": "max|v|"}


def _value(metric: str, entry: dict) -> str:
    value = entry[metric]
    if metric == "Ts" and value is None:
        return "not settled"
    if metric in ("MSEhat",) and value is None:
        return "— (no observer)"
    return short_text(value)


def case_table(bench, case: str) -> tuple:
    """``(head, rows)`` of one case: a row per controller, the winners marked with :data:`WINNER_MARK`."""
    from .benchmark_study import CASE_METRICS

    head = ["controller", "knows", *(_METRIC_HEAD[m] for m in CASE_METRICS)]
    rows = []
    won = bench.winners[case]
    for kind, run in bench.controllers.items():
        entry = run.cases[case]
        label = run.facts.label + ("" if run.facts.realisable else ", not realisable")
        if entry["diverged"]:
            rows.append([label, run.facts.knows, "diverged", *[""] * (len(CASE_METRICS) - 1)])
            continue
        rows.append([label, run.facts.knows, *(_value(m, entry) + (WINNER_MARK if won.get(m) == kind else "")
                                               for m in CASE_METRICS)])
    return head, rows


def tuning_table(bench) -> tuple:
    """``(head, rows)`` of the tunings: the objective of the start and of the best trial (one scale for all:
    normalised by the design as given), trials, and the note of a kept start."""
    head = ["controller", "knows", "objective: start", "best", "trials", "note"]
    rows = [[run.facts.label, run.facts.knows, short_text(run.tuning["start"]), short_text(run.tuning["best"]),
             run.tuning["trials"], run.tuning["note"] or "tuned"] for run in bench.controllers.values()]
    return head, rows


def robustness_table(bench) -> tuple:
    """``(head, rows)`` of the robustness runs: per controller and case, violations / runs, p̂ and p_upper."""
    c = bench.inputs["confidence"]
    head = ["controller", "case", "violations / runs", "p̂", f"p_upper ({100 * c:g} %)"]
    rows = []
    for run in bench.controllers.values():
        for case, r in (run.robustness_results() or {}).items():
            rows.append([run.facts.label, case, f"{r['violations']} / {r['runs']}", short_text(r["p_hat"]),
                         short_text(r["p_upper"])])
    return head, rows


def response_figure(bench, case: str):
    """y(t) with y_d and u(t) of every controller in one case, one axis each (fl dashed: the bound)."""
    from .plotting import new_figure, signal_units

    units = signal_units(bench.design)
    fig = new_figure(5.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    reference = False
    for i, run in enumerate(bench.controllers.values()):
        s = run.signals.get(case) or {}
        style = "--" if not run.facts.realisable else "-"
        if "t" not in s:
            top.plot([], [], style, color=f"C{i}", label=f"{run.facts.label} (diverged)")
            continue
        if not reference:
            top.plot(s["t"], s["yd"], "k:", linewidth=1, label="$y_d$")
            reference = True
        top.plot(s["t"], s["y"], style, color=f"C{i}", linewidth=1.2, label=run.facts.label)
        bottom.plot(s["t"], s["u"], style, color=f"C{i}", linewidth=1)
    top.set_ylabel(f"y ({units['y']})")
    top.legend(loc="best", fontsize="small")
    bottom.set_ylabel(f"u ({units['ubar'][0] if bench.design.m else units['v']})")
    bottom.set_xlabel(f"t ({units['t']})")
    fig.suptitle(f"{bench.design.name}, case {case}: every controller tuned alike")
    return fig


def robustness_figure(bench):
    """Per case, the probability of violation of each controller: p̂ (bar) and its Clopper–Pearson bound."""
    from .plotting import new_figure

    fig = new_figure(3.2)
    ax = fig.subplots()
    kinds = list(bench.controllers)
    width = 0.8 / max(1, len(kinds))
    x = np.arange(len(bench.cases))
    for i, kind in enumerate(kinds):
        run = bench.controllers[kind]
        res = run.robustness_results() or {}
        p = np.array([res[c]["p_hat"] for c in bench.cases])
        upper = np.array([res[c]["p_upper"] for c in bench.cases])
        hatch = "//" if not run.facts.realisable else None
        ax.bar(x + (i - (len(kinds) - 1) / 2) * width, p, width, yerr=[np.zeros_like(p), upper - p], capsize=3,
               color=f"C{i}", hatch=hatch, label=run.facts.label)
    ax.set_xticks(x)
    ax.set_xticklabels([f"case {c}" for c in bench.cases])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("probability of violation")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=len(kinds), fontsize="small", frameon=False)
    ax.set_title(rf"{bench.inputs['require']}: $\hat p$ (bars) and $p_U$ at {100 * bench.inputs['confidence']:g} % "
                 "(whiskers), the same draws for every controller", fontsize="medium")
    return fig


def table_text(head, rows, markdown: bool = False) -> str:
    """A table as aligned text, or as Markdown (``|`` in a cell escaped)."""
    rows = [[str(c) for c in r] for r in rows]
    if markdown:
        lines = ["| " + " | ".join(c.replace("|", "\\|") for c in head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*head), fmt.format(*["-" * w for w in widths])] + [fmt.format(*r) for r in rows])


def format_tables(bench, markdown: bool = False) -> str:
    """The tunings, each case's table and the robustness runs as text (or Markdown), a title line each."""
    out = [f"Tunings ({bench.inputs['trials']} trials each, seed {bench.inputs['seed']}, objective "
           f"{bench.inputs['objective']} over cases {' '.join(bench.cases)}, each metric normalised by "
           f"{bench.inputs.get('normalisation', 'the design as given')}; lower is better):",
           table_text(*tuning_table(bench), markdown)]
    for case in bench.cases:
        out += [f"Case {case} ({WINNER_MARK.strip()}: the lowest among the realisable controllers):",
                table_text(*case_table(bench, case), markdown)]
    if bench.inputs["vary"]:
        out += [f"Robustness ({bench.inputs['runs']} runs per case, requirement {bench.inputs['require']}):",
                table_text(*robustness_table(bench), markdown)]
    return "\n\n".join(out)


def _inputs_rows(bench) -> list:
    rows = []
    for key, value in bench.inputs.items():
        if isinstance(value, dict):
            value = ", ".join(f"{k} = {v}" for k, v in value.items()) or "none"
        elif isinstance(value, list):
            value = " ".join(map(str, value))
        rows.append([key, short_text(value) if value is not None else "—"])
    return rows


def benchmark_report_html(bench) -> str:
    """The HTML page of a :class:`fuzzyhinf.benchmark_study.Benchmark` (the module docstring).

    Parameters
    ----------
    bench : fuzzyhinf.benchmark_study.Benchmark
    """
    from .plotting import figure_png
    from .report import ReportDocument

    doc = ReportDocument()
    doc.h(1, f"Benchmark: {bench.design.name}")
    doc.p("Every controller tuned alike (the same objective, cases, trial budget, seed and bounds; the same noise "
          "and arrival draws; docs/user-guide.md, \"Benchmark\"), then run over the cases. What each controller knows: "
          + "; ".join(f"{r.facts.sentence()}" for r in bench.controllers.values()) + ".")
    doc.p(f"{WINNER_MARK.strip()} marks the lowest value of a metric among the realisable controllers; FL feeds "
          "back the true state with the exact model: the bound of model-based control, never the winner.")
    failures = bench.failures()
    doc.verdict(not failures, "; ".join(failures) if failures else
                "no run diverged" + (" and no robustness run violates the requirement" if bench.inputs["vary"] else ""))
    doc.table(["input", "value"], _inputs_rows(bench))
    doc.h(2, "Tunings")
    doc.p(f"start and best: the objective {bench.inputs['objective']} summed over the cases, each metric normalised "
          f"by {bench.inputs['normalisation']} (lower is better; the design as given scores the number of cases "
          "times the sum of the weights).")
    doc.table(*tuning_table(bench))
    for case in bench.cases:
        doc.h(2, f"Case {case}")
        doc.table(*case_table(bench, case))
        doc.img(f"case{case}_response.png", figure_png(response_figure(bench, case)),
                f"Case {case}: y(t) and u(t) of every controller (FL dashed: the bound)")
    if bench.inputs["vary"]:
        doc.h(2, "Robustness")
        doc.p(f"{bench.inputs['runs']} plain Monte Carlo runs per case and controller over "
              + ", ".join(f"{k} ~ {v}" for k, v in bench.inputs["vary"].items())
              + "; the same draws and noise seeds for every controller (common random numbers). "
              f"A run violates {bench.inputs['require']} when a bound fails; p_upper is the exact one-sided "
              "Clopper–Pearson bound.")
        doc.table(*robustness_table(bench))
        doc.img("robustness.png", figure_png(robustness_figure(bench)), "Probability of violation per controller")
    return doc.html(f"fuzzyhinf benchmark: {bench.design.name}")


def write_benchmark_report(path, bench) -> Path:
    """Write :func:`benchmark_report_html` to ``path`` (atomically)."""
    return atomic_write_text(path, benchmark_report_html(bench))
