"""Benchmark: the generated C of two revisions, compiled and run by one driver in one process (issue #30, item 1).

The per-rule loops change only the model library's C.  For each design (the
trolley, 27 rules; the third-order design, 81 rules; case A, v2 defaults)
this script writes that C with revision ``--before`` (its fuzzyhinf,
exported with ``git archive``, in a subprocess) and with this checkout, then
in this one process compiles both with the engine's flags and runs them
through this checkout's driver, so that the two differ in their C alone:

* the size of the C: characters and lines, scalar and with the lane functions;
* the compile time of each source (gcc and loading, an empty cache; median of
  ``--builds`` runs, the revisions alternating; the lane variant too);
* a single run as ``simulate`` asks it of the engine (``RK4Integrator.run``:
  trajectory, the 18 signals, the §9 metrics; T = 1 s, 10 000 steps) and a
  batch of 8 runs in SIMD lanes on one thread (``run_batch``, y kept): the
  calling thread's CPU time, median of ``--repeat`` rounds, the revisions
  interleaved in every round (another process on the machine slows neither
  side alone), in ``--processes`` fresh processes (a process on a shared VM
  sometimes runs its compiled code slower for its whole life); the ratio this
  checkout / before of each process and their median;
* whether the two give the same states, signals and metrics bit for bit;
* the exported controller's C (``fuzzyhinf.export.ccode.generated_code``, CasADi's code generator; this
  checkout builds it with the per-rule Functions written out) in characters, and in this checkout
  with the per-rule calls kept;
* a run in CasADi's virtual machine (``compile=False``, T = 0.05 s) with the per-rule calls written
  out (what the virtual-machine backend runs) and with the calls kept, interleaved.

The two revisions must share the C interface of ``engine/abi.py`` (checked:
``FZH_ABI``).  Needs no numba.  Run from the repository root::

    python benchmarks/bench_loops.py --before 3f8dea9 [--repeat 15] [--builds 5] [--processes 3]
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

DESIGNS = ("trolley", "third_order")
GENERATE = """
import sys
from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine import abi, cstep
from fuzzyhinf.engine.integrator import step_model
from fuzzyhinf.scenarios import build_scenario
out = sys.argv[1]
import re
print(re.search(r"#define FZH_ABI\s+(\S+)", abi.header()).group(1))
from fuzzyhinf.controller_part import ControllerPart
from fuzzyhinf.export.ccode import generated_code
for name in sys.argv[2].split(","):
    d = load_design(f"design/{name}.json")
    model = step_model(ClosedLoop(d, build_scenario(d, "A")))
    for lanes in (0, 1):
        with open(f"{out}/{name}-{lanes}.c", "w") as f:
            f.write(cstep.model_source(model, lanes=bool(lanes)))
    with open(f"{out}/{name}-export.c", "w") as f:
        f.write(generated_code(ControllerPart(d), "fzh")[0])
"""


def sources(tree: Path | None, out: Path) -> str:
    """Write the designs' model-library C of the fuzzyhinf in ``tree`` (None: this checkout) to ``out``; its ABI."""
    out.mkdir()
    env = dict(os.environ, PYTHONPATH=str(tree or Path.cwd()))
    done = subprocess.run([sys.executable, "-c", GENERATE, str(out), ",".join(DESIGNS)], check=True, env=env,
                          cwd=tree or Path.cwd(), capture_output=True, text=True)
    return done.stdout.split()[0]


def integrators(design, folder: Path, cache: Path, lanes: bool):
    """This checkout's RK4Integrator of ``design`` (case A) on the C in ``folder``; and its build seconds."""
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.engine import RK4Integrator, cstep
    from fuzzyhinf.scenarios import build_scenario

    cl = ClosedLoop(design, build_scenario(design, "A"))
    original = cstep.model_source
    text = (folder / f"{design.name}-{int(lanes)}.c").read_text()
    cstep.model_source = lambda model, lanes=False: text
    try:
        t = time.perf_counter()
        integ = RK4Integrator(cl, design.dt, compile=True, cache=str(cache), lanes=lanes)
        return cl, integ, time.perf_counter() - t
    finally:
        cstep.model_source = original


def exported_with_calls(design) -> int:
    """Characters of this checkout's exported controller C with the per-rule calls kept (not written out)."""
    import contextlib

    from fuzzyhinf import controller_part
    from fuzzyhinf.export.ccode import generated_code

    original = controller_part.rules_written_out
    controller_part.rules_written_out = contextlib.nullcontext
    try:
        return len(generated_code(controller_part.ControllerPart(design), "fzh")[0])
    finally:
        controller_part.rules_written_out = original


def virtual_machine(design, repeat: int) -> None:
    """A T = 0.05 s run in CasADi's virtual machine, the per-rule calls written out and kept (interleaved)."""
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.engine import RK4Integrator, inlining
    from fuzzyhinf.scenarios import build_scenario

    cl = ClosedLoop(design, build_scenario(design, "A"))
    N, q, s0 = 500, cl.parameter_values(), cl.initial_state()
    nu, ar = np.zeros(N + 1), np.ones(N + 1)
    runs = {}
    for label, keep in (("written out", False), ("calls", True)):
        original = inlining.written_out_model
        if keep:
            inlining.written_out_model = lambda model: model
        try:
            integ = RK4Integrator(cl, design.dt, compile=False)
            integ.run(s0, 0.0, 1, nu, ar, float(design.x0[0]), bound=design.divergence_bound,
                      parameters=q)  # the runner is built on first use
        finally:
            inlining.written_out_model = original
        runs[label] = lambda integ=integ: integ.run(s0, 0.0, N, nu, ar, float(design.x0[0]),
                                                    bound=design.divergence_bound, parameters=q)
    t = interleaved(runs, max(3, repeat // 3))
    print(f"   CasADi's virtual machine, {N} steps: per-rule calls written out {t['written out'] * 1e3:.1f} ms, kept "
          f"{t['calls'] * 1e3:.1f} ms: {t['calls'] / t['written out']:.2f} times")


def interleaved(funs: dict, repeat: int) -> dict:
    for f in funs.values():
        f()
    samples: dict = {k: [] for k in funs}
    for _ in range(repeat):
        for k, f in funs.items():
            t = time.thread_time()
            f()
            samples[k].append(time.thread_time() - t)
    return {k: statistics.median(v) for k, v in samples.items()}


def same(a, b) -> bool:
    return (np.array_equal(a.states, b.states) and all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)
            and np.array_equal(a.metrics, b.metrics, equal_nan=True))


def timed(name: str, folders: dict, work: Path, repeat: int) -> dict:
    """This process's interleaved times (s) of a single run and a lane batch of each revision's C, and
    whether they agree bit for bit."""
    from fuzzyhinf.design import load_design

    design = load_design(f"design/{name}.json")
    runs, results = {}, {}
    for label, folder in folders.items():
        cl, integ, _ = integrators(design, Path(folder), work / f"cache-{label}-False", False)
        _, batch, _ = integrators(design, Path(folder), work / f"cache-{label}-True", True)
        N, q, s0 = design.steps, cl.parameter_values(), cl.initial_state()
        nu, ar, held, bound = np.zeros(N + 1), np.ones(N + 1), float(design.x0[0]), design.divergence_bound
        S0, Q = np.tile(s0, (8, 1)), np.tile(q, (8, 1))

        def run(integ=integ):
            return integ.run(s0, 0.0, N, nu, ar, held, bound=bound, parameters=q, signals=True, metrics=True)

        def lanes(batch=batch):
            return batch.run_batch(S0, 0.0, N, nu, ar, held, bound=bound, parameters=Q, signals=("y",), threads=1,
                                   lanes=True)
        runs[f"{label} run"], runs[f"{label} lanes"] = run, lanes
        results[label] = (run(), lanes().signals["y"])
    first = next(iter(folders))
    same_bits = all(same(results[first][0], r[0]) and np.array_equal(results[first][1], r[1]) for r in results.values())
    return dict(interleaved(runs, repeat), bitwise=same_bits)


def compare(name: str, folders: dict, work: Path, repeat: int, builds: int, processes: int) -> None:
    from fuzzyhinf.design import load_design

    design = load_design(f"design/{name}.json")
    print(f"== {name} (case A, {design.steps} steps)")
    for label, folder in folders.items():
        scalar, lanes, export = ((folder / f"{name}-{k}.c").read_text() for k in (0, 1, "export"))
        print(f"   {label}: C {len(scalar):,} characters, {scalar.count(chr(10)):,} lines; with the lane functions "
              f"{len(lanes):,} characters; the exported controller's C {len(export):,} characters")
    print(f"   this checkout, the exported controller's C with the per-rule calls kept: {exported_with_calls(design):,} "
          "characters")
    virtual_machine(design, repeat)
    seconds: dict = {(label, lanes): [] for label in folders for lanes in (False, True)}
    for b in range(builds):
        for label, folder in folders.items():
            for lanes in (False, True):
                seconds[label, lanes].append(integrators(design, folder, work / f"build-{label}-{lanes}-{b}",
                                                         lanes)[2])
    print("   compile and load, empty cache (median s): " + "; ".join(
        f"{label} {statistics.median(seconds[label, False]):.2f} (lanes {statistics.median(seconds[label, True]):.2f})"
        for label in folders))
    probes = []
    for p in range(processes):
        done = subprocess.run([sys.executable, __file__, "--probe", name, "--repeat", str(repeat), "--work",
                               str(work / f"probe-{p}")] + [f"{k}={v}" for k, v in folders.items()],
                              check=True, capture_output=True, text=True)
        probes.append(json.loads(done.stdout.strip().splitlines()[-1]))
    first, *others = folders
    print(f"   bit for bit equal in every process: {all(r['bitwise'] for r in probes)}")
    for kind, what in (("run", "single run (signals, metrics)"), ("lanes", "8 runs in lanes, 1 thread")):
        for label in others:
            ratios = [r[f"{label} {kind}"] / r[f"{first} {kind}"] for r in probes]
            ms = ", ".join(f"{k} {statistics.median(r[f'{k} {kind}'] for r in probes) * 1e3:.2f} ms" for k in folders)
            print(f"   {what}: {ms}; {label} / {first}: median {statistics.median(ratios):.3f} over {len(probes)} "
                  f"processes ({', '.join(f'{x:.3f}' for x in ratios)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="the revision to compare with (git)")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--builds", type=int, default=5)
    ap.add_argument("--processes", type=int, default=3, help="fresh processes timing the runs (ratios: medians)")
    ap.add_argument("--probe", help=argparse.SUPPRESS)  # a design: time its runs in this process (JSON)
    ap.add_argument("--work", help=argparse.SUPPRESS)
    ap.add_argument("folders", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.probe:
        folders = dict(f.split("=", 1) for f in args.folders)
        print(json.dumps(timed(args.probe, folders, Path(args.work), args.repeat)))
        return
    if not args.before:
        ap.error("--before REV is required")
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; thread CPU time")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        tree = work / "before"
        tree.mkdir()
        archive = subprocess.run(["git", "archive", args.before], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        abis = {args.before: sources(tree, work / "c-before"), "this checkout": sources(None, work / "c-after")}
        if len(set(abis.values())) != 1:
            raise SystemExit(f"the revisions have different C interfaces (FZH_ABI {abis}): compare them with "
                             "bench_engine_split.py --before instead")
        folders = {args.before: work / "c-before", "this checkout": work / "c-after"}
        for name in DESIGNS:
            compare(name, folders, work, args.repeat, args.builds, args.processes)


if __name__ == "__main__":
    main()
