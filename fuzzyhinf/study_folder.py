"""The output folder of a long study (``fuzzyhinf montecarlo``, ``fuzzyhinf robustness``): plan, parts, resume.

A study writes into one folder, in this order:

``plan.json``
    What the study depends on (:func:`monte_carlo_plan`, :func:`robustness_plan`: the
    design's hash :func:`design_sha256`, ``--vary``, ``--runs``, ``--seed`` ...).  A
    resumed study (``--resume``) must have the very same plan (:func:`check_resume`, which
    names the input that differs).
``parts/KEY.parquet``
    The results table of one batch of runs (one row per run: ``run``, ``case``, the
    inputs, ``seed``, the metrics, ``settled``, ``diverged``, ``t_diverged``,
    ``diverged_state``), each written atomically and recorded in the folder's journal
    first (:meth:`fuzzyhinf.files.OutputFolder.write_bytes`), so that a killed study
    loses at most the batches in flight and ``--resume`` runs only the missing ones.
    ``montecarlo`` keys its chunks ``CASE-00000`` and writes beside each part the
    decimated y(t) and y_d(t) of its runs (``CASE-00000-y.npy``, ``-yd.npy``, before
    the ``.parquet``: a chunk whose ``.parquet`` exists is complete; :func:`run_chunks`,
    :func:`combine`); ``robustness`` keeps every batch of every stage in a
    :class:`PartStore`.
the results
    Written last by the command (``runs.parquet`` and its summary and report).

The runs table of ``--vary`` is drawn by :func:`draw_runs` (run ``i`` has the noise seed
``seed + i`` unless ``seed`` is varied, so a row is the same whatever the chunk size,
the threads or workers, and whether the study was resumed).
"""
from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .arguments import SEED_MAX
from .design import DesignError
from .errors import OptionError
from .extras import require
from .files import OutputError, atomic_write_bytes

__all__ = ["parse_vary", "draw_runs", "design_sha256", "monte_carlo_plan", "robustness_plan", "check_resume",
           "remove_stale", "PartStore", "decimation", "part_paths", "run_chunks", "combine", "parquet_bytes",
           "SEED_MAX", "ENVELOPE_POINTS", "MONTE_CARLO_PLAN_LABELS", "ROBUSTNESS_PLAN_LABELS"]

ENVELOPE_POINTS = 1000
"""At most this many points of y(t) per run are kept for the envelope of the Monte Carlo report."""
DROPPED_COLUMNS = ("wall_time",)
"""Columns of :attr:`Ensemble.table` left out of the parts (not reproducible from run to run)."""

MONTE_CARLO_PLAN_FORMAT = "fuzzyhinf.montecarlo-plan/1"
ROBUSTNESS_PLAN_FORMAT = "fuzzyhinf.robustness-plan/1"
#: The keys of a Monte Carlo plan and what the user calls them (for :func:`check_resume`).
MONTE_CARLO_PLAN_LABELS = {"design_sha256": "the design (its contents)", "vary": "--vary", "runs": "--runs",
                           "seed": "--seed", "method": "--method", "cases": "--cases", "chunk_size": "--chunk-size",
                           "T": "--T (the horizon)",
                           "table_sha256": "the drawn runs table (a different scipy/numpy?)",
                           "format": "the plan format"}
#: The keys of a robustness plan and what the user calls them (``--confidence`` and ``--target`` only change
#: the statistics: they may differ).
ROBUSTNESS_PLAN_LABELS = {"format": "the plan format", "design_sha256": "the design (its contents)",
                          "vary": "--vary", "runs": "--runs", "seed": "--seed", "cases": "--cases",
                          "requirement": "--require", "chunk_size": "--chunk-size", "T": "--T (the horizon)",
                          "worst_case_trials": "--worst-case-trials", "worst_case_metric": "--worst-case-metric",
                          "degradation": "--degradation", "resolution": "--resolution", "max_scale": "--max-scale",
                          "sobol": "--sobol", "sobol_samples": "--sobol-samples"}


# --- the runs table -----------------------------------------------------------------------------------------

def parse_vary(values) -> dict:
    """``["PATH=DIST", ...]`` -> ``{PATH: DIST text}``, each distribution parsed (never evaluated).

    Raises
    ------
    OptionError
        Naming ``--vary`` and the value: no ``=``, an empty path, a bad
        distribution, a path given twice.
    """
    from .sampling import parse_distribution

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
        except OptionError as exc:
            raise OptionError("--vary", value, exc.expected) from None
        vary[path] = dist
    return vary


def draw_runs(design, vary: dict, n: int, method: str, seed: int):
    """The runs table (:func:`fuzzyhinf.sampling.sample`) with a ``seed`` column ``seed + i`` unless varied.

    Raises
    ------
    OptionError
        Naming ``--vary`` and the ``PATH=DIST`` at fault: an unknown path, or a
        distribution whose values the design cannot take (a negative mass);
        ``--seed`` when ``seed + n - 1`` exceeds :data:`SEED_MAX`.
    """
    from .sampling import sample

    for path, dist in vary.items():  # one path at a time, so that the message names the culprit
        try:
            sample(design, {path: dist}, 1, method, seed)
        except (DesignError, OptionError) as exc:
            raise OptionError("--vary", f"{path}={dist}", exc.expected) from None
    table = sample(design, vary, n, method, seed)
    if "seed" not in table.columns:
        if seed + n - 1 > SEED_MAX:
            raise OptionError("--seed", seed, f"a seed <= 2**63 - {n} (run i uses the noise seed S + i)")
        table["seed"] = [seed + i for i in range(n)]
    return table


# --- the plan -----------------------------------------------------------------------------------------------

def _sha256(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode("utf-8")).hexdigest()


def design_sha256(design) -> str:
    """SHA-256 of the design's document without ``simulation.T`` (``--T`` is compared on its own)."""
    document = design.to_document()
    document.get("simulation", {}).pop("T", None)
    return _sha256(document)


def monte_carlo_plan(design, vary: dict, table, *, runs: int, seed: int, method: str, cases: tuple,
                     chunk_size: int) -> dict:
    """The plan of a Monte Carlo folder: what the runs table was drawn from, and the table's hash."""
    return {"format": MONTE_CARLO_PLAN_FORMAT, "design_sha256": design_sha256(design), "vary": vary,
            "runs": runs, "seed": seed, "method": method, "cases": list(cases), "chunk_size": chunk_size,
            "T": design.T, "table_sha256": _sha256(table.to_dict(orient="list"))}


def robustness_plan(design, vary: dict, requirement, cases: tuple, settings: dict, *, runs: int, seed: int,
                    chunk_size: int) -> dict:
    """The plan of a robustness folder: everything the runs depend on (``settings``: the stages' options)."""
    return {"format": ROBUSTNESS_PLAN_FORMAT, "design_sha256": design_sha256(design), "vary": vary, "runs": runs,
            "seed": seed, "cases": list(cases), "requirement": requirement.text, "chunk_size": chunk_size,
            "T": design.T, **settings}


def check_resume(folder: Path, plan: dict, labels: dict, verb: str) -> None:
    """Refuse ``--resume`` unless ``folder/plan.json`` is ``plan``; the message says which input differs.

    ``labels`` maps the plan's keys to what the user calls them (:data:`MONTE_CARLO_PLAN_LABELS`,
    :data:`ROBUSTNESS_PLAN_LABELS`); ``verb`` names the command in the message.

    Raises
    ------
    OutputError
        Naming ``--resume``: no readable plan, or an input that differs.
    """
    try:
        old = json.loads((Path(folder) / "plan.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise OutputError("--resume", str(folder), f"a folder an interrupted 'fuzzyhinf {verb}' wrote "
                                                   "(no readable plan.json in it)") from None
    for key, label in labels.items():
        if old.get(key) != plan[key]:
            was = "" if key.endswith("sha256") else f": {old.get(key)!r} in plan.json, {plan[key]!r} now"
            raise OutputError("--resume", str(folder), f"the same inputs as the interrupted run; {label} "
                                                       f"differs{was}")


def remove_stale(folder: Path, patterns) -> None:
    """A fresh (not resumed) study: remove the files of ``patterns`` an earlier study left in ``folder``.

    Only files :class:`~fuzzyhinf.files.OutputFolder` has let through (written by fuzzyhinf, or
    ``--force``) are there.
    """
    for pattern in patterns:
        for path in Path(folder).glob(pattern):
            if path.is_file():
                path.unlink()


# --- parts: one results table per batch ------------------------------------------------------------------------

def parquet_bytes(frame) -> bytes:
    """A DataFrame as the bytes of a Parquet file (no index)."""
    buffer = io.BytesIO()
    frame.to_parquet(buffer, index=False)
    return buffer.getvalue()


class PartStore:
    """Part files ``FOLDER/parts/KEY.parquet`` of batches of runs of a deterministic computation.

    Every computation that uses it (:func:`fuzzyhinf.certificates.robustness`) asks, on a
    second call with the same inputs, for the same batches under the same keys in the same
    order: a batch whose part exists is read instead of run (after checking that the part
    holds the very inputs asked for), the others are run and written.

    Parameters
    ----------
    folder : path-like
        The output folder (``parts/`` is created in it when the first part is written).
    write : callable(path, bytes), optional
        How a file is written (default :func:`fuzzyhinf.files.atomic_write_bytes`; the command
        line passes :meth:`fuzzyhinf.files.OutputFolder.write_bytes`).
    """

    def __init__(self, folder, write: Callable | None = None):
        self.folder = Path(folder)
        self.write = write or atomic_write_bytes
        self.read = 0
        """Number of batches read from existing parts by this store (not run again)."""

    def path(self, key: str) -> Path:
        """The part file of ``key``."""
        return self.folder / "parts" / f"{key}.parquet"

    def load(self, key: str, rows):
        """The results table of batch ``key`` when its part exists and holds the runs ``rows``, else None.

        Raises
        ------
        OptionError
            Option ``--resume``: the part holds other runs than those asked for
            (it was written by another computation).
        """
        pd = require("pandas")

        path = self.path(key)
        if not path.is_file():
            return None
        table = pd.read_parquet(path)
        if len(table) != len(rows) or not all(c in table.columns for c in rows.columns) or not all(
                np.array_equal(np.asarray(table[c].tolist(), dtype=object), np.asarray(rows[c].tolist(), dtype=object))
                for c in rows.columns):
            raise OptionError("--resume", str(path), "parts written by the same computation (this part holds "
                                                     "other runs; start afresh without --resume)")
        self.read += 1
        return table

    def save(self, key: str, table) -> Path:
        """Write the results table of batch ``key`` (atomically, with ``write``)."""
        path = self.path(key)
        self.write(path, parquet_bytes(table))
        return path


# --- Monte Carlo chunks: a part and the decimated signals of its runs ----------------------------------------------

def decimation(steps: int, points: int = ENVELOPE_POINTS) -> np.ndarray:
    """Indices of the kept grid points, at most ``points`` of ``0..steps`` (both ends included)."""
    return np.unique(np.linspace(0, steps, min(points, steps + 1)).round().astype(int))


def part_paths(folder: Path, case: str, k: int) -> tuple[Path, Path, Path]:
    """``(table part, decimated y, decimated y_d)`` of chunk ``k`` of ``case``."""
    stem = Path(folder) / "parts" / f"{case.replace('+', '_')}-{k:05d}"
    return stem.with_suffix(".parquet"), Path(f"{stem}-y.npy"), Path(f"{stem}-yd.npy")


def _npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _chunk_table(table, rows: range, case: str):
    """The part of one chunk: global run numbers, a ``case`` column, no wall time."""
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
        write(parquet, parquet_bytes(_chunk_table(result.table.iloc[part], rows, case)))
        offset += len(rows)


def run_chunks(design, table, cases: tuple, folder: Path, *, chunk_size: int, seed: int, where: dict,
               report=None, write=atomic_write_bytes) -> None:
    """Run every missing chunk of every case and write its part files (with ``write(path, bytes)``).

    ``where`` holds the ``threads``/``scheduler``/``workers`` of
    :func:`fuzzyhinf.ensembles.ensemble` and ``group``, the number of chunks
    given to one call (1 in-process; on Dask enough to keep the workers busy).
    ``report(i, total, label)`` is called before each call and at the end,
    ``i`` in runs.
    """
    from .ensembles import ensemble

    where = dict(where)
    size, keep, group, n = chunk_size, decimation(design.steps), where.pop("group", 1), len(table)
    todo = [(case, k) for case in cases for k in range(0, n, size)
            if not part_paths(folder, case, k // size)[0].is_file()]
    total, done = sum(min(size, n - k) for _, k in todo), 0
    for case, starts in _groups(todo, group):
        if report:
            report(done, total, f"runs (case {case})")
        ranges = [range(k, min(k + size, n)) for k in starts]
        rows = table.iloc[[i for r in ranges for i in r]].reset_index(drop=True)
        result = ensemble(design, rows, case=case, seed=seed, signals=("y", "yd"), progress=False,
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
