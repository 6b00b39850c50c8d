"""Batches in SIMD lanes against one run at a time, and what the lane functions cost to compile.

For each shipped design (case A, its own horizon), one ``RK4Integrator(..., lanes=True)``
runs R = 16 runs (λ spread over [0.5, 2]× the design's) with ``run_batch(..., lanes=True)``
and ``lanes=False`` on 1 and on 2 threads, interleaved, median of ``--repeat`` rounds; the
script checks that both give the same signals, metrics and final states bit for bit and
prints the ratio.  Then it compiles the trolley's case-A library into an empty cache folder
with and without the lane functions (median of 3) -- the price of ``lanes=True``.

Run from the repository root: ``python benchmarks/bench_lanes.py [--runs R] [--repeat K]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fuzzyhinf import load_design  # noqa: E402
from fuzzyhinf.closedloop import ClosedLoop  # noqa: E402
from fuzzyhinf.engine.integrator import RK4Integrator  # noqa: E402
from fuzzyhinf.scenarios import build_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def closed_loop(name: str):
    design = load_design(ROOT / "design" / f"{name}.json")
    scenario = build_scenario(design, "A")
    run_design = scenario.apply_to_design(design)
    return ClosedLoop(run_design, scenario), run_design


def batch_inputs(cl, design, runs: int):
    q = np.tile(cl.parameter_values(design), (runs, 1))
    q[:, cl.parameter_names.index("lambda")] *= np.linspace(0.5, 2.0, runs)
    return np.tile(cl.initial_state(design), (runs, 1)), q


def compare(name: str, runs: int, repeat: int) -> None:
    cl, design = closed_loop(name)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True)
    s0, q = batch_inputs(cl, design, runs)
    N = design.steps

    def call(lanes, threads):
        return integ.run_batch(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), s0[:, 0], bound=design.divergence_bound,
                               parameters=q, signals=("y",), metrics=True, threads=threads, lanes=lanes)

    a, b = call(True, 2), call(False, 2)
    same = (np.array_equal(a.signals["y"], b.signals["y"]) and np.array_equal(a.metrics, b.metrics, equal_nan=True)
            and np.array_equal(a.final_states, b.final_states))
    for threads in (1, 2):
        times: dict = {True: [], False: []}
        for _ in range(repeat):
            for lanes in (True, False):
                t0 = time.perf_counter()
                call(lanes, threads)
                times[lanes].append(time.perf_counter() - t0)
        t_l, t_s = statistics.median(times[True]), statistics.median(times[False])
        print(f"  {name:14s} {threads} thread(s): lanes {t_l * 1e3:7.1f} ms, one run at a time {t_s * 1e3:7.1f} ms "
              f"({runs} runs of {N} steps): {t_s / t_l:.2f}x; bitwise equal: {same}")


def compile_times(repeat: int) -> None:
    cl, design = closed_loop("trolley")
    for lanes in (False, True):
        samples = []
        for _ in range(repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                RK4Integrator(cl, design.dt, compile=True, cache=tmp, lanes=lanes)
                samples.append(time.perf_counter() - t0)
        print(f"  trolley case A, cold cache, lanes={lanes}: {statistics.median(samples):.2f} s to generate, "
              "compile and load")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"1. run_batch of {args.runs} runs, lanes=True against lanes=False (median of {args.repeat}):")
    for name in ("trolley", "third_order", "rate_actuator"):
        compare(name, args.runs, args.repeat)
    print("2. the price: compile time")
    compile_times(3)


if __name__ == "__main__":
    main()
