"""The score of a run and the worst case of the uncertainty box by CMA-ES (robustness certificates).

:func:`run_scores` is the largest normalised metric of each run (or one
chosen metric); :func:`cma_search` maximises it over the unit cube of the box
with Optuna's CMA-ES, one generation of :func:`popsize` points per batch
call; :func:`worst_search` starts it from the Monte Carlo worst.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np

from .case_batches import CaseBatches
from .extras import require
from .requirements import Requirement

__all__ = ["run_scores", "worst_run", "cma_search", "worst_search", "popsize", "json_number", "SIGMA0"]

SIGMA0 = 0.2
"""Initial step size of the CMA-ES search on the unit cube of the box."""
_BIG = 1e300  # what the search is told for an infinite score (CMA-ES ranks; a finite stand-in keeps it sane)


def popsize(dims: int) -> int:
    """Points per CMA-ES generation: the default ``4 + ⌊3 ln d⌋`` rounded up to a multiple of 4 (the
    engine's SIMD lanes run blocks of 4)."""
    return 4 * math.ceil((4 + math.floor(3 * math.log(max(dims, 1)))) / 4)


def run_scores(requirement: Requirement, table, case: str, metric: str | None = None) -> dict:
    """:meth:`Requirement.assess` of the runs, with ``value`` the chosen metric when ``metric`` is given."""
    out = requirement.assess(table, case)
    if metric is not None:
        values = np.asarray(table[metric], dtype=float)
        diverged = np.asarray(table["diverged"], dtype=bool)
        out["value"] = np.where(np.isnan(values) | diverged, math.inf, values)
        out["metric"] = ["diverged" if d else metric for d in diverged]
    return out


def json_number(x):
    x = float(x)
    return x if math.isfinite(x) else None


def inputs_of(table, i: int, paths: Sequence[str]) -> dict:
    row = table.iloc[i]
    return {**{p: float(row[p]) for p in paths}, "seed": int(row["seed"])}


def worst_run(table, score: dict, paths: Sequence[str]) -> dict:
    """The run with the largest score (the first of equals): ``run``, ``value``, ``metric``, ``metric_value``,
    ``inputs``.

    ``value`` is the score of docs/equations.md §13.1 (the largest normalised bound excess ``metric / bound``, or the
    chosen metric); ``metric_value`` is that metric's own value in the run (``None`` for a run without one:
    diverged, or Ts not settled).
    """
    i = int(np.argmax(score["value"]))
    metric = score["metric"][i]
    own = json_number(table[metric].iloc[i]) if metric in table.columns else None
    return {"run": int(table["run"].iloc[i]), "value": json_number(score["value"][i]), "metric": metric,
            "metric_value": own, "diverged": bool(table["diverged"].iloc[i]), "violated": bool(score["violated"][i]),
            "inputs": inputs_of(table, i, paths), "_score": float(score["value"][i])}


def cma_sampler(u0: np.ndarray, seed: int, size: int):
    from .progress import import_optuna
    optuna = import_optuna()

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():  # x0 and sigma0 are deprecated in Optuna 4.9 (kept up to 6; pyproject: < 6)
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(x0={f"u{j}": float(v) for j, v in enumerate(u0)}, sigma0=SIGMA0,
                                            seed=seed % 2**32, popsize=size, n_startup_trials=0,
                                            warn_independent_sampling=False)


def cma_search(batches: CaseBatches, distributions, u0, seed_noise: int, trials: int, sampler_seed: int, prefix: str,
            score_of: Callable, label: str):
    """CMA-ES over the unit cube from ``u0``: ``trials`` evaluations, one generation per batch call; the
    first batch also holds the corner of the box nearest ``u0`` (the worst case of a metric monotone in
    the inputs is a corner, which a search centred inside the box reaches slowly).

    Returns the table of the evaluations (inputs, seed, metrics, ``value``, ``score_metric``,
    ``violated``, ``generation``).
    """
    from .progress import import_optuna
    optuna = import_optuna()
    pd = require("pandas")
    FloatDistribution = require("optuna.distributions", "FloatDistribution")

    d = len(distributions)
    size = popsize(d)
    study = optuna.create_study(direction="maximize", sampler=cma_sampler(u0, sampler_seed, size))
    space = {f"u{j}": FloatDistribution(0.0, 1.0) for j in range(d)}
    tables, done, g = [], 0, 0
    while done < trials:
        if batches.report:
            batches.report(done, trials, label)
        probe = np.round(np.atleast_2d(u0)) if g == 0 else np.empty((0, d))  # the nearest corner, once
        asked = [study.ask(space) for _ in range(min(size, trials - done) - len(probe))]
        u = np.vstack([probe, [[t.params[f"u{j}"] for j in range(d)] for t in asked]]) if asked else probe
        rows = batches.rows(distributions, u, seed_noise)
        table = batches.run([f"{prefix}{g:05d}"], [rows])[0]
        score = score_of(table)
        for trial, value in zip(asked, score["value"][len(probe):]):
            study.tell(trial, float(value) if math.isfinite(value) else _BIG)
        tables.append(table.assign(value=score["value"], score_metric=score["metric"], violated=score["violated"],
                                   generation=g))
        done, g = done + len(u), g + 1
    if batches.report:
        batches.report(trials, trials, label)
    return pd.concat(tables, ignore_index=True) if tables else None


def worst_search(batches, unc, u0, start: dict, trials: int, seed: int, score_of, paths) -> tuple:
    """``(worst_search dict, evaluations table or None)``: the search from the Monte Carlo worst ``start``
    (skipped when its score is infinite: nothing is above it)."""
    table = None
    if trials > 0 and math.isfinite(start["_score"]):
        table = cma_search(batches, [x.dist for x in unc], u0, start["inputs"]["seed"], trials, seed,
                        f"{batches.tag}-search-", score_of, f"case {batches.case}: worst-case search")
    best = None
    if table is not None:
        best = worst_run(table, {"value": table["value"].to_numpy(), "metric": list(table["score_metric"]),
                              "violated": table["violated"].to_numpy()}, paths)
    if best is None or not best["_score"] > start["_score"]:
        best = dict(start)  # the Monte Carlo worst stays the worst
    best.pop("run", None)
    best["evaluations"] = 0 if table is None else int(len(table))
    finite = math.isfinite(best["_score"]) and math.isfinite(start["_score"])
    best["ratio"] = json_number(best["_score"] / start["_score"]) if finite and start["_score"] > 0 else None
    return best, table
