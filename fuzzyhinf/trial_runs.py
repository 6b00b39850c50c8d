"""Candidate designs run through the cases of a tuning: one compiled batch call per (structure, case).

:class:`CaseRunner` holds the closed loop of one structure under one case and
the draws of the tuning's seed, and runs many designs of that structure in
one batch call (their run-time values as rows of the parameter column);
:class:`Evaluator` groups candidates by structure, case by case, and rejects
those that diverge or break the limits on |u| and |u^(m)|.
:func:`fuzzyhinf.tune` uses an :class:`Evaluator` in this process;
:class:`fuzzyhinf.tuning_cluster.ClusterEvaluator` sends the same batch calls
to Dask workers.
"""
from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence

import numpy as np

from .design import Design

__all__ = ["CaseRunner", "Evaluator"]


class CaseRunner:
    """The closed loop of one structure under one case, and the draws of ``seed`` (shared by every row)."""

    def __init__(self, design: Design, case: str, seed: int):
        from .builds import build, check_run_size
        from .scenarios import build_scenario

        self.case = case
        self.scenario = build_scenario(design, case)
        run_design = self.scenario.apply_to_design(design)
        check_run_size(run_design)
        self.cl, self.integ = build(run_design, self.scenario, lanes=True)  # batches: SIMD lanes
        from .kinds import kind_facts
        self.observer = kind_facts(design.kind).observer
        self.steps, self.dt, self.T = run_design.steps, run_design.dt, run_design.T
        self.bound = run_design.divergence_bound
        self.t = run_design.dt * np.arange(self.steps + 1)
        q = self.cl.parameter_values(run_design, self.scenario)
        yd = self.integ.reference_grid(self.steps, q, dt=self.dt)[0] if self.scenario.noise is not None else None
        # as fuzzyhinf.simulate draws them: the same noise and arrivals for every row
        self.noise, self.arrival = self.scenario.sample(np.random.default_rng(seed), self.steps, yd)

    def inputs(self, design: Design) -> tuple:
        """``(q, initial state, held measurement)`` of a design of this structure (as simulate makes them)."""
        run_design = self.scenario.apply_to_design(design)
        return (self.cl.parameter_values(run_design, self.scenario), self.cl.initial_state(run_design),
                float(run_design.x0[0]))

    def run(self, designs: Sequence[Design], threads: int | None) -> list:
        """One dict per design: the §9 metrics (``Ts = T`` when not settled), ``max_u``, ``max_v``,
        or ``{"diverged": message}``."""
        start = time.perf_counter()
        rows = [self.inputs(d) for d in designs]
        Q, S0 = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
        held = np.array([r[2] for r in rows])
        middle = time.perf_counter()
        batch = self.integ.run_batch(S0, 0.0, self.steps, self.noise, self.arrival, held, bound=self.bound, dt=self.dt,
                                     parameters=Q, signals=(), threads=threads, metrics=True)
        self.time = {"inputs": middle - start, "simulation": time.perf_counter() - middle}
        return [self._metrics(batch, r) for r in range(len(designs))]

    def _metrics(self, batch, r: int) -> dict:
        from .metrics import GRID_METRICS

        if batch.diverged[r]:
            return {"diverged": f"the case {self.case} run diverged at t = {float(batch.time[r]):.6g} s "
                                f"({batch.state_name[r]})"}
        out = dict(zip(GRID_METRICS, batch.metrics[r].tolist()))  # computed in the batch call
        if not self.observer:  # pid, fl (docs/equations.md §15): no x̂, so MSÊ and MSẼ are absent
            out.update(MSEhat=None, MSEtilde=None)
        settled = not math.isnan(out["Ts"])
        out.update(Ts=out["Ts"] if settled else self.T, settled=settled)
        return out


class Evaluator:
    """Runs candidates over a scenario set, case by case, with the early rejections of :func:`fuzzyhinf.tune`."""

    def __init__(self, cases: Sequence[str], seed: int, threads: int | None, bounds: Mapping | None):
        self.cases, self.seed, self.threads = tuple(cases), int(seed), threads
        self.bounds = dict(bounds or {})
        self.runners: dict = {}
        self.time = {"build": 0.0, "inputs": 0.0, "simulation": 0.0}

    def runner(self, design: Design, case: str) -> CaseRunner:
        from .closedloop import structure_key

        key = (structure_key(design), case)
        if key not in self.runners:
            start = time.perf_counter()
            self.runners[key] = CaseRunner(design, case, self.seed)
            self.time["build"] += time.perf_counter() - start
        return self.runners[key]

    def prebuild(self, design: Design, progress=None) -> None:
        """Build (compile) the closed loop of every case of ``design``'s structure at once, the compilers in
        parallel (:func:`fuzzyhinf.builds.build_many`, ``progress(k, n, label)``)."""
        from .builds import build_many, check_run_size
        from .scenarios import build_scenario

        items = []
        for case in self.cases:
            scenario = build_scenario(design, case)
            run_design = scenario.apply_to_design(design)
            check_run_size(run_design)
            items.append((run_design, scenario))
        start = time.perf_counter()
        build_many(items, lanes=True, progress=progress, threads=self.threads)
        self.time["build"] += time.perf_counter() - start

    def _bound_violation(self, values: dict, case: str) -> str | None:
        for key, label in (("max_u", "|u|"), ("max_v", "|u^(m)|")):
            limit = self.bounds.get(key)
            if limit is not None and values[key] > limit:
                return f"max {label} = {values[key]:.6g} > {limit:g} in case {case}"
        return None

    def run_group(self, designs: Sequence[Design], case: str) -> list:
        """:meth:`CaseRunner.run` of designs of one structure (here; on a cluster in
        :class:`fuzzyhinf.tuning_cluster.ClusterEvaluator`)."""
        runner = self.runner(designs[0], case)
        results = runner.run(designs, self.threads)
        for key, seconds in runner.time.items():
            self.time[key] += seconds
        return results

    def run_case(self, designs: Sequence[Design], case: str, bounds: bool = True) -> list:
        """Metrics (or ``{"infeasible": reason}``) of each design in one case; one batch call per structure
        (``bounds=False``: only a divergence is infeasible)."""
        from .closedloop import structure_key

        groups: dict = {}
        for i, d in enumerate(designs):
            groups.setdefault(structure_key(d), []).append(i)
        out: list = [None] * len(designs)
        for members in groups.values():
            results = self.run_group([designs[i] for i in members], case)
            for i, values in zip(members, results):
                reason = values.get("diverged") or (self._bound_violation(values, case) if bounds else None)
                out[i] = {"infeasible": reason} if reason else values
        return out
