"""``fuzzyhinf montecarlo DESIGN.json --vary PATH=DIST ... --runs N -o DIR [--resume]``: an ensemble.

The ensembles of docs/equations.md §13.

The runs table is drawn once (:func:`fuzzyhinf.study_folder.draw_runs`) and run
chunk by chunk with :func:`fuzzyhinf.ensembles.ensemble`
(:func:`fuzzyhinf.study_folder.run_chunks`).  The output folder
(:mod:`fuzzyhinf.study_folder`) holds, in the order they are written:

``plan.json``
    What the runs table was drawn from (design hash, ``--vary``, ``--runs``,
    ``--seed``, ``--method``, cases, chunk size, ``--T``) and the hash of the
    table; ``--resume`` refuses a folder whose plan differs.
``parts/CASE-00000.parquet``, ``parts/CASE-00000-y.npy``, ``parts/CASE-00000-yd.npy``
    One chunk of runs of one case: its rows of the table, and y(t) and y_d(t)
    of its runs decimated to at most :data:`~fuzzyhinf.study_folder.ENVELOPE_POINTS` points (for the
    envelope of the report), each written atomically, the ``.npy`` first: a
    chunk whose ``.parquet`` exists is complete.  An interrupted ensemble loses at most the chunks in
    flight; ``--resume`` runs only the chunks that are missing.  Each file is recorded in the folder's
    journal (:meth:`fuzzyhinf.files.OutputFolder.write_bytes`) before it is written, so a folder
    left by a killed command (SIGKILL, SIGTERM) is resumed without ``--force``.
``runs.parquet``, ``summary.json``, ``report.html``
    At the end: every part combined (one row per run and case), the robustness
    statistics per case and the command's inputs, and the HTML report.

Run ``i`` of the table has the noise seed ``--seed + i`` unless ``seed`` is
varied, so every row is the same whatever the chunk size, the number of
threads or workers, and whether the ensemble was resumed.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ..extras import require
from ..files import OutputFolder, atomic_write_bytes, atomic_write_text
from ..study_folder import (
    MONTE_CARLO_PLAN_LABELS,
    check_resume,
    combine,
    decimation,
    design_sha256,
    draw_runs,
    monte_carlo_plan,
    parquet_bytes,
    parse_vary,
    remove_stale,
    run_chunks,
)
from . import options

__all__ = ["register", "handler"]

OUTPUT_NAMES = ("plan.json", "runs.parquet", "summary.json", "report.html", "parts/*.parquet", "parts/*.npy")
"""The files ``montecarlo -o DIR`` writes into DIR."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "montecarlo", help="an ensemble over plant uncertainty, initial states and seeds; tables and a report",
        description="Draw --runs runs of the design from the --vary distributions (Latin hypercube or Monte "
                    "Carlo), simulate each under every case and write DIR/runs.parquet, DIR/summary.json and "
                    "DIR/report.html, chunk by chunk (--resume finishes an interrupted folder). Exit 0 when the "
                    "ensemble ran and no run diverged, 1 when a run diverged (everything is written all the "
                    "same), 2 on bad input, 130 when interrupted.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--vary", action="append", required=True, metavar="PATH=DIST",
                   help="a dotted design path and its distribution, e.g. 'plant.params.m=uniform(0.8,1.2)', "
                        "'controller.lambda=loguniform(1e-3,1e-1)', 'simulation.x0[0]=normal(0,0.1,-0.3,0.3)', "
                        "'seed=list(1,2,3)'; repeatable")
    p.add_argument("--runs", type=options.positive_int, required=True, metavar="N", help="number of runs per case")
    p.add_argument("--cases", nargs="+", default=["A"], metavar="C", help="cases to run (default: A)")
    p.add_argument("--seed", type=options.seed, default=0,
                   help="seed of the draws; run i has the noise seed S + i unless 'seed' is varied (default 0)")
    p.add_argument("--method", choices=["lhs", "random"], default="lhs",
                   help="Latin hypercube (default) or plain Monte Carlo")
    options.add_study_folder(
        p, "the chunks",
        chunk_help="runs per chunk: the unit of work, of a part file and of what an interruption loses (default 256)",
        resume_help="finish an interrupted DIR: run only its missing chunks (refused when DIR/plan.json differs "
                    "from what this command draws)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handler)


# --- the runs table -------------------------------------------------------------------------------------------

def check_size(design, runs: int, inputs: int, cases: int) -> None:
    """Refuse ``--runs`` before drawing when the folder's tables and envelopes would not fit in
    :func:`fuzzyhinf.ensembles.max_ensemble_memory` (OptionError naming ``--runs``)."""
    from ..ensembles import check_ensemble_size

    envelope = 2 * 4 * len(decimation(design.steps))  # y and y_d, float32, per run and case
    check_ensemble_size(runs, inputs, cases=cases, signal_bytes=envelope, option="--runs")


# --- the command -------------------------------------------------------------------------------------------

def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("fuzzyhinf", "numpy", "scipy", "pandas", "pyarrow", "casadi", "distributed"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _inputs(args, design, vary: dict, cases: tuple) -> dict:
    return {"design": str(args.design), "design_name": design.name, "design_sha256": design_sha256(design),
            "vary": vary, "runs": args.runs, "seed": args.seed, "method": args.method, "cases": list(cases),
            "T": design.T, "chunk_size": args.chunk_size, "versions": _versions()}


def handler(args: argparse.Namespace) -> int:
    """Run ``montecarlo``: 0, or 1 when a run diverged (after writing everything)."""
    from .compare import parse_cases

    options.require_extras(args, "fuzzyhinf montecarlo", "pandas", "pyarrow")
    design = options.study_design(args)
    cases = parse_cases(args.cases, design)
    vary = parse_vary(args.vary)
    check_size(design, args.runs, len(vary), len(cases))
    table = draw_runs(design, vary, args.runs, args.method, args.seed)
    folder = OutputFolder(args.output, "--output", OUTPUT_NAMES, inputs=[args.design], force=args.force)
    plan = monte_carlo_plan(design, vary, table, runs=args.runs, seed=args.seed, method=args.method, cases=cases,
                            chunk_size=args.chunk_size)
    if args.resume:
        check_resume(folder.path, plan, MONTE_CARLO_PLAN_LABELS, "montecarlo")
    fresh = not folder.path.exists()
    try:
        return _write(design, table, cases, folder, plan, args, vary)
    except Exception:
        if fresh and folder.path.is_dir() and not any(folder.path.iterdir()):
            folder.path.rmdir()  # refused before the first chunk: leave nothing behind
        raise


def _write(design, table, cases: tuple, folder: OutputFolder, plan: dict, args, vary: dict) -> int:
    """Write plan.json (unless resumed), the missing chunks and the results; the exit code."""
    with folder, _placement(args) as where:
        if not args.resume:
            remove_stale(folder.path, OUTPUT_NAMES[1:])
            folder.write_bytes(folder.path / "plan.json", (json.dumps(plan, indent=1) + "\n").encode("utf-8"))
        try:
            run_chunks(design, table, cases, folder.path, chunk_size=args.chunk_size, seed=args.seed, where=where,
                       report=_progress(args), write=folder.write_bytes)
        except Exception:  # refused before any chunk (a structure change, no scheduler): leave no plan behind
            if not args.resume and not any((folder.path / "parts").glob("*.parquet")):
                (folder.path / "plan.json").unlink(missing_ok=True)
            raise
        diverged = _finish(design, folder.path, cases, args,
                           {**_inputs(args, design, vary, cases), "input_columns": list(table.columns)})
    return 1 if diverged else 0


def _progress(args):
    if args.no_progress:
        return None
    from ..progress import ProgressBar
    return ProgressBar(unit="runs")


REMOTE_GROUP = 8
"""Chunks given to one call on a running cluster (``--scheduler``): what an interruption may lose."""


class _placement:
    """Where the chunks run: in-process threads, a LocalCluster started once for the command, or a cluster."""

    def __init__(self, args):
        self.args, self.cluster, self.client = args, None, None

    def __enter__(self) -> dict:
        args = self.args
        if args.scheduler is not None:  # fuzzyhinf.scaleout connects (and says so when nobody answers)
            return {"threads": args.threads, "scheduler": args.scheduler, "group": REMOTE_GROUP}
        if args.dask_workers is None:
            return {"threads": args.threads}
        import logging

        Client, LocalCluster = require("distributed", "Client", "LocalCluster")
        self.cluster = LocalCluster(n_workers=args.dask_workers, threads_per_worker=1, processes=True,
                                    host="127.0.0.1", dashboard_address=None, silence_logs=logging.WARNING)
        self.client = Client(self.cluster, set_as_default=False)
        return {"threads": args.threads, "scheduler": self.client, "group": 2 * args.dask_workers}

    def __exit__(self, *exc) -> None:
        for thing in (self.client, self.cluster):
            if thing is not None:
                thing.close()


def case_summary(design, case: str, table, inputs: list) -> dict:
    """:meth:`Ensemble.summary` of the combined runs of one case (the rows of every chunk)."""
    from ..ensembles import Ensemble

    t = design.dt * np.arange(design.steps + 1)
    return Ensemble(design, case, t, table.drop(columns=["case"]), (), tuple(inputs)).summary()


def _finish(design, folder: Path, cases: tuple, args, inputs: dict) -> bool:
    """Combine the parts, write runs.parquet, summary.json and report.html; True when a run diverged."""
    from ..ensemble_report import write_ensemble_report

    runs, envelopes = combine(folder, cases, args.runs, args.chunk_size)
    atomic_write_bytes(folder / "runs.parquet", parquet_bytes(runs))
    summaries = {case: case_summary(design, case, runs[runs["case"] == case].reset_index(drop=True),
                                    inputs["input_columns"]) for case in cases}
    atomic_write_text(folder / "summary.json", json.dumps({"format": "fuzzyhinf.montecarlo/1", **inputs,
                                                           "summary": summaries}, indent=1, default=str) + "\n")
    t = design.dt * decimation(design.steps)
    write_ensemble_report(folder / "report.html", design, runs, envelopes, t, summaries, inputs)
    for case in cases:
        s = summaries[case]
        mse = (s.get("quantiles") or {}).get("MSE") or {}
        spread = (f"; MSE median {mse['50']:.4g} (5-95 %: {mse['5']:.4g} to {mse['95']:.4g})"
                  if all(isinstance(mse.get(q), float) for q in ("5", "50", "95")) else "")
        print(f"case {case}: {s.get('runs')} runs, success rate {100 * s.get('success_rate', float('nan')):.1f} % "
              f"(settled, not diverged), {int(runs.loc[runs['case'] == case, 'diverged'].sum())} diverged{spread}")
    print(f"wrote {folder / 'runs.parquet'}, {folder / 'summary.json'} and {folder / 'report.html'}")
    n_diverged = int(runs["diverged"].sum())
    if n_diverged:
        print(f"fuzzyhinf montecarlo: {n_diverged} run(s) diverged (see report.html)", file=sys.stderr)
    return bool(n_diverged)
