"""Option types and options shared by several verbs.

An option type raises :class:`argparse.ArgumentTypeError`, which argparse
turns into exit code 2 with ``argument --seed: got '-1'; expected ...``.
"""
from __future__ import annotations

import argparse
import math
import re
import zipfile
from pathlib import Path

from ..arguments import SEED_MAX
from ..errors import OptionError

__all__ = ["seed", "positive_number", "positive_int", "probability", "add_sample_time", "with_sample_time", "add_study_folder",
           "study_design", "add_cluster", "require_extras", "add_force", "is_result_file"]


def seed(text: str) -> int:
    """``--seed``: a decimal integer 0 <= seed <= :data:`SEED_MAX`."""
    value = str(text).strip()
    if not re.fullmatch(r"[0-9]+", value) or int(value) > SEED_MAX:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected an integer 0 <= seed <= 2**63 - 1")
    return int(value)


def positive_number(text: str) -> float:
    """A finite number > 0 (``--T``, ``--dt``, ``--spr-observer``)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a finite number > 0")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (``--runs``, ``--trials``, ``--workers``, ``--substeps`` ...)."""
    value = str(text).strip()
    if not value.isdigit() or int(value) < 1:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a positive integer (>= 1)")
    return int(value)


def probability(text: str) -> float:
    """A number 0 < p < 1 (``--confidence``, ``--target``)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 0 < value < 1):
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a number between 0 and 1 (exclusive)")
    return value


def add_sample_time(parser: argparse.ArgumentParser) -> None:
    """The ``--sample-time TS`` option: the sampled-data controller (docs/deployment.md)."""
    parser.add_argument("--sample-time", type=positive_number, default=None, metavar="TS", dest="sample_time",
                        help="run the sampled-data controller (docs/deployment.md, \"Sampled-data mode\") with "
                             "period TS, s, an integer multiple of dt no longer than the horizon T (default: the "
                             "design's simulation.sampling.period, else continuous)")


def with_sample_time(design, args):
    """``design`` with ``--sample-time`` applied (OptionError, exit 2, unless a multiple of dt)."""
    ts = getattr(args, "sample_time", None)
    if ts is None:
        return design
    from ..simulation import with_sample_time as apply
    try:
        return apply(design, ts)
    except OptionError as err:
        if err.field != "sample_time":
            raise
        raise OptionError("--sample-time", ts, err.expected) from None


def add_study_folder(parser: argparse.ArgumentParser, work: str, chunk_help: str, resume_help: str) -> None:
    """The options of a study verb's run and output folder (``montecarlo``, ``robustness``): ``--T``,
    ``--sample-time``, ``--chunk-size``, ``--threads``, where ``work`` runs (:func:`add_cluster`),
    ``-o DIR``, ``--resume`` and ``--force``."""
    parser.add_argument("--T", type=positive_number, default=None, dest="T", metavar="SECONDS",
                        help="horizon, s (default: the design's simulation.T)")
    add_sample_time(parser)
    parser.add_argument("--chunk-size", type=positive_int, default=256, metavar="C", help=chunk_help)
    parser.add_argument("--threads", type=positive_int, default=None, metavar="T",
                        help="threads of the in-process batch (default: FUZZYHINF_THREADS or the machine's cores)")
    add_cluster(parser, work)
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write")
    parser.add_argument("--resume", action="store_true", help=resume_help)
    add_force(parser, "existing files in DIR")


def study_design(args):
    """The design of a study verb (``montecarlo``, ``robustness``): ``args.design`` with ``--T`` and
    ``--sample-time`` applied."""
    from ..design import load_design

    design = load_design(args.design)
    if args.T is not None:
        design = design.with_changes({"simulation": {"T": float(args.T)}})
    return with_sample_time(design, args)


def add_cluster(parser: argparse.ArgumentParser, work: str) -> None:
    """``--dask-workers W | --scheduler ADDRESS`` (one of them, or neither: in-process): where ``work`` runs."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--dask-workers", type=positive_int, default=None, metavar="W",
                       help=f"run {work} on a Dask LocalCluster of W worker processes")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help=f"run {work} on a running Dask cluster, e.g. tcp://HOST:8786 (README, 'Running on a "
                            "cluster')")


def require_extras(args, feature: str, *modules: str) -> None:
    """Before any work: import the optional libraries a verb needs, ``distributed`` too with a cluster option.

    Raises :class:`fuzzyhinf.errors.MissingExtraError` (exit 2, one line with
    ``pip install 'fuzzyhinf[EXTRA]'``) for the first one missing
    (:func:`fuzzyhinf.extras.require`).
    """
    from ..extras import require

    for module in modules:
        require(module, feature=feature)
    if getattr(args, "dask_workers", None) is not None or getattr(args, "scheduler", None) is not None:
        require("distributed", feature=f"{feature} on a Dask cluster (--dask-workers, --scheduler)")


def add_force(parser: argparse.ArgumentParser, what: str) -> None:
    """The ``--force`` option: replace existing output files fuzzyhinf did not write."""
    parser.add_argument("--force", action="store_true",
                        help=f"replace {what} even when fuzzyhinf did not write it (an input file of the "
                             f"command is never replaced)")


RESULT_MEMBERS = ("t", "y", "yd", "x", "xhat", "u", "theta_f", "theta_g", "MSE", "design", "case", "seed",
                  "backend", "observer_form")
"""Arrays every result file of :meth:`fuzzyhinf.simulation.Result.save` holds."""


def is_result_file(path: Path) -> bool:
    """True when ``path`` is a result ``.npz`` written by fuzzyhinf (it holds :data:`RESULT_MEMBERS`).

    Only the zip directory is read; no array is loaded.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (OSError, zipfile.BadZipFile, ValueError):
        return False
    return all(f"{m}.npy" in names for m in RESULT_MEMBERS)
