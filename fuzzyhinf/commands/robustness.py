"""``fuzzyhinf robustness DESIGN.json --vary PATH=DIST ... --runs N --require 'METRIC<=X' ... -o DIR``.

Robustness certificates of docs/equations.md §13.1 (:func:`fuzzyhinf.certificates.robustness`): the probability
of violating a requirement with its exact Clopper–Pearson bound, the worst case by CMA-ES from
the Monte Carlo worst, the degradation scale s* and Sobol indices.  The output folder holds, in
the order they are written:

``plan.json``
    What the computation depends on (design hash, ``--vary``, ``--runs``, ``--seed``, cases, the
    requirement, the budgets and stages, ``--chunk-size``, ``--T``); ``--resume`` refuses a folder
    whose plan differs (``--confidence`` and ``--target`` only change the statistics: they may).
``parts/CASE-00000.parquet`` ...
    Each batch of runs, as ``montecarlo``'s parts (one row per run: ``run``, ``case``, the inputs,
    ``seed``, every metric, ``settled``, ``diverged`` ...): the Monte Carlo chunks
    ``CASE-00000``, the search's generations ``CASE-search-00000``, the degradation steps
    ``CASE-scale00-start`` / ``CASE-scale00-search-00000``, ``CASE-nominal``, the Sobol chunks
    ``CASE-sobol-00000``.  Each is recorded in the folder's journal before it is written, so a
    killed run (Ctrl-C, SIGTERM, SIGKILL) keeps its finished batches and ``--resume`` continues
    every stage where it stopped, with the same results as an uninterrupted run.
``runs.parquet``, ``robustness.json``, ``report.html``
    At the end: the Monte Carlo runs of every case with their score (``value``, ``score_metric``,
    ``violated``), the results (docs/user-guide.md, "Robustness certificates") and the report.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import OptionError
from ..extras import require
from ..files import OutputFolder
from ..formatting import short_text as _fmt
from . import options

__all__ = ["register", "handler"]

OUTPUT_NAMES = ("plan.json", "runs.parquet", "robustness.json", "report.html", "parts/*.parquet")
"""The files ``robustness -o DIR`` writes into DIR."""



def _trials(text: str) -> int:
    value = str(text).strip()
    if not value.isdigit():
        raise argparse.ArgumentTypeError(f"got {text!r}; expected an integer >= 0")
    return int(value)


def _power_of_two(text: str) -> int:
    value = str(text).strip()
    if not value.isdigit() or int(value) < 8 or int(value) & (int(value) - 1):
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a power of two >= 8 (8, 16, ..., 256, ...)")
    return int(value)


def _scale(text: str) -> float:
    value = options.positive_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a number >= 1 (the box as given is s = 1)")
    return value


def register(subparsers) -> None:
    from ..certificates import CONFIDENCE, MAX_SCALE, RESOLUTION, SOBOL_SAMPLES, TARGET, WORST_CASE_TRIALS
    from ..requirements import METRICS

    p = subparsers.add_parser(
        "robustness", help="robustness certificates: probability of violation with a confidence bound, "
                           "worst case, degradation s*, Sobol indices",
        description="Over the uncertainty box of the --vary distributions: plain Monte Carlo runs give the "
                    "probability of violating the --require bounds and its exact one-sided Clopper-Pearson bound; "
                    "CMA-ES from the Monte Carlo worst searches the worst case; --degradation finds the largest "
                    "scale s* of the box that still meets the requirement; --sobol gives Sobol indices with "
                    "bootstrap intervals. Writes DIR/robustness.json, DIR/runs.parquet, DIR/report.html and the "
                    "parts (--resume continues an interrupted DIR). Exit 0 when no run violates the requirement, "
                    "1 when one does (everything is written all the same), 2 on bad input, 130 when interrupted.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--vary", action="append", required=True, metavar="PATH=DIST",
                   help="a dotted design path and a bounded distribution: uniform(a,b), loguniform(a,b) or "
                        "normal(mu,sigma,lo,hi), e.g. 'plant.params.m=uniform(0.8,1.2)'; repeatable")
    p.add_argument("--runs", type=options.positive_int, required=True, metavar="N",
                   help="plain Monte Carlo runs per case")
    p.add_argument("--require", action="append", required=True, metavar="'METRIC<=X'",
                   help="bounds METRIC<=X (METRIC one of " + ", ".join(METRICS) + "), comma-separated, "
                        "optionally for one case: 'D: MSE<=0.3'; repeatable")
    p.add_argument("--cases", nargs="+", default=["A"], metavar="C", help="cases to run (default: A)")
    p.add_argument("--confidence", type=options.probability, default=CONFIDENCE, metavar="C",
                   help=f"confidence of the Clopper-Pearson bound (default {CONFIDENCE:g})")
    p.add_argument("--target", type=options.probability, default=TARGET, metavar="P",
                   help=f"the bound whose runs needed without a violation are reported (default {TARGET:g})")
    p.add_argument("--worst-case-trials", type=_trials, default=WORST_CASE_TRIALS, metavar="T",
                   help=f"evaluations of the CMA-ES worst-case search, also per degradation step (default "
                        f"{WORST_CASE_TRIALS}; 0: the Monte Carlo worst only)")
    p.add_argument("--worst-case-metric", choices=METRICS, default=None, metavar="METRIC",
                   help="maximise this metric instead of the largest metric/bound ratio")
    p.add_argument("--degradation", action="store_true", help="find s*, the largest scale of the ranges about the "
                                                              "design's values that still meets the requirement")
    p.add_argument("--resolution", type=options.positive_number, default=None, metavar="R",
                   help=f"resolution of s* (default {RESOLUTION:g}; needs --degradation)")
    p.add_argument("--max-scale", type=_scale, default=None, metavar="S",
                   help=f"largest scale tried (default {MAX_SCALE:g}; needs --degradation)")
    p.add_argument("--sobol", choices=METRICS, default=None, metavar="METRIC",
                   help="Sobol first-order and total indices of METRIC (SALib, Saltelli sampling)")
    p.add_argument("--sobol-samples", type=_power_of_two, default=None, metavar="S",
                   help=f"base sample size, a power of two: S*(d+2) runs (default {SOBOL_SAMPLES}; needs --sobol)")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the draws, searches and bootstrap; Monte Carlo run i has the noise seed S + i")
    options.add_study_folder(
        p, "the batches", chunk_help="runs per batch call and per Monte Carlo part (default 256)",
        resume_help="continue an interrupted DIR: every batch already written is read, not run (refused when "
                    "DIR/plan.json differs from this command's inputs)")
    p.add_argument("--json", action="store_true", help="print robustness.json on stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handler)


def _settings(args) -> dict:
    """The stage options, defaults filled in; an option of a stage not asked for is refused."""
    from ..certificates import MAX_SCALE, RESOLUTION, SOBOL_SAMPLES

    for name, given, needs in (("--resolution", args.resolution, args.degradation),
                               ("--max-scale", args.max_scale, args.degradation),
                               ("--sobol-samples", args.sobol_samples, args.sobol)):
        if given is not None and not needs:
            stage = "--sobol METRIC" if name == "--sobol-samples" else "--degradation"
            raise OptionError(name, given, f"{stage} as well (it sets an option of that stage)")
    return {"worst_case_trials": args.worst_case_trials, "worst_case_metric": args.worst_case_metric,
            "degradation": bool(args.degradation),
            "resolution": args.resolution if args.resolution is not None else RESOLUTION,
            "max_scale": args.max_scale if args.max_scale is not None else MAX_SCALE,
            "sobol": args.sobol, "sobol_samples": args.sobol_samples or SOBOL_SAMPLES}


def _inputs(args) -> tuple:
    """``(design, cases, vary, requirement, settings)``, every input checked before any work."""
    from ..certificates import uncertain_inputs
    from ..ensembles import check_ensemble_size
    from ..requirements import parse_requirements
    from ..study_folder import draw_runs, parse_vary
    from .compare import parse_cases

    design = options.study_design(args)
    cases = parse_cases(args.cases, design)
    vary = parse_vary(args.vary)
    requirement = parse_requirements(args.require, "--require")
    requirement.check_cases(cases, "--require")
    settings = _settings(args)
    uncertain_inputs(design, vary, "--vary", settings["degradation"])
    if len(vary) < 2 and settings["sobol"]:
        raise OptionError("--sobol", settings["sobol"], "at least two --vary inputs (one input explains all of "
                                                        "the variance)")
    check_ensemble_size(args.runs, len(vary), cases=len(cases), option="--runs")
    draw_runs(design, vary, 1, "random", args.seed)  # the domain of each distribution, naming --vary
    if args.seed + args.runs - 1 > options.SEED_MAX:
        raise OptionError("--seed", args.seed, f"a seed <= 2**63 - {args.runs} (run i uses the noise seed S + i)")
    return design, cases, vary, requirement, settings


def handler(args: argparse.Namespace) -> int:
    """Run ``robustness``: 0, or 1 when a run violates the requirement (after writing everything)."""
    from ..joint_bound import robustness_statements
    from ..study_folder import ROBUSTNESS_PLAN_LABELS, check_resume, robustness_plan

    search = ["optuna", "cmaes"] if args.worst_case_trials else []  # the worst-case search (CMA-ES)
    options.require_extras(args, "fuzzyhinf robustness", "pandas", "pyarrow", *search,
                           *(["SALib"] if args.sobol else []))
    design, cases, vary, requirement, settings = _inputs(args)
    folder = OutputFolder(args.output, "--output", OUTPUT_NAMES, inputs=[args.design], force=args.force)
    plan = robustness_plan(design, vary, requirement, cases, settings, runs=args.runs, seed=args.seed,
                           chunk_size=args.chunk_size)
    if args.resume:
        check_resume(folder.path, plan, ROBUSTNESS_PLAN_LABELS, "robustness")
    fresh = not folder.path.exists()
    try:
        with folder:
            result = _compute(design, cases, vary, requirement, settings, folder, plan, args)
            statements = robustness_statements(result)
            _write_results(folder, result, statements)
    except Exception:
        if fresh and folder.path.is_dir() and not any(folder.path.iterdir()):
            folder.path.rmdir()  # refused before the first batch: leave nothing behind
        raise
    _print(result, folder.path, args, statements)
    return 1 if result.violated else 0


def _compute(design, cases, vary, requirement, settings, folder: OutputFolder, plan: dict, args):
    """plan.json (unless resumed), then every stage with its batches kept as parts."""
    from ..certificates import robustness
    from ..study_folder import PartStore, remove_stale

    if not args.resume:
        remove_stale(folder.path, OUTPUT_NAMES[1:])  # an earlier computation's (OutputFolder let them through)
        folder.write_bytes("plan.json", (json.dumps(plan, indent=1) + "\n").encode("utf-8"))
    try:
        return robustness(design, vary, args.runs, requirement, cases=cases, confidence=args.confidence,
                          target=args.target, seed=args.seed, threads=args.threads, scheduler=args.scheduler,
                          workers=args.dask_workers, chunk_size=args.chunk_size,
                          store=PartStore(folder.path, folder.write_bytes), progress=not args.no_progress,
                          **settings)
    except Exception:  # refused before any batch (a structure change, no scheduler): leave no plan behind
        if not args.resume and not any((folder.path / "parts").glob("*.parquet")):
            (folder.path / "plan.json").unlink(missing_ok=True)
        raise


def _write_results(folder: OutputFolder, result, statements: dict) -> None:
    pd = require("pandas")

    from ..robustness_report import robustness_report_html
    from ..study_folder import parquet_bytes

    runs = pd.concat([result.runs[c] for c in result.cases], ignore_index=True)
    folder.write_bytes("runs.parquet", parquet_bytes(runs))
    data = {**result.to_json(), **statements}
    folder.write_bytes("robustness.json", (json.dumps(data, indent=1) + "\n").encode("utf-8"))
    folder.write_bytes("report.html", robustness_report_html(result, statements).encode("utf-8"))


def worst_text(entry: dict, normalised: bool = True) -> str:
    """A worst case in words: ``MSE 0.1302 = 1.008 × the bound`` (the metric's value, then the score).

    ``normalised``: the score is docs/equations.md §13.1's largest ``metric / bound`` (False: ``--worst-case-metric``,
    the score is the metric itself).
    """
    metric, own = entry["metric"], entry.get("metric_value")
    if metric == "diverged":
        return "a run that diverged"
    if own is None:
        return f"{metric} without a value (not settled)"
    return f"{metric} {_fmt(own)}" + (f" = {_fmt(entry['value'])} × the bound" if normalised else "")


def _print(result, folder: Path, args, statements: dict) -> None:
    from ..joint_bound import joint_text

    for warning in statements["warnings"]:
        print(f"fuzzyhinf robustness: warning: {warning}", file=sys.stderr)
    if args.json:
        print(json.dumps({**result.to_json(), **statements}, indent=1))
        return
    normalised = not result.options.get("worst_case_metric")
    for case in result.cases:
        r = result.results[case]
        w, m = r["worst_search"], r["worst_monte_carlo"]
        line = (f"case {case}: {r['violations']} of {r['runs']} runs violate {result.requirement.text}; "
                f"p_hat {r['p_hat']:.4g}, p_upper {r['p_upper']:.4g} at {100 * r['confidence']:g} %; "
                f"worst {worst_text(m, normalised)} (Monte Carlo), {worst_text(w, normalised)} (search, "
                f"{w['evaluations']} evaluations, ratio {_fmt(w['ratio'])})")
        if "s_star" in r:
            line += f"; s* = {r['s_star']:.4g} (resolution {r['degradation']['resolution']:g})"
        print(line)
        for metric, indices in (r.get("sobol") or {}).items():
            if indices is None:
                print(f"  Sobol indices of {metric}: {r.get('sobol_note', 'not defined')}")
                continue
            text = ", ".join(f"{p} {v['S1']:.2f}/{v['ST']:.2f}" for p, v in indices.items())
            print(f"  Sobol S1/ST of {metric}: {text}")
    if "joint" in statements:
        print(joint_text(statements["joint"]))
    print(f"wrote {folder / 'robustness.json'}, {folder / 'runs.parquet'} and {folder / 'report.html'}")
    if result.violated:
        print("fuzzyhinf robustness: the requirement is violated (see report.html)", file=sys.stderr)
