"""Benchmark: ``RK4Integrator.run_batch`` against sequential ``RK4Integrator.run`` calls.

The trolley, case A, full horizon (T = 1 s, dt = 1e-4 s: 10 000 steps), a
100-run sweep of λ = linspace(0.005, 0.02, 100) sharing one compiled loop:

1. 100 sequential ``integ.run(..., signals=True)`` calls (one ctypes call
   each, the whole (N+1) x 113 state trajectory and the 18 signals kept);
2. one ``integ.run_batch(..., signals=("y",))`` call with 1 and with 2
   threads (only y and the final state kept);

checks that every batch row equals its single run to the last bit, and
measures the per-run overhead of a batch: a batch of R runs of one step
against R single one-step ``run`` calls, and the whole-call cost of a
batch of one run.  The parameter columns are built once, outside every
timing (``ClosedLoop.parameter_values`` of ``design.with_changes``).

Prints the median wall time of repeated measurements after a warm-up, and
the ratios measured in this one process.  Run from the repository root::

    python benchmarks/bench_batch.py [--repeat 3] [--runs 100]
"""
from __future__ import annotations

import argparse
import os

import numpy as np
from timing import median_time  # benchmarks/timing.py (scripts run from the repository root)

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine.integrator import RK4Integrator
from fuzzyhinf.scenarios import build_scenario

DESIGN = "design/trolley.json"




def setup(runs: int):
    """The trolley's case-A closed loop, its compiled integrator and the inputs of a λ sweep."""
    design = load_design(DESIGN)
    scenario = build_scenario(design, "A")
    run_design = scenario.apply_to_design(design)
    cl = ClosedLoop(run_design, scenario)
    integ = RK4Integrator(cl, run_design.dt, compile=True)
    N = run_design.steps
    noise, arrival = scenario.sample(np.random.default_rng(0), N, None)  # case A: no noise, no y_d needed
    lambdas = np.linspace(0.005, 0.02, runs)
    q = np.stack([cl.parameter_values(run_design.with_changes({"controller": {"lambda": float(lam)}}))
                  for lam in lambdas])
    s0 = np.tile(cl.initial_state(run_design), (runs, 1))
    return integ, run_design, dict(s0=s0, noise=noise, arrival=arrival, held0=float(run_design.x0[0]), q=q)


def sequential(integ, design, inp, steps=None):
    N = design.steps if steps is None else steps
    return [integ.run(s0, 0.0, N, inp["noise"], inp["arrival"], inp["held0"], bound=design.divergence_bound,
                      parameters=q, signals=True) for s0, q in zip(inp["s0"], inp["q"])]


def batch(integ, design, inp, threads, steps=None):
    N = design.steps if steps is None else steps
    return integ.run_batch(inp["s0"], 0.0, N, inp["noise"][:N + 1], inp["arrival"][:N + 1], inp["held0"],
                           bound=design.divergence_bound, parameters=inp["q"], signals=("y",), threads=threads)


def bitwise_equal(singles, result) -> bool:
    return all(np.array_equal(tr.states[-1], result.final_states[r]) and
               np.array_equal(tr.signals["y"], result.signals["y"][r]) for r, tr in enumerate(singles))


def overhead(integ, design, inp, repeat: int, runs: int = 1000):
    """Per-run seconds of a batch and of single ``run`` calls, one-step runs; a one-run batch call."""
    tile = {k: (np.repeat(v, runs // len(v) + 1, axis=0)[:runs] if k in ("s0", "q") else v) for k, v in inp.items()}
    t_batch, _ = median_time(lambda: batch(integ, design, tile, 1, steps=1), repeat)
    t_single, _ = median_time(lambda: sequential(integ, design, tile, steps=1), repeat)
    one = {k: (v[:1] if k in ("s0", "q") else v) for k, v in inp.items()}
    t_call, _ = median_time(lambda: batch(integ, design, one, 1, steps=1), 20 * repeat)
    return t_batch / runs, t_single / runs, t_call


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--runs", type=int, default=100)
    args = ap.parse_args()
    integ, design, inp = setup(args.runs)
    print(f"trolley case A, T = {design.T:g} s, {design.steps} steps, {args.runs} runs (λ sweep), "
          f"{integ.state_size} states, os.cpu_count() = {os.cpu_count()}; median of {args.repeat}")
    t_seq, singles = median_time(lambda: sequential(integ, design, inp), args.repeat)
    print(f"  sequential run() x {args.runs}:      {t_seq:8.3f} s  ({t_seq / args.runs * 1e3:.2f} ms/run)")
    times = {}
    for threads in (1, 2):
        times[threads], res = median_time(lambda: batch(integ, design, inp, threads), args.repeat)
        print(f"  run_batch, {threads} thread(s):        {times[threads]:8.3f} s  "
              f"({times[threads] / args.runs * 1e3:.2f} ms/run)  bitwise equal: {bitwise_equal(singles, res)}")
    print(f"  ratio sequential / batch(1 thread):  {t_seq / times[1]:.2f}")
    print(f"  ratio sequential / batch(2 threads): {t_seq / times[2]:.2f}")
    print(f"  ratio batch(1) / batch(2 threads):   {times[1] / times[2]:.2f}")
    per_batch, per_single, call = overhead(integ, design, inp, args.repeat)
    print(f"  one-step runs, per run: batch {per_batch * 1e6:.1f} µs, single run() {per_single * 1e6:.1f} µs "
          f"(1000 runs, 1 thread; includes the C time of one step)")
    print(f"  a one-run, one-step batch call: {call * 1e6:.1f} µs")


if __name__ == "__main__":
    main()
