"""``fuzzyhinf montecarlo DESIGN.json --vary PATH=DIST ... --runs N -o DIR [--resume]``: an ensemble (spec §13).

The runs table is drawn once (:func:`fuzzyhinf.sampling.sample`) and run
chunk by chunk with :func:`fuzzyhinf.ensembles.ensemble`.  The output folder
holds, in the order they are written:

``plan.json``
    What the runs table was drawn from (design hash, ``--vary``, ``--runs``,
    ``--seed``, ``--method``, cases, chunk size, ``--T``) and the hash of the
    table; ``--resume`` refuses a folder whose plan differs.
``parts/CASE-00000.parquet``, ``parts/CASE-00000-y.npy``, ``parts/CASE-00000-yd.npy``
    One chunk of runs of one case: its rows of the table, and y(t) and y_d(t)
    of its runs decimated to at most :data:`ENVELOPE_POINTS` points (for the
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
import hashlib
import io
import json
import sys
from pathlib import Path

import numpy as np

from ..design import DesignError, load_design
from ..errors import OptionError
from ..extras import require
from ..files import OutputError, OutputFolder, atomic_write_bytes, atomic_write_text
from . import options

OUTPUT_NAMES = ("plan.json", "runs.parquet", "summary.json", "report.html", "parts/*.parquet", "parts/*.npy")
"""The files ``montecarlo -o DIR`` writes into DIR."""

PLAN_FORMAT = "fuzzyhinf.montecarlo-plan/1"
ENVELOPE_POINTS = 1000
"""At most this many points of y(t) per run are kept for the envelope of the report."""

DROPPED_COLUMNS = ("wall_time",)
"""Columns of :attr:`Ensemble.table` left out of ``runs.parquet`` (not reproducible from run to run)."""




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
    p.add_argument("--T", type=options.positive_number, default=None, dest="T", metavar="SECONDS",
                   help="horizon, s (default: the design's simulation.T)")
    options.add_sample_time(p)
    p.add_argument("--chunk-size", type=options.positive_int, default=256, metavar="C",
                   help="runs per chunk: the unit of work, of a part file and of what an interruption loses "
                        "(default 256)")
    p.add_argument("--threads", type=options.positive_int, default=None, metavar="T",
                   help="threads of the in-process batch (default: FUZZYHINF_THREADS or the machine's cores)")
    options.add_cluster(p, "the chunks")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    p.add_argument("--resume", action="store_true",
                   help="finish an interrupted DIR: run only its missing chunks (refused when DIR/plan.json "
                        "differs from what this command draws)")
    options.add_force(p, "existing files in DIR")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=handler)


# --- the runs table and the plan ---------------------------------------------------------------------------

def parse_vary(values) -> dict:
    """``["PATH=DIST", ...]`` -> ``{PATH: DIST text}``, each distribution parsed (never evaluated).

    Raises
    ------
    DesignError
        Naming ``--vary`` and the value: no ``=``, an empty path, a bad
        distribution, a path given twice.
    """
    from ..sampling import parse_distribution

    vary = {}
    for value in values:
        path, sep, dist = str(value).partition("=")
        path, dist = path.strip(), dist.strip()
        if not sep or not path or not dist:
            raise OptionError("--vary", value, "PATH=DISTRIBUTION, e.g. 'plant.params.m=uniform(0.8,1.2)'")
        if path in vary:
            raise OptionError("--vary", value, f"each path once ({path} is given twice)")
        try:
            parse_distribution(dist, "--vary")
        except DesignError as exc:
            raise OptionError("--vary", value, exc.expected) from None
        vary[path] = dist
    return vary


def draw_runs(design, vary: dict, n: int, method: str, seed: int):
    """The runs table (:func:`fuzzyhinf.sampling.sample`) with a ``seed`` column ``seed + i`` unless varied.

    Raises
    ------
    DesignError
        Naming ``--vary`` and the ``PATH=DIST`` at fault: an unknown path, or a
        distribution whose values the design cannot take (a negative mass).
    """
    from ..sampling import sample

    for path, dist in vary.items():  # one path at a time, so that the message names the culprit
        try:
            sample(design, {path: dist}, 1, method, seed)
        except DesignError as exc:
            raise OptionError("--vary", f"{path}={dist}", exc.expected) from None
    table = sample(design, vary, n, method, seed)
    if "seed" not in table.columns:
        if seed + n - 1 > options.SEED_MAX:
            raise OptionError("--seed", seed, f"a seed <= 2**63 - {n} (run i uses the noise seed S + i)")
        table["seed"] = [seed + i for i in range(n)]
    return table


def check_size(design, runs: int, inputs: int, cases: int) -> None:
    """Refuse ``--runs`` before drawing when the folder's tables and envelopes would not fit in
    :func:`fuzzyhinf.ensembles.max_ensemble_memory` (DesignError naming ``--runs``)."""
    from ..ensembles import check_ensemble_size

    envelope = 2 * 4 * len(decimation(design.steps))  # y and y_d, float32, per run and case
    check_ensemble_size(runs, inputs, cases=cases, signal_bytes=envelope, option="--runs")


def _sha256(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode("utf-8")).hexdigest()


def design_sha256(design) -> str:
    """SHA-256 of the design's document without ``simulation.T`` (``--T`` is compared on its own)."""
    document = design.to_document()
    document.get("simulation", {}).pop("T", None)
    return _sha256(document)


def make_plan(design, vary: dict, table, args, cases: tuple) -> dict:
    """The plan of an output folder: what the runs table was drawn from, and the table's hash."""
    return {"format": PLAN_FORMAT, "design_sha256": design_sha256(design), "vary": vary,
            "runs": args.runs, "seed": args.seed, "method": args.method, "cases": list(cases),
            "chunk_size": args.chunk_size, "T": design.T,
            "table_sha256": _sha256(table.to_dict(orient="list"))}


_PLAN_LABELS = {"design_sha256": "the design (its contents)", "vary": "--vary", "runs": "--runs",
                "seed": "--seed", "method": "--method", "cases": "--cases", "chunk_size": "--chunk-size",
                "T": "--T (the horizon)", "table_sha256": "the drawn runs table (a different scipy/numpy?)",
                "format": "the plan format"}


def check_resume(folder: Path, plan: dict, labels: dict | None = None, verb: str = "montecarlo") -> None:
    """Refuse ``--resume`` unless ``folder/plan.json`` is ``plan``; the message says which input differs.

    ``labels`` maps the plan's keys to what the user calls them (default: ``montecarlo``'s);
    ``verb`` names the command in the message.
    """
    try:
        old = json.loads((folder / "plan.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise OutputError("--resume", str(folder), f"a folder an interrupted 'fuzzyhinf {verb}' wrote "
                                                   "(no readable plan.json in it)") from None
    for key, label in (labels or _PLAN_LABELS).items():
        if old.get(key) != plan[key]:
            was = "" if key.endswith("sha256") else f": {old.get(key)!r} in plan.json, {plan[key]!r} now"
            raise OutputError("--resume", str(folder), f"the same inputs as the interrupted run; {label} "
                                                       f"differs{was}")


# --- chunks ------------------------------------------------------------------------------------------------

def decimation(steps: int, points: int = ENVELOPE_POINTS) -> np.ndarray:
    """Indices of the kept grid points, at most ``points`` of ``0..steps`` (both ends included)."""
    return np.unique(np.linspace(0, steps, min(points, steps + 1)).round().astype(int))


def part_paths(folder: Path, case: str, k: int) -> tuple[Path, Path, Path]:
    """``(table part, decimated y, decimated y_d)`` of chunk ``k`` of ``case``."""
    stem = folder / "parts" / f"{case.replace('+', '_')}-{k:05d}"
    return stem.with_suffix(".parquet"), Path(f"{stem}-y.npy"), Path(f"{stem}-yd.npy")


def _parquet_bytes(frame) -> bytes:
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=False)
    return buffer.getvalue()


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _chunk_table(table, rows: range, case: str):
    """The part of ``runs.parquet`` of one chunk: global run numbers, a ``case`` column, no wall time."""
    table = table.drop(columns=[c for c in DROPPED_COLUMNS if c in table.columns]).reset_index(drop=True)
    table["run"] = list(rows)
    table.insert(1, "case", case)
    return table


def _groups(todo: list, group: int) -> list:
    """``[(case, [chunk start, ...]), ...]``: the missing chunks, at most ``group`` of one case per call."""
    out = []
    for case, k in todo:
        if out and out[-1][0] == case and len(out[-1][1]) < group:
            out[-1][1].append(k)
        else:
            out.append((case, [k]))
    return out


def _write_parts(folder: Path, case: str, size: int, ranges: list, result, keep: np.ndarray,
                 write=atomic_write_bytes) -> None:
    """Split one :class:`Ensemble` of consecutive chunks into their part files (``.npy`` first), each
    with ``write(path, bytes)``."""
    offset = 0
    for rows in ranges:
        part = slice(offset, offset + len(rows))
        parquet, *npys = part_paths(folder, case, rows.start // size)
        for npy, name in zip(npys, ("y", "yd")):
            y = np.asarray(result.signal(name))[part][:, keep].astype(np.float32)
            write(npy, _npy_bytes(y))
        write(parquet, _parquet_bytes(_chunk_table(result.table.iloc[part], rows, case)))
        offset += len(rows)


def run_chunks(design, table, cases: tuple, folder: Path, args, where: dict, report=None,
               write=atomic_write_bytes) -> None:
    """Run every missing chunk of every case and write its part files (with ``write(path, bytes)``).

    ``where`` holds the ``threads``/``scheduler``/``workers`` of
    :func:`fuzzyhinf.ensembles.ensemble` and ``group``, the number of chunks
    given to one call (1 in-process; on Dask enough to keep the workers busy).
    ``report(i, total, label)`` is called before each call and at the end,
    ``i`` in runs.
    """
    from ..ensembles import ensemble

    where = dict(where)
    size, keep, group, n = args.chunk_size, decimation(design.steps), where.pop("group", 1), len(table)
    todo = [(case, k) for case in cases for k in range(0, n, size)
            if not part_paths(folder, case, k // size)[0].is_file()]
    total, done = sum(min(size, n - k) for _, k in todo), 0
    for case, starts in _groups(todo, group):
        if report:
            report(done, total, f"runs (case {case})")
        ranges = [range(k, min(k + size, n)) for k in starts]
        rows = table.iloc[[i for r in ranges for i in r]].reset_index(drop=True)
        result = ensemble(design, rows, case=case, seed=args.seed, signals=("y", "yd"), progress=False,
                          chunk_size=size, **where)
        _write_parts(folder, case, size, ranges, result, keep, write)
        done += len(rows)
    if report:
        report(total, total, "runs done")


def combine(folder: Path, cases: tuple, runs: int, size: int):
    """``(table of every run and case, {case: {"y", "yd": decimated signal (runs, K)}})`` from the parts."""
    pd = require("pandas")

    frames, signals = [], {}
    for case in cases:
        parts = [part_paths(folder, case, j) for j in range((runs + size - 1) // size)]
        frames += [pd.read_parquet(parquet) for parquet, _, _ in parts]
        signals[case] = {name: np.concatenate([np.load(p[i], allow_pickle=False) for p in parts])
                         for i, name in ((1, "y"), (2, "yd"))}
    return pd.concat(frames, ignore_index=True), signals


def _remove_stale(folder: Path) -> None:
    """A fresh (not resumed) run: remove the parts and results of an earlier ensemble in ``folder``.

    Only files :class:`OutputFolder` has let through (written by fuzzyhinf, or ``--force``) are here.
    """
    for pattern in ("parts/*.parquet", "parts/*.npy", "runs.parquet", "summary.json", "report.html"):
        for path in folder.glob(pattern):
            if path.is_file():
                path.unlink()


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


def _design(args):
    design = load_design(args.design)
    if args.T is not None:
        design = design.with_changes({"simulation": {"T": float(args.T)}})
    return options.with_sample_time(design, args)


def handler(args: argparse.Namespace) -> int:
    """Run ``montecarlo``: 0, or 1 when a run diverged (after writing everything)."""
    from .compare import parse_cases

    options.require_extras(args, "fuzzyhinf montecarlo", "pandas", "pyarrow")
    design = _design(args)
    cases = parse_cases(args.cases, design)
    vary = parse_vary(args.vary)
    check_size(design, args.runs, len(vary), len(cases))
    table = draw_runs(design, vary, args.runs, args.method, args.seed)
    folder = OutputFolder(args.output, "--output", OUTPUT_NAMES, inputs=[args.design], force=args.force)
    plan = make_plan(design, vary, table, args, cases)
    if args.resume:
        check_resume(folder.path, plan)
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
            _remove_stale(folder.path)
            folder.write_bytes(folder.path / "plan.json", (json.dumps(plan, indent=1) + "\n").encode("utf-8"))
        try:
            run_chunks(design, table, cases, folder.path, args, where, _progress(args), folder.write_bytes)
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
    atomic_write_bytes(folder / "runs.parquet", _parquet_bytes(runs))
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
