"""Constrained tuning of a design with Optuna (spec §12): :func:`tune`, :class:`Tuning`.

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
* ``alpha`` is a *structural* value (it fixes the filter realisation that is
  compiled into the closed loop): a choice among α/2, α, 2α of the starting
  design, each choice one build per case (compiled once, then cached on disk).
* ``lambda`` (not for the competitor, which has no H∞ term), ``gamma[0]``,
  ``gamma[1]``: ×/÷ 10 of the starting design's, log scale.
* ``theta_g0`` only when the ``space`` mapping gives a range.
* The fuzzy sets' run-time values, only when the ``space`` mapping gives a
  range (log scale), named by their design paths (:func:`fuzzy_space_paths`):
  ``fuzzy.inputs[j].width``, for an interval type-2 design the footprints
  ``fuzzy.inputs[j].fou.lower`` / ``.fou.upper`` (kind ``"width"``) or
  ``fuzzy.inputs[j].fou.spread`` (kind ``"mean"``), the same under
  ``fuzzy.g_inputs``, and ``fuzzy.bmm_weight`` (BMM type reduction, spec
  §3.1).  They are entries of the closed loop's parameter column: every
  candidate runs in the same compiled library.  A candidate whose lower width
  exceeds its upper one is infeasible ("not placeable"), so give the two
  ranges that do not overlap (e.g. lower in [0.3, 0.5], upper in [0.5, 0.8]).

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
feasible candidates of one structure (α) go through one compiled batch call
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
"""
from __future__ import annotations

import contextlib
import json
import math
import re
import time
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .design import Design, DesignError, load_design, parse_design, to_json_number
from .errors import OptionError
from .extras import require
from .objective import METRICS, Objective, parse_objective, parse_pareto
from .trial_runs import Evaluator

__all__ = ["tune", "Tuning", "design_space", "fuzzy_space_paths", "screen", "candidate_design", "evaluate",
           "DEFAULT_OBJECTIVE",
           "SAMPLERS", "STUDY_NAME"]

DEFAULT_OBJECTIVE = "MSE + 0.1*J2"
SAMPLERS = ("tpe", "cmaes", "nsga2")
STUDY_NAME = "fuzzyhinf-tune"
BATCH = 16
_ZETA = (0.3, 3.0)


# ---------------------------------------------------------------------------
# Design space
# ---------------------------------------------------------------------------

def _factor_poles(K) -> tuple:
    """``(pairs, pole)``: the A1 poles of ``K`` as ``[(ω, ζ), ...]`` and the odd real pole magnitude (or None)."""
    roots = np.roots([1.0, *[float(k) for k in K][::-1]])
    pairs = [(float(abs(p)), float(-p.real / abs(p))) for p in roots if p.imag > 0]
    real = sorted(float(-p.real) for p in roots if p.imag == 0)
    pole = real.pop() if len(real) % 2 else None
    pairs += [(math.sqrt(a * b), (a + b) / (2 * math.sqrt(a * b))) for a, b in zip(real[::2], real[1::2])]
    return pairs, pole


def design_space(design: Design, space: Mapping | None = None) -> dict:
    """The search space of :func:`tune` for a starting design (see the module docstring).

    Parameters
    ----------
    design : Design
    space : mapping, optional
        Overrides by parameter name: ``[low, high]`` (log range), a number
        (fixed), a list of numbers under ``"alpha"`` (choices), and
        ``"observer": "spr" | "free"``.  ``"theta_g0": [low, high]`` adds θ_g(0).

    Returns
    -------
    dict
        Parameter name -> ``("log", low, high)`` / ``("choice", values)`` /
        ``("fixed", value)``; key ``"observer"`` -> ``"spr"`` or ``"free"``.

    Raises
    ------
    DesignError
        An unknown name or a bad value, naming ``space.<name>``.
    """
    n, alpha = design.n, float(design.alpha)
    pairs, pole = _factor_poles(design.K)
    out: dict = {}
    for i, (w, z) in enumerate(pairs):
        out[f"K.omega[{i}]"] = ("log", w / 4, w * 4)
        out[f"K.zeta[{i}]"] = ("log", *_ZETA)
    if pole is not None:
        out["K.pole"] = ("log", pole / 4, pole * 4)
    fast = float(design.observer_gain[0]) - (n - 1) * alpha
    fast = fast if fast > 0 else alpha
    out["K0.fast"] = ("log", fast / 4, fast * 4)
    out["alpha"] = ("choice", (alpha / 2, alpha, alpha * 2))
    if design.kind == "ohinf":
        out["lambda"] = ("log", float(design.lam) / 10, float(design.lam) * 10)
    for i, g in enumerate(design.gamma):
        out[f"gamma[{i}]"] = ("log", float(g) / 10, float(g) * 10)
    out["observer"] = "spr"
    for key, value in dict(space or {}).items():
        _override(out, design, key, value)
    if out["observer"] == "free":
        for i in range(n - 1):
            out.setdefault(f"K0.ratio[{i}]", ("log", 0.25, 4.0))
    return out


def fuzzy_space_paths(design: Design) -> tuple:
    """The fuzzy values a design space may include (design paths, see the module docstring)."""
    paths = []
    for key, inputs in (("inputs", design.fuzzy_inputs), ("g_inputs", design.g_inputs)):
        for j, fi in enumerate(inputs or ()):
            paths.append(f"fuzzy.{key}[{j}].width")
            paths += [f"fuzzy.{key}[{j}].fou.{value}" for value in (fi.fou.keys if fi.fou is not None else ())]
    if design.interval_type2 and design.type_reduction == "bmm":
        paths.append("fuzzy.bmm_weight")
    return tuple(paths)


def _fuzzy_value(design: Design, path: str) -> float:
    """The number at one of :func:`fuzzy_space_paths` in a design (η's default included)."""
    if path == "fuzzy.bmm_weight":
        return float(design.bmm_weight)
    key, index, field_ = re.fullmatch(r"fuzzy\.(\w+)\[(\d+)\]\.(.+)", path).groups()
    fi = getattr(design, "fuzzy_inputs" if key == "inputs" else "g_inputs")[int(index)]
    return float(fi.width if field_ == "width" else getattr(fi.fou, field_.split(".")[1]))


def _override(out: dict, design: Design, key: str, value) -> None:
    """Apply one ``space`` entry to the default space ``out`` (checked)."""
    name = f"space.{key}"
    known = (set(out) | {"theta_g0"} | {f"K0.ratio[{i}]" for i in range(design.n - 1)}
             | set(fuzzy_space_paths(design)))
    if key == "observer":
        if value not in ("spr", "free"):
            raise DesignError(name, value, "'spr' (SPR by construction) or 'free' (the exact proof decides)")
        out[key] = value
        return
    if key not in known:
        raise DesignError(name, value, "one of " + ", ".join(sorted(known | {"observer"})))
    if isinstance(value, bool):
        raise DesignError(name, value, "[low, high] with 0 < low <= high, or a number > 0")
    if isinstance(value, (int, float)):
        ok = math.isfinite(value) and value > 0
        if not ok:
            raise DesignError(name, value, "a finite number > 0")
        out[key] = ("fixed", float(value))
        return
    if key == "alpha" and isinstance(value, list) and value and all(_positive(v) for v in value):
        out[key] = ("choice", tuple(float(v) for v in value))
        return
    if not (isinstance(value, list) and len(value) == 2 and all(_positive(v) for v in value)
            and value[0] <= value[1]):
        raise DesignError(name, value, "[low, high] with 0 < low <= high (log range), or a number > 0 (fixed)"
                          + (", or a list of choices" if key == "alpha" else ""))
    out[key] = ("log", float(value[0]), float(value[1]))


def _positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def suggest(trial, space: dict) -> dict:
    """The parameters of one Optuna trial (``trial.suggest_*`` in the space's order)."""
    params = {}
    for name, spec in space.items():
        if name == "observer":
            continue
        if spec[0] == "log":
            params[name] = trial.suggest_float(name, spec[1], spec[2], log=True) if spec[1] < spec[2] else spec[1]
        elif spec[0] == "choice":
            params[name] = trial.suggest_categorical(name, list(spec[1]))
        else:
            params[name] = spec[1]
    return params


def _pair_poles(w: float, z: float) -> list:
    """Roots of ``s² + 2ζω s + ω²``."""
    if z < 1:
        d = w * math.sqrt(1 - z * z)
        return [complex(-z * w, d), complex(-z * w, -d)]
    d = w * math.sqrt(z * z - 1)
    return [-z * w - d, -z * w + d]


def candidate_design(start: Design, params: Mapping, space: dict) -> Design:
    """The design of one point of the space (K0 written in the realisable convention).

    Raises
    ------
    ValueError
        Poles whose gains do not fit in double precision
        (:class:`fuzzyhinf.placement.PlacementError`), or a design the
        validation refuses (:class:`DesignError`).
    """
    from .placement import feedback_gain, observer_gain, spr_observer_poles

    n = start.n
    poles = []
    for i in range(n // 2):
        poles += _pair_poles(params[f"K.omega[{i}]"], params[f"K.zeta[{i}]"])
    if n % 2:
        poles.append(-params["K.pole"])
    alpha = float(params["alpha"])
    if space.get("observer") == "free":
        observer = [-alpha * params[f"K0.ratio[{i}]"] for i in range(n - 1)] + [-params["K0.fast"]]
    else:
        observer = spr_observer_poles(alpha, n, params["K0.fast"])
    ctl = {"K": [to_json_number(k) for k in feedback_gain(poles)],
           "K0": [to_json_number(k) for k in observer_gain(observer)],
           "observer_convention": "realizable", "alpha": alpha}
    if "lambda" in params:
        ctl["lambda"] = params["lambda"]
    gammas = [params.get(f"gamma[{i}]", float(g)) for i, g in enumerate(start.gamma)]
    ctl["gamma"] = gammas
    changes: dict = {"controller": ctl}
    if "theta_g0" in params:
        changes["adaptation"] = {"theta_g0": params["theta_g0"]}
    from .sampling import set_path
    for name in params:
        if name.startswith("fuzzy."):  # the sets' widths, footprints and η: entries of q (spec §13)
            set_path(changes, start.document, name, params[name])
    return start.with_changes(changes)


# ---------------------------------------------------------------------------
# Hard constraints that need no run
# ---------------------------------------------------------------------------

def screen(design: Design) -> str | None:
    """The first hard constraint of spec §12 a design violates before any run, or None.

    :func:`fuzzyhinf.checks.verdict` — the one definition of spec §7's verdict
    (A1 Hurwitz, A2 Hurwitz, H(s)L(s) SPR by the exact proof, the linearised
    error loop of the design's observer form stable; for the competitor the
    loop without u_h and u_s) — and its first failure's message.
    """
    from .checks import verdict
    failures = verdict(design).failures()
    return failures[0] if failures else None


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
        Case -> §9 metrics of the starting and the best design (``Ts = T`` when not settled).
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
             "normalisation": "sum over cases of sum over terms w*metric/metric of the starting design "
                              "(same case, same seed); Ts of an unsettled run counts as T",
             "versions": _versions()}
    if settings.get("pareto"):
        block["pareto"] = settings["pareto"]
    return block


# ---------------------------------------------------------------------------
# Study, sampler, batches
# ---------------------------------------------------------------------------

def _sampler(name: str, seed: int, batch: int):
    from .progress import import_optuna
    optuna = import_optuna()

    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=10, multivariate=True)
    if name == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False,
                                            independent_sampler=optuna.samplers.RandomSampler(seed=seed))
    return optuna.samplers.NSGAIISampler(seed=seed, population_size=2 * batch)


#: Tables every Optuna RDB storage holds (optuna.storages.RDBStorage); a SQLite file without them is no study.
OPTUNA_TABLES = frozenset({"studies", "trials", "version_info"})


def check_study_file(path) -> None:
    """Refuse a ``--study`` file that is not an Optuna study, before any work and without touching it.

    Accepted: a path that does not exist yet, an empty file (both become a
    new study) and a SQLite database holding Optuna's tables
    (:data:`OPTUNA_TABLES`; a study of another tuning is refused later,
    naming the setting that differs).  Anything else — a text file, a
    SQLite database of something else, a folder — is a DesignError naming
    ``--study``; the file is opened read-only (SQLite's ``immutable`` mode),
    so its bytes stay as they were.
    """
    import sqlite3
    from pathlib import Path

    p = Path(path)
    if not p.exists() and not p.is_symlink():
        return
    expected = "an Optuna study file (SQLite) or a new path"
    if not p.is_file():
        raise DesignError("--study", str(path), f"{expected}; it is not a regular file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise DesignError("--study", str(path), f"{expected}; it cannot be read ({exc.strerror})") from None
    if not head:
        return
    if head != b"SQLite format 3\x00":
        raise DesignError("--study", str(path), f"{expected}; it is not a SQLite database (left untouched)")
    try:
        with contextlib.closing(sqlite3.connect(p.resolve().as_uri() + "?mode=ro&immutable=1", uri=True)) as db:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error as exc:
        raise DesignError("--study", str(path), f"{expected}; SQLite cannot read it ({exc})") from None
    if not OPTUNA_TABLES <= tables:
        shown = ", ".join(sorted(tables)[:6]) + (", …" if len(tables) > 6 else "") if tables else "none"
        raise DesignError("--study", str(path), f"{expected}; it is a SQLite database without Optuna's tables "
                          f"(tables: {shown}), left untouched")


def _open_study(path, directions: list, settings: dict):
    """The Optuna study (SQLite file ``path`` or in memory), its settings checked; RUNNING trials marked FAIL."""
    from .progress import import_optuna
    optuna = import_optuna()
    TrialState = require("optuna.trial", "TrialState")

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = None if path is None else f"sqlite:///{path}"
    try:
        study = optuna.create_study(storage=storage, study_name=STUDY_NAME, directions=directions,
                                    load_if_exists=True)
    except Exception as exc:  # a file that is not an Optuna SQLite database
        reason = str(getattr(exc, "orig", None) or exc).splitlines()[0]
        raise OptionError("--study", str(path), f"an Optuna SQLite study file or a new path ({reason})") from None
    saved = study.user_attrs.get("fuzzyhinf.settings")
    if saved is None:
        study.set_user_attr("fuzzyhinf.settings", settings)
    elif saved != settings:
        diff = next(k for k in settings if saved.get(k) != settings[k])
        raise OptionError("--study", str(path), f"a study of the same tuning: it holds {diff} = "
                          f"{json.dumps(saved.get(diff))}, this command asks {json.dumps(settings[diff])}")
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):  # left by a killed process
        optuna.trial.Trial(study, t._trial_id).set_user_attr("fuzzyhinf", {"interrupted": True})
        study.tell(t.number, state=TrialState.FAIL)
    return study


def _told(study) -> tuple:
    """``(trials done, next batch index)``: trials told by a batch (not interrupted ones)."""
    done = [t.user_attrs["fuzzyhinf"]["batch"] for t in study.get_trials(deepcopy=False)
            if "batch" in t.user_attrs.get("fuzzyhinf", {})]
    return len(done), (max(done) + 1 if done else 0)


@dataclass
class _Run:
    """What one :func:`tune` call shares between batches."""

    start: Design
    space: dict
    objectives: tuple
    cases: tuple
    start_metrics: dict
    evaluator: Evaluator
    settings: dict
    seed: int
    batch: int
    time: dict = field(default_factory=lambda: {"sampler": 0.0, "checks": 0.0})

    def normalised(self, objective: Objective, metrics: Mapping, cases=None) -> float:
        from .objective import normalised_value
        return normalised_value(objective, metrics, self.start_metrics, cases)


def _candidates(run: _Run, trials: list) -> tuple:
    """``(designs, reasons)`` of asked trials: a design or the hard constraint it violates before any run."""
    params = []
    start = time.perf_counter()
    for trial in trials:
        params.append(suggest(trial, run.space))
    run.time["sampler"] += time.perf_counter() - start
    start = time.perf_counter()
    designs, reasons = [], []
    for p in params:
        try:
            d = candidate_design(run.start, p, run.space)
        except ValueError as exc:  # PlacementError, DesignError
            designs.append(None)
            reasons.append(f"not placeable: {exc}")
            continue
        reason = screen(d)
        designs.append(None if reason else d)
        reasons.append(reason)
    run.time["checks"] += time.perf_counter() - start
    return designs, reasons


def _run_cases(run: _Run, designs: list, bound: float) -> tuple:
    """Run the feasible designs case by case: ``(metrics, outcome)`` per design.

    ``outcome`` is ``("complete",)``, ``("infeasible", reason)`` or
    ``("pruned", step, partial)`` (single objective: the partial sum reached
    ``bound`` before the last case).
    """
    metrics = [{} for _ in designs]
    outcome: list = [("complete",) if d is not None else None for d in designs]
    partial = [0.0] * len(designs)
    last = len(run.cases) - 1
    for k, case in enumerate(run.cases):
        active = [i for i, o in enumerate(outcome) if o == ("complete",)]
        if not active:
            break
        results = run.evaluator.run_case([designs[i] for i in active], case)
        for i, values in zip(active, results):
            if "infeasible" in values:
                outcome[i] = ("infeasible", values["infeasible"])
                continue
            metrics[i][case] = {m: values[m] for m in (*METRICS, "settled")}
            if len(run.objectives) == 1:
                partial[i] += run.normalised(run.objectives[0], {case: metrics[i][case]}, [case])
                if k < last and partial[i] >= bound:
                    outcome[i] = ("pruned", k, partial[i])
    return metrics, outcome


def _batch(study, run: _Run, index: int, size: int, best: float) -> None:
    """Ask ``size`` trials, evaluate them and tell them, in trial order."""
    TrialState = require("optuna.trial", "TrialState")

    start = time.perf_counter()
    study.sampler = _sampler(run.settings["sampler"], (run.seed * 1000003 + index) % 2**32, run.batch)
    trials = [study.ask() for _ in range(size)]
    run.time["sampler"] += time.perf_counter() - start
    designs, reasons = _candidates(run, trials)
    metrics, outcome = _run_cases(run, designs, best)
    start = time.perf_counter()
    for trial, reason, m, o in zip(trials, reasons, metrics, outcome):
        if o is None or o[0] == "infeasible":
            trial.set_user_attr("fuzzyhinf", {"batch": index, "infeasible": reason if o is None else o[1]})
            study.tell(trial, state=TrialState.FAIL)
        elif o[0] == "pruned":
            trial.report(o[2], step=o[1])
            trial.set_user_attr("fuzzyhinf", {"batch": index, "pruned_after": run.cases[o[1]]})
            study.tell(trial, state=TrialState.PRUNED)
        else:
            trial.set_user_attr("fuzzyhinf", {"batch": index, "metrics": m})
            study.tell(trial, [run.normalised(obj, m) for obj in run.objectives])
    run.time["sampler"] += time.perf_counter() - start


def _feasible(study) -> list:
    TrialState = require("optuna.trial", "TrialState")
    return [t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
            if "metrics" in t.user_attrs.get("fuzzyhinf", {})]


def _best(study, pareto: bool):
    """``(best trial or None, front)``: lowest value (ties: lowest number) or, for two objectives, the
    front point with the lowest sum of values."""
    trials = _feasible(study)
    if not trials:
        return None, []
    if not pareto:
        return min(trials, key=lambda t: (t.values[0], t.number)), []
    front = [t for t in trials if not any(_dominates(o.values, t.values) for o in trials)]
    front.sort(key=lambda t: (t.values[0], t.number))
    return min(front, key=lambda t: (sum(t.values), t.number)), front


def _dominates(a, b) -> bool:
    return all(x <= y for x, y in zip(a, b)) and any(x < y for x, y in zip(a, b))


def _trial_design(run: _Run, trial) -> Design:
    params = {k: v for k, v in trial.params.items()}
    for name, spec in run.space.items():  # fixed values (and log ranges of one point) are not suggested
        if name != "observer" and name not in params and spec[0] in ("fixed", "log"):
            params[name] = spec[1]
    return candidate_design(run.start, params, run.space)


def _tuned_design(run: _Run, trial, start_value, trials: int) -> Design:
    """The trial's design with its ``tuning`` block, after the full checks of §7 (exact SPR proof)."""
    from .checks import check_design

    d = _trial_design(run, trial)
    check = check_design(d, kyp=False)
    proven = check.spr and check.A1_hurwitz and check.A2_hurwitz and screen(d) is None
    if not proven:  # cannot happen after screen(); refuse to write rather than return an unproven design
        raise RuntimeError(f"trial {trial.number} passed the search checks but not check_design: "
                           + "; ".join(check.failures()))
    value = trial.values[0] if len(trial.values) == 1 else list(trial.values)
    block = tuning_block(run.settings, value, start_value, trial.number, trials)
    name = f"{run.start.name}_tuned"
    text = (f"{run.start.name} tuned by fuzzyhinf tune ({run.settings['sampler']}, {trials} trials, seed "
            f"{run.settings['seed']}) over cases {' '.join(run.cases)} for {run.settings['objective']}; "
            "K0 in the realisable convention.")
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
    def integer(value, name, low):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise DesignError(name, value, f"an integer >= {low}")
        return int(value)

    trials, seed = integer(trials, "trials", 1), integer(seed, "seed", 0)
    workers, batch = integer(workers, "workers", 1), integer(batch, "batch", 1)
    sampler = sampler or ("nsga2" if pareto else "tpe")
    if sampler not in SAMPLERS:
        raise DesignError("sampler", sampler, "one of " + ", ".join(SAMPLERS))
    if pareto and sampler == "cmaes":
        raise DesignError("sampler", sampler, "'tpe' or 'nsga2' for two objectives (CMA-ES has one)")
    out = {}
    for key, value in dict(bounds or {}).items():
        if key not in ("max_u", "max_v"):
            raise DesignError(f"bounds.{key}", value, "max_u or max_v")
        if value is None:
            continue
        if not _positive(value):
            raise OptionError(f"--{key.replace('_', '-')}", value, "a finite number > 0")
        out[key] = float(value)
    return trials, seed, workers, sampler, out, batch


def _start_metrics(evaluator: Evaluator, design: Design, objectives) -> dict:
    """The starting design's metrics (it need not meet the bounds); refused when a run diverges or a used
    metric is 0."""
    metrics = evaluate_with(evaluator, design, bounds=False)
    for case, values in metrics.items():
        for obj in objectives:
            for _, m in obj.terms:
                if not values[m] > 0:
                    raise DesignError("objective", obj.text, f"metrics the starting design does not make 0 "
                                      f"({m} = {values[m]:g} in case {case} cannot normalise)")
    return metrics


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
         dask_workers: int | None = None) -> Tuning:
    """Tune a design under the hard constraints of spec §12 with Optuna.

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

    Returns
    -------
    Tuning

    Raises
    ------
    DesignError
        Bad options (naming the option), a starting design that diverges, a
        study file of another tuning.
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
    space = design_space(design, space)
    with _evaluator(cases, seed, workers, bounds, scheduler, dask_workers) as evaluator:
        bar = _progress_bar(progress)
        evaluator.prebuild(design, bar.compiling if bar else None)
        start_metrics = _start_metrics(evaluator, design, objectives)
        settings = _settings(design, objectives, pareto, cases, sampler, seed, space, bounds, batch)
        run = _Run(design, space, objectives, cases, start_metrics, evaluator, settings, seed, batch)
        start_values = [run.normalised(o, start_metrics) for o in objectives]
        start_value = start_values[0] if len(objectives) == 1 else start_values
        st = _open_study(study, ["minimize"] * len(objectives), settings)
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


def start_point(design: Design, space: dict) -> dict:
    """The point of the space nearest the starting design, the first trial of a new study.

    Its A1 poles, ``K0.fast = K0[0] − (n−1)α`` (the sum of the observer poles
    with n − 1 of them at −α), α, λ, γ, each clipped into its range (the
    starting K0 itself is in the space only when its poles are of that form).
    """
    pairs, pole = _factor_poles(design.K)
    fast = float(design.observer_gain[0]) - (design.n - 1) * float(design.alpha)
    values = {f"K.omega[{i}]": w for i, (w, _) in enumerate(pairs)}
    values.update({f"K.zeta[{i}]": z for i, (_, z) in enumerate(pairs)})
    values.update({"K.pole": pole, "K0.fast": fast if fast > 0 else float(design.alpha),
                   "alpha": float(design.alpha), "lambda": float(design.lam), "theta_g0": None})
    values.update({f"gamma[{i}]": float(g) for i, g in enumerate(design.gamma)})
    values.update({f"K0.ratio[{i}]": 1.0 for i in range(design.n - 1)})
    values.update({path: _fuzzy_value(design, path) for path in fuzzy_space_paths(design) if path in space})
    out = {}
    for name, spec in space.items():
        v = values.get(name)
        if name == "observer" or v is None or spec[0] == "fixed" or (spec[0] == "log" and spec[1] == spec[2]):
            continue
        if spec[0] == "log":
            out[name] = min(max(v, spec[1]), spec[2])
        elif v in spec[1]:
            out[name] = v
    return out


def _loop(study, run: _Run, trials: int, start_value, out, progress) -> None:
    """Batches until the study holds ``trials`` trials; the best design so far written after each one."""
    TrialState = require("optuna.trial", "TrialState")

    pareto = len(run.objectives) > 1
    done, index = _told(study)
    if done == 0 and not study.get_trials(deepcopy=False, states=(TrialState.WAITING,)):
        study.enqueue_trial(start_point(run.start, run.space))  # again after an interrupted first batch
    best_trial, _ = _best(study, pareto)
    written = None
    clock, first = time.perf_counter(), done
    if isinstance(progress, _TuneProgress):  # the bar from the start (a caller's callable: after each batch)
        progress(done, trials, None if best_trial is None or pareto else best_trial.values[0])
    while done < trials:
        size = min(run.batch, trials - done)
        bound = math.inf if pareto or best_trial is None else best_trial.values[0]
        _batch(study, run, index, size, bound)
        done, index = done + size, index + 1
        best_trial, _ = _best(study, pareto)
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


def _result(study, run: _Run, trials: int, start_value, out, clock: float) -> Tuning:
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
    held = _told(study)[0]
    best_trial, front = _best(study, pareto)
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
