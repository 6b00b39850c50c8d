"""``fuzzyhinf compare DESIGN.json [--cases A..J] [--seed S] [--ablation] [--tune-both --trials N] [--json]
[--out DIR]``."""
from __future__ import annotations

import argparse
import json
import sys

from ..design import DesignError, load_design
from ..errors import OptionError
from ..files import OutputFolder, atomic_write_text
from ..kinds import kind_facts
from . import options

__all__ = ["register", "handler", "parse_cases"]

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
        except (DesignError, OptionError) as exc:
            raise OptionError("--cases", t, exc.expected) from None
    return tuple(dict.fromkeys(t.upper() for t in tokens))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "compare", help="the paper's comparison: OH∞IAZTSFC against OIAFTSFC over cases A-G",
        description="Run the proposed controller and the first-order TS competitor (docs/equations.md §11) over "
                    "the cases, "
                    "print MSE, MSEhat, J1, J2, Ts for each, the improvement 100*(competitor - proposed)/competitor "
                    "and the paper's claimed improvement beside it.")
    p.add_argument("design")
    p.add_argument("--cases", nargs="+", default=None, metavar="C",
                   help="case letters or combinations such as F+H (default: the paper's A B C D E F G; "
                        "H saturation, I backlash, J delay); a case whose section the design leaves out runs "
                        "with its default (docs/simulation.md)")
    p.add_argument("--T", type=options.positive_number, default=None, metavar="SECONDS",
                   help="simulation horizon (default: the design's simulation.T)")
    options.add_sample_time(p)
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the random cases D and E, 0 <= S < 2**63 (default 0)")
    p.add_argument("--ablation", action="store_true",
                   help="also run the proposed controller without u_h (lambda -> inf), without u_s and without "
                        "adaptation (gamma = 0, the same loop as theta frozen at theta(0)); one row each per case")
    p.add_argument("--rival", default=None, metavar="RIVAL.json",
                   help="the rival's design file instead of the design's OIAFTSFC twin: a design of any controller "
                        "kind for the same plant — a competitor (controller.kind 'oiaftsfc', e.g. a tuned one), "
                        "another design of the proposed controller (e.g. the type-1 design an interval type-2 one "
                        "was made from), or a baseline pid, smc, fl (docs/baselines.md); required for a baseline "
                        "design, which has no OIAFTSFC twin")
    p.add_argument("--competitor-gain", choices=["paper", "effective"], default="paper",
                   help="the competitor's K: 'paper' (default), the design's K as the paper compares; 'effective', "
                        "K + P0 K0' (realisable K0'), the feedback the proposed law applies with its compensation "
                        "term on, so that both feed back the same gain on ehat (docs/checks.md, 'Effective tracking "
                        "poles'); not with --rival or --tune-both")
    p.add_argument("--tune-both", action="store_true",
                   help="also tune both controllers (fuzzyhinf tune: same default objective, cases, --trials and "
                        "--seed) and print the tuned pair's table after the untuned one")
    p.add_argument("--trials", type=options.positive_int, default=200, help="trials of each tuning with --tune-both (default 200)")
    p.add_argument("--workers", type=options.positive_int, default=1, help="threads of the tuning's batch runs (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write comparison.json, comparison.md and comparison.txt into DIR")
    options.add_force(p, "existing comparison.* files in DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handler)


TUNED_NAMES = ("comparison_tuned.json", "comparison_tuned.md", "comparison_tuned.txt")
"""The further files ``compare --tune-both --out DIR`` writes."""


def tuned_comparison(args, design, cases, opts) -> tuple:
    """``(Comparison, (Tuning, Tuning))`` of ``--tune-both``: both tuned (same objective, cases, budget, seed),
    then compared under the same seed."""
    from ..comparison import compare, tune_both

    start = design if args.T is None else design.with_changes({"simulation": {"T": args.T}})
    pair = tune_both(start, cases, trials=args.trials, seed=args.seed, workers=args.workers,
                     progress=not args.no_progress)
    if pair[0].design is None or pair[1].design is None:
        raise OptionError("--tune-both", args.trials, "a budget with a feasible trial for both controllers")
    result = compare(pair[0].design, cases, seed=args.seed, progress=not args.no_progress,
                     rival=pair[1].design, ablation=args.ablation, **opts)
    return result, pair


def _print_tuned(result, pair, args) -> None:
    from ..comparison import format_table

    print()
    print(f"Tuned pair ({args.trials} trials each, seed {args.seed}, objective {pair[0].objectives[0].text} over "
          f"cases {' '.join(pair[0].cases)}; normalised objective: proposed {pair[0].value:.6g} from "
          f"{pair[0].start_value:.6g}, competitor {pair[1].value:.6g} from {pair[1].start_value:.6g})")
    if args.markdown:
        print()
    print(format_table(result, markdown=args.markdown))


def result_gain(design) -> list:
    """``K + P0K0′`` of ``--competitor-gain effective`` (what the competitor's K becomes)."""
    from ..comparison import competitor_of

    return list(competitor_of(design, "effective").K)


def diverged_runs(result) -> list:
    """``["proposed A", "competitor C", ...]``: the runs of a comparison that diverged."""
    return [f"{role} {row['case']}" for row in result.rows() for role in ("proposed", "competitor")
            if row[role]["diverged"]]


def handler(args: argparse.Namespace) -> int:
    """Run ``compare``: 0, or 1 when a run diverged (after writing and printing everything)."""
    from ..comparison import compare, format_table

    if args.tune_both:
        options.require_extras(args, "fuzzyhinf compare --tune-both", "optuna")
    design = options.with_sample_time(load_design(args.design), args)
    cases = parse_cases(args.cases, design)
    if args.tune_both and args.json:
        raise OptionError("--json", True, "no --json with --tune-both (--out DIR writes comparison_tuned.json)")
    if args.competitor_gain != "paper" and (args.rival or args.tune_both):
        raise OptionError("--competitor-gain", args.competitor_gain, "'paper' with --rival or --tune-both (the "
                          "effective gain is the default competitor's)")
    names = OUTPUT_NAMES + (TUNED_NAMES if args.tune_both else ())
    folder = None if not args.out else OutputFolder(args.out, "--out", names, inputs=[args.design],
                                                    force=args.force)  # checked before any run
    opts = {} if args.T is None else {"T": args.T}
    rival = None
    if args.rival:
        rival = options.with_sample_time(load_design(args.rival), args)
        same_plant = (rival.plant_model, rival.n, rival.m) == (design.plant_model, design.n, design.m)
        if args.tune_both or not same_plant or rival.kind == design.kind == "oiaftsfc":
            raise OptionError("--rival", args.rival, "a design of any controller kind (ohinf, oiaftsfc, pid, smc, "
                              f"fl) for the same plant ({design.plant_model!r}, n = {design.n}, m = {design.m}; "
                              "e.g. a competitor, the type-1 twin of an interval type-2 design, a baseline of "
                              "docs/baselines.md), not a competitor against a competitor, and not with --tune-both")
    result = compare(design, cases, seed=args.seed, progress=not args.no_progress, ablation=args.ablation,
                     rival=rival, competitor_gain=args.competitor_gain, **opts)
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
        mine, theirs = result.labels
        who = "the proposed controller" if (mine, theirs) == ("OH∞IAZTSFC", "OIAFTSFC") else mine
        print(f"Design '{design.name}', seed {args.seed}: improvement = 100*({theirs} - {mine})/{theirs} "
              f"(positive: {who} is lower)")
        if args.competitor_gain == "effective":
            print(f"  the competitor runs with K + P0 K0' = ({', '.join(f'{float(k):.6g}' for k in result_gain(design))}) "
                  "in place of the design's K")
        for kind, label in zip(result.kinds, result.labels):
            if not kind_facts(kind).realisable:
                print(f"  {label}: the bound of model-based control (exact model and true state), NOT a realisable "
                      "controller")
        if args.markdown:
            print()
        print(text)
    if args.tune_both:
        tuned, pair = tuned_comparison(args, design, cases, opts)
        if folder is not None:
            with folder:
                atomic_write_text(folder.path / "comparison_tuned.json", json.dumps(tuned.to_dict(), indent=2) + "\n")
                atomic_write_text(folder.path / "comparison_tuned.md", format_table(tuned, markdown=True) + "\n")
                atomic_write_text(folder.path / "comparison_tuned.txt", format_table(tuned) + "\n")
        _print_tuned(tuned, pair, args)
    ablated = [f"{v} {row['case']}" for row in result.rows() for v, run in row.get("ablation", {}).items()
               if run["diverged"]]
    if ablated:  # a result of the ablation, not a failure of the design: the exit code ignores it
        print(f"fuzzyhinf compare: ablation run(s) diverged: {', '.join(ablated)}", file=sys.stderr)
    diverged = diverged_runs(result) + (["tuned " + r for r in diverged_runs(tuned)] if args.tune_both else [])
    if diverged:
        print(f"fuzzyhinf compare: {len(diverged)} run(s) diverged: {', '.join(diverged)}", file=sys.stderr)
    return 1 if diverged else 0
