"""The HTML report of an ensemble (``fuzzyhinf montecarlo``, docs/equations.md §13).

:func:`write_ensemble_report` writes one self-contained page (figures
embedded as PNG data URIs, the style of :mod:`fuzzyhinf.report`): the
command's inputs, and per case the success rate, the quantiles of the §9
metrics, their histograms, the envelope of y(t) — median and 5–95 % band
over the runs, with y_d — and a table of the worst runs with their inputs.
The figure functions :func:`metric_histograms` and :func:`output_envelope`
return pyplot-free figures (they display in Jupyter).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .files import atomic_write_text
from .formatting import short_text

__all__ = ["HISTOGRAM_METRICS", "RESULT_COLUMNS", "metric_histograms", "output_envelope", "worst_runs",
           "input_columns", "write_ensemble_report"]

HISTOGRAM_METRICS = ("MSE", "MSEhat", "J1", "J2", "Ts")
"""Metrics shown as histograms (docs/equations.md §9)."""

RESULT_COLUMNS = ("run", "case", "MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts", "max_abs_u", "max_abs_v", "settled",
                  "diverged", "t_diverged", "diverged_state", "wall_time")
"""Columns of a runs table that are results, not inputs."""

_LABELS = {"MSE": "MSE", "MSEhat": "MSÊ", "MSEtilde": "MSẼ", "J1": "J1", "J2": "J2", "Ts": "Ts (s)",
           "max_abs_u": "max |u|", "max_abs_v": "max |u^(m)|"}


def input_columns(table) -> list:
    """The input columns of a runs table: dotted design paths and ``seed``."""
    return [c for c in table.columns if c not in RESULT_COLUMNS]


def _finite(values) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    return v[np.isfinite(v)]


def metric_histograms(table, title: str = ""):
    """Histograms of the §9 metrics over the runs that did not diverge.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run, with the columns of :data:`HISTOGRAM_METRICS` and
        ``diverged``.  A metric spanning more than two decades is binned on
        a log scale.  Ts counts only the runs that settled.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .plotting import new_figure

    fig = new_figure(5.2)
    axes = fig.subplots(2, 3).ravel()
    ok = table[~table["diverged"].astype(bool)]
    for ax, metric in zip(axes, HISTOGRAM_METRICS):
        values = _finite(ok[metric])
        ax.set_xlabel(_LABELS[metric])
        if values.size == 0:
            ax.text(0.5, 0.5, "no run settled" if metric == "Ts" else "no value", ha="center", va="center",
                    transform=ax.transAxes)
            continue
        bins = min(30, max(5, int(np.sqrt(values.size))))
        positive = values[values > 0]
        if positive.size == values.size and positive.max() > 100 * positive.min():
            ax.hist(values, bins=np.geomspace(positive.min(), positive.max(), bins + 1), color="C0")
            ax.set_xscale("log")
        else:
            ax.hist(values, bins=bins, color="C0")
            ax.locator_params(axis="x", nbins=4)  # long tick labels of narrow ranges must not collide
        ax.set_ylabel("runs")
    axes[-1].axis("off")
    axes[-1].text(0, 0.5, f"{len(table)} runs\n{int(table['diverged'].sum())} diverged (not shown)",
                  va="center", transform=axes[-1].transAxes)
    if title:
        fig.suptitle(title)
    return fig


def output_envelope(t, y, yd=None, title: str = "", units: str = ""):
    """The envelope of y(t) over the runs: median and the 5–95 % band, with the reference y_d.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Times, s.
    y : ndarray, shape (R, K)
        Outputs of the runs (NaN after a divergence: such points are left
        out of the statistics).
    yd : ndarray, shape (K,), optional
        The reference.
    title, units : str
        Figure title; unit of y for the axis label.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from .plotting import new_figure

    y = np.asarray(y, dtype=float)
    fig = new_figure(3.4)
    ax = fig.subplots()
    counted = np.isfinite(y).any(axis=0)
    low, mid, high = np.full((3, y.shape[1]), np.nan)
    if counted.any():
        low[counted], mid[counted], high[counted] = np.nanpercentile(y[:, counted], [5, 50, 95], axis=0)
    ax.fill_between(t, low, high, color="C0", alpha=0.3, linewidth=0, label="y, 5–95 % of the runs")
    ax.plot(t, mid, color="C0", label="y, median")
    if yd is not None:
        ax.plot(t, yd, "k--", linewidth=1, label="y_d")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"y ({units})" if units and units != "–" else "y")
    ax.legend(loc="best")
    if title:
        ax.set_title(title)
    return fig


def worst_runs(table, count: int = 10):
    """The ``count`` worst runs: the diverged ones first (earliest divergence first), then by MSE, largest first."""
    order = table.assign(_div=~table["diverged"].astype(bool), _t=table["t_diverged"].astype(float),
                         _mse=-table["MSE"].astype(float).fillna(np.inf))
    order = order.sort_values(["_div", "_t", "_mse"], na_position="last", kind="stable")
    return table.loc[order.index[:count]]


def _worst_table(doc, table) -> None:
    worst = worst_runs(table)
    head = ["run", *input_columns(table), "diverged", "t_diverged", "MSE", "J1", "Ts"]
    doc.table(head, [[short_text(row[c]) for c in head] for _, row in worst.iterrows()])


def _quantile_rows(summary: Mapping) -> list:
    """Rows ``[metric, q5, q25, q50, q75, q95]`` from the ``quantiles`` of an ensemble summary."""
    rows = []
    for metric, q in (summary.get("quantiles") or {}).items():
        if isinstance(q, Mapping):
            rows.append([_LABELS.get(metric, metric), *(short_text(v) for v in q.values())])
    return rows


def _quantile_head(summary: Mapping) -> list:
    first = next((q for q in (summary.get("quantiles") or {}).values() if isinstance(q, Mapping)), {})
    return ["metric", *map(str, first)]


def _case_section(doc, design, case: str, table, y, t, summary: Mapping) -> None:
    from .plotting import figure_png, signal_units

    diverged = int(table["diverged"].sum())
    unsettled = int((~table["settled"].astype(bool) & ~table["diverged"].astype(bool)).sum())
    rate = summary.get("success_rate")
    doc.h(2, f"Case {case}")
    doc.p(f"{len(table)} runs; success rate {100 * rate:.1f} % (neither diverged nor failed to settle); "
          f"{diverged} diverged; {unsettled} did not settle in the ±2 % band." if rate is not None else
          f"{len(table)} runs; {diverged} diverged; {unsettled} did not settle.")
    if _quantile_rows(summary):
        doc.table(_quantile_head(summary), _quantile_rows(summary))
    title = f"{design.name}, case {case}"
    doc.img(f"case{case}_histograms.png", figure_png(metric_histograms(table, title)),
            f"Case {case}: histograms of the metrics over the runs that did not diverge")
    yd = None
    if y.get("yd") is not None and np.isfinite(y["yd"]).any():
        yd = np.nanmedian(y["yd"], axis=0)
    doc.img(f"case{case}_envelope.png",
            figure_png(output_envelope(t, y["y"], yd, title, signal_units(design)["y"])),
            f"Case {case}: envelope of y(t), median and 5–95 % band over the runs, with y_d")
    doc.h(3, f"Worst runs of case {case}")
    doc.p("Diverged runs first (earliest first), then the largest MSE; with the inputs of each run.")
    _worst_table(doc, table)


def write_ensemble_report(path, design, table, signals: Mapping, t, summaries: Mapping, inputs: Mapping) -> Path:
    """Write the HTML report of an ensemble.

    Parameters
    ----------
    path : path-like
        The ``.html`` file (written atomically).
    design : Design
        The nominal design.
    table : pandas.DataFrame
        Every run of every case: a ``case`` column, the inputs, the metrics,
        ``settled``, ``diverged`` and ``t_diverged``.
    signals : mapping of str to mapping
        Per case, ``{"y": ndarray (R, K), "yd": ndarray (R, K) or None}``, the runs in table order.
    t : ndarray, shape (K,)
        The times of those K points, s.
    summaries : mapping of str to dict
        Per case, :meth:`fuzzyhinf.ensemble.Ensemble.summary` (``success_rate``, ``quantiles``).
    inputs : mapping
        The command's inputs (design file, vary, runs, seed, method, versions), shown as a table.

    Returns
    -------
    Path
    """
    from .kinds import kind_facts
    from .report import ReportDocument

    doc = ReportDocument()
    doc.h(1, f"Ensemble report: {design.name}")
    doc.p(f"Controller: {kind_facts(design.kind).sentence()}.")
    doc.table(["input", "value"], [[k, short_text(v) if not isinstance(v, Mapping) else
                                    ", ".join(f"{a} = {b}" for a, b in v.items())] for k, v in inputs.items()])
    for case in summaries:
        rows = table[table["case"] == case].reset_index(drop=True)
        _case_section(doc, design, case, rows, signals[case], t, summaries[case])
    return atomic_write_text(path, doc.html(f"fuzzyhinf ensemble: {design.name}"))
