"""Sensitivity of the robustness certificates: Sobol indices with SALib (:func:`sobol_indices`).

:func:`sobol_indices` is the code path for any function of the inputs;
:func:`sobol_stage` runs it on the batches of one case.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from .case_batches import CaseBatches
from .errors import OptionError
from .extras import require
from .sampling import parse_distribution

__all__ = ["sobol_indices", "sobol_stage", "power_of_two", "SOBOL_SAMPLES", "SOBOL_RESAMPLES"]

SOBOL_SAMPLES = 256
"""Default base sample size of the Saltelli design (a power of two; ``samples·(d + 2)`` runs)."""
SOBOL_RESAMPLES = 100
"""Bootstrap resamples of the Sobol confidence intervals."""


def power_of_two(samples) -> int:
    ok = isinstance(samples, (int, np.integer)) and not isinstance(samples, bool) and samples >= 8
    if not ok or int(samples) & (int(samples) - 1):
        raise OptionError("sobol_samples", samples, "a power of two >= 8 (Saltelli's design of a Sobol' sequence)")
    return int(samples)


def sobol_indices(inputs: Mapping, evaluate: Callable, samples: int = SOBOL_SAMPLES, seed: int = 0,
                  confidence: float = 0.95, resamples: int = SOBOL_RESAMPLES):
    """Sobol first-order and total indices of ``evaluate`` over independent inputs, with bootstrap intervals.

    Saltelli's design on a scrambled Sobol' sequence (``SALib.sample.sobol.sample``, no second
    order: ``samples·(d + 2)`` points) in the unit cube, each coordinate mapped through its input's
    quantile function (:meth:`fuzzyhinf.sampling.Distribution.ppf`), and Saltelli's and Jansen's
    estimators with bootstrap confidence intervals (``SALib.analyze.sobol.analyze``).

    Parameters
    ----------
    inputs : mapping of str to distribution
        Name (a dotted design path) -> distribution (text such as ``"uniform(-3.14, 3.14)"``, a tuple or a
        :class:`~fuzzyhinf.sampling.Distribution`); d >= 2 inputs.
    evaluate : callable
        ``evaluate(table) -> array (R,)``: the output for each row of a pandas DataFrame whose columns are
        the input names (finite values).
    samples : int, default 256
        Base sample size, a power of two >= 8.
    seed : int, default 0
        Seed of the scrambling (``seed``) and of the bootstrap (``seed + 1``: SALib does not seed its
        bootstrap with 0).
    confidence : float, default 0.95
        Level of the bootstrap intervals.
    resamples : int, default 100
        Bootstrap resamples.

    Returns
    -------
    pandas.DataFrame
        Index: the input names; columns ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` (``*_conf``: the half
        width of the interval).

    Raises
    ------
    OptionError
        Fewer than two inputs, a bad sample size, or outputs that are not finite.
    """
    pd = require("pandas")
    analyze = require("SALib.analyze.sobol")
    saltelli = require("SALib.sample.sobol")

    names = list(inputs)
    dists = [parse_distribution(inputs[k], f"sobol[{k!r}]") for k in names]
    if len(names) < 2:
        raise OptionError("sobol", names, "at least two uncertain inputs (one input explains all of the variance)")
    samples = power_of_two(samples)
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    u = saltelli.sample(problem, samples, calc_second_order=False, seed=int(seed))
    table = pd.DataFrame({k: d.ppf(u[:, j]) for j, (k, d) in enumerate(zip(names, dists))})
    y = np.asarray(evaluate(table), dtype=float)
    if y.shape != (len(table),) or not np.isfinite(y).all():
        raise OptionError("sobol", "evaluate", f"one finite output per point ({len(table)} points)")
    si = analyze.analyze(problem, y, calc_second_order=False, num_resamples=int(resamples),
                         conf_level=float(confidence), seed=int(seed) + 1)  # SALib leaves a seed of 0 unseeded
    return pd.DataFrame({key: np.asarray(si[key], dtype=float) for key in ("S1", "S1_conf", "ST", "ST_conf")},
                        index=pd.Index(names, name="input"))


def sobol_stage(batches: CaseBatches, unc: tuple, metric: str, samples: int, seed: int, T: float) -> tuple:
    """``(indices DataFrame or None, note or None, evaluations table)`` of one metric in one case."""
    store = {}

    def evaluate(table):
        rows = table.copy()
        rows["seed"] = seed
        store["table"] = runs = batches.run_chunked(f"{batches.tag}-sobol-", rows, f"case {batches.case}: Sobol runs")
        diverged = runs["diverged"].to_numpy(bool)
        if diverged.any():
            raise Undefined(f"{int(diverged.sum())} of {len(runs)} Sobol runs diverged: the indices of {metric} "
                             "are not defined")
        y = runs[metric].to_numpy(float)
        return np.where(np.isnan(y), T, y) if metric == "Ts" else y  # not settled: Ts = T

    try:
        indices = sobol_indices({x.path: x.dist for x in unc}, evaluate, samples, seed)
    except Undefined as exc:
        return None, str(exc), store.get("table")
    unsettled = int(np.isnan(store["table"][metric].to_numpy(float)).sum()) if metric == "Ts" else 0
    note = f"{unsettled} runs did not settle: their Ts counts as T = {T:g} s" if unsettled else None
    return indices, note, store["table"]


class Undefined(Exception):
    """A statistic that the runs leave undefined (a diverged run among the Sobol runs)."""
