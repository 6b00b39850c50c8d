"""Python cost around the compiled integrator: one ``simulate`` call, and one run of an ensemble.

Issue #8 asks that a single :func:`fuzzyhinf.simulate` call cost at most 0.3 ms above
its integrator and that a batch cost at most 50 µs of Python per run.  Both are
measured here in one process, interleaved, as medians (the machines are shared and
noisy; the differences are what this script reports):

1. ``simulate(design, case)`` against the integrator call it makes (the same initial
   state, parameter column, draws and signals, made alone without the metrics), case A
   and case D, trolley design (10 000 RK4 steps), two ways: the median of the paired
   differences of the two calls made one after the other (what simulate costs above a
   bare integrator call, the metrics included), and simulate's time minus that of the
   ``RK4Integrator.run`` call inside it (the Python of simulate alone).
2. ``fuzzyhinf.ensemble`` of R runs (a λ sweep) against the time spent inside the
   compiled batch call (``fzh_rk4_batch``, timed by wrapping the method that calls it):
   the rest, divided by R, is the Python cost per run, split into the batch engine's
   own (``RK4Integrator.run_batch`` around the C call) and the rest (rows, draws, the
   table).  The §9 metrics are computed inside the compiled call, by its threads.

Run from the repository root: ``python benchmarks/bench_overhead.py [--runs R] [--repeat K]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fuzzyhinf import (  # noqa: E402
    ensemble,
    load_design,
    simulate,
    simulation,  # noqa: E402
)
from fuzzyhinf.engine import compiled, integrator  # noqa: E402
from fuzzyhinf.scenarios import build_scenario  # noqa: E402

DESIGN = Path(__file__).resolve().parents[1] / "design" / "trolley.json"


def integrator_call(design, case: str, seed: int):
    """The integrator call ``simulate(design, case, seed)`` makes, as a closure."""
    scenario = build_scenario(design, case)
    run_design = scenario.apply_to_design(design)
    cl, integ = simulation.build(run_design, scenario, run_design.observer_form)
    N = run_design.steps
    q = cl.parameter_values(run_design, scenario)
    yd = integ.reference_grid(N, q)[0] if scenario.noise is not None else None
    noise, arrival = scenario.sample(np.random.default_rng(seed), N, yd)
    s0 = cl.initial_state(run_design)
    return lambda: integ.run(s0, 0.0, N, noise, arrival, float(run_design.x0[0]),
                             bound=run_design.divergence_bound, parameters=q, signals=True)


def single_run_overhead(design, case: str, repeat: int) -> dict:
    """Medians (s): simulate, its integrator call made alone, their paired difference, and simulate
    minus the integrator call inside it (interleaved, ``repeat`` times)."""
    call = integrator_call(design, case, 0)
    whole = lambda: simulate(design, case, seed=0)  # noqa: E731
    whole(), call()  # warm-up
    sink: dict = {}
    original = _timing(integrator.RK4Integrator, "run", sink)
    t_sim, t_int, inside = [], [], []
    try:
        for _ in range(repeat):
            sink.clear()
            t0 = time.perf_counter()
            whole()
            t1 = time.perf_counter()
            inside.append(t1 - t0 - sink["run"])
            call()
            t2 = time.perf_counter()
            t_sim.append(t1 - t0)
            t_int.append(t2 - t1)
    finally:
        integrator.RK4Integrator.run = original
    return {"simulate": statistics.median(t_sim), "integrator": statistics.median(t_int),
            "paired": statistics.median(a - b for a, b in zip(t_sim, t_int)), "inside": statistics.median(inside)}


def _timing(cls, name: str, sink: dict):
    """Wrap ``cls.name`` so that each call adds its wall time to ``sink[name]``; returns the original."""
    original = getattr(cls, name)

    def timed(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            sink[name] = sink.get(name, 0.0) + time.perf_counter() - t0

    setattr(cls, name, timed)
    return original


def ensemble_overhead(design, case: str, runs: int, repeat: int) -> dict:
    """Medians (s) of the ensemble call, of its run_batch call and of the compiled batch call inside."""
    rows = [{"controller.lambda": float(lam)} for lam in np.linspace(0.005, 0.02, runs)]
    sink: dict = {}
    wrapped = [(compiled.CompiledBackend, "batch"), (integrator.RK4Integrator, "run_batch")]
    originals = [_timing(cls, name, sink) for cls, name in wrapped]
    try:
        ensemble(design, rows, case=case, progress=False)  # warm-up (builds)
        samples: dict = {}
        for _ in range(repeat):
            sink.clear()
            t0 = time.perf_counter()
            ensemble(design, rows, case=case, progress=False)
            sink["ensemble"] = time.perf_counter() - t0
            for key, value in sink.items():
                samples.setdefault(key, []).append(value)
    finally:
        for (cls, name), original in zip(wrapped, originals):
            setattr(cls, name, original)
    return {key: statistics.median(values) for key, values in samples.items()}


def generator_time(steps: int, runs: int, repeat: int) -> float:
    """Median (s) of drawing every run's N+1 normal numbers from its own seeded generator, as case D does."""
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for seed in range(runs):
            np.random.default_rng(seed).standard_normal(steps + 1)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=101, help="interleaved repetitions of part 1 (median)")
    ap.add_argument("--runs", type=int, default=100, help="runs of the ensemble in part 2")
    ap.add_argument("--ensemble-repeat", type=int, default=5, help="repetitions of part 2 (median)")
    args = ap.parse_args()
    design = load_design(DESIGN)
    print(f"trolley design, {design.steps} RK4 steps per run")
    print("1. one simulate() call above the integrator call it makes (target <= 0.3 ms):")
    for case in ("A", "D"):
        t = single_run_overhead(design, case, args.repeat)
        print(f"   case {case}: simulate {t['simulate'] * 1e3:.2f} ms, integrator alone {t['integrator'] * 1e3:.2f} ms; "
              f"above it {t['paired'] * 1e3:.3f} ms (median of paired differences), "
              f"{t['inside'] * 1e3:.3f} ms (simulate minus the integrator call inside it)")
    print(f"2. Python per run of an ensemble of {args.runs} runs (target <= 50 µs), µs/run:")
    for case in ("A", "D"):
        t = ensemble_overhead(design, case, args.runs, args.ensemble_repeat)
        per = lambda seconds: seconds / args.runs * 1e6  # noqa: E731
        c = t["batch"]
        print(f"   case {case}: ensemble {t['ensemble'] * 1e3:.1f} ms, compiled batch {c * 1e3:.1f} ms (the runs and "
              f"their §9 metrics); Python {per(t['ensemble'] - c):.0f} µs/run = run_batch's own "
              f"{per(t['run_batch'] - c):.0f} + the rest (rows, draws, table) {per(t['ensemble'] - t['run_batch']):.0f}")
        if build_scenario(design, case).draws:
            g = generator_time(design.steps, args.runs, args.ensemble_repeat)
            print(f"      (for comparison: NumPy's generator in Python, default_rng(seed).standard_normal(N+1) one run "
                  f"after the other, takes {per(g):.0f} µs/run; the batch draws in its threads when the library has "
                  "NumPy's distributions)")


if __name__ == "__main__":
    main()
