"""``fuzzyhinf report DESIGN.json [--cases ...] [--seed S] -o DIR``."""
from __future__ import annotations

import argparse

from ..design import load_design


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="write a self-contained HTML design report (and Markdown)",
        description="Check the design (spec §7), simulate the cases and write DIR/report.html (figures embedded), "
                    "DIR/report.md and DIR/figures/*.png.")
    p.add_argument("design")
    p.add_argument("--cases", nargs="+", default=["A"], metavar="C", help="cases to simulate (default: A)")
    p.add_argument("--T", type=float, default=None, metavar="SECONDS",
                   help="simulation horizon (default: the design's simulation.T)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    from ..comparison import _progress
    from ..report import write_report
    from .compare import parse_cases

    design = load_design(args.design)
    cases = parse_cases(args.cases, design)
    opts = {} if args.T is None else {"T": args.T}
    files = write_report(design, args.output, cases, seed=args.seed, progress=_progress, **opts)
    print(f"wrote {files.html} ({len(files.figures)} figures) and {files.markdown}")
    return 0
