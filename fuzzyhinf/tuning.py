"""Constrained tuning of a design with Optuna (docs/equations.md §12): :func:`tune`, :class:`Tuning`.

Design space (:func:`design_space`)
-----------------------------------
Each entry is an Optuna parameter: ``("log", low, high)`` sampled on a log
scale, ``("choice", values)`` or ``("fixed", value)``.  The defaults are
derived from the starting design:

* ``K`` from the closed-loop poles of ``A1``, Hurwitz by construction: the
  poles come in factors ``s² + 2ζω s + ω²`` (``K.omega[i]``, ``K.zeta[i]``;
  ζ < 1 a complex pair, ζ ≥ 1 two real poles) and, for odd n, one real pole
  ``-K.pole``.  Ranges: ω and the pole within ×/÷ 4 of the starting
  design's, ζ in [0.3, 3].
* ``K0`` from the observer poles, SPR by construction (``observer = "spr"``,
  :func:`fuzzyhinf.placement.spr_observer_poles`): n − 1 poles at −α and one
  at ``-K0.fast`` (×/÷ 4 of the starting design's ``K0[0] − (n−1)α``);
  ``H(s)L(s) = 1/(s + fast)``.  With ``observer = "free"`` the n − 1 poles
  are ``-α·K0.ratio[i]`` (ratio in [1/4, 4]) and the exact SPR proof decides.
* ``alpha``: a choice among α/2, α, 2α of the starting design.  α is a
  run-time value of the closed loop (an entry of its parameter column,
  :data:`fuzzyhinf.loop_structure.VALUE_FIELDS`), so every choice runs in the
  same compiled library.
* ``lambda`` (not for the competitor, which has no H∞ term), ``gamma[0]``,
  ``gamma[1]``: ×/÷ 10 of the starting design's, log scale.
* ``theta_g0`` only when the ``space`` mapping gives a range.
* The fuzzy sets' run-time values, only when the ``space`` mapping gives a
  range (log scale), named by their design paths (:func:`fuzzy_space_paths`):
  ``fuzzy.inputs[j].width``, for an interval type-2 design the footprints
  ``fuzzy.inputs[j].fou.lower`` / ``.fou.upper`` (kind ``"width"``) or
  ``fuzzy.inputs[j].fou.spread`` (kind ``"mean"``), the same under
  ``fuzzy.g_inputs``, and ``fuzzy.bmm_weight`` (BMM type reduction, docs/equations.md
  §3.1).  They are entries of the closed loop's parameter column: every
  candidate runs in the same compiled library.  A candidate whose lower width
  exceeds its upper one is infeasible ("not placeable"), so give the two
  ranges that do not overlap (e.g. lower in [0.3, 0.5], upper in [0.5, 0.8]).

A baseline design (``controller.kind`` pid, smc or fl, docs/equations.md §15.4) has its own
space (:mod:`fuzzyhinf.baseline_space`: pid's gains and time constants on log
scales, smc's sliding and observer poles and k_l, k_s, φ, fl's poles of A1)
and its own checks in place of §7's (:mod:`fuzzyhinf.baseline_verification`).

Hard constraints (:func:`screen`, then the runs)
------------------------------------------------
A1 and A2 Hurwitz (exact Routh), H(s)L(s) SPR (the exact proof of §7, on
every candidate), the linearised error loop stable (the competitor's own:
without u_h and u_s), no run of the scenario
set diverges, and the optional ``bounds`` ``max_u`` / ``max_v`` on
``max |u|`` / ``max |u^(m)|`` over every run.  A candidate that violates one
is an Optuna trial in state FAIL with the reason in the user attribute
``fuzzyhinf`` (``{"infeasible": reason}``); it is never returned.

Evaluation
----------
Trials are asked in batches of ``batch`` (16); per case, the batch's
feasible candidates of one structure (:func:`fuzzyhinf.loop_structure.structure_key`) go through one compiled batch call
(:meth:`fuzzyhinf.engine.RK4Integrator.run_batch`, the rows as
:func:`fuzzyhinf.simulate` computes them, to the bit), on ``workers``
threads.  Every run uses the noise and arrival draws of ``seed`` (common
random numbers; the starting design is evaluated the same way).  A
single-objective trial whose partial sum over the cases done already reaches
the best feasible value known at the batch's start is pruned (the remaining
terms are ≥ 0, so it cannot win): Optuna state PRUNED with the partial sum as
its intermediate value.  The sampler of batch b is seeded with
``seed·1000003 + b`` and the batch composition does not depend on
``workers``, so a seed gives the same study for any number of workers, and
a study continued from its storage gives the same trials as one that was not
interrupted (trials left RUNNING by a killed process are marked FAIL,
``{"interrupted": true}``, and ignored by the samplers).

The design space is :mod:`fuzzyhinf.tuning_space`, the study and its
batches :mod:`fuzzyhinf.tuning_study`; this module holds the result and the
entry point.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .arguments import integer_argument
from .design import Design, DesignError, load_design, parse_design
from .errors import OptionError
from .extras import require
from .objective import METRICS, parse_objective, parse_pareto
from .trial_runs import Evaluator
from .tuning_space import candidate_design, design_space, fuzzy_space_paths, is_positive, start_point
from .tuning_study import (
    STUDY_NAME,
    TuneRun,
    best_and_front,
    check_study_file,
    open_study,
    run_batch,
    screen,
    trials_told,
)

__all__ = ["tune", "Tuning", "design_space", "fuzzy_space_paths", "screen", "candidate_design", "evaluate",
           "DEFAULT_OBJECTIVE",
           "SAMPLERS", "STUDY_NAME"]

DEFAULT_OBJECTIVE = "MSE + 0.1*J2"
SAMPLERS = ("tpe", "cmaes", "nsga2")
BATCH = 16


def evaluate(design: Design, cases: Sequence[str] = ("A", "B", "C", "D", "E", "F", "G"), seed: int = 0, *,
             bounds: Mapping | None = None, threads: int | None = None) -> dict:
    """The metrics :func:`tune` uses for one design: case -> §9 metrics (``Ts = T`` when not settled).

    Raises
    ------
    DesignError
        When a run diverges or violates a bound (field ``design``, naming the case).
    """
    return evaluate_with(Evaluator(cases, seed, threads, bounds), design)


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

@dataclass
class Tuning:
    """The result of :func:`tune`.

    Attributes
    ----------
    design : Design or None
        The best feasible design (proven by :func:`fuzzyhinf.checks.check_design`),
        with its ``tuning`` block; None when no trial was feasible.
    value : float or tuple of float or None
        Its objective value(s) (normalised, summed over the cases).
    start_value : float or tuple of float
        The starting design's value (``len(cases)·Σw`` by the normalisation).
    start, best : dict
        Case -> :ref:`§9 <eq-s9>` metrics of the starting and the best design (``Ts = T`` when not settled).
    objectives : tuple of Objective
        One, or two for a Pareto study.
    cases : tuple of str
    trials : int
        Trials the study holds (interrupted ones not counted).
    sampler : str
    seed : int
    best_trial : int or None
        Optuna trial number of :attr:`design`.
    front : list of dict
        Pareto front (``{"trial", "values"}``), for two objectives; else empty.
    counts : dict
        ``complete``, ``pruned``, ``infeasible``, ``interrupted`` trials.
    reasons : dict
        Infeasibility reason kind -> count.
    timings : dict
        Seconds spent in ``sampler`` (ask, suggest, tell, storage), ``checks``,
        ``build``, ``inputs`` (designs and parameter columns), ``simulation``
        (batch calls) and ``total``, in this call.
    study : optuna.Study
    space : dict
        The design space (:func:`design_space`).
    """

    design: Design | None
    value: Any
    start_value: Any
    start: dict
    best: dict | None
    objectives: tuple
    cases: tuple
    trials: int
    sampler: str
    seed: int
    best_trial: int | None
    front: list
    counts: dict
    reasons: dict
    timings: dict
    study: Any = field(repr=False)
    space: dict = field(repr=False, default_factory=dict)

    @property
    def improved(self) -> bool:
        """Whether a feasible design beats the starting one (single objective)."""
        return self.value is not None and len(self.objectives) == 1 and self.value < self.start_value

    def __repr__(self) -> str:
        """The outcome in one line, every number a decimal (:mod:`fuzzyhinf.formatting`)."""
        from .formatting import value_text
        design = None if self.design is None else self.design.name
        def shown(v):
            return "None" if v is None else value_text(v)

        fields = [("design", repr(design)), ("value", shown(self.value)),
                  ("start_value", shown(self.start_value)), ("improved", self.improved),
                  ("objectives", tuple(o.text for o in self.objectives)), ("cases", self.cases),
                  ("trials", self.trials), ("counts", self.counts), ("best_trial", self.best_trial),
                  ("sampler", repr(self.sampler)), ("seed", self.seed)]
        return "Tuning(" + ", ".join(f"{k}={v}" for k, v in fields) + ")"


def _versions() -> dict:
    import casadi
    import control

    from .progress import import_optuna
    optuna = import_optuna()
    import scipy

    from . import __version__
    return {"fuzzyhinf": __version__, "optuna": optuna.__version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "casadi": casadi.__version__, "control": control.__version__}


def _space_json(space: dict) -> dict:
    return {k: (v if isinstance(v, str) else [v[0], *([list(v[1])] if v[0] == "choice" else list(v[1:]))])
            for k, v in space.items()}


def tuning_block(settings: dict, value, start_value, best_trial, trials: int) -> dict:
    """The ``tuning`` block of a tuned design file (documented in docs/design-files.md)."""
    block = {"objective": settings["objective"], "cases": settings["cases"], "trials": trials,
             "sampler": settings["sampler"], "seed": settings["seed"], "batch": settings["batch"],
             "best_trial": best_trial, "best_value": value, "start_value": start_value,
             "start_design": settings["start_design"], "space": settings["space"], "bounds": settings["bounds"],
             "normalisation": ("sum over cases of sum over terms w*metric/metric of the reference metrics "
                               "given to tune (fuzzyhinf benchmark: the design as given; same case, same seed)"
                               if settings.get("reference") else
                               "sum over cases of sum over terms w*metric/metric of the starting design "
                               "(same case, same seed)") + "; Ts of an unsettled run counts as T",
             "versions": _versions()}
    if settings.get("pareto"):
        block["pareto"] = settings["pareto"]
    if settings.get("reference"):
        block["reference"] = settings["reference"]
    return block


def _trial_design(run: TuneRun, trial) -> Design:
    params = {k: v for k, v in trial.params.items()}
    for name, spec in run.space.items():  # fixed values (and log ranges of one point) are not suggested
        if name != "observer" and name not in params and spec[0] in ("fixed", "log"):
            params[name] = spec[1]
    return candidate_design(run.start, params, run.space)


def _tuned_design(run: TuneRun, trial, start_value, trials: int) -> Design:
    """The trial's design with its ``tuning`` block, after the full checks of §7 (exact SPR proof)."""
    from .checks import check_design

    d = _trial_design(run, trial)
    if d.is_baseline:  # its own checks (docs/equations.md §15.4), exact
        from .baseline_verification import baseline_checks
        check = baseline_checks(d)
        proven = check.passed
    else:
        check = check_design(d, kyp=False)
        proven = check.spr and check.A1_hurwitz and check.A2_hurwitz and screen(d) is None
    if not proven:  # cannot happen after screen(); refuse to write rather than return an unproven design
        raise RuntimeError(f"trial {trial.number} passed the search checks but not its design checks: "
                           + "; ".join(check.failures()))
    value = trial.values[0] if len(trial.values) == 1 else list(trial.values)
    block = tuning_block(run.settings, value, start_value, trial.number, trials)
    name = f"{run.start.name}_tuned"
    text = (f"{run.start.name} tuned by fuzzyhinf tune ({run.settings['sampler']}, {trials} trials, seed "
            f"{run.settings['seed']}) over cases {' '.join(run.cases)} for {run.settings['objective']}"
            + ("; K0 in the realisable convention." if d.kind in ("ohinf", "oiaftsfc", "smc") else "."))
    return d.with_changes({"name": name, "description": text, "tuning": block})


# ---------------------------------------------------------------------------
# The public entry point
# ---------------------------------------------------------------------------

def _settings(design: Design, objectives, pareto, cases, sampler, seed, space, bounds, batch) -> dict:
    return {"objective": objectives[0].text if not pareto else ", ".join(o.text for o in objectives),
            "pareto": [o.text for o in objectives] if pareto else None, "cases": list(cases),
            "sampler": sampler, "seed": seed, "batch": batch, "start_design": design.name,
            "start_document": json.dumps(design.document, sort_keys=True), "space": _space_json(space),
            "bounds": dict(sorted(bounds.items()))}


def _checked_options(trials, seed, workers, sampler, pareto, bounds, batch) -> tuple:
    trials, seed = integer_argument(trials, "trials", 1), integer_argument(seed, "seed", 0)
    workers, batch = integer_argument(workers, "workers", 1), integer_argument(batch, "batch", 1)
    sampler = sampler or ("nsga2" if pareto else "tpe")
    if sampler not in SAMPLERS:
        raise OptionError("sampler", sampler, "one of " + ", ".join(SAMPLERS))
    if pareto and sampler == "cmaes":
        raise OptionError("sampler", sampler, "'tpe' or 'nsga2' for two objectives (CMA-ES has one)")
    out = {}
    for key, value in dict(bounds or {}).items():
        if key not in ("max_u", "max_v"):
            raise OptionError(f"bounds.{key}", value, "max_u or max_v")
        if value is None:
            continue
        if not is_positive(value):
            raise OptionError(f"--{key.replace('_', '-')}", value, "a finite number > 0")
        out[key] = float(value)
    return trials, seed, workers, sampler, out, batch


def _start_metrics(evaluator: Evaluator, design: Design, objectives, reference: Mapping | None = None) -> dict:
    """The starting design's metrics (it need not meet the bounds); refused when a run diverges or a used
    metric is absent or, unless ``reference`` normalises instead, 0."""
    metrics = evaluate_with(evaluator, design, bounds=False)
    for case, values in metrics.items():
        for obj in objectives:
            for _, m in obj.terms:
                if values[m] is None:
                    raise OptionError("objective", obj.text, f"metrics controller.kind {design.kind!r} has ({m} "
                                      "is absent: it has no observer)")
                if reference is None and not values[m] > 0:
                    raise OptionError("objective", obj.text, f"metrics the starting design does not make 0 "
                                      f"({m} = {values[m]:g} in case {case} cannot normalise)")
    return metrics


def _checked_reference(reference, cases, objectives) -> dict | None:
    """``reference`` as plain floats: every case of the tuning, each metric of the objectives finite and > 0."""
    if reference is None:
        return None
    out = {}
    for case in cases:
        values = reference.get(case) if isinstance(reference, Mapping) else None
        if not isinstance(values, Mapping):
            raise OptionError("reference", reference, f"a mapping case -> metrics with every case of the tuning "
                              f"(case {case} is missing)")
        out[case] = {}
        for obj in objectives:
            for _, m in obj.terms:
                v = values.get(m)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                    raise OptionError("reference", reference, f"a finite {m} > 0 in case {case} to normalise by "
                                      f"(got {v!r})")
                out[case][m] = float(v)
    return out


def evaluate_with(evaluator: Evaluator, design: Design, bounds: bool = True) -> dict:
    """:func:`evaluate` with an evaluator (``bounds=False``: the bounds are not applied)."""
    out = {}
    for case in evaluator.cases:
        values = evaluator.run_case([design], case, bounds)[0]
        if "infeasible" in values:
            raise DesignError("design", design.name, f"a design whose runs do not diverge or break a "
                              f"bound ({values['infeasible']})")
        out[case] = {m: values[m] for m in (*METRICS, "settled")}
    return out


def tune(design, *, cases=None, objective: str = DEFAULT_OBJECTIVE, pareto: str | None = None, trials: int = 200,
         seed: int = 0, sampler: str | None = None, study=None, workers: int = 1, space: Mapping | None = None,
         bounds: Mapping | None = None, out=None, batch: int = BATCH, progress=False, scheduler=None,
         dask_workers: int | None = None, reference: Mapping | None = None) -> Tuning:
    """Tune a design under the hard constraints of :ref:`§12 <eq-s12>` with Optuna.

    Parameters
    ----------
    design : Design or path-like
        The starting design (proposed controller or competitor).
    cases : sequence of str, optional
        Scenario set (default: A–G).
    objective : str, default "MSE + 0.1*J2"
        ``w*METRIC + ...`` (:func:`fuzzyhinf.objective.parse_objective`).
    pareto : str, optional
        Two objectives, e.g. ``"MSE,J2"``: a Pareto study (NSGA-II by
        default); ``objective`` is then ignored.
    trials : int, default 200
        Trials the study holds at the end (a continued study runs the rest).
    seed : int, default 0
        Seed of the samplers and of every run's noise and arrivals.
    sampler : {"tpe", "cmaes", "nsga2"}, optional
    study : path-like, optional
        SQLite file of the study; an existing one of the same tuning is continued.
    workers : int, default 1
        Threads of each batch call; the result does not depend on it.
    space : mapping, optional
        Overrides of :func:`design_space`.
    bounds : mapping, optional
        ``{"max_u": U, "max_v": V}``: hard bounds on max ``|u|``, max ``|u^(m)|`` over every run.
    out : path-like, optional
        Where the best feasible design so far is written (atomically) after
        every batch that improves it, and at the end, once it beats the
        starting design (one objective; for two, once a front exists): a
        tuning that finds nothing better writes nothing there.
    batch : int, default 16
        Trials per batch (part of the study's identity: reproducibility needs the same batch).
    progress : bool or callable, default False
        True: progress lines on stderr — "compiling k/n" while the closed
        loops of the cases build (in parallel), then a bar of the trials with
        the elapsed time and an estimate of the time left; a callable gets
        ``progress(done, total, best)`` after every batch.
    scheduler, dask_workers : optional
        Evaluate the batches on Dask (:mod:`fuzzyhinf.tuning_cluster`): a
        running cluster's scheduler address or ``distributed.Client``, or a
        LocalCluster of ``dask_workers`` processes started for the call.  The
        study, and so the tuned design, is the one of an in-process run with
        the same seed; a worker that dies costs only time.
    reference : mapping, optional
        Case -> metrics (``Ts = T`` when not settled) that normalise every term of the objective in place
        of the starting design's own, e.g. those of another design over the same cases and seed
        (:func:`fuzzyhinf.tuning.evaluate`): tunings of different starting designs with one reference
        minimise one function (``fuzzyhinf.benchmark`` tunes every controller so).  The starting design's
        value is then its objective on that scale, not ``len(cases)·Σw``.

    Returns
    -------
    Tuning

    Raises
    ------
    DesignError
        A starting design that diverges.
    OptionError
        Bad options (naming the option), an objective the starting design
        cannot normalise, a study file of another tuning.
    """
    from .scenarios import PAPER_CASES as CASES
    from .scenarios import build_scenario

    clock = time.perf_counter()
    if not isinstance(design, Design):
        design = load_design(design)
    if "tuning" in design.document:  # a tuned design as the start: its old block does not carry over
        doc = design.to_document()
        del doc["tuning"]
        design = parse_design(doc, source=design.source)
    objectives = parse_pareto(pareto) if pareto else (parse_objective(objective),)
    trials, seed, workers, sampler, bounds, batch = _checked_options(trials, seed, workers, sampler, pareto,
                                                                     bounds, batch)
    if study is not None:
        check_study_file(study)  # before the starting design's runs: a wrong file costs no work
    cases = tuple(CASES if cases is None else cases)
    for c in cases:
        build_scenario(design, c)
    reference = _checked_reference(reference, cases, objectives)
    space = design_space(design, space)
    with _evaluator(cases, seed, workers, bounds, scheduler, dask_workers) as evaluator:
        bar = _progress_bar(progress)
        evaluator.prebuild(design, bar.compiling if bar else None)
        start_metrics = _start_metrics(evaluator, design, objectives, reference)
        settings = _settings(design, objectives, pareto, cases, sampler, seed, space, bounds, batch)
        if reference is not None:  # a study normalised by other metrics is another tuning
            settings["reference"] = reference
        run = TuneRun(design, space, objectives, cases, start_metrics, evaluator, settings, seed, batch,
                      reference=reference)
        start_values = [run.normalised(o, start_metrics) for o in objectives]
        start_value = start_values[0] if len(objectives) == 1 else start_values
        st = open_study(study, ["minimize"] * len(objectives), settings)
        _loop(st, run, trials, start_value, out, bar or progress)
        return _result(st, run, trials, start_value, out, clock)


def _evaluator(cases, seed, workers, bounds, scheduler, dask_workers):
    """A context manager giving the evaluator of :func:`tune`: in this process, or on a Dask cluster."""
    import contextlib

    if scheduler is None and dask_workers is None:
        return contextlib.nullcontext(Evaluator(cases, seed, workers, bounds))
    from .tuning_cluster import cluster_evaluator
    return cluster_evaluator(cases, seed, workers, bounds, scheduler, dask_workers)


def _write(out, design: Design) -> None:
    from .design import save_design
    save_design(design, out)


class _TuneProgress:
    """``tune``'s progress line on stderr: "compiling k/n" while the closed loops build, then a bar of
    the trials with the elapsed time, the rate and an estimate of the time left, and the best value."""

    def __init__(self):
        from .progress import ProgressBar
        self.compile_bar, self.trial_bar = ProgressBar(), ProgressBar(unit="trials")

    def compiling(self, k: int, n: int, label: str) -> None:
        self.compile_bar(k, n, f"compiling: {label}")

    def __call__(self, done: int, total: int, best) -> None:
        best_text = "none feasible yet" if best is None else f"best {best:.6g}"
        self.trial_bar(done, total, f"trials, {best_text}")


def _progress_bar(progress):
    """A :class:`_TuneProgress` for ``progress=True``; None for False or a callable of the caller's."""
    return _TuneProgress() if progress is True else None


def _report_progress(progress, done: int, total: int, best, rate: float) -> None:
    if progress:
        progress(done, total, best)


def _loop(study, run: TuneRun, trials: int, start_value, out, progress) -> None:
    """Batches until the study holds ``trials`` trials; the best design so far written after each one."""
    TrialState = require("optuna.trial", "TrialState")

    pareto = len(run.objectives) > 1
    done, index = trials_told(study)
    if done == 0 and not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        study.enqueue_trial(start_point(run.start, run.space))  # again after an interrupted first batch
    best_trial, _ = best_and_front(study, pareto)
    written = None
    clock, first = time.perf_counter(), done
    if isinstance(progress, _TuneProgress):  # the bar from the start (a caller's callable: after each batch)
        progress(done, trials, None if best_trial is None or pareto else best_trial.values[0])
    while done < trials:
        size = min(run.batch, trials - done)
        bound = math.inf if pareto or best_trial is None else best_trial.values[0]
        run_batch(study, run, index, size, bound)
        done, index = done + size, index + 1
        best_trial, _ = best_and_front(study, pareto)
        if out is not None and _beats_start(best_trial, start_value, pareto) and best_trial.number != written:
            _write(out, _tuned_design(run, best_trial, start_value, done))
            written = best_trial.number
        elapsed = time.perf_counter() - clock
        _report_progress(progress, done, trials, None if best_trial is None or pareto else best_trial.values[0],
                         (done - first) / elapsed if elapsed > 0 else 0.0)


def _beats_start(best_trial, start_value, pareto: bool) -> bool:
    """Whether the best trial is worth writing: it beats the start (one objective), or a front exists (two)."""
    return best_trial is not None and (pareto or best_trial.values[0] < start_value)


def _reason_kind(reason: str) -> str:
    for key in ("not Hurwitz", "not SPR", "error loop", "diverged", "max |u|", "max |u^(m)|", "not placeable"):
        if key in reason:
            return {"diverged": "a run diverged", "error loop": "error loop unstable"}.get(key, key)
    return reason


def _result(study, run: TuneRun, trials: int, start_value, out, clock: float) -> Tuning:
    """The :class:`Tuning` of a study (final file written when ``out`` is given)."""
    TrialState = require("optuna.trial", "TrialState")

    pareto = len(run.objectives) > 1
    counts = {"complete": 0, "pruned": 0, "infeasible": 0, "interrupted": 0}
    reasons: dict = {}
    for t in study.get_trials(deepcopy=False):
        attrs = t.user_attrs.get("fuzzyhinf", {})
        if attrs.get("interrupted"):
            counts["interrupted"] += 1
        elif "infeasible" in attrs:
            counts["infeasible"] += 1
            kind = _reason_kind(attrs["infeasible"])
            reasons[kind] = reasons.get(kind, 0) + 1
        elif t.state == TrialState.PRUNED:
            counts["pruned"] += 1
        elif t.state == TrialState.COMPLETE:
            counts["complete"] += 1
    held = trials_told(study)[0]
    best_trial, front = best_and_front(study, pareto)
    design = value = best = None
    if best_trial is not None:
        design = _tuned_design(run, best_trial, start_value, held)
        value = best_trial.values[0] if not pareto else tuple(best_trial.values)
        best = best_trial.user_attrs["fuzzyhinf"]["metrics"]
        if out is not None and _beats_start(best_trial, start_value, pareto):
            _write(out, design)
    timings = dict(run.time, **run.evaluator.time, total=time.perf_counter() - clock)
    return Tuning(design=design, value=value, start_value=start_value, start=run.start_metrics, best=best,
                  objectives=run.objectives, cases=run.cases, trials=held, sampler=run.settings["sampler"],
                  seed=run.seed, best_trial=None if best_trial is None else best_trial.number,
                  front=[{"trial": t.number, "values": list(t.values)} for t in front], counts=counts,
                  reasons=reasons, timings=timings, study=study, space=run.space)
