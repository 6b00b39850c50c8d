"""The report of a tuning (:func:`fuzzyhinf.tune`): text summary and an HTML page with embedded figures.

:func:`write_tuning_report` writes ``tuning.html`` (self-contained),
``tuning.md`` and ``figures/*.png`` into a folder: the optimisation
history, the parameter importances (:func:`optuna.importance.get_param_importances`),
the Pareto front with the starting design marked (two objectives), and
the before/after metrics table per case.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["summary_lines", "before_after_rows", "history_figure", "importance_figure", "pareto_figure",
           "write_tuning_report"]

_METRICS = ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts")


def _value_text(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, (tuple, list)):
        return "(" + ", ".join(f"{v:.6g}" for v in value) + ")"
    return f"{value:.6g}"


def summary_lines(result) -> list:
    """What ``fuzzyhinf tune`` prints: objective, counts, start and best value, where the time went."""
    objective = ", ".join(o.text for o in result.objectives)
    c = result.counts
    lines = [f"Tuning ({result.sampler}, seed {result.seed}) over cases {' '.join(result.cases)}: {objective}",
             f"  trials: {result.trials} ({c['complete']} complete, {c['pruned']} pruned, "
             f"{c['infeasible']} infeasible" + (f", {c['interrupted']} interrupted" if c["interrupted"] else "") + ")"]
    if result.reasons:
        lines.append("  infeasible: " + ", ".join(f"{k} ({v})" for k, v in sorted(result.reasons.items())))
    lines.append(f"  starting design: {_value_text(result.start_value)}")
    if result.value is not None:
        lines.append(f"  best (trial {result.best_trial}): {_value_text(result.value)}"
                     + ("" if len(result.objectives) > 1 else
                        ("  (beats the start)" if result.improved else "  (does NOT beat the start)")))
    t = result.timings
    lines.append("  time: " + ", ".join(f"{k} {t[k]:.2f} s" for k in
                                        ("simulation", "inputs", "checks", "sampler", "build", "total") if k in t))
    return lines


def before_after_rows(result) -> list:
    """``[case, metric, start, best, change %]`` rows (change: 100·(best − start)/start)."""
    rows = []
    if result.best is None:
        return rows
    for case in result.cases:
        for m in _METRICS:
            a, b = result.start[case][m], result.best[case][m]
            change = 100.0 * (b - a) / a if a else None
            rows.append([case, m, f"{a:.6g}", f"{b:.6g}", "—" if change is None else f"{change:+.1f}"])
    return rows


def _trial_values(result) -> tuple:
    """``(numbers, values)`` of the complete feasible trials (first objective)."""
    from optuna.trial import TrialState

    pts = [(t.number, t.values[0]) for t in result.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
           if "metrics" in t.user_attrs.get("fuzzyhinf", {})]
    return np.array([p[0] for p in pts], float), np.array([p[1] for p in pts], float)


def history_figure(result):
    """Objective of every complete trial and the best so far, against the trial number."""
    from .plotting import new_figure

    fig = new_figure(3.2)
    ax = fig.add_subplot()
    x, y = _trial_values(result)
    if x.size:
        ax.plot(x, y, ".", ms=3, color="0.6", label="complete trials")
        if len(result.objectives) == 1:
            ax.step(x, np.minimum.accumulate(y), where="post", color="C0", label="best so far")
    start = result.start_value if len(result.objectives) == 1 else result.start_value[0]
    ax.axhline(start, color="C3", ls="--", lw=1, label="starting design")
    ax.set_xlabel("trial")
    ax.set_ylabel(result.objectives[0].text)
    ax.set_title("normalised by the starting design, summed over the cases", fontsize=9)
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return fig


def importance_figure(result):
    """Parameter importances (:func:`optuna.importance.get_param_importances`) as bars, or None."""
    import optuna

    from .plotting import new_figure

    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the evaluator's note that it ranks for low target values
            imp = optuna.importance.get_param_importances(result.study, target=lambda t: t.values[0])
    except (RuntimeError, ValueError, ZeroDivisionError):  # too few complete trials, a constant objective
        return None
    fig = new_figure(0.35 * len(imp) + 1.2)
    ax = fig.add_subplot()
    names = list(imp)[::-1]
    ax.barh(names, [imp[n] for n in names], color="C0")
    ax.set_xlabel("importance (first objective)")
    return fig


def pareto_figure(result):
    """The feasible trials, the Pareto front and the starting design (two objectives)."""
    from optuna.trial import TrialState

    from .plotting import new_figure

    fig = new_figure(4.0, 5.5)
    ax = fig.add_subplot()
    pts = np.array([t.values for t in result.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
                    if "metrics" in t.user_attrs.get("fuzzyhinf", {})], float).reshape(-1, 2)
    front = np.array([f["values"] for f in result.front], float).reshape(-1, 2)
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=3, color="0.6", label="feasible trials")
    ax.plot(front[:, 0], front[:, 1], "o-", ms=4, color="C0", label="Pareto front")
    ax.plot(*result.start_value, "*", ms=12, color="C3", label="starting design")
    ax.set_xlabel(result.objectives[0].text + " (normalised)")
    ax.set_ylabel(result.objectives[1].text + " (normalised)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return fig


def write_tuning_report(result, folder) -> Path:
    """Write ``tuning.html``, ``tuning.md`` and ``figures/*.png`` into ``folder``; returns the HTML path."""
    from .files import atomic_write_bytes, atomic_write_text
    from .plotting import figure_png
    from .report import ReportDocument

    folder = Path(folder)
    doc = ReportDocument()
    doc.h(1, f"Tuning report: {result.design.name if result.design is not None else 'no feasible design'}")
    doc.pre("\n".join(summary_lines(result)))
    figures = [("history.png", history_figure(result), "Optimisation history")]
    figures.append(("importance.png", importance_figure(result), "Parameter importances (optuna.importance)"))
    if len(result.objectives) > 1:
        figures.append(("pareto.png", pareto_figure(result), "Pareto front, starting design marked"))
    for name, fig, alt in figures:
        if fig is None:
            doc.p(f"{alt}: not available (too few complete trials).")
            continue
        png = figure_png(fig)
        atomic_write_bytes(folder / "figures" / name, png)
        doc.img(name, png, alt)
    doc.h(2, "Before and after, per case")
    doc.p("Metrics of the starting design and of the tuned one under the same seed (Ts = T when a run does not "
          "settle); change = 100·(tuned − start)/start.")
    doc.table(["case", "metric", "start", "tuned", "change %"], before_after_rows(result))
    if result.design is not None:
        doc.h(2, "Tuned gains")
        ctl = result.design.document["controller"]
        doc.table(["field", "value"], [[k, str(ctl[k])] for k in ("K", "K0", "alpha", "lambda", "gamma")])
    atomic_write_text(folder / "tuning.md", doc.markdown())
    return atomic_write_text(folder / "tuning.html", doc.html("fuzzyhinf tuning report"))
