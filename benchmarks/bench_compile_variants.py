"""Benchmark: ways of compiling the trolley's closed loop (the experiments of docs/performance.md).

Times the 10 000-step integrator alone (``RK4Integrator.run`` without the
signals; median of repeated runs after a warm-up) for the model library
(``fuzzyhinf/engine/cstep.py``, called by the driver ``engine/driver.c``)
compiled with

* the default flags :data:`fuzzyhinf.engine.native.MODEL_FLAGS`;
* the default without ``-march=native``, without ``-fno-tree-slp-vectorize``
  (gcc then packs pairs of scalar operations into SSE registers, which costs
  more shuffles than it saves on this code), without
  ``-fno-semantic-interposition``, and with ``-O2``;
* ``-O3 -ffast-math -march=native``, an upper bound that the project cannot
  use (it reorders sums, so the result is no longer the virtual machine's);

and the same loop in CasADi's virtual machine (``compile=False``), and prints
each time with its ratio to the default and the largest state difference to
the default run (0 for every variant that keeps IEEE semantics).  Run from
the repository root::

    python benchmarks/bench_compile_variants.py [--repeat 7]
"""
from __future__ import annotations

import argparse
import tempfile

import numpy as np
from timing import median_cpu_time

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine.integrator import RK4Integrator
from fuzzyhinf.engine.native import MODEL_FLAGS

DESIGN = "design/trolley.json"


def variants() -> list:
    """``(label, flags or None for the virtual machine)`` of every variant, the default first."""
    default = tuple(MODEL_FLAGS)

    def without(flag):
        return tuple(f for f in default if f != flag)

    return [
        ("default " + " ".join(default), default),
        ("default without -march=native", without("-march=native")),
        ("default without -fno-tree-slp-vectorize", without("-fno-tree-slp-vectorize")),
        ("default without -fno-semantic-interposition", without("-fno-semantic-interposition")),
        ("default with -O2", ("-O2",) + default[1:]),
        ("-O3 -ffast-math -march=native (upper bound, not usable)", ("-O3", "-ffast-math", "-march=native")),
        ("CasADi virtual machine (compile=False)", None),
    ]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    design = load_design(DESIGN)
    N = design.steps
    cl = ClosedLoop(design)
    s0 = cl.initial_state()
    base_time, base_states = None, None
    for label, flags in variants():
        with tempfile.TemporaryDirectory() as cache:
            if flags is None:
                integ = RK4Integrator(cl, design.dt, compile=False)
            else:
                integ = RK4Integrator(cl, design.dt, compile=True, cache=cache, optimization_flags=flags)

            def run():
                return integ.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), design.x0[0]).states

            t, states = median_cpu_time(run, max(1, args.repeat if flags else args.repeat // 3))
        if base_time is None:
            base_time, base_states = t, states
        diff = float(np.abs(states - base_states).max())
        print(f"{label:62s} run {t * 1e3:7.1f} ms CPU  ({t / base_time:5.2f}x the default)  "
              f"max |state difference| {diff:.1e}")


if __name__ == "__main__":
    main()
