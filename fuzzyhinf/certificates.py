"""Robustness certificates beyond Monte Carlo (docs/equations.md §13.1): :func:`robustness`, :class:`Robustness`.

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

The stages live in their own modules: the box in :mod:`fuzzyhinf.uncertainty`, the batches of
runs in :mod:`fuzzyhinf.case_batches`, the scores and the search in :mod:`fuzzyhinf.worst_case`,
s* in :mod:`fuzzyhinf.degradation`, the indices in :mod:`fuzzyhinf.sobol`; this module holds the
statistics, the result and the entry point.

Every batch of runs can be kept in a :class:`fuzzyhinf.study_folder.PartStore`:
the computation is deterministic, so a second call with the same inputs
reads the batches already run and continues (``fuzzyhinf robustness
--resume``).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .arguments import SEED_MAX, integer_argument, number_argument
from .case_batches import CaseBatches
from .degradation import degradation_stage
from .design import Design, load_design
from .errors import OptionError
from .requirements import METRICS as REQUIREMENT_METRICS
from .requirements import Requirement, parse_requirements
from .sampling import unit_draws
from .sobol import SOBOL_SAMPLES, power_of_two, sobol_indices, sobol_stage
from .uncertainty import Uncertain, uncertain_inputs
from .worst_case import SIGMA0, json_number, popsize, run_scores, worst_run, worst_search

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
CHUNK_SIZE = 256
"""Runs per batch call (and per Monte Carlo part file)."""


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
        raise OptionError("confidence", confidence, f"0 < c < 1 with 0 <= k = {k} <= n = {n}, n >= 1")
    if k == n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def runs_needed(p_upper: float, confidence: float = CONFIDENCE) -> int:
    """The runs without a violation that give the Clopper–Pearson bound ``p_upper`` at ``confidence``.

    The smallest N with ``1 − (1 − c)^(1/N) <= p_upper``:
    ``⌈ln(1 − c) / ln(1 − p_upper)⌉`` (6 905 for p_upper = 10⁻³, c = 0.999).
    """
    if not (0 < p_upper < 1 and 0 < confidence < 1):
        raise OptionError("target", p_upper, "a probability 0 < p < 1 (and a confidence 0 < c < 1)")
    n = max(1, math.ceil(math.log1p(-confidence) / math.log1p(-p_upper)))
    while n > 1 and -math.expm1(math.log1p(-confidence) / (n - 1)) <= p_upper:  # rounding of the quotient
        n -= 1
    return n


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
    batches = CaseBatches(design, case, unc, store, where, o["chunk_size"], report)
    u = unit_draws(len(unc), o["runs"], "random", o["seed"])
    rows = batches.rows([x.dist for x in unc], u, o["seed"] + np.arange(o["runs"], dtype=np.int64))
    runs = batches.run_chunked(f"{batches.tag}-", rows, f"case {case}: Monte Carlo runs", o["group"])
    score_of = lambda table: run_scores(requirement, table, case, o["worst_case_metric"])  # noqa: E731
    score = score_of(runs)
    runs = runs.assign(value=score["value"], score_metric=score["metric"], violated=score["violated"])
    results = _probability(run_scores(requirement, runs, case), o["runs"], o["confidence"], o["target"])
    worst = worst_run(runs, score, paths)
    case_seed = (o["seed"] * 1000003 + 104729 * (1 + o["case_index"][case])) % 2**32
    search, evaluations = worst_search(batches, unc, u[worst["run"]], worst, o["worst_case_trials"], case_seed,
                                        score_of, paths)
    results["worst_monte_carlo"] = _public(worst)
    results["worst_search"] = _public(search)
    out = {"results": results, "runs": runs, "search": evaluations, "degradation": None, "sobol": None}
    if o["degradation"]:
        out["degradation"] = degradation_stage(batches, unc, requirement, u[worst["run"]], search, evaluations, runs,
                                                o, case_seed, results)
    if o["sobol"]:
        indices, note, _ = sobol_stage(batches, unc, o["sobol"], o["sobol_samples"], o["seed"], design.T)
        results["sobol"] = {o["sobol"]: None if indices is None else {
            p: {k: json_number(indices.loc[p, k]) for k in indices.columns} for p in indices.index}}
        results["sobol_samples"] = o["sobol_samples"] * (len(unc) + 2)
        if note:
            results["sobol_note"] = note
        out["sobol"] = indices
    return out



def _checked(runs, confidence, target, worst_case_trials, worst_case_metric, resolution, max_scale, sobol,
             sobol_samples, seed, chunk_size) -> dict:
    """The options of :func:`robustness`, checked (OptionError naming the option)."""
    o = {"runs": integer_argument(runs, "runs", 1), "seed": integer_argument(seed, "seed", 0),
         "worst_case_trials": integer_argument(worst_case_trials, "worst_case_trials", 0),
         "chunk_size": integer_argument(chunk_size, "chunk_size", 1),
         "confidence": number_argument(confidence, "confidence", lambda c: 0 < c < 1, "a confidence 0 < c < 1"),
         "target": number_argument(target, "target", lambda p: 0 < p < 1, "a target bound 0 < p < 1"),
         "resolution": number_argument(resolution, "resolution", lambda r: r > 0, "a resolution of s > 0"),
         "max_scale": number_argument(max_scale, "max_scale", lambda m: m >= 1, "a largest scale >= 1")}
    for name, metric in (("worst_case_metric", worst_case_metric), ("sobol", sobol)):
        if metric is not None and metric not in REQUIREMENT_METRICS:
            raise OptionError(name, metric, "one of " + ", ".join(REQUIREMENT_METRICS))
    o.update(worst_case_metric=worst_case_metric, sobol=sobol,
             sobol_samples=power_of_two(sobol_samples) if sobol else int(sobol_samples))
    if o["seed"] + o["runs"] - 1 > SEED_MAX:
        raise OptionError("seed", seed, f"a seed <= 2**63 - {o['runs']} (run i uses the noise seed seed + i)")
    return o


def robustness(design, vary: Mapping, runs: int, require, *, cases=("A",), confidence: float = CONFIDENCE,
               target: float = TARGET, worst_case_trials: int = WORST_CASE_TRIALS, worst_case_metric: str | None = None,
               degradation: bool = False, resolution: float = RESOLUTION, max_scale: float = MAX_SCALE,
               sobol: str | None = None, sobol_samples: int = SOBOL_SAMPLES, seed: int = 0,
               threads: int | None = None, scheduler=None, workers: int | None = None, chunk_size: int = CHUNK_SIZE,
               store=None, progress=False) -> Robustness:
    """Robustness certificates of a design over an uncertainty box (:ref:`§13.1 <eq-s13-1>`; the module docstring).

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
    store : fuzzyhinf.study_folder.PartStore, optional
        Keep every batch of runs (and read those already kept: a resumed computation).
    progress : bool or callable, default False
        Progress lines on stderr (or ``progress(done, total, label)``).

    Returns
    -------
    Robustness

    Raises
    ------
    DesignError
        A bad design.
    OptionError
        A bad distribution (naming ``vary``), requirement (naming the token
        and its position), case, budget or option.
    """
    from .ensembles import check_ensemble_size
    from .scenarios import build_scenario

    if not isinstance(design, Design):
        design = load_design(design)
    requirement = require if isinstance(require, Requirement) else parse_requirements(require, "require")
    cases = tuple(str(c).upper() for c in ((cases,) if isinstance(cases, str) else cases))
    if not cases:
        raise OptionError("cases", cases, "at least one case")
    for case in cases:
        build_scenario(design, case)
    requirement.check_cases(cases, "require")
    requirement.check_metrics(design.kind, "require")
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
