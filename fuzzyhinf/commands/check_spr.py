"""``fuzzyhinf check-spr DESIGN.json [--convention paper|realizable] [--json]``."""
from __future__ import annotations

import argparse
import json

from ..check_report import format_report
from ..design import load_design


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-spr", help="prove (or refute) that H(s)L(s) is SPR and that A1, A2 are Hurwitz",
        description="Spec §7 design checks: A1 and A2 Hurwitz, exact SPR proof of H(s)L(s) with sympy, "
                    "numeric sweep, KYP certificate, linearised error loop. "
                    "Exit 0 when every check passes, 1 when one fails, 2 on bad input.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--convention", choices=["paper", "realizable"], default=None,
                   help="read the written K0 in this convention (default: the design's own)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--no-kyp", action="store_true", help="skip the KYP certificate (LMI)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from ..checks import check_design

    design = load_design(args.design)
    check = check_design(design, convention=args.convention, kyp=not args.no_kyp)
    if args.json:
        print(json.dumps(check.to_dict(), indent=2))
    else:
        print(format_report(check))
    return 0 if check.passed else 1
