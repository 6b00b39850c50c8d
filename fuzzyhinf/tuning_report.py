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

from .extras import require
from .formatting import short_text

__all__ = ["summary_lines", "verdict", "improvement_text", "before_after_rows", "history_figure", "importance_figure", "pareto_figure",
           "write_tuning_report"]

_METRICS = ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts")


def _metric_lines(result) -> list:
    """The objectives' metrics themselves, start -> best, one line per case: ``case A: MSE 0.1291 -> 0.05``."""
    if result.best is None:
        return []
    metrics = list(dict.fromkeys(m for o in result.objectives for m in o.metrics))
    return [f"    case {c}: " + ", ".join(f"{m} {result.start[c][m]:.4g} -> {result.best[c][m]:.4g}" for m in metrics)
            for c in result.cases]


def summary_lines(result) -> list:
    """What ``fuzzyhinf tune`` prints: objective, counts, start and best value, where the time went.

    The value optimised is normalised (docs/equations.md §12: each metric divided by the starting design's, summed
    over the cases, so the start scores ``len(cases)·Σw``); the metrics themselves follow, start -> best.
    """
    objective = ", ".join(o.text for o in result.objectives)
    c = result.counts
    lines = [f"Tuning ({result.sampler}, seed {result.seed}) over cases {' '.join(result.cases)}: {objective}",
             f"  trials: {result.trials} ({c['complete']} complete, {c['pruned']} pruned, "
             f"{c['infeasible']} infeasible" + (f", {c['interrupted']} interrupted" if c["interrupted"] else "") + ")"]
    if result.reasons:
        lines.append("  infeasible: " + ", ".join(f"{k} ({v})" for k, v in sorted(result.reasons.items())))
    lines.append(f"  objective values normalised: each metric divided by the starting design's, summed over the "
                 f"{len(result.cases)} case(s)")
    lines.append(f"  starting design: {short_text(result.start_value, 6)}")
    if result.value is not None:
        lines.append(f"  best (trial {result.best_trial}): {short_text(result.value, 6)}"
                     + ("" if len(result.objectives) > 1 else
                        ("  (beats the start)" if result.improved else "  (does NOT beat the start)")))
        lines += _metric_lines(result)
    t = result.timings
    lines.append("  time: " + ", ".join(f"{k} {t[k]:.2f} s" for k in
                                        ("simulation", "inputs", "checks", "sampler", "build", "total") if k in t))
    return lines


def improvement_text(percent) -> str:
    """An improvement in % for a table: ``+12.3``, or ``-4.5 (worse)`` for a regression, ``—`` when undefined."""
    if percent is None:
        return "—"
    return f"{percent:+.1f}" + (" (worse)" if percent < -0.05 else "")


def verdict(result) -> tuple:
    """``(passed, sentence)`` of a tuning: did the best feasible design beat the start (one objective), or
    was a Pareto front found (two)."""
    if result.design is None:
        return False, "no feasible trial; nothing written."
    if len(result.objectives) > 1:
        return True, f"a Pareto front of {len(result.front)} design(s) was found."
    if result.improved:
        return True, (f"the tuned design beats the start: objective {short_text(result.value, 6)} against "
                      f"{short_text(result.start_value, 6)}.")
    return False, (f"no feasible design beats the start (best {short_text(result.value, 6)} against "
                   f"{short_text(result.start_value, 6)}); no tuned design was written.")


def before_after_rows(result) -> list:
    """``[case, metric, start, best, improvement %]`` rows.

    The improvement is that of ``fuzzyhinf compare``
    (:func:`fuzzyhinf.comparison.improvement`): ``100·(start − tuned)/start``,
    positive when the tuned design's metric is lower (every metric here is
    better lower); a regression is marked "(worse)".
    """
    from .comparison import improvement

    rows = []
    if result.best is None:
        return rows
    for case in result.cases:
        for m in _METRICS:
            a, b = result.start[case][m], result.best[case][m]
            rows.append([case, m, f"{a:.6g}", f"{b:.6g}", improvement_text(improvement(b, a))])
    return rows


def _trial_values(result) -> tuple:
    """``(numbers, values)`` of the complete feasible trials (first objective)."""
    TrialState = require("optuna.trial", "TrialState")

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
    from .progress import import_optuna
    optuna = import_optuna()

    import warnings

    from .plotting import new_figure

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
    TrialState = require("optuna.trial", "TrialState")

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
    doc.verdict(*verdict(result))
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
          "settle); improvement = 100·(start − tuned)/start, as in fuzzyhinf compare: positive when the tuned "
          "design is lower (better), negative and marked (worse) when it is higher.")
    doc.table(["case", "metric", "start", "tuned", "improvement %"], before_after_rows(result))
    if result.design is not None:
        from .formatting import value_text
        doc.h(2, "Tuned gains")
        d = result.design
        doc.table(["field", "value"], [["K", value_text(d.K)], ["K0 (realisable)", value_text(d.observer_gain)],
                                       ["alpha", value_text(d.alpha)], ["lambda", value_text(d.lam)],
                                       ["gamma", value_text(d.gamma)]])
    atomic_write_text(folder / "tuning.md", doc.markdown())
    return atomic_write_text(folder / "tuning.html", doc.html("fuzzyhinf tuning report"))
