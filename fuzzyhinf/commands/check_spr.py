"""``fuzzyhinf check-spr DESIGN.json [--convention paper|realizable] [--sample-time TS] [--json|--markdown]
[--repair -o FIXED.json]``."""
from __future__ import annotations

import argparse
import json

from ..check_report import format_markdown, format_report
from ..design import DesignError, load_design, save_design
from ..errors import OptionError
from ..files import check_output_file
from . import options

__all__ = ["register", "handler"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-spr", help="prove (or refute) that H(s)L(s) is SPR and that A1, A2 are Hurwitz",
        description="The design checks of docs/checks.md: A1 and A2 Hurwitz, exact SPR proof of H(s)L(s) "
                    "with sympy, numeric sweep, KYP certificate, linearised error loop, the placed and the "
                    "effective tracking poles, and the premises of the paper's theorem with their status "
                    "(docs/guarantees.md); with --sample-time also the sampled-data loop. "
                    "Exit 0 when every check passes (a premise estimate that fails is a warning), 1 when one "
                    "fails, 2 on bad input. A baseline design (controller.kind pid, smc, fl; docs/baselines.md) "
                    "has none of these checks: exit 2, naming the checks that apply to it (fuzzyhinf report "
                    "shows them).")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--convention", choices=["paper", "realizable"], default=None,
                   help="read the written K0 in this convention (default: the design's own)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--markdown", action="store_true", help="print the report as Markdown tables")
    p.add_argument("--sample-time", type=options.positive_number, default=None, metavar="TS", dest="sample_time",
                   help="also check the sampled-data loop with period TS, s, an integer multiple of dt: the exact "
                        "map over one period of the linearised loop with the held y_m and v (docs/guarantees.md, "
                        "'Sampled data'); unstable: exit 1 (default: the design's simulation.sampling.period, "
                        "else none)")
    p.add_argument("--frozen-theta", choices=["ideal", "initial"], default="ideal",
                   help="with --sample-time: freeze theta at the ideal theta* (f-hat = f, g-hat = g of the nominal "
                        "plant, the default) or at the design's theta(0) (scalar theta_f0, theta_g0: f-hat, g-hat "
                        "constant, the plant's own dynamics uncancelled)")
    p.add_argument("--no-kyp", action="store_true", help="skip the KYP certificate (LMI)")
    p.add_argument("--repair", action="store_true",
                   help="for a failing design, write the nearest passing one (docs/checks.md, repair: minimal "
                        "change of the observer poles, then of alpha, in log-pole distance) to -o; exit 0 when the design "
                        "passes (nothing written) or was repaired, 1 when no repair was found")
    p.add_argument("-o", "--output", default=None, metavar="FIXED.json",
                   help="with --repair: the repaired design file (written atomically; never over DESIGN; "
                        "an existing file only with --force)")
    options.add_force(p, "an existing --output file")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from ..checks import check_design, refuse_baseline

    design = load_design(args.design)
    refuse_baseline(design, "check-spr (the SPR proof and the checks of docs/equations.md §7)")  # exit 2, naming its own checks
    if args.json and args.markdown:
        raise OptionError("--markdown", True, "one of --json and --markdown")
    if args.repair or args.output is not None:
        return repair_handler(args, design)
    sample_time = args.sample_time if args.sample_time is not None else design.sample_period
    try:
        check = check_design(design, convention=args.convention, kyp=not args.no_kyp, sample_time=sample_time,
                             frozen_theta=args.frozen_theta)
    except (DesignError, OptionError) as err:
        if err.field == "adaptation.theta_f0" and args.frozen_theta == "initial":
            raise OptionError("--frozen-theta", "initial", err.expected) from None
        if err.field != "sample_time":
            raise
        raise OptionError("--sample-time", sample_time, err.expected.replace(", or give substeps", "")) from None
    if args.json:
        print(json.dumps(check.to_dict(), indent=2))
    elif args.markdown:
        print(format_markdown(check))
    else:
        print(format_report(check))
    return 0 if check.passed else 1


def repair_handler(args: argparse.Namespace, design) -> int:
    """``--repair -o FIXED.json``: 0 passing (nothing written) or repaired (written), 1 not repairable."""
    from ..repair import repair_design

    if not args.repair:
        raise OptionError("--output", args.output, "no -o without --repair (check-spr writes only a repaired design)")
    if args.output is None:
        raise OptionError("--output", None, "a file for the repaired design with --repair (-o FIXED.json)")
    check_output_file(args.output, "--output", inputs=[args.design], force=args.force)
    result = repair_design(design, convention=args.convention, kyp=not args.no_kyp)
    if result.repaired:
        path = save_design(result.fixed, args.output)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
        return 1 if result.status == "not repairable" else 0
    print(format_report(result.check))
    print()
    if result.status == "passing":
        print(f"Repair: {result.reason}; {args.output} not written.")
        return 0
    if result.status == "not repairable":
        print(f"Repair: not repairable: {result.reason}; {args.output} not written.")
        return 1
    print(f"Repair ({' and '.join(result.varied)} changed; {result.evaluations} candidates evaluated):")
    for line in result.changes():
        print(f"  {line}")
    print(f"wrote {path}; its checks:")
    print()
    print(format_report(result.fixed_check))
    return 0
