"""Ensembles of runs of one design structure (docs/equations.md §13): :func:`ensemble`.

An ensemble is a runs table — one row per run, one column per dotted design
path (``"controller.lambda"``, ``"plant.params.m"``, ``"simulation.x0"``,
``"simulation.reference.value"``, ``"cases.sine_disturbance.amplitude"``,
see :mod:`fuzzyhinf.sampling`) and optionally ``"seed"`` — run under one
case.  Run ``i`` of the table (0-based) uses its ``"seed"`` when the table
has that column, else ``seed + i``.  Every row is what
``fuzzyhinf.simulate(apply_run(design, row)[0], case, seed=row seed)``
computes, to the last bit, but the rows go through the compiled driver in
batches (:meth:`~fuzzyhinf.engine.RK4Integrator.run_batch`), ``chunk_size``
rows per call, on one build of the closed loop.

Only run-time values may vary (:data:`fuzzyhinf.closedloop.VALUE_FIELDS`):
a row whose design has another structure (number of sets, observer form,
sampling period ...) is refused, naming the key.  The horizon ``simulation.T``,
the step ``simulation.dt`` and the ``divergence_bound`` are the same for every run.

How a row becomes its inputs
----------------------------
The nominal parameter column ``q`` and initial state are computed once.  A
column that is one entry of them — λ, γ, M_f, M_g, ε, the plant parameters,
the reference's value/amplitude/offset, the disturbance amplitudes of cases
B and C, x(0), x̂(0), ū(0) — and the sampling values ``cases.noise.snr_db``
and ``cases.data_loss.arrival_probability`` are written into the rows
directly, after a per-column check (finite; λ, γ, M_f, M_g, ε > 0; the
projection sets' rules for θ(0), ε and M_g; the plant's own checks by
:func:`fuzzyhinf.plants.plant_values`; a probability in [0, 1]).  Any other
run-time column (K, K0 and Q0, which enter ``P0 K0`` through a Lyapunov
solve and the paper-convention conversion; θ_f(0), θ_g(0); the gains under
case G, which scales them) takes the full way per row:
:func:`~fuzzyhinf.sampling.apply_run`, then
:meth:`~fuzzyhinf.closedloop.ClosedLoop.parameter_values` (about 2 ms a row).

Noise and arrivals are drawn per row from ``numpy.random.default_rng(seed)``
through :meth:`~fuzzyhinf.scenarios.Scenario.sample`, as :func:`simulate`
does; a case without noise and data loss draws once for all rows.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .arguments import integer_argument
from .design import Design, DesignError, load_design, parse_design
from .environment import env_int
from .errors import OptionError
from .extras import require
from .kinds import kind_facts
from .memo import LRU
from .metrics import GRID_METRICS, GRID_SIGNALS
from .sampling import apply_run, resolve_path, split_path

__all__ = ["ensemble", "run_chunk", "Ensemble", "METRICS", "METRIC_SIGNALS", "max_ensemble_memory",
           "ensemble_memory", "check_ensemble_size"]

#: The §9 metrics of every run and the largest |u| and |u^(m)| on the grid (the limits of docs/equations.md §12),
#: columns of :attr:`Ensemble.table`.
METRICS = ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts", "max_abs_u", "max_abs_v")
#: Where each of :data:`METRICS` is in the batch's metrics (:data:`fuzzyhinf.metrics.GRID_METRICS`).
_GRID_NAME = {"max_abs_u": "max_u", "max_abs_v": "max_v"}
#: Signals the metrics are computed from (in the batch, returned only when requested).
METRIC_SIGNALS = GRID_SIGNALS
#: Quantiles of :meth:`Ensemble.summary`, percent.
QUANTILES = (5, 25, 50, 75, 95)
_POSITIVE = ("lambda", "gamma[0]", "gamma[1]", "M_f", "M_g", "epsilon")

#: Default memory limit of an ensemble, bytes (``$FUZZYHINF_MAX_ENSEMBLE_MEMORY`` overrides it): 4 GiB.
MAX_ENSEMBLE_MEMORY_DEFAULT = 4 * 2 ** 30
#: Bytes per value of an input column (drawn, held in the runs table, hashed by ``montecarlo``'s plan).
INPUT_BYTES = 160
#: Bytes per run and case of the results table (its row, read back from the parts and concatenated).
ROW_BYTES = 400


def max_ensemble_memory() -> int:
    """The memory limit of an ensemble, bytes: ``$FUZZYHINF_MAX_ENSEMBLE_MEMORY`` or 4 GiB.

    The ensemble counterpart of :func:`fuzzyhinf.builds.max_run_memory`
    (the limit of one run's trajectory).

    Raises
    ------
    OptionError
        ``$FUZZYHINF_MAX_ENSEMBLE_MEMORY`` is set to anything but an integer >= 1
        (:func:`fuzzyhinf.environment.env_int`).
    """
    return env_int("FUZZYHINF_MAX_ENSEMBLE_MEMORY", MAX_ENSEMBLE_MEMORY_DEFAULT, "a positive number of bytes")


def ensemble_memory(runs: int, inputs: int, *, cases: int = 1, signal_bytes: int = 0) -> int:
    """Bytes an ensemble holds at its peak, estimated before anything is allocated.

    ``runs · (INPUT_BYTES · (inputs + 1) + cases · (ROW_BYTES + 2 · signal_bytes))``: the runs
    table (``inputs`` columns and the seed), and per run and case its row of results and the
    ``signal_bytes`` of the signals it keeps (counted twice: the chunks' blocks and their
    concatenation).  The constants are measured on the trolley (``montecarlo``'s table, plan hash
    and parts) and round up.
    """
    return int(runs) * (INPUT_BYTES * (int(inputs) + 1) + int(cases) * (ROW_BYTES + 2 * int(signal_bytes)))


def check_ensemble_size(runs: int, inputs: int, *, cases: int = 1, signal_bytes: int = 0,
                        option: str = "runs") -> None:
    """Refuse, before any allocation, an ensemble that :func:`ensemble_memory` puts above
    :func:`max_ensemble_memory` (OptionError naming ``option``, the memory needed and the limit)."""
    need, limit = ensemble_memory(runs, inputs, cases=cases, signal_bytes=signal_bytes), max_ensemble_memory()
    if need > limit:
        per_run = max(1, need // max(1, int(runs)))
        raise OptionError(option, runs, f"at most {limit // per_run:,} runs: {int(runs):,} runs would need "
                          f"{need / 2**30:.3g} GiB, above the ensemble memory limit of {limit / 2**30:.3g} GiB "
                          f"(raise FUZZYHINF_MAX_ENSEMBLE_MEMORY, in bytes, to allow it, or split the ensemble)")
_STATE_PATHS = {"simulation.x0": "x", "simulation.xhat0": "xhat", "simulation.u0": "ubar"}
_SAMPLING_PATHS = {"cases.noise.snr_db": "noise", "cases.data_loss.arrival_probability": "data_loss"}


@dataclass
class Ensemble:
    """The runs of an ensemble.

    Attributes
    ----------
    design : Design
        The nominal design.
    case : str
        Case label (``"A"``, ``"D+F"``).
    t : ndarray, shape (N+1,)
        Time grid, s.
    table : pandas.DataFrame
        One row per run: ``run`` (row index of the runs table), the input
        columns, ``seed``, the metrics :data:`METRICS` (NaN for a diverged
        run; ``Ts`` NaN when not settled), ``settled``, ``diverged``,
        ``t_diverged`` (s, NaN), ``diverged_state`` (e.g. ``"x[0]"``, None),
        ``wall_time`` (s, the run's share of its batch call).
    signals : tuple of str
        The signals kept (:meth:`signal`).
    inputs : tuple of str
        The input columns (dotted paths, ``"seed"``).
    """

    design: Design
    case: str
    t: np.ndarray
    table: Any
    signals: tuple
    inputs: tuple
    _arrays: dict = field(default_factory=dict, repr=False)

    def signal(self, name: str) -> np.ndarray:
        """A kept signal, shape (runs, N+1), one row per run (NaN after a divergence).

        Parameters
        ----------
        name : str
            One of the signals passed to :func:`ensemble` as ``signals=``
            (``"y"``, ``"yd"``, ``"u"``, ``"v"``, ...).

        Returns
        -------
        numpy.ndarray
            Shape (runs, N+1), on the grid :attr:`t`.

        Raises
        ------
        KeyError
            When the signal was not kept.
        """
        if name not in self._arrays:
            raise KeyError(f"signal {name!r} was not kept; the ensemble has {', '.join(self.signals) or 'none'} "
                           "(pass signals=(...) to fuzzyhinf.ensemble)")
        return self._arrays[name]

    def summary(self) -> dict:
        """Robustness statistics of :ref:`§13 <eq-s13>`, JSON-ready.

        ``runs``, ``diverged``, ``settled``, ``success_rate`` (fraction of
        runs neither diverged nor unsettled), ``quantiles`` (metric ->
        {"5": .., "25": .., "50": .., "75": .., "95": ..} over the runs with
        a finite value, None when none has), ``worst`` (metric -> the run
        with the largest finite value: ``run``, ``value``, ``inputs``) and
        ``diverged_runs`` (the first 20 run indices that diverged); ``controller``,
        ``knows`` and ``realisable``: the design's kind and its facts
        (:mod:`fuzzyhinf.kinds`; MSÊ and MSẼ are None without an observer).
        """
        tab = self.table
        diverged = tab["diverged"].to_numpy(bool)
        settled = tab["settled"].to_numpy(bool)
        facts = kind_facts(self.design.kind)
        out = {"design": self.design.name, "controller": facts.kind, "knows": facts.knows,
               "realisable": facts.realisable, "case": self.case, "runs": int(len(tab)),
               "diverged": int(diverged.sum()), "settled": int(settled.sum()),
               "success_rate": float(np.mean(~diverged & settled)) if len(tab) else math.nan,
               "quantiles": {}, "worst": {}, "diverged_runs": [int(r) for r in tab["run"][diverged][:20]]}
        for name in METRICS:
            values = tab[name].to_numpy(float)
            finite = np.isfinite(values)
            if not finite.any():
                out["quantiles"][name] = out["worst"][name] = None
                continue
            qs = np.quantile(values[finite], [q / 100 for q in QUANTILES])
            out["quantiles"][name] = {str(q): float(v) for q, v in zip(QUANTILES, qs)}
            i = int(np.flatnonzero(finite)[np.argmax(values[finite])])
            out["worst"][name] = {"run": int(tab["run"].iloc[i]), "value": float(values[i]),
                                  "inputs": {k: _json_ready(tab[k].iloc[i]) for k in self.inputs}}
        return out


def _json_ready(value):
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        value = value.item()
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# ---------------------------------------------------------------------------
# The closed loop of an ensemble, once per (design, case)
# ---------------------------------------------------------------------------

@dataclass
class _Context:
    """What every row of an ensemble shares: the build, the nominal ``q`` and initial state."""

    design: Design
    case: Any
    scenario: Any
    run_design: Design
    cl: Any
    integ: Any
    q0: np.ndarray
    s0: np.ndarray
    t: np.ndarray
    structure: str
    index: dict  # parameter name -> entry of q


#: Built contexts of design documents, per process (a Dask worker parses and builds a design once).
_CONTEXTS = LRU(8)


def _context(design: Design, case) -> _Context:
    """Build (or take from the in-process memo of :func:`fuzzyhinf.builds.build`) a case's closed loop."""
    from .builds import build, check_run_size
    from .closedloop import structure_key
    from .scenarios import build_scenario

    scenario = build_scenario(design, case)
    run_design = scenario.apply_to_design(design)
    check_run_size(run_design)
    cl, integ = build(run_design, scenario, lanes=True)  # batches: SIMD lanes
    q0 = cl.parameter_values(run_design, scenario)
    t = run_design.dt * np.arange(run_design.steps + 1)
    return _Context(design, case, scenario, run_design, cl, integ, q0, cl.initial_state(run_design), t,
                    structure_key(run_design), {name: i for i, name in enumerate(cl.parameter_names)})


def _context_of_document(document: Mapping, case) -> _Context:
    """:func:`_context` of a design document, memoised in the process (a worker parses a design once)."""
    key = json.dumps([document, case], sort_keys=True, default=str)
    return _CONTEXTS.get(key, lambda: _context(parse_design(document), case))


# ---------------------------------------------------------------------------
# Columns of a runs table: where each one goes
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Column:
    """One column of a runs table and where its values go.

    ``kind``: ``"seed"``; ``"noop"`` (a name, or a case section the case does
    not use: checked finite, no effect); ``"q"`` (``target``: entries of the
    parameter column); ``"state"`` (``target``: entries of the initial
    state); ``"sampling"`` (``target``: ``("noise",)`` or ``("data_loss",)``);
    ``"full"`` (through :func:`~fuzzyhinf.sampling.apply_run` per row);
    ``"structure"`` (not a run-time value: refused unless equal to the design's).
    """

    path: str
    kind: str
    target: tuple = ()


def _is_value_path(design: Design, base: str) -> bool:
    """Whether a dotted path is a run-time value (:func:`fuzzyhinf.closedloop.is_value_path`)."""
    from .closedloop import is_value_path
    return is_value_path(design, base)


def _q_names(ctx: _Context, base: str) -> tuple:
    """The entries of ``q`` a (non-indexed) path sets (:func:`~fuzzyhinf.closedloop.parameter_entries`)."""
    from .closedloop import parameter_entries
    return parameter_entries(base, ctx.index)


def _classify(ctx: _Context, path: str) -> _Column:
    """Where the values of column ``path`` go (see :class:`_Column`)."""
    if path == "seed":
        return _Column(path, "seed")
    base, index = split_path(path)
    if not _is_value_path(ctx.design, base):
        return _Column(path, "structure")
    if "." not in base:
        return _Column(path, "noop")
    if base.startswith("controller.") and ctx.scenario.sensitivity is not None:
        return _Column(path, "full")  # case G scales the gains as written
    if base == "simulation.u0" and "w" in ctx.cl.slices:
        return _Column(path, "full")  # case I: the play state starts at u(0) too (initial_state)
    if any(base == p or base.startswith((p + ".", p + "[")) for p in ctx.cl.structure.kind.initial_state_paths):
        return _Column(path, "full")  # the controller's initial state reads it too (pid: x_D(0) = y_d(0) − y(0))
    names = _q_names(ctx, base)
    if base in _STATE_PATHS:
        block = ctx.cl.slices[_STATE_PATHS[base]]
        names = tuple(range(block.start, block.stop))
    if names and (index is None or index < len(names)):
        kind = "state" if base in _STATE_PATHS else "q"
        return _Column(path, kind, names if index is None else (names[index],))
    if base in _SAMPLING_PATHS and index is None:
        return _Column(path, "sampling", (_SAMPLING_PATHS[base],))
    keys = base.split(".")
    if keys[0] == "cases" and len(keys) == 3 and keys[1] not in _used_sections(ctx):
        return _Column(path, "noop")
    return _Column(path, "full")


def _used_sections(ctx: _Context) -> set:
    from .scenarios import CASE_LETTERS
    return {CASE_LETTERS[letter][0] for letter in ctx.scenario.letters}


def _numbers(rows: Sequence[Mapping], row_ids: Sequence[int], path: str, width: int | None) -> np.ndarray:
    """The values of column ``path``, shape (R,) or (R, width), checked numeric and finite."""
    raw = [row[path] for row in rows]
    shape = (len(rows),) if width is None else (len(rows), width)
    try:
        values = np.asarray(raw, float)
    except (TypeError, ValueError):
        values = None
    if values is None or values.shape != shape:
        expected = "a number" if width is None else f"a vector of {width} numbers"
        for i, v in enumerate(raw):
            if np.shape(v) != shape[1:] or isinstance(v, (bool, str)):
                raise DesignError(path, v, f"{expected} (run {row_ids[i]} of the runs table)")
        raise DesignError(path, raw[0], f"{expected} in every run of the runs table")
    bad = ~np.isfinite(values) if width is None else ~np.isfinite(values).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DesignError(path, _json_ready(raw[i]), f"finite numbers (run {row_ids[i]} of the runs table)")
    return values


def _refuse_row(path: str, values: np.ndarray, bad: np.ndarray, row_ids, expected: str):
    """DesignError for the first row where ``bad`` holds (no-op when none)."""
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DesignError(path, _json_ready(values[i]), f"{expected} (run {row_ids[i]} of the runs table)")


# ---------------------------------------------------------------------------
# Rows -> (q, initial state, held, scenario) per run
# ---------------------------------------------------------------------------

def _fast_inputs(ctx: _Context, columns: list, rows, row_ids) -> tuple:
    """``(Q, S0, held0, scenarios)`` of rows whose columns are all direct entries (checked per column)."""
    R = len(rows)
    Q = np.tile(ctx.q0, (R, 1))
    S0 = np.tile(ctx.s0, (R, 1))
    sampling: dict = {}
    for col in columns:
        width = None if (len(col.target) == 1 or col.kind in ("noop", "sampling")) else len(col.target)
        if col.kind == "noop":
            if "." in col.path:
                _numbers(rows, row_ids, col.path, None)
            continue
        values = _numbers(rows, row_ids, col.path, width)
        if col.kind == "sampling":
            if col.target == ("data_loss",):
                _refuse_row(col.path, values, ~((values >= 0) & (values <= 1)), row_ids, "a probability in [0, 1]")
            sampling[col.target[0]] = values
            continue
        columns_of = [ctx.index[n] for n in col.target] if col.kind == "q" else list(col.target)
        (Q if col.kind == "q" else S0)[:, columns_of] = values.reshape(R, -1)
        for j, name in enumerate(col.target if col.kind == "q" else ()):
            if name in _POSITIVE:
                v = values if width is None else values[:, j]
                _refuse_row(col.path, values, ~(v > 0), row_ids, "a number > 0")
    _check_projection_sets(ctx, columns, Q, row_ids)
    _check_plant(ctx, columns, Q, row_ids)
    held0 = S0[:, ctx.cl.slices["x"].start].copy()
    return Q, S0, held0, _row_scenarios(ctx.scenario, sampling, R)


def _check_projection_sets(ctx: _Context, columns: list, Q: np.ndarray, row_ids) -> None:
    """Every row's M_f, M_g, ε (θ(0) as designed) against the rules of docs/equations.md §6
    (:func:`fuzzyhinf.design.projection_set_violation`, the loader's own rules)."""
    from .design import projection_set_violation

    varied = {n: c.path for c in columns if c.kind == "q" for n in c.target if n in ("M_f", "M_g", "epsilon")}
    if not varied:
        return
    sl = ctx.cl.slices
    theta_f, theta_g, low = ctx.s0[sl["theta_f"]], ctx.s0[sl["theta_g"]], ctx.run_design.epsilon_indices()
    Mf, Mg, eps = (Q[:, ctx.index[n]] for n in ("M_f", "M_g", "epsilon"))
    rule_inputs = {"adaptation.theta_f0": ("M_f",), "adaptation.theta_g0": ("M_g", "epsilon"),
                   "adaptation.epsilon": ("epsilon", "M_g")}
    for r in range(Q.shape[0]):
        found = projection_set_violation(eps[r], Mf[r], Mg[r], theta_f, theta_g, low)
        if found is not None:
            field, expected = found
            column = next((varied[n] for n in rule_inputs[field] if n in varied), field)
            value = Q[r, ctx.index[column.split(".")[1]]] if column in varied.values() else None
            raise DesignError(column, value, f"{expected} (run {row_ids[r]} of the runs table)")


def _check_plant(ctx: _Context, columns: list, Q: np.ndarray, row_ids) -> None:
    """The plant's own checks (:func:`fuzzyhinf.plants.plant_values`) on every row with a varied plant parameter."""
    from .plants import plant_values

    varied = [(c.path, c.target[0]) for c in columns if c.kind == "q" and c.target[0].startswith("plant.")]
    if not varied:
        return
    keys = [name for name in ctx.cl.parameter_names if name.startswith("plant.")]
    cols = [ctx.index[k] for k in keys]
    seen = set()
    for row in range(Q.shape[0]):
        values = tuple(Q[row, cols])
        if values in seen:
            continue
        seen.add(values)
        try:
            plant_values(ctx.design.plant_model, dict(zip((k[len("plant."):] for k in keys), values)))
        except DesignError as exc:
            raise DesignError(exc.field or varied[0][0], exc.value,
                              f"{exc.expected} (run {row_ids[row]} of the runs table)") from None


def _row_scenarios(scenario, sampling: Mapping, R: int):
    """One scenario per row with the varied snr_db / arrival probability, or None when nothing varies."""
    from .scenarios import DataLoss, MeasurementNoise

    if not sampling or not scenario.draws:
        return None
    out = []
    for r in range(R):
        comps = []
        for c in scenario.components:
            if isinstance(c, MeasurementNoise) and "noise" in sampling:
                c = replace(c, snr_db=float(sampling["noise"][r]))
            elif isinstance(c, DataLoss) and "data_loss" in sampling:
                c = replace(c, arrival_probability=float(sampling["data_loss"][r]))
            comps.append(c)
        out.append(type(scenario)(tuple(comps), scenario.letters))
    return out


def _full_inputs(ctx: _Context, rows, row_ids) -> tuple:
    """``(Q, S0, held0, scenarios)`` through the full design of every row (:func:`apply_run`)."""
    R = len(rows)
    Q, S0, held0, scenarios = np.empty((R, ctx.q0.size)), np.empty((R, ctx.s0.size)), np.empty(R), []
    for r, (row, run_id) in enumerate(zip(rows, row_ids)):
        run_design, scenario = _row_design(ctx, row, run_id)
        try:
            Q[r] = ctx.cl.parameter_values(run_design, scenario)
        except DesignError as exc:
            raise DesignError(exc.field, exc.value, f"{exc.expected} (run {run_id} of the runs table)") from None
        S0[r] = ctx.cl.initial_state(run_design)
        held0[r] = float(run_design.x0[0])
        scenarios.append(scenario)
    return Q, S0, held0, scenarios


def _row_design(ctx: _Context, row: Mapping, run_id: int) -> tuple:
    """The run design and scenario of one row (as :func:`fuzzyhinf.simulate` makes them), checked."""
    from .closedloop import structure_difference, structure_key
    from .scenarios import build_scenario

    values = {k: v for k, v in row.items() if k != "seed"}
    try:
        design, _ = apply_run(ctx.design, values)
        scenario = build_scenario(design, ctx.case)
        run_design = scenario.apply_to_design(design)
    except DesignError as exc:
        raise DesignError(exc.field, exc.value, f"{exc.expected} (run {run_id} of the runs table)") from None
    if structure_key(run_design) != ctx.structure:
        key = structure_difference(ctx.run_design, run_design)
        raise DesignError(key, _json_ready(values),
                          f"the design's own value: {key} changes the structure of the closed loop (run {run_id} "
                          "of the runs table); an ensemble varies only run-time values (closedloop.VALUE_FIELDS)")
    nominal = ctx.run_design
    if run_design.steps != nominal.steps:
        raise DesignError("simulation.T", run_design.T, f"the ensemble's horizon T = {nominal.T:g} s in every run "
                          f"(run {run_id}); run ensembles of other horizons separately")
    if run_design.dt != nominal.dt:
        raise DesignError("simulation.dt", run_design.dt, f"the ensemble's step dt = {nominal.dt:g} s in every run "
                          f"(run {run_id}); run ensembles of other steps separately")
    if run_design.divergence_bound != nominal.divergence_bound:
        raise DesignError("simulation.divergence_bound", run_design.divergence_bound,
                          f"the ensemble's bound {nominal.divergence_bound:g} in every run (run {run_id})")
    return run_design, scenario


def _seeds(rows, row_ids, seed: int) -> list:
    """Each run's seed: its ``"seed"`` entry, else ``seed + run index``."""
    if "seed" not in rows[0]:
        return [seed + int(i) for i in row_ids]
    out = []
    for row, run_id in zip(rows, row_ids):
        v = row["seed"]
        ok = not isinstance(v, (bool, str)) and isinstance(v, (int, float, np.integer, np.floating))
        if not ok or not math.isfinite(v) or int(v) != v or v < 0:
            raise OptionError("seed", _json_ready(v), f"a non-negative integer (run {run_id} of the runs table)")
        out.append(int(v))
    return out


def _draws(ctx: _Context, seeds: list, Q: np.ndarray, scenarios) -> dict:
    """The step inputs of the rows as ``run_batch`` arguments: what ``Scenario.sample(default_rng(seed), N,
    y_d)`` draws for each, as :func:`simulate` draws them.

    Without noise and data loss the draws do not enter the run: one row serves all.  With them, a compiled
    integrator that has NumPy's distributions (``batch_draws``) gets each row's generator, σ and arrival
    probability and draws in its threads; otherwise the rows are drawn here.
    """
    N = ctx.run_design.steps
    if not ctx.scenario.draws:
        noise, arrival = ctx.scenario.sample(None, N, None)
        return {"noise": noise, "arrival": arrival}
    R = len(seeds)
    reference = [i for name, i in ctx.index.items() if name.startswith("reference.")]
    grids: dict = {}  # y_d on the grid, per value of the reference's entries of q
    rows, keys = [], []
    for r in range(R):
        scenario = scenarios[r] if scenarios is not None else ctx.scenario
        yd, key = None, None
        if scenario.noise is not None:
            key = tuple(Q[r, reference])
            if key not in grids:
                grids[key] = ctx.integ.reference_grid(N, Q[r], dt=ctx.run_design.dt)[0]
            yd = grids[key]
        rows.append((scenario, yd))
        keys.append((r if scenarios is not None else -1, key))
    if ctx.integ.batch_draws:
        known: dict = {}  # (σ, p) per scenario and y_d grid
        plans = [known[k] if k in known else known.setdefault(k, scenario.draw_parameters(yd))
                 for k, (scenario, yd) in zip(keys, rows)]
        nan = math.nan
        return {"noise": None, "arrival": None,
                "draws": ([np.random.default_rng(s).bit_generator for s in seeds],
                          [nan if sigma is None else sigma for sigma, _ in plans],
                          [nan if p is None else p for _, p in plans])}
    noise, arrival = np.empty((R, N + 1)), np.empty((R, N + 1))
    for r, (scenario, yd) in enumerate(rows):
        noise[r], arrival[r] = scenario.sample(np.random.default_rng(seeds[r]), N, yd)
    return {"noise": noise, "arrival": arrival}


def _records(ctx: _Context, rows, row_ids, seeds, batch, wall_share: float) -> list:
    """One table record per run: inputs, seed, the §9 metrics of the batch, divergence."""
    columns = {k: batch.metrics[:, GRID_METRICS.index(_GRID_NAME.get(k, k))].tolist()  # computed in the batch
               for k in METRICS}
    out = []
    for r, (row, run_id) in enumerate(zip(rows, row_ids)):
        rec = {"run": int(run_id), **row, "seed": seeds[r]}
        if batch.diverged[r]:
            rec.update(dict.fromkeys(METRICS, math.nan), settled=False, diverged=True,
                       t_diverged=float(batch.time[r]), diverged_state=batch.state_name[r])
        else:
            rec.update({k: columns[k][r] for k in METRICS})
            rec.update(settled=not math.isnan(rec["Ts"]), diverged=False, t_diverged=math.nan,
                       diverged_state=None)
        rec["wall_time"] = wall_share
        out.append(rec)
    return out


def run_chunk(document: Mapping, case, rows: list, row_ids: list, seed: int, signals: tuple,
              threads: int | None) -> dict:
    """Run rows of a runs table in one batch call: the unit of work of an ensemble (picklable, top level).

    Parameters
    ----------
    document : dict
        The design document (``Design.document``); parsed and built once per
        process (in-process memo, then :func:`fuzzyhinf.builds.build`).
    case : str or sequence of str
    rows : list of dict
        Rows of the runs table, dotted path (or ``"seed"``) -> value, all with the same keys.
    row_ids : list of int
        Their indices in the runs table (``run``; the default seed is ``seed + run``).
    seed : int
    signals : tuple of str
        Signals to return (the metrics are computed in the batch call either way).
    threads : int or None
        Threads of the batch call (:func:`fuzzyhinf.engine.integrator.batch_threads`).

    Returns
    -------
    dict
        ``records`` (one dict per run, the columns of :attr:`Ensemble.table`),
        ``signals`` (name -> ndarray (len(rows), N+1)), ``t`` (ndarray (N+1,)).
    """
    return _run_rows(_context_of_document(document, case), rows, row_ids, seed, signals, threads)


def _run_rows(ctx: _Context, rows, row_ids, seed, signals, threads) -> dict:
    """:func:`run_chunk` on a built context."""
    start = time.perf_counter()
    columns = [_classify(ctx, path) for path in rows[0] if path != "seed"]
    seeds = _seeds(rows, row_ids, int(seed))
    if any(c.kind in ("full", "structure") for c in columns):
        Q, S0, held0, scenarios = _full_inputs(ctx, rows, row_ids)
    else:
        Q, S0, held0, scenarios = _fast_inputs(ctx, columns, rows, row_ids)
    inputs = _draws(ctx, seeds, Q, scenarios)
    batch = ctx.integ.run_batch(S0, 0.0, ctx.run_design.steps, inputs.pop("noise"), inputs.pop("arrival"), held0,
                                bound=ctx.run_design.divergence_bound, dt=ctx.run_design.dt, parameters=Q,
                                signals=tuple(signals),
                                threads=threads, metrics=True, **inputs)
    kept = dict(batch.signals)  # one contiguous (runs, N+1) block per requested signal
    records = _records(ctx, rows, row_ids, seeds, batch, (time.perf_counter() - start) / len(rows))
    return {"records": records, "signals": kept, "t": ctx.t}


# ---------------------------------------------------------------------------
# The public entry point
# ---------------------------------------------------------------------------

def ensemble(design, runs, case="A", seed: int = 0, *, signals=("y",), threads: int | None = None,
             scheduler=None, workers: int | None = None, progress: bool | Callable = True,
             chunk_size: int = 256) -> Ensemble:
    """Run every row of a runs table under one case, in batches on one build of the closed loop.

    Parameters
    ----------
    design : Design or path-like
        The nominal design.
    runs : pandas.DataFrame or list of dict
        One row per run, keyed by dotted design paths (``"controller.lambda"``,
        ``"plant.params.m"``, ``"simulation.x0"``, ``"simulation.x0[1]"`` ...)
        and optionally ``"seed"``; every row has the same keys (see
        :func:`fuzzyhinf.sample`).  Only run-time values may vary.
    case : str or sequence of str, default "A"
        Case letters A–G, alone or combined.
    seed : int, default 0
        Run i (0-based row index) without a ``"seed"`` column uses ``seed + i``.
    signals : sequence of str, default ("y",)
        Signals of :data:`fuzzyhinf.closedloop.SIGNALS` to keep, (runs, N+1) each.
    threads : int, optional
        Threads of each batch call (default ``$FUZZYHINF_THREADS`` or the cores).
    scheduler, workers : optional
        Run the chunks on Dask (:func:`fuzzyhinf.scaleout.map_chunks`): a
        scheduler address or ``distributed.Client``, or a LocalCluster of
        ``workers`` processes.  Default: in this process.
    progress : bool or callable, default True
        A progress line on stderr per chunk (or ``progress(done, total, label)``).
    chunk_size : int, default 256
        Rows per batch call (the unit of work on Dask).

    Returns
    -------
    Ensemble

    Raises
    ------
    DesignError
        A bad runs table: an unknown path, a structure change naming the key, a
        value outside its field's domain naming the path and the run.
    OptionError
        A runs table of the wrong form, a bad case, seed, signal or option, an
        ensemble above :func:`max_ensemble_memory`.
    """
    from .closedloop import SIGNALS

    if not isinstance(design, Design):
        design = load_design(design)
    rows, inputs, frame = _table_rows(design, runs)
    seed = integer_argument(seed, "seed", 0, "a non-negative integer")
    chunk_size = integer_argument(chunk_size, "chunk_size", 1, "a positive integer")
    signals = (signals,) if isinstance(signals, str) else tuple(signals)
    unknown = [s for s in signals if s not in SIGNALS]
    if unknown:
        raise OptionError("signals", unknown, "names among " + ", ".join(SIGNALS))
    ctx = _context(design, case)
    check_ensemble_size(len(rows), len(inputs), signal_bytes=8 * (ctx.run_design.steps + 1) * len(signals))
    _refuse_structure_changes(ctx, rows, inputs)
    starts = range(0, len(rows), chunk_size)
    chunks = [(design.document, case, rows[i:i + chunk_size], list(range(i, min(i + chunk_size, len(rows)))),
               seed, signals, threads) for i in starts]
    report = _progress(progress, len(rows), f"{design.name} case {ctx.scenario.label}", chunks)
    if scheduler is not None or workers is not None:
        from .scaleout import map_chunks
        done = [0]

        def chunk_done(count, total):
            done[0] = sum(len(c[2]) for c in chunks[:count])
            report(done[0])
        results = map_chunks(run_chunk, chunks, scheduler=scheduler, workers=workers, progress=chunk_done)
    else:
        results = []
        for chunk in chunks:
            results.append(_run_rows(ctx, *chunk[2:]))
            report(sum(len(r["records"]) for r in results))
    return _assemble(design, ctx, frame, inputs, signals, results)


def _progress(progress, total: int, label: str, chunks) -> Callable[[int], None]:
    """``report(done)``: the progress callback of :func:`ensemble` (a no-op without progress)."""
    if not progress:
        return lambda done: None
    if progress is True:
        from .progress import ProgressBar
        progress = ProgressBar()
    progress(0, total, label)
    return lambda done: progress(done, total, label)


def _table_rows(design: Design, runs) -> tuple:
    """``(rows, inputs, frame)``: the runs as dicts, the column names, the runs as a DataFrame (checked)."""
    pd = require("pandas")


    if isinstance(runs, pd.DataFrame):
        frame = runs.reset_index(drop=True)
        rows = frame.to_dict("records")
    elif (isinstance(runs, Sequence) and not isinstance(runs, (str, bytes))
          and all(isinstance(r, Mapping) for r in runs)):
        rows = [dict(r) for r in runs]
        frame = None
    else:
        raise OptionError("runs", type(runs).__name__, "a pandas DataFrame or a list of dicts keyed by design paths")
    if not rows:
        raise OptionError("runs", [], "at least one run")
    inputs = tuple(rows[0])
    for i, row in enumerate(rows):
        if tuple(row) != inputs and set(row) != set(inputs):
            raise OptionError(f"runs[{i}]", sorted(row), f"the keys of runs[0] ({', '.join(inputs)}): "
                              "every run sets the same paths")
    for path in inputs:
        if not isinstance(path, str) or path in ("run",):
            raise OptionError(str(path), path, "a dotted design path or 'seed'")
        resolve_path(design.document, path)
    if frame is None:
        frame = pd.DataFrame({p: [row[p] for row in rows] for p in inputs})
    return [{p: row[p] for p in inputs} for row in rows], inputs, frame


def _refuse_structure_changes(ctx: _Context, rows, inputs) -> None:
    """Refuse, before any run, a column outside the run-time values whose value differs from the design's."""

    for path in inputs:
        if _classify(ctx, path).kind != "structure":
            continue
        nominal = json.dumps(_json_ready(resolve_path(ctx.design.document, path)), sort_keys=True, default=str)
        for i, row in enumerate(rows):
            if json.dumps(_json_ready(row[path]), sort_keys=True, default=str) != nominal:
                _row_design(ctx, {path: row[path]}, i)  # raises, naming the key that changes
                break


def _assemble(design: Design, ctx: _Context, frame, inputs: tuple, signals: tuple, results: list) -> Ensemble:
    """The :class:`Ensemble` of the chunks' results (in run order)."""
    pd = require("pandas")

    records = [rec for res in results for rec in res["records"]]
    order = ["run", *inputs] + (["seed"] if "seed" not in inputs else []) + list(METRICS) + [
        "settled", "diverged", "t_diverged", "diverged_state", "wall_time"]
    # the inputs as the runs table held them (vectors stay tuples), the rest from the records
    table = pd.DataFrame({key: frame[key].to_numpy() if key in inputs else [rec[key] for rec in records]
                          for key in order})
    # one chunk: its signal blocks as they are (no copy)
    arrays = {name: results[0]["signals"][name] if len(results) == 1 else
              np.concatenate([res["signals"][name] for res in results]) for name in signals}
    return Ensemble(design, ctx.scenario.label, ctx.t, table, signals, inputs, arrays)

