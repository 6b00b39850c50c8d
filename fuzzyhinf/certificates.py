"""Robustness certificates beyond Monte Carlo (spec §13.1): :func:`robustness`, :class:`Robustness`.

(``fuzzyhinf.robustness`` is the function; this module is named for what it gives, so that importing it
never hides the function.)

For one design, an uncertainty box (``--vary`` distributions with bounded
support) and a requirement (:mod:`fuzzyhinf.requirements`), per case:

Probability of violation
    ``runs`` plain Monte Carlo draws (independent, not Latin hypercube: the
    binomial model needs independent runs); run ``i`` has the noise seed
    ``seed + i``.  With k violations in N runs, ``p_hat = k/N`` and the exact
    one-sided Clopper–Pearson upper bound at confidence c,
    ``p_upper = Beta⁻¹(c; k + 1, N − k)`` (1 for k = N; ``1 − (1 − c)^(1/N)``
    for k = 0), :func:`clopper_pearson_upper`; and the N that k = 0 needs
    for a target bound, :func:`runs_needed`.
Worst case
    The score of a run is the largest normalised metric ``max_j metric_j /
    X_j`` over the bounds ``metric_j <= X_j`` (> 1 violates; infinite for a
    run that diverged, or did not settle under a bound on Ts), or one chosen
    metric.  Optuna's CMA-ES (``CmaEsSampler``) maximises it over the unit
    cube of the box (each coordinate mapped through its distribution's
    quantile function, as the Monte Carlo draws are), started at the Monte
    Carlo worst (``x0``, ``sigma0`` = :data:`SIGMA0`), one generation of
    :func:`popsize` points per batch call of the ensemble engine, with the
    Monte Carlo worst's noise seed.  The reported worst is the largest of
    the Monte Carlo worst and every evaluation, so it is never below the
    Monte Carlo worst, and ``simulate`` with its inputs reproduces it bit
    for bit (the ensemble engine's rows are single runs).
Degradation
    Every range is scaled about the design's value by s > 0 (uniform and
    normal linearly, loguniform in log scale: :meth:`Uncertain.scaled`);
    s* is the largest s at which the worst case still meets the
    requirement, found by bisection to ``resolution`` after doubling s from
    1 up to ``max_scale``.  The worst case at s is the largest score of the
    corners and the centre of the scaled box and the Monte Carlo and search
    worst points (mapped into it), and of a CMA-ES search of
    ``worst_case_trials`` from the best of them.  The boxes are nested, so a
    violation found at s is one at every larger s.  A box that leaves the
    values the design can take ends the search (``limited_by``).
Sensitivity
    Sobol first-order and total indices of one metric with bootstrap
    confidence intervals: SALib's Saltelli sampling (``SALib.sample.sobol``,
    ``samples·(d + 2)`` runs) and estimators (``SALib.analyze.sobol``), the
    runs by the batch engine, all with the noise seed ``seed`` (common random
    numbers: the indices are about the parameters, not the noise); a Ts that
    does not settle counts as T; a diverged run leaves the indices
    undefined (reported as such).  :func:`sobol_indices` is the code path,
    for any function of the inputs.

Every batch of runs can be kept in a :class:`fuzzyhinf.parts.PartStore`:
the computation is deterministic, so a second call with the same inputs
reads the batches already run and continues (``fuzzyhinf robustness
--resume``).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .design import Design, DesignError, load_design
from .extras import require
from .requirements import METRICS as REQUIREMENT_METRICS
from .requirements import Requirement, parse_requirements
from .sampling import Distribution, parse_distribution, resolve_path, table_of_draws, unit_draws

__all__ = ["robustness", "Robustness", "Uncertain", "uncertain_inputs", "clopper_pearson_upper", "runs_needed",
           "sobol_indices", "popsize", "CONFIDENCE", "TARGET", "WORST_CASE_TRIALS", "RESOLUTION", "MAX_SCALE",
           "SOBOL_SAMPLES", "SIGMA0"]

CONFIDENCE = 0.99
"""Default confidence of the Clopper–Pearson bound."""
TARGET = 1e-3
"""Default target bound of :func:`runs_needed` in the results."""
WORST_CASE_TRIALS = 64
"""Default evaluations of the worst-case search (and of each degradation step's search)."""
RESOLUTION = 0.05
"""Default resolution of s* (in units of the box scale)."""
MAX_SCALE = 4.0
"""Default largest scale the degradation tries."""
SOBOL_SAMPLES = 256
"""Default base sample size of the Saltelli design (a power of two; ``samples·(d + 2)`` runs)."""
SOBOL_RESAMPLES = 100
"""Bootstrap resamples of the Sobol confidence intervals."""
SIGMA0 = 0.2
"""Initial step size of the CMA-ES search on the unit cube of the box."""
CHUNK_SIZE = 256
"""Runs per batch call (and per Monte Carlo part file)."""
_BIG = 1e300  # what the search is told for an infinite score (CMA-ES ranks; a finite stand-in keeps it sane)


# ---------------------------------------------------------------------------
# Statistics
# ---------------------------------------------------------------------------

def clopper_pearson_upper(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """The exact one-sided Clopper–Pearson upper bound of a binomial proportion.

    ``Beta⁻¹(c; k + 1, n − k)`` (:func:`scipy.stats.beta.ppf`); 1 for ``k = n``.
    With probability at least ``confidence``, the true probability of the
    event is at most this bound, when k events were seen in n independent trials.

    Parameters
    ----------
    k : int
        Events (violations), ``0 <= k <= n``.
    n : int
        Trials (runs), >= 1.
    confidence : float, default 0.99
        In (0, 1).
    """
    from scipy.stats import beta

    k, n = int(k), int(n)
    if not (n >= 1 and 0 <= k <= n and 0 < confidence < 1):
        raise DesignError("confidence", confidence, f"0 < c < 1 with 0 <= k = {k} <= n = {n}, n >= 1")
    if k == n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def runs_needed(p_upper: float, confidence: float = CONFIDENCE) -> int:
    """The runs without a violation that give the Clopper–Pearson bound ``p_upper`` at ``confidence``.

    The smallest N with ``1 − (1 − c)^(1/N) <= p_upper``:
    ``⌈ln(1 − c) / ln(1 − p_upper)⌉`` (6 905 for p_upper = 10⁻³, c = 0.999).
    """
    if not (0 < p_upper < 1 and 0 < confidence < 1):
        raise DesignError("target", p_upper, "a probability 0 < p < 1 (and a confidence 0 < c < 1)")
    n = max(1, math.ceil(math.log1p(-confidence) / math.log1p(-p_upper)))
    while n > 1 and -math.expm1(math.log1p(-confidence) / (n - 1)) <= p_upper:  # rounding of the quotient
        n -= 1
    return n


# ---------------------------------------------------------------------------
# The uncertainty box
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Uncertain:
    """One uncertain input: a dotted design path, its distribution (bounded support) and the design's value.

    Attributes
    ----------
    path : str
    dist : Distribution
        ``uniform(a, b)``, ``loguniform(a, b)`` or ``normal(mu, sigma, lo, hi)``.
    nominal : float
        The design's own value at ``path`` (the centre of the degradation scaling).
    """

    path: str
    dist: Distribution
    nominal: float

    @property
    def box(self) -> tuple:
        """``(low, high)`` of the support."""
        return tuple(self.dist.args[2:4]) if self.dist.kind == "normal" else tuple(self.dist.args)

    def scaled(self, s: float) -> Distribution:
        """The distribution with its range scaled about :attr:`nominal` by ``s`` > 0.

        ``uniform`` and ``normal`` (mean, σ and bounds): ``x → nominal + s (x − nominal)``;
        ``loguniform``: the same in log scale, ``x → nominal (x / nominal)^s``.  At s = 1 the
        distribution itself.
        """
        if s == 1:
            return self.dist
        c, args = self.nominal, self.dist.args
        if self.dist.kind == "loguniform":
            return Distribution("loguniform", tuple(c * (a / c) ** s for a in args))
        if self.dist.kind == "uniform":
            return Distribution("uniform", tuple(c + s * (a - c) for a in args))
        mu, sigma, lo, hi = args
        return Distribution("normal", (c + s * (mu - c), s * sigma, c + s * (lo - c), c + s * (hi - c)))

    def unit(self, value: float) -> float:
        """The unit coordinate of ``value`` (the inverse of the distribution's quantile function)."""
        kind, args = self.dist.kind, self.dist.args
        if kind == "uniform":
            u = (value - args[0]) / (args[1] - args[0])
        elif kind == "loguniform":
            u = math.log(value / args[0]) / math.log(args[1] / args[0])
        else:
            from scipy.stats import truncnorm
            mu, sigma, lo, hi = args
            u = float(truncnorm.cdf(value, (lo - mu) / sigma, (hi - mu) / sigma, loc=mu, scale=sigma))
        return min(max(u, 0.0), 1.0)


def uncertain_inputs(design: Design, vary: Mapping, option: str = "--vary", degradation: bool = False) -> tuple:
    """The :class:`Uncertain` inputs of ``vary`` (path -> distribution), checked.

    Raises
    ------
    DesignError
        Naming ``option`` and ``PATH=DIST``: ``seed`` (runs take the seeds of
        their own), a path that is not one number of the design, a list or a
        normal without bounds (the worst case, s* and the indices need a
        bounded box), and with ``degradation`` a design value outside its range.
    """
    if not vary:
        raise DesignError(option, vary, "at least one PATH=DIST")
    out = []
    for path, spec in vary.items():
        text = f"{path}={spec}"
        dist = parse_distribution(spec, option)
        if path == "seed":
            raise DesignError(option, text, "design paths only: run i of the Monte Carlo stage has the noise seed "
                                            "--seed + i, the searches the seed of the run they start from")
        value = resolve_path(design.document, path)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise DesignError(option, text, f"a path to one number of the design ({path} holds {value!r}; give one "
                                            "component, e.g. simulation.x0[0])")
        if dist.kind == "list" or (dist.kind == "normal" and len(dist.args) == 2):
            raise DesignError(option, text, "a distribution on a bounded interval: uniform(a, b), loguniform(a, b) "
                                            "or normal(mu, sigma, lo, hi) (the worst-case search, s* and the Sobol "
                                            "indices need a box)")
        item = Uncertain(path, dist, float(value))
        low, high = item.box
        if degradation and not low <= item.nominal <= high:
            raise DesignError(option, text, f"a range that holds the design's value {item.nominal:g} of {path} "
                                            "(--degradation scales the range about it)")
        out.append(item)
    return tuple(out)


# ---------------------------------------------------------------------------
# Batches of runs through the ensemble engine, kept in a store
# ---------------------------------------------------------------------------

def popsize(dims: int) -> int:
    """Points per CMA-ES generation: the default ``4 + ⌊3 ln d⌋`` rounded up to a multiple of 4 (the
    engine's SIMD lanes run blocks of 4)."""
    return 4 * math.ceil((4 + math.floor(3 * math.log(max(dims, 1)))) / 4)


class _Batches:
    """The runs of one case: runs tables through :func:`fuzzyhinf.ensemble`, batch by batch, each kept in
    the store under a key (its part file) and read from it when it is there."""

    def __init__(self, design: Design, case: str, inputs: tuple, store, where: dict, chunk_size: int, report):
        self.design, self.case, self.inputs, self.store = design, case, inputs, store
        self.where, self.chunk_size, self.report = where, chunk_size, report
        self.tag = case.replace("+", "_")
        self.evaluations = 0
        self.checked: set = set()  # distribution sets whose domain was checked

    def rows(self, distributions: Sequence[Distribution], u: np.ndarray, seeds) -> Any:
        """The runs table of unit points ``u`` (R, d) under ``distributions``, with a ``seed`` column (the
        domain of a set of distributions is checked once: every value lies in the supports checked)."""
        vary = {x.path: d for x, d in zip(self.inputs, distributions)}
        key = tuple(distributions)
        if key not in self.checked:
            table_of_draws(self.design, vary, np.asarray(u, dtype=float)[:1])  # DesignError outside the domain
            self.checked.add(key)
        table = table_of_draws(self.design, vary, u, check_domain=False)
        table["seed"] = [int(s) for s in np.broadcast_to(np.asarray(seeds, dtype=np.int64), (len(table),))]
        return table

    def run(self, keys: Sequence[str], blocks: Sequence, first: Sequence[int] | None = None) -> list:
        """The results table of each runs table in ``blocks`` (stored under ``keys``; its ``run`` column
        numbered from ``first``, default 0), the missing ones run in one ensemble call (chunk by chunk on
        Dask)."""
        pd = require("pandas")

        out = [self.store.load(k, b) if self.store is not None else None for k, b in zip(keys, blocks)]
        todo = [i for i, t in enumerate(out) if t is None]
        if todo:
            rows = pd.concat([blocks[i] for i in todo], ignore_index=True)
            result = self._ensemble(rows)
            start = 0
            for i in todo:
                table = result.iloc[start:start + len(blocks[i])].reset_index(drop=True)
                offset = 0 if first is None else int(first[i])
                table["run"] = list(range(offset, offset + len(table)))
                start += len(blocks[i])
                if self.store is not None:
                    self.store.save(keys[i], table)
                out[i] = table
        self.evaluations += sum(len(b) for b in blocks)
        return out

    def _ensemble(self, rows):
        from .ensembles import ensemble

        result = ensemble(self.design, rows, case=self.case, signals=(), progress=False, chunk_size=self.chunk_size,
                          **self.where)
        table = result.table.drop(columns=["wall_time"])
        table.insert(1, "case", self.case)
        return table

    def run_chunked(self, prefix: str, rows, label: str, group: int = 1):
        """``rows`` in parts of ``chunk_size`` (keys ``prefix00000`` ...), ``group`` parts per call; the
        results in one table with ``run`` the row number."""
        pd = require("pandas")

        size, n = self.chunk_size, len(rows)
        starts = list(range(0, n, size))
        tables = []
        for g in range(0, len(starts), group):
            if self.report:
                self.report(starts[g], n, label)
            chunk = starts[g:g + group]
            blocks = [rows.iloc[k:k + size].reset_index(drop=True) for k in chunk]
            tables += self.run([f"{prefix}{k // size:05d}" for k in chunk], blocks, chunk)
        if self.report:
            self.report(n, n, label)
        return pd.concat(tables, ignore_index=True)


# ---------------------------------------------------------------------------
# Scores, the worst case and its search
# ---------------------------------------------------------------------------

def _score(requirement: Requirement, table, case: str, metric: str | None = None) -> dict:
    """:meth:`Requirement.assess` of the runs, with ``value`` the chosen metric when ``metric`` is given."""
    out = requirement.assess(table, case)
    if metric is not None:
        values = np.asarray(table[metric], dtype=float)
        diverged = np.asarray(table["diverged"], dtype=bool)
        out["value"] = np.where(np.isnan(values) | diverged, math.inf, values)
        out["metric"] = ["diverged" if d else metric for d in diverged]
    return out


def _json_number(x):
    x = float(x)
    return x if math.isfinite(x) else None


def _inputs_of(table, i: int, paths: Sequence[str]) -> dict:
    row = table.iloc[i]
    return {**{p: float(row[p]) for p in paths}, "seed": int(row["seed"])}


def _worst(table, score: dict, paths: Sequence[str]) -> dict:
    """The run with the largest score (the first of equals): ``run``, ``value``, ``metric``, ``metric_value``,
    ``inputs``.

    ``value`` is the score of spec §13.1 (the largest normalised bound excess ``metric / bound``, or the
    chosen metric); ``metric_value`` is that metric's own value in the run (``None`` for a run without one:
    diverged, or Ts not settled).
    """
    i = int(np.argmax(score["value"]))
    metric = score["metric"][i]
    own = _json_number(table[metric].iloc[i]) if metric in table.columns else None
    return {"run": int(table["run"].iloc[i]), "value": _json_number(score["value"][i]), "metric": metric,
            "metric_value": own, "diverged": bool(table["diverged"].iloc[i]), "violated": bool(score["violated"][i]),
            "inputs": _inputs_of(table, i, paths), "_score": float(score["value"][i])}


def _cma_sampler(u0: np.ndarray, seed: int, size: int):
    from .progress import import_optuna
    optuna = import_optuna()

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():  # x0 and sigma0 are deprecated in Optuna 4.9 (kept up to 6; pyproject: < 6)
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(x0={f"u{j}": float(v) for j, v in enumerate(u0)}, sigma0=SIGMA0,
                                            seed=seed % 2**32, popsize=size, n_startup_trials=0,
                                            warn_independent_sampling=False)


def _search(batches: _Batches, distributions, u0, seed_noise: int, trials: int, sampler_seed: int, prefix: str,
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
    study = optuna.create_study(direction="maximize", sampler=_cma_sampler(u0, sampler_seed, size))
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


def _worst_search(batches, unc, u0, start: dict, trials: int, seed: int, score_of, paths) -> tuple:
    """``(worst_search dict, evaluations table or None)``: the search from the Monte Carlo worst ``start``
    (skipped when its score is infinite: nothing is above it)."""
    table = None
    if trials > 0 and math.isfinite(start["_score"]):
        table = _search(batches, [x.dist for x in unc], u0, start["inputs"]["seed"], trials, seed,
                        f"{batches.tag}-search-", score_of, f"case {batches.case}: worst-case search")
    best = None
    if table is not None:
        best = _worst(table, {"value": table["value"].to_numpy(), "metric": list(table["score_metric"]),
                              "violated": table["violated"].to_numpy()}, paths)
    if best is None or not best["_score"] > start["_score"]:
        best = dict(start)  # the Monte Carlo worst stays the worst
    best.pop("run", None)
    best["evaluations"] = 0 if table is None else int(len(table))
    finite = math.isfinite(best["_score"]) and math.isfinite(start["_score"])
    best["ratio"] = _json_number(best["_score"] / start["_score"]) if finite and start["_score"] > 0 else None
    return best, table


# ---------------------------------------------------------------------------
# Degradation: s* by bisection
# ---------------------------------------------------------------------------

def _corners(d: int) -> np.ndarray:
    """The 2^d corners of the unit cube (d <= 6), else the 2d centres of its faces."""
    if d <= 6:
        return np.array([[(i >> j) & 1 for j in range(d)] for i in range(2 ** d)], dtype=float)
    faces = np.full((2 * d, d), 0.5)
    for j in range(d):
        faces[2 * j, j], faces[2 * j + 1, j] = 0.0, 1.0
    return faces


class _Degradation:
    """The worst case at scale s of one case (see the module docstring) and the bisection for s*."""

    def __init__(self, batches: _Batches, unc: tuple, requirement: Requirement, starts: list, seed_noise: int,
                 trials: int, seed: int):
        self.batches, self.unc, self.requirement, self.seed_noise = batches, unc, requirement, seed_noise
        self.trials, self.seed = trials, seed
        self.centre = np.array([[x.unit(x.nominal) for x in unc]])
        self.starts = np.vstack([_corners(len(unc)), self.centre, *[np.atleast_2d(s) for s in starts]])
        self.steps: list = []
        self.count = 0  # scales tried (the keys of their batches)

    def _score(self, table) -> dict:
        return _score(self.requirement, table, self.batches.case)

    def worst_at(self, s: float) -> dict:
        """One step: ``{"s", "value", "metric", "violated", "domain"}`` (``domain``: why the box at s leaves
        the values the design can take, else None)."""
        k, b = self.count, self.batches
        self.count += 1
        distributions = [x.scaled(s) for x in self.unc]
        try:
            rows = b.rows(distributions, self.starts, self.seed_noise)
        except DesignError as exc:
            step = {"s": s, "value": None, "metric": None, "violated": None, "domain": str(exc)}
            self.steps.append(step)
            return step
        table = b.run([f"{b.tag}-scale{k:02d}-start"], [rows])[0]
        score = self._score(table)
        best = int(np.argmax(score["value"]))
        value, metric = float(score["value"][best]), score["metric"][best]
        if self.trials and math.isfinite(value):
            found = _search(b, distributions, self.starts[best], self.seed_noise, self.trials,
                            self.seed * 1000003 + 7919 * (k + 1), f"{b.tag}-scale{k:02d}-search-", self._score,
                            f"case {b.case}: worst case at s = {s:.3g}")
            i = int(np.argmax(found["value"].to_numpy()))
            if found["value"].iloc[i] > value:
                value, metric = float(found["value"].iloc[i]), found["score_metric"].iloc[i]
        step = {"s": s, "value": _json_number(value), "metric": metric, "violated": bool(value > 1), "domain": None}
        self.steps.append(step)
        return step

    def bisect(self, at_1: dict, resolution: float, max_scale: float) -> dict:
        """s* (the largest s found passing), the steps and what limited it; ``at_1`` is the worst case of
        the box itself (``value``, ``metric``, ``violated``), from the Monte Carlo runs and their search."""
        self.steps.append({"s": 1.0, **at_1, "domain": None})
        passing, failing, limit = 0.0, None, None
        if at_1["violated"]:
            failing = 1.0
            if self._centre_violates():
                return self._result(0.0, "the design's own values (s = 0) violate the requirement", resolution,
                                    max_scale)
        else:
            passing, s = 1.0, 1.0
            while failing is None and s < max_scale:
                s = min(2 * s, max_scale)
                step = self.worst_at(s)
                if step["domain"] or step["violated"]:
                    failing, limit = s, step["domain"]
                else:
                    passing = s
            if failing is None:
                return self._result(passing, f"max_scale = {max_scale:g} (no violation found up to it)",
                                    resolution, max_scale)
        while failing - passing > resolution:
            mid = 0.5 * (passing + failing)
            step = self.worst_at(mid)
            if step["domain"] or step["violated"]:
                failing, limit = mid, step["domain"]
            else:
                passing = mid
        return self._result(passing, f"the values the design can take: {limit}" if limit else None, resolution,
                            max_scale)

    def _centre_violates(self) -> bool:
        b = self.batches
        rows = b.rows([x.dist for x in self.unc], self.centre, self.seed_noise)
        table = b.run([f"{b.tag}-nominal"], [rows])[0]
        score = self._score(table)
        value = float(score["value"][0])
        self.steps.append({"s": 0.0, "value": _json_number(value), "metric": score["metric"][0],
                           "violated": bool(value > 1), "domain": None})
        return value > 1

    def _result(self, s_star: float, limited_by, resolution: float, max_scale: float) -> dict:
        return {"s_star": s_star, "resolution": resolution, "max_scale": max_scale, "limited_by": limited_by,
                "steps": sorted(self.steps, key=lambda st: st["s"])}


# ---------------------------------------------------------------------------
# Sensitivity: Sobol indices (SALib)
# ---------------------------------------------------------------------------

def _power_of_two(samples) -> int:
    ok = isinstance(samples, (int, np.integer)) and not isinstance(samples, bool) and samples >= 8
    if not ok or int(samples) & (int(samples) - 1):
        raise DesignError("sobol_samples", samples, "a power of two >= 8 (Saltelli's design of a Sobol' sequence)")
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
    DesignError
        Fewer than two inputs, a bad sample size, or outputs that are not finite.
    """
    pd = require("pandas")
    analyze = require("SALib.analyze.sobol")
    saltelli = require("SALib.sample.sobol")

    names = list(inputs)
    dists = [parse_distribution(inputs[k], f"sobol[{k!r}]") for k in names]
    if len(names) < 2:
        raise DesignError("sobol", names, "at least two uncertain inputs (one input explains all of the variance)")
    samples = _power_of_two(samples)
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    u = saltelli.sample(problem, samples, calc_second_order=False, seed=int(seed))
    table = pd.DataFrame({k: d.ppf(u[:, j]) for j, (k, d) in enumerate(zip(names, dists))})
    y = np.asarray(evaluate(table), dtype=float)
    if y.shape != (len(table),) or not np.isfinite(y).all():
        raise DesignError("sobol", "evaluate", f"one finite output per point ({len(table)} points)")
    si = analyze.analyze(problem, y, calc_second_order=False, num_resamples=int(resamples),
                         conf_level=float(confidence), seed=int(seed) + 1)  # SALib leaves a seed of 0 unseeded
    return pd.DataFrame({key: np.asarray(si[key], dtype=float) for key in ("S1", "S1_conf", "ST", "ST_conf")},
                        index=pd.Index(names, name="input"))


def _sobol_stage(batches: _Batches, unc: tuple, metric: str, samples: int, seed: int, T: float) -> tuple:
    """``(indices DataFrame or None, note or None, evaluations table)`` of one metric in one case."""
    store = {}

    def evaluate(table):
        rows = table.copy()
        rows["seed"] = seed
        store["table"] = runs = batches.run_chunked(f"{batches.tag}-sobol-", rows, f"case {batches.case}: Sobol runs")
        diverged = runs["diverged"].to_numpy(bool)
        if diverged.any():
            raise _Undefined(f"{int(diverged.sum())} of {len(runs)} Sobol runs diverged: the indices of {metric} "
                             "are not defined")
        y = runs[metric].to_numpy(float)
        return np.where(np.isnan(y), T, y) if metric == "Ts" else y  # not settled: Ts = T

    try:
        indices = sobol_indices({x.path: x.dist for x in unc}, evaluate, samples, seed)
    except _Undefined as exc:
        return None, str(exc), store.get("table")
    unsettled = int(np.isnan(store["table"][metric].to_numpy(float)).sum()) if metric == "Ts" else 0
    note = f"{unsettled} runs did not settle: their Ts counts as T = {T:g} s" if unsettled else None
    return indices, note, store["table"]


class _Undefined(Exception):
    """A statistic that the runs leave undefined (a diverged run among the Sobol runs)."""


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

@dataclass
class Robustness:
    """The result of :func:`robustness`.

    Attributes
    ----------
    design : Design
        The nominal design.
    requirement : Requirement
    cases : tuple of str
    inputs : tuple of Uncertain
        The uncertainty box.
    results : dict
        Case -> the JSON-ready results of the case (``runs``, ``violations``,
        ``p_hat``, ``p_upper``, ``confidence``, ``runs_needed``,
        ``worst_monte_carlo``, ``worst_search``, and with the stages asked
        for ``s_star`` and ``degradation``, ``sobol``), as in
        ``robustness.json`` (docs/user-guide.md, "Robustness certificates").
    runs : dict
        Case -> pandas.DataFrame of the Monte Carlo runs: ``run``, ``case``,
        the inputs, ``seed``, the metrics of :data:`fuzzyhinf.ensembles.METRICS`,
        ``settled``, ``diverged``, ``t_diverged``, ``diverged_state``, and the
        requirement's ``value`` (largest normalised metric), ``score_metric``
        and ``violated``.
    search : dict
        Case -> DataFrame of the worst-case search's evaluations (the same
        columns and ``generation``), or None when it did not run.
    degradation : dict
        Case -> DataFrame of the degradation steps (``s``, ``value``,
        ``metric``, ``violated``, ``domain``), or None.
    sobol : dict
        Case -> DataFrame of the Sobol indices (:func:`sobol_indices`), or None.
    options : dict
        The options of the call (seed, confidence, target, trials ...).
    """

    design: Design
    requirement: Requirement
    cases: tuple
    inputs: tuple
    results: dict
    runs: dict
    search: dict = field(default_factory=dict)
    degradation: dict = field(default_factory=dict)
    sobol: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)

    @property
    def violated(self) -> bool:
        """Whether any run (Monte Carlo or search) violates the requirement."""
        return any(r["violations"] > 0 or r["worst_search"]["violated"] for r in self.results.values())

    def to_json(self) -> dict:
        """The document of ``robustness.json``: ``{"format", "cases": {CASE: results}, "inputs"}``."""
        return {"format": "fuzzyhinf.robustness/1", "cases": self.results,
                "inputs": {"design": self.design.name, "requirement": self.requirement.text,
                           "vary": {x.path: f"{x.dist.kind}({', '.join(f'{a:g}' for a in x.dist.args)})"
                                    for x in self.inputs},
                           **self.options}}


# ---------------------------------------------------------------------------
# The public entry point
# ---------------------------------------------------------------------------

def _probability(score: dict, runs: int, confidence: float, target: float) -> dict:
    k = int(np.sum(score["violated"]))
    return {"runs": runs, "violations": k, "p_hat": k / runs, "p_upper": clopper_pearson_upper(k, runs, confidence),
            "confidence": confidence, "runs_needed": {"p_upper": target, "runs": runs_needed(target, confidence)}}


def _public(entry: dict) -> dict:
    return {k: v for k, v in entry.items() if not k.startswith("_")}


def _run_case(design: Design, case: str, unc: tuple, requirement: Requirement, o: dict, store, where: dict,
              report) -> dict:
    """Every stage of one case: ``{"results", "runs", "search", "degradation", "sobol"}``."""
    paths = [x.path for x in unc]
    batches = _Batches(design, case, unc, store, where, o["chunk_size"], report)
    u = unit_draws(len(unc), o["runs"], "random", o["seed"])
    rows = batches.rows([x.dist for x in unc], u, o["seed"] + np.arange(o["runs"], dtype=np.int64))
    runs = batches.run_chunked(f"{batches.tag}-", rows, f"case {case}: Monte Carlo runs", o["group"])
    score_of = lambda table: _score(requirement, table, case, o["worst_case_metric"])  # noqa: E731
    score = score_of(runs)
    runs = runs.assign(value=score["value"], score_metric=score["metric"], violated=score["violated"])
    results = _probability(_score(requirement, runs, case), o["runs"], o["confidence"], o["target"])
    worst = _worst(runs, score, paths)
    case_seed = (o["seed"] * 1000003 + 104729 * (1 + o["case_index"][case])) % 2**32
    search, evaluations = _worst_search(batches, unc, u[worst["run"]], worst, o["worst_case_trials"], case_seed,
                                        score_of, paths)
    results["worst_monte_carlo"] = _public(worst)
    results["worst_search"] = _public(search)
    out = {"results": results, "runs": runs, "search": evaluations, "degradation": None, "sobol": None}
    if o["degradation"]:
        out["degradation"] = _degradation_stage(batches, unc, requirement, u[worst["run"]], search, evaluations, runs,
                                                o, case_seed, results)
    if o["sobol"]:
        indices, note, _ = _sobol_stage(batches, unc, o["sobol"], o["sobol_samples"], o["seed"], design.T)
        results["sobol"] = {o["sobol"]: None if indices is None else {
            p: {k: _json_number(indices.loc[p, k]) for k in indices.columns} for p in indices.index}}
        results["sobol_samples"] = o["sobol_samples"] * (len(unc) + 2)
        if note:
            results["sobol_note"] = note
        out["sobol"] = indices
    return out


def _degradation_stage(batches, unc, requirement, u_worst, search, evaluations, runs, o, seed, results):
    """s* of one case (into ``results``); the steps as a DataFrame."""
    pd = require("pandas")

    starts = [u_worst] + ([np.array([x.unit(search["inputs"][x.path]) for x in unc])]
                          if search["evaluations"] else [])
    seen = [t for t in (runs, evaluations) if t is not None]  # the box itself: every run so far
    table = pd.concat(seen, ignore_index=True)
    score = _score(requirement, table, batches.case)
    i = int(np.argmax(score["value"]))
    first = {"value": _json_number(score["value"][i]), "metric": score["metric"][i],
             "violated": bool(score["violated"].any())}
    deg = _Degradation(batches, unc, requirement, starts, search["inputs"]["seed"], o["worst_case_trials"], seed)
    found = deg.bisect(first, o["resolution"], o["max_scale"])
    results["s_star"] = found["s_star"]
    results["degradation"] = found
    return pd.DataFrame(found["steps"])


def _checked(runs, confidence, target, worst_case_trials, worst_case_metric, resolution, max_scale, sobol,
             sobol_samples, seed, chunk_size) -> dict:
    """The options of :func:`robustness`, checked (DesignError naming the option)."""
    def integer(value, name, low):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise DesignError(name, value, f"an integer >= {low}")
        return int(value)

    def number(value, name, ok, expected):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
                math.isfinite(value) and ok(value)):
            raise DesignError(name, value, expected)
        return float(value)

    o = {"runs": integer(runs, "runs", 1), "seed": integer(seed, "seed", 0),
         "worst_case_trials": integer(worst_case_trials, "worst_case_trials", 0),
         "chunk_size": integer(chunk_size, "chunk_size", 1),
         "confidence": number(confidence, "confidence", lambda c: 0 < c < 1, "a confidence 0 < c < 1"),
         "target": number(target, "target", lambda p: 0 < p < 1, "a target bound 0 < p < 1"),
         "resolution": number(resolution, "resolution", lambda r: r > 0, "a resolution of s > 0"),
         "max_scale": number(max_scale, "max_scale", lambda m: m >= 1, "a largest scale >= 1")}
    for name, metric in (("worst_case_metric", worst_case_metric), ("sobol", sobol)):
        if metric is not None and metric not in REQUIREMENT_METRICS:
            raise DesignError(name, metric, "one of " + ", ".join(REQUIREMENT_METRICS))
    o.update(worst_case_metric=worst_case_metric, sobol=sobol,
             sobol_samples=_power_of_two(sobol_samples) if sobol else int(sobol_samples))
    if o["seed"] + o["runs"] - 1 > 2**63 - 1:
        raise DesignError("seed", seed, f"a seed <= 2**63 - {o['runs']} (run i uses the noise seed seed + i)")
    return o


def robustness(design, vary: Mapping, runs: int, require, *, cases=("A",), confidence: float = CONFIDENCE,
               target: float = TARGET, worst_case_trials: int = WORST_CASE_TRIALS, worst_case_metric: str | None = None,
               degradation: bool = False, resolution: float = RESOLUTION, max_scale: float = MAX_SCALE,
               sobol: str | None = None, sobol_samples: int = SOBOL_SAMPLES, seed: int = 0,
               threads: int | None = None, scheduler=None, workers: int | None = None, chunk_size: int = CHUNK_SIZE,
               store=None, progress=False) -> Robustness:
    """Robustness certificates of a design over an uncertainty box (spec §13.1; the module docstring).

    Parameters
    ----------
    design : Design or path-like
        The nominal design.
    vary : mapping of str to distribution
        Dotted design path -> ``uniform(a, b)``, ``loguniform(a, b)`` or
        ``normal(mu, sigma, lo, hi)`` (text or tuple; :mod:`fuzzyhinf.sampling`).
    runs : int
        Monte Carlo runs per case.
    require : str or sequence of str or Requirement
        Bounds such as ``"MSE<=0.2, Ts<=1.5"`` (:func:`fuzzyhinf.requirements.parse_requirements`).
    cases : sequence of str, default ("A",)
        Case labels (``"A"``, ``"D+F"``).
    confidence : float, default 0.99
        Confidence of the Clopper–Pearson bound.
    target : float, default 1e-3
        The bound whose ``runs_needed`` (for k = 0) is reported.
    worst_case_trials : int, default 64
        Evaluations of the worst-case search (0: the Monte Carlo worst only); also those of the search
        at each degradation step.
    worst_case_metric : str, optional
        Maximise this metric instead of the largest normalised bound.
    degradation : bool, default False
        Find s*, the largest scale s of the uncertainty box at which the worst case still meets the
        requirements (by bisection).
    resolution : float, default 0.05
        The resolution of s* (in units of the box scale).
    max_scale : float, default 4
        The largest s tried.
    sobol : str, optional
        A metric whose Sobol indices to estimate.
    sobol_samples : int, default 256
        Base samples of the Sobol estimate (a power of two).
    seed : int, default 0
        Seed of the draws, the searches and the bootstrap; Monte Carlo run i has the noise seed seed + i.
    threads, scheduler, workers :
        Where the runs go (:func:`fuzzyhinf.ensemble`): threads of the in-process batch, a Dask
        scheduler address or client, or a LocalCluster of ``workers`` processes (started once for the call).
    chunk_size : int, default 256
        Runs per batch call and per Monte Carlo part.
    store : fuzzyhinf.parts.PartStore, optional
        Keep every batch of runs (and read those already kept: a resumed computation).
    progress : bool or callable, default False
        Progress lines on stderr (or ``progress(done, total, label)``).

    Returns
    -------
    Robustness

    Raises
    ------
    DesignError
        A bad design, distribution (naming ``vary``), requirement (naming the
        token and its position), case, budget or option.
    """
    from .ensembles import check_ensemble_size
    from .scenarios import build_scenario

    if not isinstance(design, Design):
        design = load_design(design)
    requirement = require if isinstance(require, Requirement) else parse_requirements(require, "require")
    cases = tuple(str(c).upper() for c in ((cases,) if isinstance(cases, str) else cases))
    if not cases:
        raise DesignError("cases", cases, "at least one case")
    for case in cases:
        build_scenario(design, case)
    requirement.check_cases(cases, "require")
    o = _checked(runs, confidence, target, worst_case_trials, worst_case_metric, resolution, max_scale, sobol,
                 sobol_samples, seed, chunk_size)
    unc = uncertain_inputs(design, vary, "vary", degradation)
    o.update(degradation=bool(degradation), case_index={c: i for i, c in enumerate(cases)})
    check_ensemble_size(o["runs"], len(unc), cases=len(cases), option="runs")
    report = _reporter(progress)
    with _placement(threads, scheduler, workers) as (where, group):
        o["group"] = group
        parts = {case: _run_case(design, case, unc, requirement, o, store, where, report) for case in cases}
    options = {k: o[k] for k in ("runs", "seed", "confidence", "target", "worst_case_trials", "worst_case_metric",
                                 "degradation", "resolution", "max_scale", "sobol", "sobol_samples", "chunk_size")}
    options["cases"] = list(cases)
    return Robustness(design, requirement, cases, unc, {c: p["results"] for c, p in parts.items()},
                      {c: p["runs"] for c, p in parts.items()}, {c: p["search"] for c, p in parts.items()},
                      {c: p["degradation"] for c, p in parts.items()}, {c: p["sobol"] for c, p in parts.items()},
                      options)


def _reporter(progress):
    if not progress:
        return None
    if progress is True:
        from .progress import ProgressBar
        return ProgressBar(unit="runs")
    return progress


class _placement:
    """``(where, group)``: the runs' place for :func:`fuzzyhinf.ensemble` (threads, or a Dask client
    made once for the whole call) and the Monte Carlo chunks given to one call."""

    def __init__(self, threads, scheduler, workers):
        self.threads, self.scheduler, self.workers, self.context = threads, scheduler, workers, None

    def __enter__(self) -> tuple:
        if self.scheduler is None and self.workers is None:
            return {"threads": self.threads}, 1
        from .scaleout import cluster

        self.context = cluster(self.scheduler, self.workers)
        client = self.context.__enter__()
        width = max(1, sum(client.nthreads().values())) if hasattr(client, "nthreads") else 1
        return {"threads": self.threads, "scheduler": client}, 2 * width

    def __exit__(self, *exc):
        if self.context is not None:
            return self.context.__exit__(*exc)
        return None
