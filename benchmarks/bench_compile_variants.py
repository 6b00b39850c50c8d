"""Benchmark: ways of compiling the trolley's RK4 chunk (the experiments of docs/performance.md).

Times the compiled 10 000-step integrator alone (median of repeated runs
after a warm-up) for

* compiler flags: the default ``-O2 -ffp-contract=off``, ``-O3``,
  ``-O2 -march=native -fno-math-errno`` and, as an upper bound that the
  project cannot use, ``-O3 -ffast-math -march=native``;
* the RK4 step expanded into one SX expression (``Function.expand``);
* ``casadi.cse`` applied to the stage function;

and prints each time with its ratio to the default and the largest state
difference to the default run.  Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_compile_variants.py [--repeat 7]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import casadi as ca
import numpy as np

from fuzzyhinf import integrator as integ_module
from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.integrator import DEFAULT_OPTIMIZATION_FLAGS, RK4Integrator

DESIGN = "design/trolley.json"


def cse_stage(cl: ClosedLoop) -> ClosedLoop:
    """The closed loop with ``casadi.cse`` applied to its parametric stage."""
    st = cl.stage_parametric
    sx_in = st.sx_in()
    cl.stage_parametric = ca.Function(st.name(), sx_in, [ca.cse(o) for o in st.call(sx_in)],
                                      st.name_in(), st.name_out())
    return cl


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    design = load_design(DESIGN)
    N = design.steps
    variants = [
        ("default " + " ".join(DEFAULT_OPTIMIZATION_FLAGS), DEFAULT_OPTIMIZATION_FLAGS, None),
        ("-O3 -ffp-contract=off", ("-O3", "-ffp-contract=off"), None),
        ("-O2 -ffp-contract=off -march=native -fno-math-errno",
         ("-O2", "-ffp-contract=off", "-march=native", "-fno-math-errno"), None),
        ("-O3 -ffast-math -march=native (upper bound, not usable)", ("-O3", "-ffast-math", "-march=native"), None),
        ("RK4 step expanded to one SX expression", DEFAULT_OPTIMIZATION_FLAGS, "expand"),
        ("casadi.cse on the stage", DEFAULT_OPTIMIZATION_FLAGS, "cse"),
    ]
    base_time, base_states = None, None
    print(f"stage: {ClosedLoop(design).stage_parametric.n_instructions()} SX instructions, 4 per RK4 step")
    for label, flags, how in variants:
        cl = ClosedLoop(design)
        if how == "cse":
            cl = cse_stage(cl)
        original = integ_module.rk4_step_sx
        if how == "expand":
            integ_module.rk4_step_sx = lambda *a: original(*a).expand()
        try:
            with tempfile.TemporaryDirectory() as cache:
                t0 = time.perf_counter()
                integ = RK4Integrator(cl, design.dt, compile=True, cache=cache, optimization_flags=flags)
                t_build = time.perf_counter() - t0
        finally:
            integ_module.rk4_step_sx = original
        s0 = cl.initial_state()

        def run():
            return integ.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), design.x0[0]).states

        states = run()
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        if base_time is None:
            base_time, base_states = t, states
        diff = np.abs(states - base_states).max()
        print(f"{label:58s} build {t_build:5.2f} s  run {t * 1e3:6.1f} ms  "
              f"({base_time / t:4.2f}x of default)  max |state difference| {diff:.1e}")


if __name__ == "__main__":
    main()
