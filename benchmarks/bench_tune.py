"""Benchmark: tuning throughput (issue #9, item 5) — trials/s of ``fuzzyhinf.tune`` on the trolley over A–G.

Run from the repository root::

    FUZZYHINF_THREADS=2 python benchmarks/bench_tune.py [--trials 500] [--workers 2] [--seed 0]

Prints, in this one process:

1. the calibration of the machine at this moment: the median wall time of
   one trolley case-A run (``fuzzyhinf.simulate``, 10 000 RK4 steps) and of
   a batch of 14 case-A runs on ``--workers`` threads (``fuzzyhinf.ensemble``),
   hence the simulation time of one trial (7 cases) in batches of that size
   and the trials/s that it allows without pruning;
2. ``fuzzyhinf.tune(design/trolley.json, trials=N, seed=S, workers=W)``
   (default objective ``MSE + 0.1*J2``, cases A–G, TPE, in-memory study),
   timed from the call to its return with the optimiser's own cost
   included: trials/s over the N trials (target ≥ 20 on 2 cores), the
   counts (complete, pruned, infeasible) and where the time went
   (``Tuning.timings``: simulation = the batch calls, inputs = designs and
   parameter columns per case, checks = candidate designs and the §7
   screen, sampler = Optuna ask/suggest/tell, build = closed loops and
   libraries per α and case, other = the rest: start-design runs, the
   final exact check, writing nothing).

The compiled libraries of the α choices are built on the first run (cached
on disk); run the script twice and quote the second run (the first line
says how long the builds took).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import median_time  # noqa: E402

import fuzzyhinf  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def calibrate(design, workers: int) -> dict:
    """Seconds of one case-A run and of a batch of 14 on ``workers`` threads."""
    single, _ = median_time(lambda: fuzzyhinf.simulate(design, "A"), repeat=3)
    rows = [{"controller.lambda": 0.01 * (1 + i / 100)} for i in range(14)]
    batch, _ = median_time(lambda: fuzzyhinf.ensemble(design, rows, "A", signals=(), threads=workers,
                                                      progress=False), repeat=3)
    return {"single": single, "batch14": batch}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    design = fuzzyhinf.load_design(ROOT / "design" / "trolley.json")
    cal = calibrate(design, args.workers)
    per_trial = cal["batch14"] / 2  # 14 runs = 2 trials of 7 cases
    print(f"machine now: one trolley run {cal['single'] * 1e3:.1f} ms; 14 runs on {args.workers} threads "
          f"{cal['batch14'] * 1e3:.0f} ms -> {per_trial * 1e3:.1f} ms of simulation per trial of 7 cases in batches "
          f"of this size, {1 / per_trial:.1f} trials/s from the simulation alone (tune's batches of 16 trials fill "
          "the SIMD lanes better) "
          f"(os.cpu_count() = {os.cpu_count()}, load average {os.getloadavg()[0]:.2f})")
    start = time.perf_counter()
    r = fuzzyhinf.tune(design, trials=args.trials, seed=args.seed, workers=args.workers)
    total = time.perf_counter() - start
    t = r.timings
    other = total - sum(t[k] for k in ("simulation", "inputs", "checks", "sampler", "build"))
    print(f"tune: {args.trials} trials in {total:.1f} s = {args.trials / total:.2f} trials/s "
          f"(target >= 20; seed {args.seed}, {args.workers} workers, load average now {os.getloadavg()[0]:.2f})")
    print(f"  counts: {r.counts}; reasons: {r.reasons}")
    print(f"  best normalised objective {r.value:.6g} (trial {r.best_trial}) from {r.start_value:.6g} (each metric "
          f"divided by the starting design's, summed over the cases)")
    print("  time: " + ", ".join(f"{k} {t[k]:.1f} s ({100 * t[k] / total:.0f} %)"
                                 for k in ("simulation", "inputs", "checks", "sampler", "build"))
          + f", other {other:.1f} s ({100 * other / total:.0f} %)")
    runs = sum(1 for tr in r.study.trials for _ in tr.user_attrs.get("fuzzyhinf", {}).get("metrics", {}))
    print(f"  simulation per complete-case run: {t['simulation'] / max(runs, 1) * 1e3:.1f} ms wall "
          f"({runs} runs in complete trials; pruned and infeasible trials ran fewer)")


if __name__ == "__main__":
    main()
