"""``fuzzyhinf benchmark DESIGN.json [--controllers K,...] [--cases ..] [--trials N] ... -o DIR [--resume]``.

Every controller tuned alike on one plant, then run over the cases (docs/equations.md §15.4,
:func:`fuzzyhinf.benchmark`).  The output folder holds, in the order they are written:

``plan.json``
    What the benchmark depends on (design hash, controllers, cases, trials, seed, objective, bounds,
    ``--vary``, ``--runs``, ``--require``, ``--confidence``, ``--T``); ``--resume`` refuses a folder whose
    plan differs.
``parts/KIND-tuning.json``, ``parts/KIND-signals.npz``, ``parts/KIND-cases.json``, ``parts/KIND-*.parquet``
    Each controller's stages as they finish (:mod:`fuzzyhinf.benchmark_parts`): the tuned design and its
    tuning's record, the case runs, the robustness batches.  Each is recorded in the folder's journal before
    it is written, so a killed benchmark keeps its finished stages and ``--resume`` runs only the rest (a
    tuning killed half-way runs again from its start: same seed, same trials).
``KIND.json``, ``benchmark.json``, ``report.html``
    At the end: each controller's tuned design file, the results (docs/user-guide.md, "Benchmark") and the
    report.

Exit 0 when no run diverged (and, with ``--vary``, no Monte Carlo run violates ``--require``), 1 when one
did (everything is written all the same), 2 on bad input, 130 when interrupted.
"""
from __future__ import annotations

import argparse
import json
import sys

from ..design import design_text, load_design
from ..files import OutputFolder
from . import options

__all__ = ["register", "handler"]

PLAN_FORMAT = "fuzzyhinf.benchmark-plan/1"
#: The keys of a benchmark's plan and what the user calls them (for ``--resume``).
PLAN_LABELS = {"format": "the plan format", "design_sha256": "the design (its contents)", "T": "--T (the horizon)",
               "controllers": "--controllers", "cases": "--cases", "trials": "--trials", "seed": "--seed",
               "objective": "--objective", "sampler": "the sampler", "bounds": "--max-u / --max-v",
               "vary": "--vary", "runs": "--runs", "require": "--require", "confidence": "--confidence"}
_OPTIONS = {"controllers": "--controllers", "cases": "--cases", "trials": "--trials", "seed": "--seed",
            "objective": "--objective", "max_u": "--max-u", "max_v": "--max-v", "vary": "--vary", "runs": "--runs",
            "require": "--require", "confidence": "--confidence", "T": "--T", "threads": "--threads"}


def output_names() -> tuple:
    """The files ``benchmark -o DIR`` writes into DIR."""
    from ..benchmark_study import CONTROLLERS
    return ("plan.json", "benchmark.json", "report.html", *(f"{k}.json" for k in CONTROLLERS), "parts/*.json",
            "parts/*.npz", "parts/*.parquet")


def register(subparsers) -> None:
    from ..benchmark_study import CONTROLLERS, TRIALS
    from ..certificates import CONFIDENCE

    p = subparsers.add_parser(
        "benchmark", help="every controller (ohinf, oiaftsfc, pid, smc, fl) tuned alike on one plant, then run "
                          "over the cases; winners, figures, robustness",
        description="Tune every controller from its starting design (the design itself, its OIAFTSFC twin, the "
                    "pid, smc and fl baselines by the rules of docs/baselines.md) with the same objective, cases, "
                    "trials, seed and bounds; run each tuned design over the cases (and with --vary its Monte Carlo "
                    "robustness runs, the same draws for every controller). Writes DIR/benchmark.json, "
                    "DIR/report.html and each tuned design as DIR/KIND.json (--resume continues an interrupted "
                    "DIR). Winners only among the realisable controllers (fl is the bound). Exit 0 when no run "
                    "diverged and no robustness run violates --require, 1 when one does (everything is written all "
                    "the same), 2 on bad input, 130 when interrupted.")
    p.add_argument("design", help="design file of the plant (JSON); a design of the proposed controller starts all "
                                  "five controllers, a baseline design only the baselines")
    p.add_argument("--controllers", nargs="+", default=None, metavar="K",
                   help=f"controller kinds, comma- or space-separated (default: {','.join(CONTROLLERS)})")
    p.add_argument("--cases", nargs="+", default=None, metavar="C",
                   help="the cases of every tuning and run (default: A B C D E F G; D+F combines)")
    p.add_argument("--trials", type=options.positive_int, default=TRIALS,
                   help=f"trials of each controller's tuning (default {TRIALS})")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of every tuning and of every run's noise (Monte Carlo run i: S + i; default 0)")
    p.add_argument("--objective", default="MSE + 0.1*J2", metavar="EXPR",
                   help="objective of every tuning: sum of w*METRIC over MSE, J1, J2, Ts (MSEhat and MSEtilde only "
                        "when every controller has an observer; default 'MSE + 0.1*J2')")
    p.add_argument("--max-u", type=options.positive_number, default=None, metavar="U",
                   help="hard bound on max |u| of every tuning")
    p.add_argument("--max-v", type=options.positive_number, default=None, metavar="V",
                   help="hard bound on max |u^(m)| of every tuning")
    p.add_argument("--vary", action="append", default=None, metavar="PATH=DIST",
                   help="robustness runs of every tuned design over this bounded distribution, e.g. "
                        "'plant.params.m=uniform(0.8,1.2)' (needs --runs and --require); repeatable")
    p.add_argument("--runs", type=options.positive_int, default=None, metavar="N",
                   help="plain Monte Carlo runs per case and controller (with --vary)")
    p.add_argument("--require", action="append", default=None, metavar="'METRIC<=X'",
                   help="bounds the robustness runs are judged by, as for fuzzyhinf robustness (with --vary)")
    p.add_argument("--confidence", type=options.probability, default=CONFIDENCE, metavar="C",
                   help=f"confidence of the Clopper-Pearson bound (default {CONFIDENCE:g})")
    p.add_argument("--T", type=options.positive_number, default=None, dest="T", metavar="SECONDS",
                   help="horizon of every run, s (default: the design's simulation.T)")
    p.add_argument("--threads", type=options.positive_int, default=None, metavar="T",
                   help="threads of the batch calls (the results do not depend on it)")
    options.add_cluster(p, "the tunings' batches and the robustness runs")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted DIR: every stage already written is read, not run (refused when "
                        "DIR/plan.json differs from this command's inputs)")
    options.add_force(p, "existing files in DIR")
    p.add_argument("--json", action="store_true", help="print benchmark.json on stdout")
    p.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=handler)


def _arguments(args) -> dict:
    """The keyword arguments of :func:`fuzzyhinf.benchmark` from the command line."""
    from ..benchmark_study import CONTROLLERS
    from ..study_folder import parse_vary

    kinds = None if args.controllers is None else [k for v in args.controllers for k in v.replace(",", " ").split()]
    cases = None if args.cases is None else [c for v in args.cases for c in v.replace(",", " ").split()]
    return {"controllers": kinds or CONTROLLERS, "cases": cases, "trials": args.trials, "seed": args.seed,
            "objective": args.objective, "max_u": args.max_u, "max_v": args.max_v,
            "vary": parse_vary(args.vary) if args.vary else None, "runs": args.runs, "require": args.require,
            "confidence": args.confidence, "T": args.T, "threads": args.threads,
            "option_name": lambda arg: _OPTIONS.get(arg, arg)}


def handler(args: argparse.Namespace) -> int:
    """Run ``benchmark``: 0, or 1 when a run diverged or violates --require (after writing everything)."""
    from ..benchmark_study import benchmark_inputs, benchmark_record
    from ..study_folder import check_resume

    # with --vary the studies extra first: it brings the tune extra too
    options.require_extras(args, "fuzzyhinf benchmark", *(["pandas", "pyarrow"] if args.vary else []), "optuna")
    kwargs = _arguments(args)
    design, starts, o = benchmark_inputs(load_design(args.design), **kwargs)  # every input, before any work
    folder = OutputFolder(args.output, "--output", output_names(), inputs=[args.design], force=args.force)
    plan = {"format": PLAN_FORMAT, **benchmark_record(design, starts, o)}
    if args.resume:
        check_resume(folder.path, plan, PLAN_LABELS, "benchmark")
    fresh = not folder.path.exists()
    try:
        with folder:
            bench = _compute(design, kwargs, folder, plan, args)
            _write_results(folder, bench)
    except Exception:
        if fresh and folder.path.is_dir() and not any(folder.path.iterdir()):
            folder.path.rmdir()  # refused before the first stage: leave nothing behind
        raise
    _print(bench, folder, args)
    failures = bench.failures()
    if failures:
        print(f"fuzzyhinf benchmark: {'; '.join(failures)}", file=sys.stderr)
    return 1 if failures else 0


def _compute(design, kwargs: dict, folder: OutputFolder, plan: dict, args):
    """plan.json (unless resumed), then every controller's stages kept as parts."""
    from ..benchmark_parts import BenchmarkStore
    from ..benchmark_study import benchmark
    from ..study_folder import remove_stale

    if not args.resume:
        remove_stale(folder.path, output_names()[1:])  # an earlier benchmark's (OutputFolder let them through)
        folder.write_bytes("plan.json", (json.dumps(plan, indent=1) + "\n").encode("utf-8"))
    store = BenchmarkStore(folder.path, folder.write_bytes)
    return benchmark(design, **{k: v for k, v in kwargs.items() if k != "T"}, scheduler=args.scheduler,
                     dask_workers=args.dask_workers, store=store, progress=not args.no_progress)


def _write_results(folder: OutputFolder, bench) -> None:
    from ..benchmark_report import benchmark_report_html

    for kind, run in bench.controllers.items():
        folder.write_bytes(f"{kind}.json", design_text(run.design).encode("utf-8"))
    folder.write_bytes("benchmark.json", (json.dumps(bench.to_json(), indent=1) + "\n").encode("utf-8"))
    folder.write_bytes("report.html", benchmark_report_html(bench).encode("utf-8"))


def _print(bench, folder: OutputFolder, args) -> None:
    from ..benchmark_report import format_tables

    if args.json:
        print(json.dumps(bench.to_json(), indent=1))
        return
    print(f"Design '{bench.design.name}': {len(bench.controllers)} controllers tuned alike "
          "(fl is the bound of model-based control: exact model and true state, NOT realisable, never the winner)")
    print()
    print(format_tables(bench, markdown=args.markdown))
    print()
    names = ", ".join(f"{k}.json" for k in bench.controllers)
    print(f"wrote {folder.path / 'benchmark.json'}, {folder.path / 'report.html'} and the tuned designs {names}")
