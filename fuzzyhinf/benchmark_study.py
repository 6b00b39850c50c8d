"""The benchmark of docs/equations.md §15.4: every controller tuned alike, then run over the cases: :func:`benchmark`.

(``fuzzyhinf.benchmark`` is the function; this module is named for what it holds, so that importing it
never hides the function.)

For one design (one plant) and a set of controller kinds (default all five, :data:`CONTROLLERS`):

Starting designs (:func:`starting_designs`)
    The proposed controller (``ohinf``) starts from the design itself, the
    competitor (``oiaftsfc``) from its twin (:func:`fuzzyhinf.competitor_of`),
    the baselines ``pid``, ``smc`` and ``fl`` from :func:`fuzzyhinf.baseline_design`
    (the documented rules of docs/baselines.md).  A baseline design as the input
    starts only the baselines (and itself): the fuzzy controllers need a fuzzy
    partition.
Tuning, alike (docs/equations.md §12's fairness)
    :func:`fuzzyhinf.tune` of each start with the same objective, scenario set
    (the cases), trial budget, seed and bounds on max|u|, max|v|; every run of
    every controller sees the same noise and arrival draws (the seed's: common
    random numbers).  The objective's metrics are normalised by those of the
    design as given (``tune(reference=...)``), the benchmark's one starting
    point, so that every controller minimises the same function (normalised by
    its own start, a controller whose start spends much energy would weigh
    energy less); when a run of the design as given diverges, or a metric of the
    objective is 0 in it, each controller falls back to its own start.  A
    tuning that finds no feasible design that beats its start (or cannot start:
    a starting design that diverges) keeps the start, with a note: it never
    stops the others.
The cases
    :func:`fuzzyhinf.simulate` of each tuned design in every case (seed ``seed``):
    MSE, MSÊ (None for pid and fl, which have no observer), J1, J2, Ts (None when
    not settled), max|u|, max|v| — what the tuned design file re-simulates to.
Robustness (with ``vary``)
    :func:`fuzzyhinf.robustness` of each tuned design: ``runs`` plain Monte Carlo
    draws of the ``vary`` box per case, the same draws and noise seeds for every
    controller (common random numbers), the requirement's probability of violation
    ``p_hat`` and its Clopper–Pearson bound ``p_upper`` (docs/equations.md §13.1).
Winners
    Per case and metric of :data:`WINNER_METRICS` the realisable controller with
    the lowest value (fl is the bound, never the winner; a diverged run, an absent
    metric and an unsettled Ts do not compete; a tie goes to the controller listed
    first).
The objective
    Each controller's objective over the cases on that one scale (the tuned
    design's, or the start's when it was kept): lower is better, and it ranks the
    controllers by the tuning's own measure.

Every stage can be kept in a :class:`fuzzyhinf.benchmark_parts.BenchmarkStore`:
a second call with the same inputs reads the stages already done and runs the rest
(``fuzzyhinf benchmark --resume``).
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .arguments import integer_argument, number_argument
from .design import Design, DesignError, load_design, parse_design
from .errors import OptionError
from .kinds import BASELINE_KINDS, CONTROLLER_KIND_NAMES, KindFacts, kind_facts

__all__ = ["benchmark", "Benchmark", "ControllerRun", "starting_designs", "winners", "benchmark_inputs",
           "benchmark_record", "FORMAT", "CONTROLLERS",
           "CASE_METRICS", "WINNER_METRICS", "TRIALS", "SIGNAL_POINTS", "CONFIDENCE"]

FORMAT = "fuzzyhinf.benchmark/1"
#: The controller kinds of a benchmark, in the order of its tables (every kind of :mod:`fuzzyhinf.kinds`).
CONTROLLERS = CONTROLLER_KIND_NAMES
#: The metrics of every case of every controller (benchmark.json's ``cases``).
CASE_METRICS = ("MSE", "MSEhat", "J1", "J2", "Ts", "max_abs_u", "max_abs_v")
#: The metrics with a winner (docs/equations.md §15.4: MSE, J1, J2, Ts, max|u|).
WINNER_METRICS = ("MSE", "J1", "J2", "Ts", "max_abs_u")
#: The statistics of each case of :func:`fuzzyhinf.robustness` a benchmark keeps.
ROBUSTNESS_KEYS = ("p_hat", "p_upper", "violations", "runs")
TRIALS = 200
"""Default trials of each controller's tuning (``fuzzyhinf tune``'s default)."""
CONFIDENCE = 0.99
"""Default confidence of the Clopper–Pearson bound."""
SIGNAL_POINTS = 1000
"""At most this many points of y(t), y_d(t) and u(t) per run are kept for the report's figures."""


# ---------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------

@dataclass
class ControllerRun:
    """One controller of a benchmark.

    Attributes
    ----------
    kind : str
        ``controller.kind``.
    facts : KindFacts
        What it knows, whether it is realisable (:func:`fuzzyhinf.kind_facts`).
    start : Design
        The starting design (:func:`starting_designs`).
    design : Design
        The tuned design, or the start when the tuning found nothing better (``tuning["note"]`` says why).
    tuning : dict
        ``start`` and ``best`` (the objective summed over the cases, normalised by the design as given;
        ``best`` None without a feasible trial), ``trials``, ``best_trial``, ``improved``, ``note`` (None,
        or why the start was kept).
    cases : dict
        Case -> ``MSE``, ``MSEhat``, ``J1``, ``J2``, ``Ts``, ``max_abs_u``, ``max_abs_v`` (None where absent:
        MSÊ without an observer, Ts not settled, every metric of a diverged run) and ``diverged``.
    objective : float or None
        The objective of :attr:`cases` normalised by the metrics of the design as given (None when they cannot
        normalise it, or a run diverged): ``tuning["best"]`` when tuned, ``tuning["start"]`` when kept.
    robustness : Robustness or None
        :func:`fuzzyhinf.robustness` of the design (with ``vary``).
    signals : dict
        Case -> ``t``, ``y``, ``yd``, ``u`` (decimated to :data:`SIGNAL_POINTS`; empty for a diverged run).
    seconds : dict
        Wall time of each stage in this call (``tuning``, ``cases``, ``robustness``; 0 for a stage read back).
    """

    kind: str
    facts: KindFacts
    start: Design
    design: Design
    tuning: dict
    cases: dict
    objective: float | None = None
    robustness: object = None
    signals: dict = field(default_factory=dict, repr=False)
    seconds: dict = field(default_factory=dict)

    def robustness_results(self) -> dict | None:
        """Case -> ``p_hat``, ``p_upper``, ``violations``, ``runs`` (None without ``vary``)."""
        if self.robustness is None:
            return None
        return {case: {k: r[k] for k in ROBUSTNESS_KEYS} for case, r in self.robustness.results.items()}

    def to_json(self) -> dict:
        """This controller's entry of benchmark.json."""
        return {"knows": self.facts.knows, "realisable": self.facts.realisable, "label": self.facts.label,
                "design": self.design.to_document(), "tuning": self.tuning, "objective": self.objective,
                "cases": self.cases, "robustness": self.robustness_results()}


@dataclass
class Benchmark:
    """The result of :func:`benchmark`.

    Attributes
    ----------
    design : Design
        The design as given (its horizon as run).
    controllers : dict of str to ControllerRun
        In the order asked.
    cases : tuple of str
    winners : dict
        Case -> metric of :data:`WINNER_METRICS` -> the winning kind (None when no realisable controller has
        a value).
    inputs : dict
        What the benchmark was run with (benchmark.json's ``inputs``).
    """

    design: Design
    controllers: dict
    cases: tuple
    winners: dict
    inputs: dict

    def failures(self) -> list:
        """The negative findings, as sentences: a run of a case that diverged, a controller whose Monte Carlo
        runs violate the requirement (``fuzzyhinf benchmark`` exits 1 when there is one)."""
        out = []
        for kind, run in self.controllers.items():
            out += [f"{kind} diverged in case {case}" for case, m in run.cases.items() if m["diverged"]]
            for case, r in (run.robustness_results() or {}).items():
                if r["violations"]:
                    out.append(f"{kind} violates the requirement in {r['violations']} of {r['runs']} runs of "
                               f"case {case}")
        return out

    def tables(self, markdown: bool = False) -> str:
        """The tunings, each case's table and the robustness runs as text (what ``fuzzyhinf benchmark`` prints).

        Parameters
        ----------
        markdown : bool, default False
            Markdown tables instead of aligned text.
        """
        from .benchmark_report import format_tables
        return format_tables(self, markdown)

    def to_json(self) -> dict:
        """The document of benchmark.json (docs/user-guide.md, "Benchmark")."""
        return {"format": FORMAT, "controllers": {k: r.to_json() for k, r in self.controllers.items()},
                "winners": self.winners, "inputs": self.inputs}


# ---------------------------------------------------------------------------
# Starting designs and options
# ---------------------------------------------------------------------------

def starting_designs(design: Design, controllers: Sequence[str] = CONTROLLERS, option: str = "controllers") -> dict:
    """The starting design of each controller (the module docstring), named ``<design name>_<kind>``.

    Parameters
    ----------
    design : Design
        The design of the plant (any kind).
    controllers : sequence of str
        Controller kinds (:data:`CONTROLLERS`).
    option : str, default "controllers"
        Named in errors.

    Returns
    -------
    dict of str to Design

    Raises
    ------
    OptionError
        A kind that is unknown, given twice, or that cannot start from ``design`` (a fuzzy controller from a
        baseline design; the proposed controller from a competitor design).
    """
    from .baseline_start import baseline_design
    from .comparison import competitor_of

    out = {}
    for kind in controllers:
        if kind not in CONTROLLERS or kind in out:
            raise OptionError(option, kind, "each once, among " + ", ".join(CONTROLLERS))
        if kind in BASELINE_KINDS:
            start = baseline_design(design, kind)
        elif kind == design.kind:
            start = design
        elif kind == "oiaftsfc" and design.kind == "ohinf":
            start = competitor_of(design)
        else:
            raise OptionError(option, kind, f"controllers that can start from a {design.kind} design: "
                              + ", ".join(k for k in CONTROLLERS if k in BASELINE_KINDS or k == design.kind)
                              + " (the fuzzy controllers start from a design of the proposed controller, "
                                "controller.kind 'ohinf')")
        out[kind] = start.with_changes({"name": f"{design.name}_{kind}"})
    return out


@dataclass
class _Options:
    cases: tuple
    trials: int
    seed: int
    objective: object
    bounds: dict
    vary: dict | None
    runs: int | None
    requirement: object
    confidence: float
    threads: int | None


def _checked_uncertainty(starts: dict, cases: tuple, vary, runs, require, confidence, seed: int, name) -> tuple:
    """``(vary, runs, requirement, confidence)`` checked on every starting design (the paths must exist in each)."""
    from .requirements import Requirement, parse_requirements
    from .uncertainty import uncertain_inputs

    confidence = number_argument(confidence, name("confidence"), lambda c: 0 < c < 1, "a confidence 0 < c < 1")
    if not vary:
        for key, value in (("runs", runs), ("require", require)):
            if value is not None:
                raise OptionError(name(key), value, f"--vary as well ({name(key)} sets the robustness runs)")
        return None, None, None, confidence
    if runs is None or require is None:
        missing = "runs" if runs is None else "require"
        raise OptionError(name(missing), None, f"{name(missing)} with --vary (the Monte Carlo runs per case and the "
                          "requirement they are judged by)")
    runs = integer_argument(runs, name("runs"), 1)
    requirement = require if isinstance(require, Requirement) else parse_requirements(require, name("require"))
    requirement.check_cases(cases, name("require"))
    from .study_folder import draw_runs

    for kind, start in starts.items():
        requirement.check_metrics(kind, name("require"))
        try:
            uncertain_inputs(start, vary, name("vary"))
            draw_runs(start, dict(vary), 1, "random", seed)  # the domain of each distribution
        except OptionError as exc:
            raise OptionError(name("vary"), exc.value, f"{exc.expected} (in the {kind} design)") from None
    return dict(vary), runs, requirement, confidence


def _checked_cases(starts: dict, cases, name) -> tuple:
    from .scenarios import PAPER_CASES, build_scenario

    cases = tuple(str(c).upper() for c in ([cases] if isinstance(cases, str) else (cases or PAPER_CASES)))
    for case in cases:
        for start in starts.values():
            try:
                build_scenario(start, case)
            except (DesignError, OptionError) as exc:
                raise OptionError(name("cases"), case, exc.expected) from None
    if len(set(cases)) != len(cases):
        raise OptionError(name("cases"), " ".join(cases), "each case once")
    return cases


def _checked_objective(kinds, objective, name):
    from .objective import parse_objective

    obj = parse_objective(objective, name("objective"))
    for kind in kinds:
        absent = [m for m in obj.metrics if m in ("MSEhat", "MSEtilde") and not kind_facts(kind).observer]
        if absent:
            raise OptionError(name("objective"), obj.text, f"metrics every controller has ({absent[0]} is absent "
                              f"for {kind}: it has no observer; the benchmark tunes all of them alike)")
    return obj


def benchmark_inputs(design, *, controllers=CONTROLLERS, cases=None, trials=TRIALS, seed=0,
                     objective="MSE + 0.1*J2", max_u=None, max_v=None, vary=None, runs=None, require=None,
                     confidence=CONFIDENCE, T=None, threads=None, option_name=None) -> tuple:
    """``(design, starting designs, options)``: the arguments of :func:`benchmark`, every one checked before
    any work (an OptionError names ``option_name(argument)``); ``design`` with its horizon ``T``."""
    name = option_name or (lambda arg: arg)
    if not isinstance(design, Design):
        design = load_design(design)
    if T is not None:
        design = design.with_changes({"simulation": {"T": number_argument(T, name("T"), lambda t: t > 0,
                                                                          "a horizon > 0, s")}})
    kinds = [controllers] if isinstance(controllers, str) else list(controllers)
    if not kinds:
        raise OptionError(name("controllers"), controllers, "at least one of " + ", ".join(CONTROLLERS))
    starts = starting_designs(design, kinds, name("controllers"))
    cases = _checked_cases(starts, cases, name)
    obj = _checked_objective(kinds, objective, name)
    bounds = {key: number_argument(v, name(key), lambda x: x > 0, "a finite number > 0")
              for key, v in (("max_u", max_u), ("max_v", max_v)) if v is not None}
    vary, runs, requirement, confidence = _checked_uncertainty(starts, cases, vary, runs, require, confidence,
                                                               integer_argument(seed, name("seed")), name)
    threads = None if threads is None else integer_argument(threads, name("threads"), 1)
    return design, starts, _Options(cases, integer_argument(trials, name("trials"), 1),
                                    integer_argument(seed, name("seed")), obj, bounds, vary, runs, requirement,
                                    confidence, threads)


# ---------------------------------------------------------------------------
# The stages of one controller
# ---------------------------------------------------------------------------

def _not_tuned_note(result) -> str:
    if result.design is None:
        reasons = ", ".join(f"{k} ({v})" for k, v in sorted(result.reasons.items())) or "none"
        return f"no feasible trial in {result.trials} trials (infeasible: {reasons}); the starting design is kept"
    return (f"no feasible trial beats the starting design in {result.trials} trials (best {result.value:.6g}, "
            f"start {result.start_value:.6g}); the starting design is kept")


def _tuning_stage(kind: str, start: Design, o: _Options, reference, store, scheduler, progress: bool) -> tuple:
    """``(design, tuning record)``: :func:`fuzzyhinf.tune` of the start (normalised by ``reference``, else by
    its own start), or the start with a note."""
    from .tuning import tune

    saved = store.load(f"{kind}-tuning") if store is not None else None
    if saved is not None:
        return parse_design(saved["design"]), saved["tuning"]
    try:
        result = tune(start, cases=o.cases, objective=o.objective.text, trials=o.trials, seed=o.seed,
                      bounds=o.bounds, workers=o.threads or 1, scheduler=scheduler, progress=progress,
                      reference=reference)
    except (DesignError, OptionError) as exc:  # the start cannot be tuned (a run diverges, a metric is 0)
        record = {"start": None, "best": None, "trials": 0, "best_trial": None, "improved": False,
                  "note": f"not tuned: {exc}"}
    else:
        record = {"start": result.start_value, "best": result.value, "trials": result.trials,
                  "best_trial": result.best_trial, "improved": bool(result.improved),
                  "note": None if result.improved else _not_tuned_note(result)}
    if record["improved"]:
        design = result.design
    else:
        design = start.with_changes({"notes": f"fuzzyhinf benchmark: {record['note']}."})
    if store is not None:
        store.save(f"{kind}-tuning", {"design": design.to_document(), "tuning": record})
    return design, record


def _case_run(design: Design, case: str, seed: int) -> tuple:
    """``(metrics, decimated signals)`` of one case (:data:`CASE_METRICS` and ``diverged``)."""
    from .simulation import SimulationDiverged, simulate
    from .study_folder import decimation

    try:
        r = simulate(design, case=case, seed=seed)
    except SimulationDiverged:
        return {**dict.fromkeys(CASE_METRICS), "diverged": True}, {}
    u, v = np.asarray(r.signals["u"], float), np.asarray(r.v, float)
    metrics = {"MSE": r.MSE, "MSEhat": r.MSEhat, "J1": r.J1, "J2": r.J2, "Ts": r.Ts,
               "max_abs_u": float(np.max(np.abs(u))), "max_abs_v": float(np.max(np.abs(v))), "diverged": False}
    keep = decimation(r.t.size - 1, SIGNAL_POINTS)
    return metrics, {"t": r.t[keep], "y": r.y[keep], "yd": r.yd[keep], "u": u[keep]}


def _cases_stage(kind: str, design: Design, o: _Options, store) -> tuple:
    """``(metrics per case, signals per case)`` of the tuned design (kept: the signals, then the metrics)."""
    saved = store.load(f"{kind}-cases") if store is not None else None
    if saved is not None:
        arrays = store.load_arrays(f"{kind}-signals") or {}
        signals = {case: {k: arrays[f"{case}.{k}"] for k in ("t", "y", "yd", "u") if f"{case}.{k}" in arrays}
                   for case in o.cases}
        return saved["cases"], signals
    metrics, signals = {}, {}
    for case in o.cases:
        metrics[case], signals[case] = _case_run(design, case, o.seed)
    if store is not None:
        store.save_arrays(f"{kind}-signals", {f"{c}.{k}": v for c, s in signals.items() for k, v in s.items()})
        store.save(f"{kind}-cases", {"cases": metrics})
    return metrics, signals


def _robustness_stage(kind: str, design: Design, o: _Options, store, scheduler, progress):
    """:func:`fuzzyhinf.robustness` of the design, its batches kept by controller (read back when there)."""
    from .certificates import robustness

    return robustness(design, o.vary, o.runs, o.requirement, cases=o.cases, confidence=o.confidence,
                      worst_case_trials=0, seed=o.seed, threads=o.threads, scheduler=scheduler,
                      store=None if store is None else store.controller_parts(kind), progress=progress)


# ---------------------------------------------------------------------------
# Winners and the objective on one scale
# ---------------------------------------------------------------------------

def winners(controllers: Mapping, cases: Sequence[str]) -> dict:
    """Case -> metric of :data:`WINNER_METRICS` -> the realisable controller with the lowest value (None when none
    has one); fl, diverged runs, absent metrics and unsettled Ts do not compete; ties go to the first listed.

    Parameters
    ----------
    controllers : mapping of str to ControllerRun
    cases : sequence of str
    """
    out = {}
    for case in cases:
        out[case] = {}
        for metric in WINNER_METRICS:
            best = None
            for kind, run in controllers.items():
                entry = run.cases[case]
                value = None if entry["diverged"] else entry[metric]
                if run.facts.realisable and value is not None and (best is None or value < best[1]):
                    best = (kind, value)
            out[case][metric] = None if best is None else best[0]
    return out


def _reference_metrics(design: Design, o: _Options, store) -> dict | None:
    """The metrics (``Ts = T`` when not settled) of the design as given in every case (None when a run diverges)."""
    from .trial_runs import Evaluator
    from .tuning import evaluate_with

    saved = store.load("reference") if store is not None else None
    if saved is None:
        try:
            metrics = evaluate_with(Evaluator(o.cases, o.seed, o.threads, {}), design, bounds=False)
        except DesignError:
            metrics = None
        saved = {"metrics": metrics}
        if store is not None:
            store.save("reference", saved)
    return saved["metrics"]


def _normalises(objective, reference: dict | None) -> bool:
    """Whether the reference metrics can normalise the objective (every used metric > 0 in every case)."""
    return reference is not None and all((m.get(metric) or 0) > 0 for m in reference.values()
                                         for _, metric in objective.terms)


def _objective_value(objective, cases: dict, reference: dict | None, T: float) -> float | None:
    """The objective of a controller's cases normalised by the reference metrics (None where undefined)."""
    if reference is None or any(m["diverged"] for m in cases.values()):
        return None
    values = {c: {k: (T if k == "Ts" and v is None else v) for k, v in m.items()} for c, m in cases.items()}
    for case, m in values.items():
        for _, metric in objective.terms:
            if m.get(metric) is None or not reference[case].get(metric):
                return None
    from .objective import normalised_value
    return normalised_value(objective, values, reference)


# ---------------------------------------------------------------------------
# The public entry point
# ---------------------------------------------------------------------------

class _Say:
    """The progress line per controller (stderr, or a callable ``progress(i, total, text)``)."""

    def __init__(self, progress, total: int):
        self.progress, self.total = progress, total

    def __call__(self, i: int, kind: str, text: str) -> None:
        if callable(self.progress):
            self.progress(i, self.total, f"{kind}: {text}")
        elif self.progress:
            print(f"fuzzyhinf benchmark: [{i + 1}/{self.total}] {kind}: {text}", file=sys.stderr, flush=True)


def _controller(i: int, kind: str, start: Design, o: _Options, reference, store, scheduler,
                say: _Say) -> ControllerRun:
    """Every stage of one controller, with its progress lines."""
    from .formatting import short_text

    seconds = {}
    clock = time.perf_counter()
    resumed = store is not None and store.has(f"{kind}-tuning")
    say(i, kind, "tuned design read back (resumed)" if resumed else
        f"tuning ({o.trials} trials over cases {' '.join(o.cases)})")
    design, record = _tuning_stage(kind, start, o, reference, store, scheduler, say.progress is True)
    seconds["tuning"], clock = time.perf_counter() - clock, time.perf_counter()
    metrics, signals = _cases_stage(kind, design, o, store)
    seconds["cases"], clock = time.perf_counter() - clock, time.perf_counter()
    tuned = (f"tuned {short_text(record['start'])} -> {short_text(record['best'])}" if record["improved"]
             else record["note"])
    say(i, kind, f"{tuned}; cases {' '.join(o.cases)} run; {seconds['tuning'] + seconds['cases']:.1f} s")
    rob = None
    if o.vary:
        say(i, kind, f"robustness ({o.runs} runs per case{', the batches kept read back' if resumed else ''})")
        rob = _robustness_stage(kind, design, o, store, scheduler, say.progress is True)
        k = sum(r["violations"] for r in rob.results.values())
        say(i, kind, f"robustness: {k} of {o.runs * len(o.cases)} runs violate {o.requirement.text}; "
                     f"{time.perf_counter() - clock:.1f} s")
    seconds["robustness"] = time.perf_counter() - clock
    return ControllerRun(kind, kind_facts(kind), start, design, record, metrics, robustness=rob, signals=signals,
                         seconds=seconds)


def benchmark_record(design: Design, starts: dict, o: _Options) -> dict:
    """What a benchmark depends on (benchmark.json's ``inputs``; its plan for ``--resume``), from
    :func:`benchmark_inputs`."""
    from .study_folder import design_sha256

    return {"design": design.name, "design_sha256": design_sha256(design), "T": design.T,
            "controllers": list(starts), "cases": list(o.cases), "trials": o.trials, "seed": o.seed,
            "objective": o.objective.text, "sampler": "tpe", "bounds": dict(sorted(o.bounds.items())),
            "vary": o.vary, "runs": o.runs, "require": None if o.requirement is None else o.requirement.text,
            "confidence": o.confidence if o.vary else None}


def benchmark(design, *, controllers: Sequence[str] = CONTROLLERS, cases: Sequence[str] | None = None,
              trials: int = TRIALS, seed: int = 0, objective: str = "MSE + 0.1*J2", max_u: float | None = None,
              max_v: float | None = None, vary: Mapping | None = None, runs: int | None = None, require=None,
              confidence: float = CONFIDENCE, T: float | None = None, threads: int | None = None, scheduler=None,
              dask_workers: int | None = None, store=None, progress: bool | Callable = False,
              option_name: Callable[[str], str] | None = None) -> Benchmark:
    """Every controller tuned alike on one plant, then run over the cases (:ref:`§15.4 <eq-s15-4>`).

    See the module docstring.

    Parameters
    ----------
    design : Design or path-like
        The design of the plant: a design of the proposed controller starts all five controllers; a baseline
        design only the baselines.
    controllers : sequence of str, default all five
        Controller kinds among :data:`CONTROLLERS`, in the order of the tables.
    cases : sequence of str, optional
        The scenario set of every tuning and the cases run (default A–G; ``"D+F"`` combines).
    trials : int, default 200
        Trials of each controller's tuning.
    seed : int, default 0
        Seed of every tuning's sampler and of every run's noise and arrivals (Monte Carlo run i: seed + i).
    objective : str, default "MSE + 0.1*J2"
        The objective of every tuning (:func:`fuzzyhinf.objective.parse_objective`; MSÊ and MSẼ are refused
        when a controller without an observer takes part).
    max_u, max_v : float, optional
        Hard bounds on max|u| and max|u^(m)| over every run of every tuning.
    vary : mapping of str to distribution, optional
        The uncertainty box of the robustness runs (as for :func:`fuzzyhinf.robustness`); needs ``runs`` and
        ``require``.
    runs : int, optional
        Plain Monte Carlo runs per case and controller.
    require : str or sequence of str, optional
        The requirement the runs are judged by (``"MSE<=0.2, Ts<=1.5"``).
    confidence : float, default 0.99
        Confidence of the Clopper–Pearson bound.
    T : float, optional
        Horizon of every run, s (default: the design's ``simulation.T``).
    threads : int, optional
        Threads of the batch calls (the result does not depend on them).
    scheduler, dask_workers : optional
        Run the tunings' batches and the robustness runs on Dask: a running cluster's address or a
        ``distributed.Client``, or a LocalCluster of ``dask_workers`` processes started once for the call.
    store : fuzzyhinf.benchmark_parts.BenchmarkStore, optional
        Keep every stage (and read those already kept: a resumed benchmark).
    progress : bool or callable, default False
        A line per controller and stage on stderr with the tuning's progress bar (or
        ``progress(i, total, text)`` per controller and stage).
    option_name : callable, optional
        How the errors name an argument (the command line passes its option names).

    Returns
    -------
    Benchmark

    Raises
    ------
    DesignError
        A bad design.
    OptionError
        A bad argument, naming it: an unknown controller or one that cannot start from the design, a case a
        controller refuses, an objective or requirement with a metric a controller lacks, a ``vary`` path
        that some controller's design does not have.

    Examples
    --------
    >>> import fuzzyhinf as fh
    >>> b = fh.benchmark("design/trolley.json", cases=["A", "D"], trials=8)     # doctest: +SKIP
    >>> b.winners["A"]["MSE"], b.controllers["pid"].cases["A"]["MSE"]             # doctest: +SKIP
    """
    design, starts, o = benchmark_inputs(design, controllers=controllers, cases=cases, trials=trials, seed=seed,
                                         objective=objective, max_u=max_u, max_v=max_v, vary=vary, runs=runs,
                                         require=require, confidence=confidence, T=T, threads=threads,
                                         option_name=option_name)
    say = _Say(progress, len(starts))
    with _cluster(scheduler, dask_workers) as client:
        reference = _reference_metrics(design, o, store)
        usable = reference if _normalises(o.objective, reference) else None
        runs_of = {kind: _controller(i, kind, start, o, usable, store, client, say) for i, (kind, start) in
                   enumerate(starts.items())}
    for run in runs_of.values():
        run.objective = _objective_value(o.objective, run.cases, usable, design.T)
    record = benchmark_record(design, starts, o)
    record["normalisation"] = ("the design as given" if usable is not None else
                               "each controller's own starting design (the design as given has a run that "
                               "diverges or a metric of the objective that is 0)")
    return Benchmark(design, runs_of, o.cases, winners(runs_of, o.cases), record)


class _cluster:
    """The Dask client of the whole call (None in-process): one cluster for every tuning and robustness run."""

    def __init__(self, scheduler, workers):
        self.scheduler, self.workers, self.context = scheduler, workers, None

    def __enter__(self):
        if self.scheduler is None and self.workers is None:
            return None
        from .scaleout import cluster

        self.context = cluster(self.scheduler, self.workers)
        return self.context.__enter__()

    def __exit__(self, *exc):
        return None if self.context is None else self.context.__exit__(*exc)
