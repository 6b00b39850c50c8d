"""Benchmark: ways of compiling the trolley's RK4 loop (the experiments of docs/performance.md).

Times the 10 000-step integrator alone (``RK4Integrator.run`` without the
signals; median of repeated runs after a warm-up) for

* the default: the CasADi-generated closed loop with the C driver
  ``fuzzyhinf/rk4_driver.c``, ``-O3 -ffp-contract=off
  -fno-semantic-interposition -march=native``;
* the portable fallback ``-O2 -ffp-contract=off``; the default without
  ``-march=native``; the default without ``-fno-semantic-interposition``
  (then every call of a CasADi helper such as ``casadi_sq`` goes through the
  PLT); the default with ``-O2``; and, as an upper bound that the project
  cannot use, ``-O3 -ffast-math -march=native``;
* ``casadi.cse`` applied to the stage function;
* the loop before the driver: the CasADi ``mapaccum`` chunk of
  :func:`fuzzyhinf.integrator.rk4_step_sx` generated as C and compiled with
  the default flags (called from Python chunk by chunk);

and prints each time with its ratio to the default and the largest state
difference to the default run.  Run from the repository root::

    PYTHONPATH=. python benchmarks/bench_compile_variants.py [--repeat 7]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import tempfile
import time

import casadi as ca
import numpy as np

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.integrator import (DEFAULT_OPTIMIZATION_FLAGS, PORTABLE_OPTIMIZATION_FLAGS, RK4Integrator,
                                  find_compiler)

DESIGN = "design/trolley.json"


def cse_stage(cl: ClosedLoop) -> ClosedLoop:
    """The closed loop with ``casadi.cse`` applied to its fused stage function."""
    st = cl.stage_signals_parametric
    sx_in = st.sx_in()
    cl.stage_signals_parametric = ca.Function(st.name(), sx_in, [ca.cse(o) for o in st.call(sx_in)],
                                              st.name_in(), st.name_out())
    return cl


def compiled_mapaccum(cl: ClosedLoop, dt: float, cache: str) -> RK4Integrator:
    """An integrator running the CasADi mapaccum chunk, generated as C and compiled (default flags)."""
    integ = RK4Integrator(cl, dt, chunk=1000, compile=False)
    cg = ca.CodeGenerator("fzh_mapaccum.c", {"with_header": False})
    cg.add(integ.chunk_function)
    cg.generate(cache + os.sep)
    so = os.path.join(cache, "fzh_mapaccum.so")
    subprocess.run([find_compiler(), *DEFAULT_OPTIMIZATION_FLAGS, "-fPIC", "-shared",
                    os.path.join(cache, "fzh_mapaccum.c"), "-o", so, "-lm"], check=True)
    integ.chunk_function = ca.external(integ.chunk_function.name(), so)
    integ.backend = "compiled mapaccum"
    return integ


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    design = load_design(DESIGN)
    N = design.steps
    default = tuple(DEFAULT_OPTIMIZATION_FLAGS)

    def without(flag):
        return tuple(f for f in default if f != flag)

    variants = [
        ("default " + " ".join(default), default, None),
        ("portable fallback " + " ".join(PORTABLE_OPTIMIZATION_FLAGS), PORTABLE_OPTIMIZATION_FLAGS, None),
        ("default without -march=native", without("-march=native"), None),
        ("default without -fno-semantic-interposition", without("-fno-semantic-interposition"), None),
        ("default with -O2", ("-O2",) + default[1:], None),
        ("-O3 -ffast-math -march=native (upper bound, not usable)",
         ("-O3", "-ffast-math", "-march=native", "-fno-semantic-interposition"), None),
        ("default, casadi.cse on the stage", default, "cse"),
        ("CasADi mapaccum chunk compiled (before the C driver)", default, "mapaccum"),
    ]
    base_time, base_states = None, None
    cl0 = ClosedLoop(design)
    print(f"stage: {cl0.stage_signals_parametric.n_instructions()} SX instructions "
          f"({cl0.stage_parametric.n_instructions()} without the signals), 4 per RK4 step")
    for label, flags, how in variants:
        cl = ClosedLoop(design)
        if how == "cse":
            cl = cse_stage(cl)
        with tempfile.TemporaryDirectory() as cache:
            t0 = time.perf_counter()
            if how == "mapaccum":
                integ = compiled_mapaccum(cl, design.dt, cache)
            else:
                integ = RK4Integrator(cl, design.dt, compile=True, cache=cache, optimization_flags=flags)
            t_build = time.perf_counter() - t0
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
        print(f"{label:62s} build {t_build:5.2f} s  run {t * 1e3:6.1f} ms  "
              f"({base_time / t:4.2f}x of default)  max |state difference| {diff:.1e}")


if __name__ == "__main__":
    main()
