"""Benchmark: the engine's targets before and after, the same probes run on two revisions in one run.

The before/after table of docs/performance.md.  Each revision is exported with
``git archive`` into a temporary folder and measured by the same probe: a
subprocess running only the public API (``fuzzyhinf.simulate``,
``fuzzyhinf.ensemble``, ``Design.with_changes``, the ``tune`` verb) with
``PYTHONPATH`` set to that folder, so the probe measures whatever engine that
revision has.  The Numba kernels of ``bench_ensemble.py`` (this checkout's)
are timed in this process.  The two revisions are measured one after the
other by the same code, and every ratio printed is of numbers taken in this
one run (run it on a quiet machine: the probes of one revision cannot be
interleaved with the other's).  The CPU-time probes (single runs, the
ensemble, the Numba kernels) run in ``--processes`` fresh processes each, the
revisions alternating, and the fastest process counts: on the project's VM a
process lands, at random, in a mode where the same compiled loop takes about
twice the CPU time for its whole life (seen for both revisions and for
Numba), which a median within one process cannot remove.

Measured, per revision:

1. one trolley case-A run (10 000 steps), ``simulate`` whole call, median thread CPU time, with the v1 laws
   (``g_regressor = "spec"``, no step projection) and the v2 defaults; against the Numba v1 kernel (target
   ≤ 1.2) and v2 / v1 (target ≤ 1.15);
2. the 100-run λ sweep with ``fuzzyhinf.ensemble`` on 2 threads against the Numba ``prange`` kernel (≤ 1.0);
3. a cold build: the first ``simulate`` of a fresh process with an empty library cache, minus the same with a
   warm cache (what compiling costs; for the engine of spec v3 it includes the driver, compiled once per
   machine): trolley (target ≤ 1 s) and third order (≤ 3 s);
4. a fresh process, ``import fuzzyhinf; fuzzyhinf.simulate("design/trolley.json")`` with a warm cache, against
   ``import numpy, scipy.linalg, casadi`` (target ≤ 2);
5. ``fuzzyhinf tune design/third_order.json --trials 30 --seed 0`` from an empty cache: total (≤ 60 s) and
   the first progress line naming what it compiles (≤ 2 s; "—" when the revision prints none).

Needs numba (``pip install -e .[bench]``) and git.  Run from the repository root::

    python benchmarks/bench_engine_compare.py --before 0f6caed [--after HEAD] [--repeat 5] [--skip-tune]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import bench_ensemble as be  # noqa: E402  (the Numba kernels)

from fuzzyhinf.design import load_design  # noqa: E402

PROBE = r"""
import json, statistics, sys, time
import numpy as np
import fuzzyhinf
from fuzzyhinf.design import load_design
repeat = int(sys.argv[1])
v2 = load_design("design/trolley.json")
v1 = v2.with_changes({"adaptation": {"g_regressor": "spec", "step_projection": False}})
out = {}
for name, d in (("v1", v1), ("v2", v2)):
    fuzzyhinf.simulate(d, "A")
samples = {"v1": [], "v2": []}
for _ in range(repeat):
    for name, d in (("v1", v1), ("v2", v2)):
        t = time.thread_time(); fuzzyhinf.simulate(d, "A"); samples[name].append(time.thread_time() - t)
out.update({k: statistics.median(v) for k, v in samples.items()})
lambdas = np.linspace(0.005, 0.02, 100)
runs = [{"controller.lambda": float(x)} for x in lambdas]
fuzzyhinf.ensemble(v2, runs, "A", signals=("y",), threads=2, progress=False)
ts = []
for _ in range(repeat):
    t = time.perf_counter(); fuzzyhinf.ensemble(v2, runs, "A", signals=("y",), threads=2, progress=False)
    ts.append(time.perf_counter() - t)
out["ensemble"] = statistics.median(ts)
print(json.dumps(out))
"""


def export(rev: str, into: Path) -> Path:
    """The tree of ``rev`` (``git archive``) in ``into``; its path."""
    into.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def run(tree: Path, args: list, cache: Path | None = None, **kw) -> subprocess.CompletedProcess:
    """``python ARGS`` in ``tree`` with that tree's package first on the path (and its own library cache)."""
    env = dict(os.environ, PYTHONPATH=str(tree), MPLBACKEND="Agg")
    if cache is not None:
        env["FUZZYHINF_CACHE"] = str(cache)
    return subprocess.run([sys.executable, *args], cwd=tree, env=env, check=True, **kw)


def wall(fun) -> float:
    t = time.perf_counter()
    fun()
    return time.perf_counter() - t


def first_simulate(tree: Path, cache: Path, design: str) -> float:
    code = f"import fuzzyhinf; fuzzyhinf.simulate('design/{design}.json')"
    return wall(lambda: run(tree, ["-c", code], cache, capture_output=True))


def cold_build(tree: Path, scratch: Path, design: str, repeat: int) -> float:
    """Median over ``repeat`` of (first simulate, empty cache) − (first simulate, that cache now warm)."""
    diffs = []
    for k in range(repeat):
        cache = scratch / f"cold-{design}-{k}"
        cold = first_simulate(tree, cache, design)
        diffs.append(cold - first_simulate(tree, cache, design))
    return statistics.median(diffs)


def fresh(tree: Path, cache: Path, repeat: int) -> tuple:
    first_simulate(tree, cache, "trolley")
    bare = [wall(lambda: run(tree, ["-c", "import numpy, scipy.linalg, casadi"])) for _ in range(repeat)]
    sim = [first_simulate(tree, cache, "trolley") for _ in range(repeat)]
    return statistics.median(sim), statistics.median(bare)


def tune(tree: Path, scratch: Path) -> tuple:
    """(total s, s to the first progress line naming a compile or None, exit code)."""
    cmd = [sys.executable, "-m", "fuzzyhinf.cli", "tune", "design/third_order.json", "--trials", "30", "--seed",
           "0", "-o", str(scratch / "t.json")]
    env = dict(os.environ, PYTHONPATH=str(tree), FUZZYHINF_CACHE=str(scratch / "tune-cache"), MPLBACKEND="Agg")
    t0 = time.perf_counter()
    first = None
    with subprocess.Popen(cmd, cwd=tree, env=env, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                          text=True) as proc:
        for line in proc.stderr:
            if first is None and "compiling" in line:
                first = time.perf_counter() - t0
    return time.perf_counter() - t0, first, proc.returncode


def numba_times(repeat: int) -> dict:
    """Median thread CPU of the v1 kernel's run and wall time of the prange sweep, this process."""
    design = load_design(be.DESIGN)
    s0, pars, N, dt, bound, centres, widths, af, bf, cf = be.numba_inputs(design, [float(design.lam)])
    s0 = s0[:5 + 3 * be.M_RULES]
    y, final = np.empty(N + 1), np.empty(s0.size)

    def one():
        be.nb_run_v1(s0, pars[0], N, dt, bound, centres, widths, af, bf, cf, y, final)

    one()
    t1 = []
    for _ in range(repeat):
        t = time.thread_time()
        one()
        t1.append(time.thread_time() - t)
    inputs = be.numba_inputs(design, np.linspace(0.005, 0.02, 100))
    be.numba_sweep(inputs)
    t2 = [wall(lambda: be.numba_sweep(inputs)) for _ in range(repeat)]
    return {"v1": statistics.median(t1), "sweep": statistics.median(t2)}


def probe(tree: Path, scratch: Path, repeat: int) -> dict:
    """The single-run and ensemble probe of one revision, in a fresh process."""
    done = run(tree, ["-c", PROBE, str(repeat)], scratch / "probe-cache", capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def numba_probe(repeat: int) -> dict:
    """:func:`numba_times` in a fresh process of this script."""
    done = subprocess.run([sys.executable, __file__, "--numba-probe", "--repeat", str(repeat)], check=True,
                          capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def fastest(samples: list) -> dict:
    """Per key, the smallest of the processes' medians."""
    return {k: min(s[k] for s in samples) for k in samples[0]}


def measure(tree: Path, scratch: Path, repeat: int, skip_tune: bool) -> dict:
    out = {}
    for design in ("trolley", "third_order"):
        out[f"build {design}"] = cold_build(tree, scratch, design, max(1, repeat // 2))
    out["fresh"], out["bare"] = fresh(tree, scratch / "fresh-cache", repeat)
    out["tune"] = (None, None, None) if skip_tune else tune(tree, scratch)
    return out


def table(revs: list, results: list, nb: dict) -> None:
    def f(x, fmt):
        return "—" if x is None else format(x, fmt)

    rows = [
        ("single run, v1 laws / Numba v1 kernel", "≤ 1.2", lambda r: f(r["v1"] / nb["v1"], ".2f")),
        ("single run, v2 defaults / v1 laws", "≤ 1.15", lambda r: f(r["v2"] / r["v1"], ".2f")),
        ("100-run ensemble / Numba prange", "≤ 1.0", lambda r: f(r["ensemble"] / nb["sweep"], ".2f")),
        ("cold build, trolley (s)", "≤ 1.0", lambda r: f(r["build trolley"], ".2f")),
        ("cold build, third order (s)", "≤ 3", lambda r: f(r["build third_order"], ".2f")),
        ("fresh process: import + first simulate / bare import", "≤ 2", lambda r: f(r["fresh"] / r["bare"], ".2f")),
        ("tune third_order, 30 trials, empty cache (s)", "≤ 60", lambda r: f(r["tune"][0], ".1f")),
        ("  first 'compiling' line (s)", "≤ 2", lambda r: f(r["tune"][1], ".2f")),
    ]
    print(f"| target | goal | {' | '.join(revs)} |")
    print("|---|---|" + "---|" * len(revs))
    for label, goal, get in rows:
        print(f"| {label} | {goal} | {' | '.join(get(r) for r in results)} |")
    print(f"\nNumba v1 kernel {nb['v1'] * 1e3:.2f} ms CPU, prange sweep {nb['sweep'] * 1e3:.0f} ms; "
          + "; ".join(f"{rev}: simulate v1 {r['v1'] * 1e3:.2f} ms, v2 {r['v2'] * 1e3:.2f} ms, ensemble "
                      f"{r['ensemble'] * 1e3:.0f} ms, bare import {r['bare']:.2f} s, fresh simulate {r['fresh']:.2f} s, "
                      f"tune exit {r['tune'][2]}" for rev, r in zip(revs, results)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="revision before (e.g. 0f6caed; required)")
    ap.add_argument("--after", default="HEAD", help="revision after (default HEAD: the committed tree)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-tune", action="store_true")
    ap.add_argument("--processes", type=int, default=3,
                    help="fresh processes per revision for the CPU-time probes (default 3; the fastest counts)")
    ap.add_argument("--numba-probe", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.numba_probe:
        print(json.dumps(numba_times(args.repeat)))
        return
    if not args.before:
        ap.error("--before REV is required")
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at the start")
    with tempfile.TemporaryDirectory() as tmp:
        revs = [args.before, args.after]
        trees, scratches = [], []
        for k, rev in enumerate(revs):
            scratches.append(Path(tmp) / f"scratch{k}")
            scratches[-1].mkdir()
            trees.append(export(rev, Path(tmp) / f"tree{k}"))
        samples = [[] for _ in revs]
        numba = []
        for _ in range(args.processes):  # the revisions (and Numba) alternate, each time in a new process
            numba.append(numba_probe(args.repeat))
            for k in range(len(revs)):
                samples[k].append(probe(trees[k], scratches[k], args.repeat))
        nb = fastest(numba)
        results = [{**fastest(samples[k]), **measure(trees[k], scratches[k], args.repeat, args.skip_tune)}
                   for k in range(len(revs))]
    table(revs, results, nb)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
