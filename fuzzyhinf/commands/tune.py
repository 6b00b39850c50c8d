"""``fuzzyhinf tune DESIGN.json [--cases ..] [--objective EXPR | --pareto A,B] [--trials N] [--seed S]
[--sampler tpe|cmaes|nsga2] [--study FILE.db] [--workers W] [--dask-workers W | --scheduler ADDRESS] [--max-u U]
[--max-v V] [--space SPACE.json] -o TUNED.json [--report DIR]``."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..design import load_design
from ..errors import OptionError
from ..files import OutputFolder, check_output_file
from . import options

__all__ = ["register", "handler"]

REPORT_NAMES = ("tuning.html", "tuning.md", "figures/*.png")
"""The files ``tune --report DIR`` writes into DIR."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "tune", help="tune the gains of a design under hard constraints (Optuna; docs/user-guide.md)",
        description="Search K (closed-loop poles), K0 (observer poles, SPR by construction), alpha, lambda and "
                    "gamma for the lowest objective over the cases, each metric normalised by the starting "
                    "design's. Infeasible candidates (not Hurwitz, not SPR, unstable error loop, a diverging "
                    "run, a broken --max-u/--max-v) are recorded with their reason, never returned. Exit 0 when "
                    "the written design beats the starting one (or, for --pareto, when a front was found), "
                    "1 when no feasible design beats it (then -o is not written), 2 on bad input. "
                    "See docs/user-guide.md, \"Tuning the gains\".")
    p.add_argument("design", help="starting design file (JSON)")
    p.add_argument("--cases", nargs="+", default=None, metavar="C",
                   help="case letters (default: A B C D E F G; a section the design leaves out takes its default, "
                        "docs/simulation.md)")
    p.add_argument("--competitor", action="store_true",
                   help="tune the design's OIAFTSFC twin (docs/equations.md §11) instead of the design itself")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--objective", default=None, metavar="EXPR",
                       help="sum of w*METRIC over MSE, MSEhat, MSEtilde, J1, J2, Ts (default 'MSE + 0.1*J2')")
    group.add_argument("--pareto", default=None, metavar="A,B", help="two objectives, e.g. MSE,J2 (NSGA-II)")
    p.add_argument("--trials", type=options.positive_int, default=200, help="trials of the study (default 200)")
    p.add_argument("--seed", type=options.seed, default=0, help="seed of the sampler and of the runs (default 0)")
    p.add_argument("--sampler", choices=["tpe", "cmaes", "nsga2"], default=None,
                   help="default tpe (nsga2 with --pareto)")
    p.add_argument("--study", default=None, metavar="FILE.db",
                   help="SQLite file of the study: rerunning the command continues it (a new path, or a file an "
                        "earlier tune wrote; any other file is refused and left untouched)")
    p.add_argument("--workers", type=options.positive_int, default=1,
                   help="threads of each batch of runs (the result does not depend on it; default 1)")
    options.add_cluster(p, "the batches of trials (the tuned design is the in-process one)")
    p.add_argument("--max-u", type=options.positive_number, default=None, metavar="U", help="hard bound on max |u|")
    p.add_argument("--max-v", type=options.positive_number, default=None, metavar="V",
                   help="hard bound on max |u^(m)|")
    options.add_sample_time(p)
    p.add_argument("--space", default=None, metavar="SPACE.json",
                   help="JSON object restricting or widening the design space (docs/user-guide.md)")
    p.add_argument("-o", "--out", required=True, metavar="TUNED.json",
                   help="the tuned design (written atomically after every improvement; not written when no "
                        "feasible design beats the start)")
    p.add_argument("--report", default=None, metavar="DIR", help="also write tuning.html (history, importances, "
                                                                "Pareto front, before/after table) into DIR")
    options.add_force(p, "an existing -o file or report files")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.set_defaults(func=handler)




def _is_design_file(path: Path) -> bool:
    """A design file fuzzyhinf tune wrote (it has a ``tuning`` block)."""
    try:
        return "tuning" in json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return False


def _space(path):
    if path is None:
        return None
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise OptionError("--space", path, "an existing JSON file") from None
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise OptionError("--space", path, f"a readable JSON file ({exc})") from None
    if not isinstance(value, dict):
        raise OptionError("--space", path, "a JSON object (parameter name -> [low, high] or a number)")
    return value


def _inputs(args) -> tuple:
    """The checked inputs: design, cases, objective texts, space, bounds (all before any work)."""
    from ..objective import parse_objective, parse_pareto
    from .compare import parse_cases

    design = load_design(args.design)
    if args.competitor:
        from ..comparison import competitor_of
        design = competitor_of(design)
    design = options.with_sample_time(design, args)  # tune the sampled-data controller (docs/equations.md §14)
    cases = parse_cases(args.cases, design)
    if args.pareto:
        parse_pareto(args.pareto, "--pareto")
    else:
        parse_objective(args.objective or "MSE + 0.1*J2", "--objective")
    if args.pareto and args.sampler == "cmaes":
        raise OptionError("--sampler", "cmaes", "tpe or nsga2 with --pareto (CMA-ES has one objective)")
    return design, cases, _space(args.space), {"max_u": args.max_u, "max_v": args.max_v}


def handler(args: argparse.Namespace) -> int:
    """Run ``tune``: 0 when the tuned design beats the start, 1 when none does, 2 on bad input."""
    from ..tuning import DEFAULT_OBJECTIVE, check_study_file, tune

    options.require_extras(args, "fuzzyhinf tune", "optuna", *(["cmaes"] if args.sampler == "cmaes" else []))
    if args.study:
        check_study_file(args.study)  # a file that is not an Optuna study: refused first, left untouched
    design, cases, space, bounds = _inputs(args)
    inputs = [args.design] + ([args.space] if args.space else []) + ([args.study] if args.study else [])
    check_output_file(args.out, "-o", inputs=inputs, force=args.force, written_by_fuzzyhinf=_is_design_file)
    if args.study:
        check_output_file(args.study, "--study", inputs=[args.design, args.out], force=True)
    folder = None if not args.report else OutputFolder(args.report, "--report", REPORT_NAMES,
                                                       inputs=inputs + [args.out], force=args.force)
    result = tune(design, cases=cases, objective=args.objective or DEFAULT_OBJECTIVE, pareto=args.pareto,
                  trials=args.trials, seed=args.seed, sampler=args.sampler, study=args.study,
                  workers=args.workers, space=space, bounds=bounds, out=args.out, progress=not args.no_progress,
                  scheduler=args.scheduler, dask_workers=args.dask_workers)
    _print(result, args)
    if folder is not None:
        from ..tuning_report import write_tuning_report
        with folder:
            write_tuning_report(result, folder.path)
        print(f"  report: {folder.path / 'tuning.html'}")
    if result.design is None:
        print("fuzzyhinf tune: no feasible trial; nothing written", file=sys.stderr)
        return 1
    if not (args.pareto or result.improved):
        print(f"fuzzyhinf tune: no feasible design beats the starting one; {args.out} not written",
              file=sys.stderr)
        return 1
    return 0


def _print(result, args) -> None:
    from ..tuning_report import summary_lines
    for line in summary_lines(result):
        print(line)
    if result.design is not None and (args.pareto or result.improved):
        print(f"  written: {args.out}")
