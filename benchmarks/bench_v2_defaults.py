"""What the spec v2 defaults cost: the RK4 integrator with each v2 field on and off.

Run from the repository root: ``python benchmarks/bench_v2_defaults.py``.

The trolley design (case A, T = 1 s, dt = 1e-4 s) is built three times — the
v2 defaults (θ_g regressor ``"filtered_product"``, ``step_projection``), the
v2 regressor without the step projection, and the v1 law — and the three
compiled integrators are timed interleaved in one process (``--repeat``
rounds, median), so the printed ratios compare runs made under the same load.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine.integrator import RK4Integrator

VARIANTS = {
    "v2 defaults (filtered_product, step_projection)": {},
    "filtered_product, no step projection": {"step_projection": False},
    "v1 law (spec, no step projection)": {"g_regressor": "spec", "step_projection": False},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15, help="interleaved timing rounds (median)")
    args = ap.parse_args()
    base = load_design("design/trolley.json")
    runs = {}
    for label, fields in VARIANTS.items():
        d = base.with_changes({"adaptation": fields}) if fields else base
        cl = ClosedLoop(d)
        integ = RK4Integrator(cl, d.dt, compile=True)
        s0, N = cl.initial_state(), d.steps
        noise, arrival = np.zeros(N + 1), np.ones(N + 1)
        runs[label] = (cl.state_size, lambda i=integ, s=s0, n=N, x=float(d.x0[0]):
                       i.run(s, 0.0, n, noise, arrival, x))
    times = {label: [] for label in runs}
    for _ in range(args.repeat):
        for label, (_, run) in runs.items():
            t0 = time.perf_counter()
            run()
            times[label].append(time.perf_counter() - t0)
    v1 = statistics.median(times["v1 law (spec, no step projection)"])
    for label, (states, _) in runs.items():
        med = statistics.median(times[label])
        print(f"{label:50s} {states:4d} states  integrator median {med * 1e3:6.2f} ms  {med / v1:5.2f}x the v1 law")


if __name__ == "__main__":
    main()
