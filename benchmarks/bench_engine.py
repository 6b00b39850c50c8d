"""Benchmark: the engine's targets (issue "One engine, described once"), every ratio measured in this run.

1. One trolley run, case A, T = 1 s, dt = 1e-4 s (10 000 RK4 steps), against the hand-written Numba kernels
   of ``bench_ensemble.py`` (the same equations; their y equals fuzzyhinf's bit for bit):
   fuzzyhinf with the v1 laws (``g_regressor = "spec"``, no step projection) against the v1 kernel
   (target ≤ 1.2), fuzzyhinf's v2 defaults against the v2 kernel, and fuzzyhinf v2 / v1 (target ≤ 1.15).
   Each time is the median of interleaved rounds of the thread's CPU time (``time.thread_time``), so that
   another process on the machine slows neither side alone.
2. The 100-run trolley λ sweep: ``fuzzyhinf.ensemble`` on 2 threads against the Numba ``prange`` kernel on 2
   threads (target ≤ 1.0; wall time, medians of interleaved rounds).
3. Cold builds from an empty library cache: the driver (compiled once per machine), then the trolley's
   and the third-order design's closed loops (targets ≤ 1.0 s and ≤ 3 s), and their lane variants.
4. A fresh process: ``import fuzzyhinf; fuzzyhinf.simulate("design/trolley.json")`` with a warm cache
   against ``import numpy, scipy.linalg, casadi`` (target ≤ 2).
5. ``fuzzyhinf tune design/third_order.json --trials 30 --seed 0`` from an empty cache: total time (target ≤
   60 s) and the time to its first "compiling" progress line (target ≤ 2 s).

6. Issue #30's targets, in this process: ``simulate(design/trolley.json, "A")`` against the constant-folded
   Numba kernel of ``bench_engine_split.py`` at T = 1 s (target ≤ 1.2) and T = 0.1 s (≤ 1.5), a keyword
   override ``simulate(d, "A", T=...)`` against the same run with T in the design (≤ 1.05), and the 100-run
   ensemble against Numba ``prange`` (≤ 0.7); the split of a run (``bench_engine_split.py`` has the
   before/after comparison).
7. The generated C's branches (``engine/cblocks.py``: ``if_else_zero`` of one condition and the arm only they
   use as one C branch) on and off: the integrator alone, trolley and third order, interleaved.

Needs numba (``pip install -e .[bench]``).  Run from the repository root::

    python benchmarks/bench_engine.py [--repeat 7] [--parts 1,2,3,4,5,6,7]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import bench_ensemble as be  # noqa: E402  (the Numba kernels)
from bench_engine_split import interleaved  # noqa: E402  (median of interleaved rounds)

import fuzzyhinf  # noqa: E402
from fuzzyhinf.closedloop import ClosedLoop  # noqa: E402
from fuzzyhinf.design import load_design  # noqa: E402
from fuzzyhinf.engine import RK4Integrator  # noqa: E402
from fuzzyhinf.scenarios import build_scenario  # noqa: E402

V1 = {"adaptation": {"g_regressor": "spec", "step_projection": False}}


def engine_run(design):
    """A function running ``design``'s case-A loop once through the compiled engine, and its y."""
    scenario = build_scenario(design, "A")
    cl = ClosedLoop(design, scenario)
    integ = RK4Integrator(cl, design.dt, compile=True)
    N, q, s0 = design.steps, cl.parameter_values(), cl.initial_state()
    nu, ar = np.zeros(N + 1), np.ones(N + 1)
    y = integ.run(s0, 0.0, N, nu, ar, float(design.x0[0]), bound=design.divergence_bound, parameters=q,
                  signals=True).signals["y"]
    return (lambda: integ.run(s0, 0.0, N, nu, ar, float(design.x0[0]), bound=design.divergence_bound,
                              parameters=q)), y


def numba_run(design, kernel):
    s0, pars, N, dt, bound, centres, widths, af, bf, cf = be.numba_inputs(design, [float(design.lam)])
    if kernel is be.nb_run_v1:
        s0 = s0[:5 + 3 * be.M_RULES]  # no z_g bank
    y, final = np.empty(N + 1), np.empty(s0.size)
    kernel(s0, pars[0], N, dt, bound, centres, widths, af, bf, cf, y, final)
    return (lambda: kernel(s0, pars[0], N, dt, bound, centres, widths, af, bf, cf, y, final)), y


def instructions_per_step(design) -> tuple:
    """CasADi instructions of one RK4 step of ``design``'s case-A loop: (4 stages, the step projection)."""
    cl = ClosedLoop(design, build_scenario(design, "A"))
    proj = cl.step_projection_parametric
    return 4 * cl.stage_parametric.n_instructions(), (proj.n_instructions() if proj is not None else 0)


def part1(repeat: int) -> None:
    print("1. one trolley run, case A, 10 000 steps (median thread CPU time)")
    v2 = load_design("design/trolley.json")
    v1 = v2.with_changes(V1)
    runs = {}
    for label, design, kernel in (("fuzzyhinf v1", v1, None), ("Numba v1", v1, be.nb_run_v1),
                                  ("fuzzyhinf v2", v2, None), ("Numba v2", v2, be.nb_run)):
        runs[label] = engine_run(design) if kernel is None else numba_run(design, kernel)
    for law in ("v1", "v2"):
        same = np.array_equal(runs[f"fuzzyhinf {law}"][1], runs[f"Numba {law}"][1])
        print(f"   {law}: fuzzyhinf y == Numba y bit for bit: {same}")
    t = interleaved({k: f for k, (f, _) in runs.items()}, repeat)
    for k, v in t.items():
        print(f"   {k:14s} {v * 1e3:8.2f} ms")
    print(f"   fuzzyhinf v1 / Numba v1: {t['fuzzyhinf v1'] / t['Numba v1']:.2f}  (target <= 1.2)")
    print(f"   fuzzyhinf v2 / Numba v2: {t['fuzzyhinf v2'] / t['Numba v2']:.2f}")
    print(f"   fuzzyhinf v2 / fuzzyhinf v1: {t['fuzzyhinf v2'] / t['fuzzyhinf v1']:.2f}  (target <= 1.15)")
    print(f"   Numba v2 / Numba v1: {t['Numba v2'] / t['Numba v1']:.2f}")
    (s1, p1), (s2, p2) = instructions_per_step(v1), instructions_per_step(v2)
    print(f"   CasADi instructions per step: v1 {s1} (4 stages) + {p1} (projection), v2 {s2} + {p2}: "
          f"ratio {(s2 + p2) / (s1 + p1):.2f}")


def part2(repeat: int) -> None:
    print("2. the 100-run trolley lambda sweep on 2 threads (median wall time)")
    design = load_design(be.DESIGN)
    lambdas = np.linspace(0.005, 0.02, 100)
    inputs = be.numba_inputs(design, lambdas)
    be.numba_sweep(inputs)
    t = interleaved({"ensemble": lambda: be.ensemble_sweep(design, lambdas),
                     "numba": lambda: be.numba_sweep(inputs)}, repeat, clock=time.perf_counter)
    print(f"   ensemble {t['ensemble'] * 1e3:.1f} ms, Numba prange {t['numba'] * 1e3:.1f} ms: "
          f"ratio {t['ensemble'] / t['numba']:.2f}  (target <= 1.0)")


def _timed_build(design, cache, lanes=False) -> float:
    scenario = build_scenario(design, "A")
    t = time.perf_counter()
    RK4Integrator(ClosedLoop(design, scenario), design.dt, compile=True, cache=cache, lanes=lanes)
    return time.perf_counter() - t


def source_sizes() -> None:
    """Characters of the generated C of each design's case-A model library (scalar; with the lane functions)."""
    from fuzzyhinf.engine import cstep
    from fuzzyhinf.engine.integrator import step_model
    for name in ("trolley", "third_order"):
        design = load_design(f"design/{name}.json")
        model = step_model(ClosedLoop(design, build_scenario(design, "A")))
        print(f"   {name}: generated C {len(cstep.model_source(model)):,} characters; with the lane functions "
              f"{len(cstep.model_source(model, lanes=True)):,}")


def part3() -> None:
    print("3. cold builds (an empty cache folder; wall time of closed loop + C + compile + load)")
    source_sizes()
    with tempfile.TemporaryDirectory() as cache:
        from fuzzyhinf.engine import find_compiler, native
        t = time.perf_counter()
        native.driver(find_compiler(), cache)
        print(f"   the driver (once per machine and cache): {time.perf_counter() - t:.2f} s")
        for name, target in (("trolley", 1.0), ("third_order", 3.0)):
            design = load_design(f"design/{name}.json")
            scalar = _timed_build(design, cache)
            lanes = _timed_build(design, cache, lanes=True)
            print(f"   {name}: {scalar:.2f} s (target <= {target:g} s); with the lane functions {lanes:.2f} s")


def _fresh(code: str, env=None) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env)
    return time.perf_counter() - t


def part4(repeat: int) -> None:
    print("4. a fresh process (median wall time)")
    fuzzyhinf.simulate("design/trolley.json")  # warm the cache
    sim = "import fuzzyhinf; fuzzyhinf.simulate('design/trolley.json')"
    bare = "import numpy, scipy.linalg, casadi"
    t = interleaved({"bare": lambda: _fresh(bare), "simulate": lambda: _fresh(sim)}, repeat, clock=time.perf_counter)
    print(f"   import numpy, scipy.linalg, casadi: {t['bare']:.2f} s; import fuzzyhinf + first simulate: "
          f"{t['simulate']:.2f} s; ratio {t['simulate'] / t['bare']:.2f}  (target <= 2)")


def part5() -> None:
    print("5. fuzzyhinf tune design/third_order.json --trials 30 --seed 0 from an empty cache")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FUZZYHINF_CACHE=str(Path(tmp) / "cache"))
        cmd = [sys.executable, "-m", "fuzzyhinf.cli", "tune", "design/third_order.json", "--trials", "30", "--seed",
               "0", "-o", str(Path(tmp) / "t.json")]
        t0 = time.perf_counter()
        first = None
        with subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env) as proc:
            for line in proc.stderr:
                if first is None and "compiling" in line:
                    first = time.perf_counter() - t0
        total = time.perf_counter() - t0
        print(f"   total {total:.1f} s (target <= 60 s); first 'compiling' line after "
              f"{first if first is not None else float('nan'):.2f} s (target <= 2 s); exit {proc.returncode}")


def part6(repeat: int) -> None:
    import bench_engine_split as split

    print("6. issue #30: simulate against the constant-folded Numba kernel (median thread CPU time; the ensemble "
          "process CPU time)")
    result = split.probe(repeat)
    for T, target in ((1.0, 1.2), (0.1, 1.5), (5.0, None)):
        s = split.split(result[f"T={T:g}"])
        goal = f" (target <= {target:g})" if target else ""
        print(f"   T = {T:g} s: simulate / folded {s['simulate/folded']:.2f}{goal}; stage / folded "
              f"{s['stage/folded']:.2f}; keyword / file {s['keyword/simulate']:.3f} (target <= 1.05); split ms: "
              f"stage {s['stage'] * 1e3:.3f}, storage {s['storage'] * 1e3:.3f}, Python {s['Python'] * 1e3:.3f}, "
              f"per call {s['per call'] * 1e3:.3f}; folded y == simulate y: {result[f'T={T:g}']['bitwise']}")
    e = result["ensemble"]
    print(f"   100-run ensemble / Numba prange: {e['ensemble'] / e['prange']:.2f} (target <= 0.7)")


def _branch_variants(design, cache) -> dict:
    """Integrator runs of ``design`` (case A) with the generated C's branches on and off."""
    from fuzzyhinf.engine import csource
    scenario = build_scenario(design, "A")
    cl = ClosedLoop(design, scenario)
    original, runs = csource.sx_function, {}
    N, q, s0 = design.steps, cl.parameter_values(), cl.initial_state()
    nu, ar = np.zeros(N + 1), np.ones(N + 1)
    for label, on in (("branches", True), ("straight", False)):
        csource.sx_function = lambda *a, _on=on, **k: original(*a, **dict(k, branches=_on))
        try:
            integ = RK4Integrator(cl, design.dt, compile=True, cache=cache)
        finally:
            csource.sx_function = original
        runs[label] = (lambda i=integ: i.run(s0, 0.0, N, nu, ar, float(design.x0[0]), bound=design.divergence_bound,
                                             parameters=q, signals=True))
    return runs


def part7(repeat: int) -> None:
    print("7. the generated C's branches on and off (integrator alone, median thread CPU time, interleaved)")
    with tempfile.TemporaryDirectory() as cache:
        for name in ("trolley", "third_order"):
            runs = _branch_variants(load_design(f"design/{name}.json"), cache)
            a, b = runs["branches"](), runs["straight"]()
            same = np.array_equal(a.states, b.states) and all(np.array_equal(a.signals[k], b.signals[k])
                                                               for k in a.signals)
            t = interleaved(runs, 3 * repeat)
            print(f"   {name}: branches {t['branches'] * 1e3:.2f} ms, straight {t['straight'] * 1e3:.2f} ms: "
                  f"ratio {t['branches'] / t['straight']:.3f}; bitwise equal: {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--parts", default="1,2,3,4,5,6,7")
    args = ap.parse_args()
    parts = {int(p) for p in args.parts.split(",")}
    print(f"fuzzyhinf {fuzzyhinf.__version__}, numpy {np.__version__}, numba {be.numba.__version__}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    for k, fn in ((1, lambda: part1(args.repeat)), (2, lambda: part2(args.repeat)), (3, part3),
                  (4, lambda: part4(args.repeat)), (5, part5), (6, lambda: part6(args.repeat)),
                  (7, lambda: part7(args.repeat))):
        if k in parts:
            fn()


if __name__ == "__main__":
    main()
