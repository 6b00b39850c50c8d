"""The Optuna study of :func:`fuzzyhinf.tune`: its file, its sampler and its batches of trials.

:func:`check_study_file` refuses a ``--study`` file that is not a study,
:func:`open_study` opens one (its settings checked), :func:`run_batch` asks
a batch of trials, screens them (:func:`screen`), runs them case by case
and tells them, and :func:`best_and_front` reads the best trial back.
"""
from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

from .design import Design
from .errors import OptionError
from .extras import require
from .objective import METRICS, Objective
from .trial_runs import Evaluator
from .tuning_space import candidate_design, suggest

__all__ = ["screen", "check_study_file", "open_study", "trials_told", "TuneRun", "run_batch", "best_and_front",
           "STUDY_NAME", "OPTUNA_TABLES"]

STUDY_NAME = "fuzzyhinf-tune"


def screen(design: Design) -> str | None:
    """The first hard constraint of docs/equations.md §12 a design violates before any run, or None.

    :func:`fuzzyhinf.checks.verdict` — the one definition of docs/equations.md §7's verdict
    (A1 Hurwitz, A2 Hurwitz, H(s)L(s) SPR by the exact proof, the linearised
    error loop of the design's observer form stable; for the competitor the
    loop without u_h and u_s) — and its first failure's message; for a
    baseline (docs/equations.md §15.4) its own checks
    (:func:`fuzzyhinf.baseline_verification.baseline_checks`: A2 Hurwitz and the
    sliding polynomial Hurwitz for smc, A1 Hurwitz for fl, none for pid).
    """
    if design.is_baseline:
        from .baseline_verification import baseline_checks
        failures = baseline_checks(design).failures()
        return failures[0] if failures else None
    from .checks import verdict
    failures = verdict(design).failures()
    return failures[0] if failures else None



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
    SQLite database of something else, a folder — is an OptionError naming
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
        raise OptionError("--study", str(path), f"{expected}; it is not a regular file")
    try:
        with open(p, "rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise OptionError("--study", str(path), f"{expected}; it cannot be read ({exc.strerror})") from None
    if not head:
        return
    if head != b"SQLite format 3\x00":
        raise OptionError("--study", str(path), f"{expected}; it is not a SQLite database (left untouched)")
    try:
        with contextlib.closing(sqlite3.connect(p.resolve().as_uri() + "?mode=ro&immutable=1", uri=True)) as db:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error as exc:
        raise OptionError("--study", str(path), f"{expected}; SQLite cannot read it ({exc})") from None
    if not OPTUNA_TABLES <= tables:
        shown = ", ".join(sorted(tables)[:6]) + (", …" if len(tables) > 6 else "") if tables else "none"
        raise OptionError("--study", str(path), f"{expected}; it is a SQLite database without Optuna's tables "
                          f"(tables: {shown}), left untouched")


def open_study(path, directions: list, settings: dict):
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


def trials_told(study) -> tuple:
    """``(trials done, next batch index)``: trials told by a batch (not interrupted ones)."""
    done = [t.user_attrs["fuzzyhinf"]["batch"] for t in study.get_trials(deepcopy=False)
            if "batch" in t.user_attrs.get("fuzzyhinf", {})]
    return len(done), (max(done) + 1 if done else 0)


@dataclass
class TuneRun:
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
    reference: dict | None = None
    """The metrics every term is normalised by (``tune(reference=...)``); None: the starting design's."""

    def normalised(self, objective: Objective, metrics: Mapping, cases=None) -> float:
        from .objective import normalised_value
        return normalised_value(objective, metrics, self.reference or self.start_metrics, cases)


def _candidates(run: TuneRun, trials: list) -> tuple:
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


def _run_cases(run: TuneRun, designs: list, bound: float) -> tuple:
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


def run_batch(study, run: TuneRun, index: int, size: int, best: float) -> None:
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


def best_and_front(study, pareto: bool):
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
