"""``fuzzyhinf simulate DESIGN.json --case A..G [--seed S] [--out RESULT.npz] [--json] ...``."""
from __future__ import annotations

import json
import math

from ..design import load_design
from ..files import check_output_file
from . import options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate a design under a case A-G and print the metrics",
        description="Closed-loop simulation (spec §8) with fixed-step RK4 compiled to C; prints MSE, MSEhat, "
                    "MSEtilde, J1, J2 and Ts (spec §9). Exit 0 when the run completes, 1 when it diverges, "
                    "2 on bad input.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--case", default="A",
                   help="case letters A..G, alone or combined with '+' (e.g. D+F); default A")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the noise and data-loss draws, 0 <= S < 2**63 (default 0)")
    p.add_argument("--out", metavar="RESULT.npz", default=None,
                   help="write the run to this .npz file (atomically; never over the design file)")
    options.add_force(p, "an existing --out file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--observer-form", choices=["error", "model"], default=None,
                   help="override the design's observer form")
    p.add_argument("--on-loss", choices=["hold", "zero"], default=None,
                   help="lost measurement in case E: hold the last arrived value or use 0")
    p.add_argument("--T", type=options.positive_number, default=None, dest="T",
                   help="horizon, s (default: the design's)")
    p.add_argument("--dt", type=options.positive_number, default=None, help="RK4 step, s (default: the design's)")
    p.add_argument("--no-compile", action="store_true", help="run in CasADi's virtual machine (no C compiler)")
    p.set_defaults(func=handler)


def _number(value):
    if value is None:
        return None
    return float(value) if math.isfinite(value) else str(value)


def handler(args) -> int:
    """Run ``simulate``; 0 on success, 1 when the run diverged (DesignError propagates, exit 2)."""
    from ..integrator import SimulationDiverged
    from ..scenarios import parse_case
    from ..simulation import simulate

    design = load_design(args.design)
    case = parse_case(args.case)  # a bad letter is a DesignError (field "case") before any build
    if args.out:  # before any work: a refused output must not cost a run
        check_output_file(args.out, "--out", inputs=[args.design], force=getattr(args, "force", False),
                          written_by_fuzzyhinf=options.is_result_file)
    label = "+".join(case)
    try:
        result = simulate(design, case, seed=args.seed, observer_form=getattr(args, "observer_form", None),
                          on_loss=getattr(args, "on_loss", None), T=getattr(args, "T", None),
                          dt=getattr(args, "dt", None),
                          compile=False if getattr(args, "no_compile", False) else None)
    except SimulationDiverged as exc:
        info = {"design": design.name, "case": label, "seed": args.seed, "diverged": True,
                "time": exc.time, "state": exc.state_name, "value": _number(exc.value),
                "message": str(exc),
                "MSE": None, "MSEhat": None, "MSEtilde": None, "J1": None, "J2": None, "Ts": None}
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            print(f"Design '{design.name}', case {label}, seed {args.seed}: DIVERGED")
            print(f"  {exc}")
        return 1
    summary = result.summary()
    if args.out:
        summary["out"] = str(result.save(args.out))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"Design '{design.name}', case {label}, seed {args.seed} "
              f"({summary['steps']} RK4 steps of {summary['dt']:g} s, {summary['observer_form']} observer, "
              f"{summary['backend']})")
        print(f"  MSE      = {summary['MSE']:.6g}")
        print(f"  MSEhat   = {summary['MSEhat']:.6g}")
        print(f"  MSEtilde = {summary['MSEtilde']:.6g}")
        print(f"  J1       = {summary['J1']:.6g}")
        print(f"  J2       = {summary['J2']:.6g}")
        ts = summary["Ts"]
        print(f"  Ts       = {ts:.6g} s" if ts is not None else "  Ts       = not settled (2 % band)")
        if args.out:
            print(f"  written: {summary['out']}")
    return 0
