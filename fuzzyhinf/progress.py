"""Progress lines for long runs: a bar with the elapsed time, the rate and the time left."""
from __future__ import annotations

import sys
import time
from collections.abc import Callable

from .extras import require

__all__ = ["ProgressBar", "format_duration", "import_optuna"]


def import_optuna():
    """``import optuna``, without tqdm's "IProgress not found" warning in a Jupyter kernel.

    Optuna imports ``tqdm.auto``, which warns on stderr in a notebook without
    ipywidgets; fuzzyhinf draws its own progress lines (:class:`ProgressBar`)
    and uses no tqdm bar, so the warning says nothing to a user of the toolbox.
    """
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="IProgress not found")
        optuna = require("optuna")
    return optuna


def format_duration(seconds: float) -> str:
    """``"42 s"``, ``"3 min 05 s"`` or ``"1 h 02 min"``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


class ProgressBar:
    """Progress lines ``[####----] i/total label  elapsed 12 s, about 30 s left`` on a stream.

    Call it as ``bar(i, total, label)`` before run ``i`` (0-based) and with
    ``i == total`` at the end.  The clock starts at the call with ``i == 0``;
    the remaining time is the mean time per finished run times the runs left.
    On a terminal the line is redrawn in place.

    Parameters
    ----------
    stream : file-like, optional
        Default ``sys.stderr`` (looked up at each call).
    clock : callable, default time.monotonic
        Seconds; pass a fake clock to test.
    unit : str, optional
        When given, the line also shows the rate, ``12.5 runs/s`` for ``unit="runs"``.
    """

    def __init__(self, stream=None, clock: Callable[[], float] = time.monotonic, unit: str | None = None):
        self.stream = stream
        self.clock = clock
        self.unit = unit
        self.started: float | None = None

    def line(self, i: int, total: int, label: str) -> str:
        """The progress text for run ``i`` of ``total`` (starts the clock when ``i == 0``)."""
        now = self.clock()
        if i == 0 or self.started is None:
            self.started = now
        elapsed = now - self.started
        width = 24
        done = int(width * i / total) if total else width
        text = f"[{'#' * done}{'-' * (width - done)}] {i}/{total} {label}  elapsed {format_duration(elapsed)}"
        if self.unit and i > 0 and elapsed > 0:
            text += f", {i / elapsed:.3g} {self.unit}/s"
        if 0 < i < total:
            text += f", about {format_duration(elapsed / i * (total - i))} left"
        return text

    def __call__(self, i: int, total: int, label: str) -> None:
        stream = self.stream or sys.stderr
        end = "\r" if stream.isatty() and i < total else "\n"
        stream.write(self.line(i, total, label).ljust(90) + end)
        stream.flush()
