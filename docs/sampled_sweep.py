"""The sampled-data check against simulated runs (docs/deployment.md, "The sampled-data check").

For each shipped design and each sample time T_s = q·dt: the linear check of
``fuzzyhinf check-spr DESIGN --sample-time TS`` (the spectral radius of the period map of the
frozen-θ linearised loop with the §14 hold, :func:`fuzzyhinf.sampled_check.check_sampled_loop`; θ frozen
at the ideal θ*, the default, and at θ(0), ``--frozen-theta initial``)
beside the simulated run of the sampled-data controller in case A (``fuzzyhinf simulate DESIGN
--sample-time TS``): its MSE and settling time, or when it diverged.  It prints one Markdown table
(progress on stderr).  From the repository root::

    PYTHONPATH=. .venv/bin/python docs/sampled_sweep.py > sampled_sweep.md

The runs use CasADi's virtual machine (every period is a structure of its own; same numbers as
compiled, no compile per period): a few minutes on one core.
"""
from __future__ import annotations

import argparse
import sys

DESIGNS = ("trolley", "third_order", "rate_actuator", "pendulum")
MULTIPLES = (1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 300)


def row(design, q: int) -> list:
    """One table row: design, T_s, spectral radius, linear verdict, the simulated run."""
    from fuzzyhinf.sampled_check import check_sampled_loop
    from fuzzyhinf.simulation import SimulationDiverged, simulate

    ts = q * design.dt
    check = check_sampled_loop(design, ts)
    initial = check_sampled_loop(design, ts, frozen_theta="initial")
    try:
        r = simulate(design, "A", sample_time=ts, compile=False)
    except SimulationDiverged as exc:
        run = f"diverged at t = {exc.time:.3g} s"
    else:
        run = f"MSE {r.MSE:.4g}, " + ("not settled" if r.Ts is None else f"Ts {r.Ts:.3g} s")
    return [design.name, f"{ts:g} ({q}·dt)", f"{check.spectral_radius:.6f}",
            "stable" if check.stable else "**unstable**",
            f"{initial.spectral_radius:.6f} ({'stable' if initial.stable else '**unstable**'})", run]


def main(argv=None) -> int:
    import fuzzyhinf as fh

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--designs", nargs="+", default=list(DESIGNS))
    p.add_argument("--multiples", nargs="+", type=int, default=list(MULTIPLES))
    args = p.parse_args(argv)
    print("| design | T_s (s) | spectral radius, θ at θ* | linear check | spectral radius, θ at θ(0) "
          "| simulated run, case A |")
    print("|---|---|---|---|---|---|")
    for name in args.designs:
        design = fh.load_design(f"design/{name}.json")
        for q in args.multiples:
            if q * design.dt > design.T:
                continue
            print(f"{name} T_s = {q}·dt", file=sys.stderr, flush=True)
            print("| " + " | ".join(row(design, q)) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
