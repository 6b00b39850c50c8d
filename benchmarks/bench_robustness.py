"""Benchmark: robustness certificates (issue #20) — ``robustness`` against ``montecarlo``, and the
worst-case search's cost per evaluation against a batch run.

One process, every ratio measured in this one run, on the trolley (``design/trolley.json``, T = 1 s,
dt = 1e-4 s: 10 000 RK4 steps a run) over ±20 % of m, k and f, case A:

1. ``--runs`` runs (default 10 000) on a 2-worker Dask LocalCluster (cluster start included), each
   command into a fresh folder, interleaved in the order montecarlo, robustness:

   a. ``fuzzyhinf montecarlo --method random --dask-workers 2`` (its parts, envelopes and report);
   b. ``fuzzyhinf robustness --require 'MSE<=0.14' --worst-case-trials 0 --dask-workers 2`` (the same
      runs: plain Monte Carlo draws, run i with seed i; its parts, the bound and the report).

   Prints the runs/s of each and the ratio robustness / montecarlo (the cost of the certificate's
   plumbing over the ensemble's: ≈ 1 expected, the runs dominate).
2. In this process (``--threads``, default 2): the worst-case search — ``--trials`` evaluations
   (default 64), one CMA-ES generation of ``popsize(3) = 8`` points per batch call — against one
   batch call of 256 Monte Carlo runs.  Prints the seconds per evaluation of each and their ratio
   (what a search evaluation costs over a run of a large batch: the per-call overhead of a small
   batch, the sampler, and the lanes and threads a batch of 8 cannot fill).

Run from the repository root::

    python benchmarks/bench_robustness.py [--runs 10000] [--trials 64] [--threads 2]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VARY = {"plant.params.m": "uniform(0.8,1.2)", "plant.params.k": "uniform(8,12)", "plant.params.f": "uniform(160,240)"}


def _vary_args() -> list:
    return [a for path, dist in VARY.items() for a in ("--vary", f"{path}={dist}")]


def part_1(runs: int, folder: Path) -> dict:
    """Wall time of montecarlo and robustness over the same runs on 2 local Dask workers."""
    from fuzzyhinf.cli import main

    design = str(ROOT / "design" / "trolley.json")
    common = [design, *_vary_args(), "--runs", str(runs), "--dask-workers", "2", "--no-progress"]
    out = {}
    for name, argv in (("montecarlo", ["montecarlo", *common, "--method", "random"]),
                       ("robustness", ["robustness", *common, "--require", "MSE<=0.14", "--worst-case-trials", "0"])):
        target = folder / name
        shutil.rmtree(target, ignore_errors=True)
        start = time.perf_counter()
        code = main([*argv, "-o", str(target)])
        out[name] = time.perf_counter() - start
        if code not in (0, 1):
            raise SystemExit(f"{name} exited {code}")
    return out


def part_2(trials: int, threads: int) -> dict:
    """Seconds per evaluation of the search and of a 256-run batch, in this process."""
    import fuzzyhinf as fh
    from fuzzyhinf.certificates import popsize

    design = fh.load_design(ROOT / "design" / "trolley.json")
    table = fh.sample(design, VARY, 256, "random", 0)
    fh.ensemble(design, table.iloc[:8], "A", signals=(), progress=False, threads=threads)  # build once
    start = time.perf_counter()
    fh.ensemble(design, table, "A", signals=(), progress=False, threads=threads)
    batch = (time.perf_counter() - start) / len(table)
    start = time.perf_counter()
    r = fh.robustness(design, VARY, 8, "MSE<=0.14", worst_case_trials=trials, threads=threads, chunk_size=8)
    whole = time.perf_counter() - start
    start = time.perf_counter()  # the same 8 Monte Carlo runs (one batch call) alone, to take them out
    fh.robustness(design, VARY, 8, "MSE<=0.14", worst_case_trials=0, threads=threads, chunk_size=8)
    mc = time.perf_counter() - start
    evaluations = r.results["A"]["worst_search"]["evaluations"]
    return {"batch": batch, "search": (whole - mc) / evaluations, "evaluations": evaluations,
            "popsize": popsize(len(VARY))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10000)
    parser.add_argument("--trials", type=int, default=64)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    os.environ.setdefault("FUZZYHINF_THREADS", "1")  # the Dask workers: one thread each
    with tempfile.TemporaryDirectory() as tmp:
        t = part_1(args.runs, Path(tmp))
    print(f"1. {args.runs} trolley runs (T = 1 s) on 2 local Dask workers, cluster start included:")
    for name, seconds in t.items():
        print(f"   {name:10s} {seconds:8.1f} s  {args.runs / seconds:7.1f} runs/s")
    print(f"   robustness / montecarlo time: {t['robustness'] / t['montecarlo']:.3f}")
    s = part_2(args.trials, args.threads)
    print(f"2. worst-case search, {s['evaluations']} evaluations in generations of {s['popsize']}, "
          f"{args.threads} threads:")
    print(f"   batch of 256 runs  {1e3 * s['batch']:8.2f} ms a run")
    print(f"   search             {1e3 * s['search']:8.2f} ms an evaluation")
    print(f"   search / batch: {s['search'] / s['batch']:.2f}")


if __name__ == "__main__":
    main()
