"""``fuzzyhinf compare DESIGN.json [--cases A..G] [--seed S] [--json] [--out DIR]``."""
from __future__ import annotations

import argparse
import json
import sys

from ..design import DesignError, load_design
from ..files import OutputFolder, atomic_write_text
from . import options

OUTPUT_NAMES = ("comparison.json", "comparison.md", "comparison.txt")
"""The files ``compare --out DIR`` writes into DIR."""


def parse_cases(values, design) -> tuple:
    """Cases from the command line: separate tokens are separate runs (``A B C`` or ``A,B``),
    ``D+F`` is one combined case.  Each is checked against the design before anything runs."""
    from ..comparison import CASES
    from ..scenarios import build_scenario

    tokens = [t for v in (values or CASES) for t in str(v).replace(",", " ").split()]
    for t in tokens:
        try:
            build_scenario(design, t)
        except DesignError as exc:
            raise DesignError("--cases", t, exc.expected) from None
    return tuple(dict.fromkeys(t.upper() for t in tokens))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare", help="the paper's comparison: OH∞IAZTSFC against OIAFTSFC over cases A-G",
        description="Run the proposed controller and the first-order TS competitor (spec §11) over the cases, "
                    "print MSE, MSEhat, J1, J2, Ts for each, the improvement 100*(competitor - proposed)/competitor "
                    "and the paper's claimed improvement beside it.")
    p.add_argument("design")
    p.add_argument("--cases", nargs="+", default=None, metavar="C", help="case letters (default: A B C D E F G)")
    p.add_argument("--T", type=options.positive_number, default=None, metavar="SECONDS",
                   help="simulation horizon (default: the design's simulation.T)")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the random cases D and E, 0 <= S < 2**63 (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write comparison.json, comparison.md and comparison.txt into DIR")
    options.add_force(p, "existing comparison.* files in DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handler)


def diverged_runs(result) -> list:
    """``["proposed A", "competitor C", ...]``: the runs of a comparison that diverged."""
    return [f"{role} {row['case']}" for row in result.rows() for role in ("proposed", "competitor")
            if row[role]["diverged"]]


def handler(args: argparse.Namespace) -> int:
    """Run ``compare``: 0, or 1 when a run diverged (after writing and printing everything)."""
    from ..comparison import compare, format_table

    design = load_design(args.design)
    cases = parse_cases(args.cases, design)
    folder = None if not args.out else OutputFolder(args.out, "--out", OUTPUT_NAMES, inputs=[args.design],
                                                    force=args.force)  # checked before any run
    opts = {} if args.T is None else {"T": args.T}
    result = compare(design, cases, seed=args.seed, progress=not args.no_progress, **opts)
    data = result.to_dict()
    text = format_table(result, markdown=args.markdown)
    if folder is not None:
        with folder:
            atomic_write_text(folder.path / "comparison.json", json.dumps(data, indent=2) + "\n")
            atomic_write_text(folder.path / "comparison.md", format_table(result, markdown=True) + "\n")
            atomic_write_text(folder.path / "comparison.txt", format_table(result) + "\n")
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(f"Design '{design.name}', seed {args.seed}: improvement = 100*(OIAFTSFC - OH∞IAZTSFC)/OIAFTSFC "
              f"(positive: the proposed controller is lower)")
        if args.markdown:
            print()
        print(text)
    diverged = diverged_runs(result)
    if diverged:
        print(f"fuzzyhinf compare: {len(diverged)} run(s) diverged: {', '.join(diverged)}", file=sys.stderr)
    return 1 if diverged else 0
