"""``fuzzyhinf report DESIGN.json [--cases ...] [--seed S] -o DIR``."""
from __future__ import annotations

import argparse
import sys

from ..design import load_design
from ..files import OutputFolder
from . import options

__all__ = ["register", "handler"]

OUTPUT_NAMES = ("report.html", "report.md", "figures/*.png")
"""The files ``report -o DIR`` writes into DIR."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="write a self-contained HTML design report (and Markdown)",
        description="Check the design (docs/checks.md), simulate the cases and write DIR/report.html (figures embedded), "
                    "DIR/report.md and DIR/figures/*.png. Exit 0 when every check passes and no run diverges, "
                    "1 otherwise (the report is written all the same), 2 on bad input.")
    p.add_argument("design")
    p.add_argument("--cases", nargs="+", default=["A"], metavar="C", help="cases to simulate (default: A)")
    p.add_argument("--T", type=options.positive_number, default=None, metavar="SECONDS",
                   help="simulation horizon (default: the design's simulation.T)")
    options.add_sample_time(p)
    p.add_argument("--sample-sweep", action=argparse.BooleanOptionalAction, default=True,
                   help="the section sweeping the sample time of the sampled-data controller (docs/deployment.md) "
                        "over "
                        "dt, 2dt, 5dt, 10dt, 20dt, 50dt for the first case: MSE, J2, Ts against it and where "
                        "tracking degrades by more than 10 %% against continuous control (7 more runs in CasADi's "
                        "virtual machine; default on, --no-sample-sweep leaves it out)")
    p.add_argument("--seed", type=options.seed, default=0, help="seed of the random cases, 0 <= S < 2**63")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    options.add_force(p, "existing report files in DIR")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run ``report``: 0, or 1 when a check failed or a run diverged (the report is written in both cases)."""
    from ..report import write_report
    from .compare import parse_cases

    design = options.with_sample_time(load_design(args.design), args)
    cases = parse_cases(args.cases, design)
    folder = OutputFolder(args.output, "--output", OUTPUT_NAMES, inputs=[args.design], force=args.force)
    opts = {} if args.T is None else {"T": args.T}
    with folder:
        files = write_report(design, folder.path, cases, seed=args.seed, progress=not args.no_progress,
                             sample_sweep=args.sample_sweep, **opts)
    print(f"wrote {files.html} ({len(files.figures)} figures) and {files.markdown}")
    if not files.check_passed:
        print("fuzzyhinf report: a design check failed (see the report's Checks section)", file=sys.stderr)
    if files.diverged:
        print(f"fuzzyhinf report: the run(s) of case(s) {', '.join(files.diverged)} diverged", file=sys.stderr)
    return 0 if files.ok else 1
