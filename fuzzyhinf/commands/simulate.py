"""``fuzzyhinf simulate DESIGN.json --case A..J [--seed S] [--sample-time TS] [--out RESULT.npz] [--json] ...``."""
from __future__ import annotations

import json
import math

from ..design import load_design
from ..errors import OptionError
from ..files import check_output_file
from ..kinds import BASELINE_KINDS, kind_facts
from . import options

__all__ = ["register", "handler"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate a design under a case A-J and print the metrics",
        description="Closed-loop simulation under the cases of docs/simulation.md with fixed-step RK4 "
                    "compiled to C; prints MSE, MSEhat, MSEtilde, J1, J2 and Ts (docs/equations.md §9) and, per "
                    "fuzzy input, the fraction of the run outside its universe and the largest excursion "
                    "(docs/guarantees.md, premise (c)). Exit 0 when the run completes, 1 when it diverges, "
                    "2 on bad input.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--case", default="A",
                   help="case letters A..J, alone or combined with '+' (e.g. D+F, D+J); default A")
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
    options.add_sample_time(p)
    p.add_argument("--sample-sweep", action="store_true",
                   help="instead of one run: continuous control and the sampled-data controller at "
                        "T_s = 1, 2, 5, 10, 20, 50 dt (docs/deployment.md), a table of MSE, J2, Ts and where tracking "
                        "degrades by more than 10 %% (CasADi's virtual machine: same numbers, no compile "
                        "per period)")
    p.add_argument("--no-compile", action="store_true", help="run in CasADi's virtual machine (no C compiler)")
    p.set_defaults(func=handler)


def _number(value):
    if value is None:
        return None
    return float(value) if math.isfinite(value) else str(value)


def _sample_sweep(args, design, case, label) -> int:
    """``--sample-sweep``: the table of :func:`fuzzyhinf.report.sample_time_sweep`; exit 0."""
    from ..report import sample_time_sweep, sweep_table

    for option, given in (("--sample-time", getattr(args, "sample_time", None) is not None),
                          ("--out", bool(args.out)), ("--json", args.json)):
        if given:
            raise OptionError(option, "given", "no " + option + " with --sample-sweep (it sweeps the "
                              "sample time and prints a table)")
    rows = sample_time_sweep(design, case, args.seed, compile=False, observer_form=getattr(args, "observer_form", None),
                             on_loss=getattr(args, "on_loss", None), T=getattr(args, "T", None),
                             dt=getattr(args, "dt", None))
    header, table, verdict = sweep_table(rows)
    dt = getattr(args, "dt", None) or design.dt
    print(f"Design '{design.name}', case {label}, seed {args.seed}: sample-time sweep (dt = {dt:g} s; "
          f"degraded: MSE more than 10 % above continuous control's, or diverged)")
    widths = [max(len(h), *(len(row[i]) for row in table)) for i, h in enumerate(header)]
    print("  " + "  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip())
    for row in table:
        print("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
    print(f"  {verdict}")
    return 0


def controller_line(kind: str) -> str:
    """``controller: PID (knows nothing of the plant)`` — and for fl, that it is the bound, not realisable."""
    return f"controller: {kind_facts(kind).sentence()}"


def universe_lines(universes: dict, kind: str = "ohinf") -> list:
    """The text lines of :attr:`fuzzyhinf.simulation.Result.universes`: inputs that leave their universe
    (none for a baseline: it has no fuzzy inputs)."""
    if not universes and kind in BASELINE_KINDS:
        return []
    out = [(name, u) for name, u in universes.items() if u["fraction_outside"] > 0]
    if not out:
        return ["  universes: every fuzzy input stays inside its universe (premise (c))"]
    lines = ["  outside the universes (premise (c); largest excursion beyond the range, and the value there):"]
    for name, u in out:
        lo, hi = u["range"]
        lines.append(f"    {name} in [{lo:g}, {hi:g}]: {100 * u['fraction_outside']:.4g} % of the run, largest "
                     f"excursion {u['largest_excursion']:.4g} (reaches {u['value']:.4g})")
    return lines


def handler(args) -> int:
    """Run ``simulate``; 0 on success, 1 when the run diverged (DesignError, OptionError propagate, exit 2)."""
    from ..engine import SimulationDiverged
    from ..scenarios import parse_case
    from ..simulation import simulate

    design = load_design(args.design)
    case = parse_case(args.case)  # a bad letter is an OptionError (option "case") before any build
    if args.out:  # before any work: a refused output must not cost a run
        check_output_file(args.out, "--out", inputs=[args.design], force=getattr(args, "force", False),
                          written_by_fuzzyhinf=options.is_result_file)
    label = "+".join(case)
    if getattr(args, "sample_sweep", False):
        return _sample_sweep(args, design, case, label)
    try:
        result = simulate(design, case, seed=args.seed, observer_form=getattr(args, "observer_form", None),
                          on_loss=getattr(args, "on_loss", None), T=getattr(args, "T", None),
                          dt=getattr(args, "dt", None), sample_time=getattr(args, "sample_time", None),
                          compile=False if getattr(args, "no_compile", False) else None)
    except OptionError as err:  # the period is checked against the run's dt (after --dt)
        if err.field != "sample_time":
            raise
        raise OptionError("--sample-time", args.sample_time, err.expected) from None
    except SimulationDiverged as exc:
        facts = kind_facts(design.kind)
        info = {"design": design.name, "case": label, "seed": args.seed, "diverged": True,
                "controller": design.kind, "knows": facts.knows, "realisable": facts.realisable,
                "time": exc.time, "state": exc.state_name, "value": _number(exc.value),
                "message": str(exc),
                "MSE": None, "MSEhat": None, "MSEtilde": None, "J1": None, "J2": None, "Ts": None}
        if args.json:
            print(json.dumps(info, indent=2))
        else:
            print(f"Design '{design.name}', case {label}, seed {args.seed}: DIVERGED")
            print(f"  {exc}")
            if design.is_baseline:
                print(f"  {controller_line(design.kind)}")
        return 1
    summary = result.summary()
    if args.out:
        summary["out"] = str(result.save(args.out))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        observer = "no observer" if summary["observer_form"] == "none" else f"{summary['observer_form']} observer"
        print(f"Design '{design.name}', case {label}, seed {args.seed} "
              f"({summary['steps']} RK4 steps of {summary['dt']:g} s, {observer}, "
              + (f"sampled every {summary['sample_time']:g} s, " if summary["sample_time"] else "")
              + f"{summary['backend']})")
        if design.is_baseline:  # what it knows (the fuzzy controllers' output stays as it was)
            print(f"  {controller_line(design.kind)}")
        print(f"  MSE      = {summary['MSE']:.6g}")
        for key in ("MSEhat", "MSEtilde"):
            value = summary[key]
            print(f"  {key:<8} = " + (f"{value:.6g}" if value is not None else "absent (no observer)"))
        print(f"  J1       = {summary['J1']:.6g}")
        print(f"  J2       = {summary['J2']:.6g}")
        ts = summary["Ts"]
        print(f"  Ts       = {ts:.6g} s" if ts is not None else "  Ts       = not settled (2 % band)")
        for line in universe_lines(summary["universes"], design.kind):
            print(line)
        if args.out:
            print(f"  written: {summary['out']}")
    return 0
