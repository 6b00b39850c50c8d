"""The HTML report of ``fuzzyhinf robustness`` (docs/equations.md §13.1): :func:`write_robustness_report`.

One self-contained page (figures embedded, the style of :mod:`fuzzyhinf.report`): the verdict,
the warnings (the certifying runs include the tuning seed), the inputs, over several cases their
joint statement (the union bound, :mod:`fuzzyhinf.joint_bound`), and per case the Clopper–Pearson
bound and what it means, the worst case found by the search against the Monte Carlo worst (a
histogram of the runs' scores with both marked, and the search's progress), the degradation curve
(worst case against the scale s of the box, s* marked) and a Sobol bar chart with the bootstrap
intervals.  The figure functions return pyplot-free figures (they display in Jupyter; notebook 08
uses them).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .files import atomic_write_text
from .formatting import short_text

__all__ = ["score_figure", "degradation_figure", "sobol_figure", "bound_text", "joint_text_html",
           "robustness_report_html", "write_robustness_report"]


def _score_label(robust) -> str:
    metric = robust.options.get("worst_case_metric")
    return metric if metric else "largest metric / bound"


def score_figure(robust, case: str):
    """The Monte Carlo runs' scores (histogram) with the bound, the Monte Carlo worst and the search's worst,
    and the search's evaluations in order."""
    from .plotting import new_figure

    runs, search, res = robust.runs[case], robust.search.get(case), robust.results[case]
    fig = new_figure(3.2)
    left, right = fig.subplots(1, 2)
    values = runs["value"].to_numpy(float)
    finite = values[np.isfinite(values)]
    if finite.size:
        left.hist(finite, bins=min(40, max(5, int(np.sqrt(finite.size)))), color="C0")
    if not robust.options.get("worst_case_metric"):
        left.axvline(1.0, color="k", linestyle="--", linewidth=1, label="bound")
    for entry, color, label in ((res["worst_monte_carlo"], "C1", "Monte Carlo worst"),
                                (res["worst_search"], "C3", "search worst")):
        if entry["value"] is not None:
            left.axvline(entry["value"], color=color, linewidth=1.5, label=label)
    left.set_xlabel(_score_label(robust))
    left.set_ylabel("runs")
    left.locator_params(axis="x", nbins=4)
    left.legend(loc="best", fontsize="small")
    left.set_title(f"{len(values)} runs, {int(np.sum(~np.isfinite(values)))} without a value", fontsize="small")
    if search is not None and len(search):
        v = search["value"].to_numpy(float)
        right.plot(np.arange(1, v.size + 1), np.where(np.isfinite(v), v, np.nan), ".", color="C3", label="evaluation")
        right.plot(np.arange(1, v.size + 1), np.maximum.accumulate(np.where(np.isfinite(v), v, -np.inf)), "-",
                   color="C3", linewidth=1, label="best so far")
        if res["worst_monte_carlo"]["value"] is not None:
            right.axhline(res["worst_monte_carlo"]["value"], color="C1", linewidth=1.5, label="Monte Carlo worst")
        right.set_xlabel("search evaluation")
        right.set_ylabel(_score_label(robust))
        right.legend(loc="best", fontsize="small")
    else:
        right.axis("off")
        right.text(0.5, 0.5, "no search (the Monte Carlo worst has no value above it, or 0 trials)",
                   ha="center", va="center", wrap=True, transform=right.transAxes)
    fig.suptitle(f"{robust.design.name}, case {case}: worst case")
    return fig


def degradation_figure(robust, case: str):
    """The worst case (largest metric / bound) against the scale s of the box, with s* and the bound."""
    from .plotting import new_figure

    res = robust.results[case]["degradation"]
    steps = [st for st in res["steps"] if st["value"] is not None]
    fig = new_figure(3.0)
    ax = fig.subplots()
    s = np.array([st["s"] for st in steps])
    v = np.array([st["value"] for st in steps], dtype=float)
    bad = np.array([bool(st["violated"]) for st in steps])
    ax.plot(s, v, "-", color="C0", linewidth=1)
    ax.plot(s[~bad], v[~bad], "o", color="C2", label="meets the requirement")
    ax.plot(s[bad], v[bad], "x", color="C3", label="violates it")
    no_value = [st["s"] for st in res["steps"] if st["value"] is None and st["violated"]]
    if no_value:  # diverged or not settled: no finite score, drawn at the top edge
        ax.plot(no_value, [0.96] * len(no_value), "x", color="C3", transform=ax.get_xaxis_transform(),
                clip_on=False, label="violates it (a run without a value: diverged or not settled)")
    for st in res["steps"]:
        if st["domain"]:
            ax.axvline(st["s"], color="0.5", linestyle=":", linewidth=1)
    ax.axhline(1.0, color="k", linestyle="--", linewidth=1, label="bound")
    ax.axvline(res["s_star"], color="C1", linewidth=1.5, label=f"s* = {res['s_star']:.3g} (±{res['resolution']:g})")
    ax.set_xlabel("scale s of the uncertainty box (1 = as given)")
    ax.set_ylabel("worst largest metric / bound")
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"{robust.design.name}, case {case}: degradation", fontsize="medium")
    return fig


def sobol_figure(robust, case: str):
    """Sobol first-order and total indices of the chosen metric, with the bootstrap intervals."""
    from .plotting import new_figure

    indices = robust.sobol[case]
    fig = new_figure(3.0)
    ax = fig.subplots()
    x = np.arange(len(indices))
    ax.bar(x - 0.2, indices["S1"], 0.4, yerr=indices["S1_conf"], capsize=3, color="C0", label="first order S1")
    ax.bar(x + 0.2, indices["ST"], 0.4, yerr=indices["ST_conf"], capsize=3, color="C1", label="total ST")
    ax.set_xticks(x)
    ax.set_xticklabels(list(indices.index), fontsize="small")
    ax.axhline(0, color="k", linewidth=0.5)
    ax.set_ylabel("Sobol index")
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"{robust.design.name}, case {case}: Sobol indices of {robust.options['sobol']} "
                 "(bars: 95 % bootstrap intervals)", fontsize="medium")
    return fig


def bound_text(robust, case: str) -> str:
    """The probability bound of a case in words."""
    r = robust.results[case]
    c = 100 * r["confidence"]
    need = r["runs_needed"]
    return (f"{r['violations']} of {r['runs']} independent Monte Carlo runs violate {robust.requirement.text} "
            f"(p̂ = {short_text(r['p_hat'])}). Exact one-sided Clopper–Pearson bound: p_upper = {short_text(r['p_upper'])} at "
            f"{c:g} % confidence — with {c:g} % confidence, a run drawn from this uncertainty violates the "
            f"requirement with probability at most {short_text(r['p_upper'])} (a statement about the distributions given, "
            f"not about values outside them). {need['runs']:,} runs without a violation would give "
            f"p_upper = {need['p_upper']:g} at this confidence.")


def joint_text_html(joint: dict) -> str:
    """The joint statement (:func:`fuzzyhinf.joint_bound.joint_statement`) in words, for the report."""
    C, c = joint["cases"], joint["confidence"]
    return (f"Each case's Clopper–Pearson bound (its section below) holds for that case with {100 * c:g} % "
            f"confidence. The {C} statements hold together with confidence at least 1 − {C}·(1 − {c:g}) = "
            f"{100 * joint['joint_confidence']:.4g} % (the union bound: each fails with probability at most "
            f"1 − {c:g}). For all {C} statements to hold together with {100 * c:g} % confidence, each case needs "
            f"its Clopper–Pearson bound at 1 − (1 − {c:g})/{C} = {100 * joint['per_case_confidence_for_joint']:.4g} %, "
            f"the last column below.")


def _joint_section(doc, robust, joint: dict) -> None:
    doc.h(2, f"Cases {', '.join(robust.cases)} together (union bound)")
    doc.p(joint_text_html(joint))
    c, cj = 100 * joint["confidence"], 100 * joint["per_case_confidence_for_joint"]
    doc.table(["case", "violations / runs", f"p_upper at {c:g} %", f"p_upper at {cj:.4g} % (joint {c:g} %)"],
              [[case, f"{robust.results[case]['violations']} / {robust.results[case]['runs']}",
                short_text(robust.results[case]["p_upper"]), short_text(p)]
               for case, p in joint["p_upper_for_joint"].items()])


def _worst_rows(robust, case: str) -> list:
    res = robust.results[case]
    rows = []
    for label, entry in (("Monte Carlo worst", res["worst_monte_carlo"]), ("search worst", res["worst_search"])):
        inputs = ", ".join(f"{k} = {short_text(v, 6)}" for k, v in entry["inputs"].items())
        rows.append([label, entry["metric"], short_text(entry.get("metric_value")), short_text(entry["value"]),
                     "yes" if entry["violated"] else "no", inputs, entry.get("evaluations", "—")])
    return rows


def _case_section(doc, robust, case: str) -> None:
    from .plotting import figure_png

    res = robust.results[case]
    doc.h(2, f"Case {case}")
    doc.p(bound_text(robust, case))
    doc.h(3, "Worst case")
    ratio = res["worst_search"].get("ratio")
    doc.p(f"Score: {_score_label(robust)} (above 1 a bound is broken; no value: a run that diverged or did not "
          f"settle). CMA-ES from the Monte Carlo worst, {res['worst_search']['evaluations']} evaluations, "
          f"ratio to the Monte Carlo worst {short_text(ratio)}. fuzzyhinf simulate with the inputs below reproduces "
          "each value bit for bit.")
    score = "score" if robust.options.get("worst_case_metric") else "score (metric / bound)"
    doc.table(["", "metric", "its value", score, "violates", "inputs", "evaluations"], _worst_rows(robust, case))
    doc.img(f"case{case}_worst.png", figure_png(score_figure(robust, case)),
            f"Case {case}: scores of the Monte Carlo runs and the search's evaluations")
    if "degradation" in res:
        deg = res["degradation"]
        doc.h(3, "Degradation")
        doc.p(f"s* = {deg['s_star']:.4g} (resolution {deg['resolution']:g}): the largest scale of every range about "
              f"the design's value at which the worst case found still meets the requirement"
              + (f"; limited by {deg['limited_by']}." if deg["limited_by"] else "."))
        doc.img(f"case{case}_degradation.png", figure_png(degradation_figure(robust, case)),
                f"Case {case}: worst case against the scale of the uncertainty box")
    if robust.sobol.get(case) is not None:
        doc.h(3, f"Sensitivity of {robust.options['sobol']}")
        ind = robust.sobol[case]
        doc.table(["input", "S1", "±", "ST", "±"], [[p, *(short_text(ind.loc[p, k], 3) for k in ind.columns)]
                                                  for p in ind.index])
        doc.img(f"case{case}_sobol.png", figure_png(sobol_figure(robust, case)),
                f"Case {case}: Sobol indices with bootstrap intervals")
    elif "sobol" in res:
        doc.p(f"Sobol indices: {res.get('sobol_note', 'not defined')}")


def robustness_report_html(robust, statements: dict | None = None) -> str:
    """The HTML page of a :class:`fuzzyhinf.certificates.Robustness`.

    Parameters
    ----------
    robust : fuzzyhinf.certificates.Robustness
    statements : dict, optional
        ``joint`` and ``warnings`` as in robustness.json (default:
        :func:`fuzzyhinf.joint_bound.robustness_statements` of ``robust``).
    """
    from .joint_bound import robustness_statements
    from .kinds import kind_facts
    from .report import ReportDocument

    statements = robustness_statements(robust) if statements is None else statements
    doc = ReportDocument()
    doc.h(1, f"Robustness report: {robust.design.name}")
    doc.p(f"Controller: {kind_facts(robust.design.kind).sentence()}.")
    verdict = "FAIL: a run violates the requirement" if robust.violated else \
        "PASS: no run found violates the requirement"
    doc.p(f"Verdict: {verdict} ({robust.requirement.text}; cases {', '.join(robust.cases)}).")
    for warning in statements.get("warnings", []):
        doc.p(f"Warning: {warning}.")
    box = "; ".join(f"{x.path} ~ {x.dist.kind}({', '.join(f'{a:g}' for a in x.dist.args)})" for x in robust.inputs)
    doc.table(["input", "value"], [["uncertain inputs", box]] + [
        [k, short_text(v) if not isinstance(v, list) else " ".join(map(str, v))] for k, v in robust.options.items()])
    if "joint" in statements:
        _joint_section(doc, robust, statements["joint"])
    for case in robust.cases:
        _case_section(doc, robust, case)
    return doc.html(f"fuzzyhinf robustness: {robust.design.name}")


def write_robustness_report(path, robust, statements: dict | None = None) -> Path:
    """Write :func:`robustness_report_html` to ``path`` (atomically)."""
    return atomic_write_text(path, robustness_report_html(robust, statements))
