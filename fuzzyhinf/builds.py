"""The closed loops and integrators built in this process, one per structure (the build memo).

A build is a :class:`~fuzzyhinf.closedloop.ClosedLoop` and its compiled
:class:`~fuzzyhinf.engine.integrator.RK4Integrator`: built and compiled on the
first request for a structure (:func:`~fuzzyhinf.loop_structure.structure_key`,
the scenario's key and the options), then taken from memory (the least
recently used of :data:`BUILD_CACHE_SIZE` is dropped; compiled libraries stay
on disk, :func:`fuzzyhinf.engine.libcache.cache_dir`).  :func:`fuzzyhinf.simulate`,
the ensembles and the tuning trials share it.  :func:`check_run_size` refuses
a run whose trajectory would not fit in memory before anything is built.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .closedloop import SIGNALS, ClosedLoop, resolve_loop, structure_key
from .design import Design, DesignError
from .engine import RK4Integrator
from .environment import env_int
from .memo import LRU
from .run_options import RunOptions, design_variant
from .scenarios import Scenario, build_scenario, parse_case

__all__ = ["build", "build_many", "prepare_run", "Run", "case_scenario", "run_design", "clear_build_cache", "cached_builds",
           "check_run_size", "run_memory", "max_run_memory", "BUILD_CACHE_SIZE", "MAX_RUN_MEMORY_DEFAULT"]

#: How many builds :func:`simulate` keeps in memory (a sweep over many designs
#: evicts the least recently used; the compiled libraries stay on disk).
BUILD_CACHE_SIZE = 32
#: Closed loops and integrators built in this process, by structure.
_BUILDS = LRU(BUILD_CACHE_SIZE)


def clear_build_cache() -> None:
    """Forget the closed loops and integrators built in this process."""
    _BUILDS.clear()


def cached_builds() -> int:
    """How many (closed loop, integrator) builds the process keeps in memory now."""
    return len(_BUILDS)


def _build_key(design: Design, scenario: Scenario, observer_form, chunk, compile, cache, lanes=False) -> tuple:
    # the design's and the scenario's structure only: gains, bounds, plant parameters, reference and
    # disturbance amplitudes (the parameter column), initial values, dt and the horizon are run-time inputs
    return (structure_key(design), scenario.key(), scenario.on_loss, observer_form, int(chunk), compile,
            str(cache) if cache is not None else None, bool(lanes))


def _build(design, scenario, observer_form, chunk, compile, cache, lanes=False):
    """The (closed loop, integrator) of a structure, from the in-process memo (thread-safe)."""
    key = _build_key(design, scenario, observer_form, chunk, compile, cache, lanes)

    def make():  # the loop resolved once, then built from what was resolved
        cl = ClosedLoop(design, structure=resolve_loop(design, scenario, observer_form))
        return cl, RK4Integrator(cl, design.dt, chunk=chunk, compile=compile, cache=cache, lanes=lanes)
    return _BUILDS.get(key, make)


def build(design: Design, scenario: Scenario, observer_form: str | None = None, *, chunk: int = 1000,
          compile: bool | None = None, cache=None, lanes: bool = False) -> tuple[ClosedLoop, RK4Integrator]:
    """The (closed loop, integrator) :func:`simulate` uses for a run design and its scenario.

    From the in-process memo (one build per structure, :func:`structure_key`;
    thread-safe), built and compiled on the first request.  ``design`` is the
    design the run uses (``scenario.apply_to_design`` applied, as in
    :func:`simulate`); the options are :func:`simulate`'s, and ``lanes``
    :class:`~fuzzyhinf.engine.integrator.RK4Integrator`'s (SIMD lanes for batches:
    what ensembles and tuning ask for; a separate build of the structure).
    """
    return _build(design, scenario, observer_form or design.observer_form, chunk, compile, cache, lanes)


def build_many(items, *, lanes: bool = False, progress=None, threads: int | None = None) -> list:
    """:func:`build` of several (run design, scenario) pairs, the compilers running side by side.

    Parameters
    ----------
    items : sequence of (Design, Scenario)
        The run designs (``scenario.apply_to_design`` applied) and their scenarios.
    lanes : bool, default False
        As :func:`build`.
    progress : callable, optional
        ``progress(k, n, label)`` before build k of the n distinct structures
        (``label`` names the case, e.g. ``"compiling case B"``) and ``(n, n, ...)`` at the end.
    threads : int, optional
        Builds at a time (default ``os.cpu_count()``): the compilers are processes, so the
        structures of a study compile in parallel.

    Returns
    -------
    list of (ClosedLoop, RK4Integrator), one per item.
    """
    from concurrent.futures import ThreadPoolExecutor

    keys = [_build_key(d, sc, d.observer_form, 1000, None, None, lanes) for d, sc in items]
    first = {}
    for i, key in enumerate(keys):
        first.setdefault(key, i)
    todo = list(first.values())
    done = [0]

    def one(i):
        d, sc = items[i]
        result = build(d, sc, lanes=lanes)
        done[0] += 1
        if progress:
            progress(done[0], len(todo), f"compiled case {sc.label}")
        return result

    if progress:
        progress(0, len(todo), "compiling the closed loops of cases " + ", ".join(items[i][1].label for i in todo))
    with ThreadPoolExecutor(max_workers=threads or os.cpu_count() or 1) as pool:
        list(pool.map(one, todo))
    return [build(d, sc, lanes=lanes) for d, sc in items]


@dataclass(frozen=True)
class Run:
    """What one run of a design under a case needs, prepared (:func:`prepare_run`).

    Attributes
    ----------
    design : Design
        The design the run uses (the case's variant: case G lowers the gains).
    scenario : Scenario
    loop : ClosedLoop
    integrator : RK4Integrator
    q : ndarray
        The parameter column of the run (read-only when it is the design's own).
    s0 : ndarray
        The initial state (read-only).
    steps : int
        N, the RK4 steps of the run (``round(T/dt)``).
    dt : float
        The RK4 step, s.
    bound : float
        The divergence bound on ``|state|``.
    """

    design: Design
    scenario: Scenario
    loop: ClosedLoop
    integrator: RK4Integrator
    q: np.ndarray
    s0: np.ndarray
    steps: int
    dt: float
    bound: float


def case_scenario(design: Design, case, on_loss=None) -> Scenario:
    """:func:`~fuzzyhinf.scenarios.build_scenario` of ``design``, kept with the (immutable) design per case
    and on_loss."""
    letters = parse_case(case)  # a bad on_loss is build_scenario's DesignError (nothing is kept then)
    return design.cached(f"simulation.scenario.{'+'.join(letters)}.{on_loss}",
                         lambda: build_scenario(design, letters, on_loss=on_loss))


def run_design(design: Design, scenario: Scenario) -> Design:
    """The design a run of ``design`` under ``scenario`` uses (``scenario.apply_to_design``: case G's
    sensitivity variant, kept with the design per factor; else ``design`` itself)."""
    s = scenario.sensitivity
    if s is None:
        return design
    return design.cached(f"simulation.sensitivity_variant.{s.factor}", lambda: scenario.apply_to_design(design))


def prepare_run(design: Design, case="A", on_loss: str | None = None, *, chunk: int = 1000,
                compile: bool | None = None, cache=None, options: RunOptions | None = None) -> Run:
    """A run of ``design`` under ``case`` prepared: its scenario, run design, build, ``q`` and ``s0``.

    The case's scenario (:func:`case_scenario`), the design it runs
    (:func:`run_design`), refused when too large for memory
    (:func:`check_run_size`), the build (:func:`build`, from the memo) and the
    run's values, kept with the run design per scenario.  ``options``
    (:func:`fuzzyhinf.run_options.run_options`: simulate's ``T``, ``dt``,
    ``divergence_bound``, ``alpha``, ``lam``, ``gamma``) are checked against
    the design and become the run's numbers and entries of its ``q``: no new
    design, the design's kept values reused (where one cannot be a run value
    for this case, it is written into a design, :mod:`fuzzyhinf.run_options`).

    Raises
    ------
    DesignError
        A bad case or on_loss; a run too large for :func:`max_run_memory`.
    OptionError
        An option the design's file could not hold (naming it).
    """
    scenario = case_scenario(design, case, on_loss)
    if options is not None:
        options.check(design)
        changes, options = options.written(design, scenario)
        if changes:
            design = design_variant(design, changes)
            scenario = case_scenario(design, case, on_loss)
    used = run_design(design, scenario)
    steps, dt, bound = options.run_numbers(used) if options is not None else (used.steps, used.dt,
                                                                             used.divergence_bound)
    check_run_size(used, steps, None if options is None or options.T is None else options.given["T"])
    loop, integrator = _build(used, scenario, used.observer_form, chunk, compile, cache)

    def values():
        q, s0 = loop.run_values(used, scenario)
        q.setflags(write=False)
        s0.setflags(write=False)
        return q, s0
    q, s0 = used.cached(f"simulation.run_values.{scenario.label}.{scenario.on_loss}", values)
    if options is not None and options.sets_controller:
        column = options.parameter_column(q, loop.parameter_names, used, scenario)
        if column is None:  # a controller whose q does not hold α, λ or γ one to one: into a design
            changes, options = options.controller_changes()
            return prepare_run(design_variant(design, changes), case, on_loss, chunk=chunk, compile=compile,
                               cache=cache, options=options)
        q = column
    return Run(used, scenario, loop, integrator, q, s0, steps, dt, bound)


#: Default largest memory (bytes) one run may allocate for its trajectory (``$FUZZYHINF_MAX_RUN_MEMORY``
#: overrides it, in bytes): 4 GiB.
MAX_RUN_MEMORY_DEFAULT = 4 * 2 ** 30


def max_run_memory() -> int:
    """The memory limit of one run, bytes: ``$FUZZYHINF_MAX_RUN_MEMORY`` or 4 GiB (OptionError when bad)."""
    return env_int("FUZZYHINF_MAX_RUN_MEMORY", MAX_RUN_MEMORY_DEFAULT, "a positive number of bytes")


def run_memory(design: Design, steps: int | None = None) -> tuple[int, int]:
    """Grid points and bytes a run of ``design`` allocates for its trajectory.

    ``N + 1`` grid points of the state column, the signals and the step
    inputs, 8 bytes each (the closed loop's layout, :func:`state_layout`);
    ``steps`` is N (default the design's, ``round(T/dt)``).
    """
    points = (design.steps if steps is None else int(steps)) + 1
    per_point = design.state_count + 1 + len(SIGNALS) + 6  # (+1: case I's play state)
    return points, points * per_point * 8


def check_run_size(design: Design, steps: int | None = None, T: float | None = None) -> None:
    """Refuse a run whose trajectory would not fit in :func:`max_run_memory` (DesignError naming
    ``simulation.T``; ``steps`` as :func:`run_memory`, ``T`` the run's horizon, s, default the design's)."""
    points, need = run_memory(design, steps)
    limit = max_run_memory()
    if need > limit:
        raise DesignError("simulation.T", design.T if T is None else T,
                          f"a horizon whose {points:,} grid points (T/dt + 1) need at most "
                          f"{limit / 2**30:.3g} GiB; this run would need {need / 2**30:.3g} GiB "
                          f"(raise FUZZYHINF_MAX_RUN_MEMORY, in bytes, to allow it)")
