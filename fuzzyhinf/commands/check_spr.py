"""``fuzzyhinf check-spr DESIGN.json [--convention paper|realizable] [--json] [--repair -o FIXED.json]``."""
from __future__ import annotations

import argparse
import json

from ..check_report import format_report
from ..design import load_design, save_design
from ..errors import OptionError
from ..files import check_output_file
from . import options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-spr", help="prove (or refute) that H(s)L(s) is SPR and that A1, A2 are Hurwitz",
        description="The design checks of docs/checks.md: A1 and A2 Hurwitz, exact SPR proof of H(s)L(s) "
                    "with sympy, numeric sweep, KYP certificate, linearised error loop. "
                    "Exit 0 when every check passes, 1 when one fails, 2 on bad input.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--convention", choices=["paper", "realizable"], default=None,
                   help="read the written K0 in this convention (default: the design's own)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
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
    from ..checks import check_design

    design = load_design(args.design)
    if args.repair or args.output is not None:
        return repair_handler(args, design)
    check = check_design(design, convention=args.convention, kyp=not args.no_kyp)
    if args.json:
        print(json.dumps(check.to_dict(), indent=2))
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
