"""Where a benchmark keeps its stages, so that a killed one continues: :class:`BenchmarkStore`.

:func:`fuzzyhinf.benchmark` runs, per controller, three stages and keeps each
one in the output folder when it is done (docs/user-guide.md, "Benchmark"):

``parts/KIND-tuning.json``
    The tuned design's document and the tuning's record (start, best, trials, note).
``parts/KIND-signals.npz`` then ``parts/KIND-cases.json``
    The decimated y, y_d and u of every case (the report's figures), then the
    metrics of every case; the ``.json`` is written last, so a case stage whose
    ``.json`` exists is complete.
``parts/KIND-CASE-00000.parquet`` ... then ``parts/KIND-robustness.json``
    With ``vary``: the Monte Carlo batches of :func:`fuzzyhinf.robustness`
    (its own parts, keyed by controller), then the statistics of every case.

plus ``parts/reference.json``, the metrics of the design as given (what every
tuning's objective is normalised by).  The computation is deterministic, so a second
call with the same inputs reads every stage that is there and runs the rest.
"""
from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .files import atomic_write_bytes
from .study_folder import PartStore

__all__ = ["BenchmarkStore", "ControllerParts"]


class ControllerParts(PartStore):
    """The :class:`~fuzzyhinf.study_folder.PartStore` of one controller's robustness batches:
    ``FOLDER/parts/KIND-KEY.parquet``."""

    def __init__(self, folder, kind: str, write: Callable | None = None):
        super().__init__(folder, write)
        self.kind = kind

    def path(self, key: str) -> Path:
        """The part file of ``key`` of this controller."""
        return self.folder / "parts" / f"{self.kind}-{key}.parquet"


class BenchmarkStore:
    """The stages of a benchmark in a folder (see the module docstring).

    Parameters
    ----------
    folder : path-like
        The output folder (``parts/`` is made in it when the first stage is kept).
    write : callable(path, bytes), optional
        How a file is written (default :func:`fuzzyhinf.files.atomic_write_bytes`; the command
        line passes :meth:`fuzzyhinf.files.OutputFolder.write_bytes`, which records it first).
    """

    def __init__(self, folder, write: Callable | None = None):
        self.folder = Path(folder)
        self.write = write or atomic_write_bytes
        self.read: list = []
        """Names of the stages read back rather than run (``"ohinf-tuning"`` ...)."""

    def _path(self, name: str) -> Path:
        return self.folder / "parts" / name

    def has(self, name: str) -> bool:
        """Whether the JSON stage ``parts/NAME.json`` is there (the stage is done)."""
        return self._path(f"{name}.json").is_file()

    def load(self, name: str) -> dict | None:
        """The JSON stage ``parts/NAME.json`` when it is there, else None."""
        path = self._path(f"{name}.json")
        if not path.is_file():
            return None
        self.read.append(name)
        return json.loads(path.read_text(encoding="utf-8"))

    def save(self, name: str, data: dict) -> None:
        """Keep the JSON stage ``parts/NAME.json`` (atomically)."""
        self.write(self._path(f"{name}.json"), (json.dumps(data, indent=1) + "\n").encode("utf-8"))

    def load_arrays(self, name: str) -> dict | None:
        """The arrays of ``parts/NAME.npz`` when it is there, else None."""
        path = self._path(f"{name}.npz")
        if not path.is_file():
            return None
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}

    def save_arrays(self, name: str, arrays: dict) -> None:
        """Keep ``parts/NAME.npz`` (atomically)."""
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        self.write(self._path(f"{name}.npz"), buffer.getvalue())

    def controller_parts(self, kind: str) -> ControllerParts:
        """The part store of ``kind``'s robustness batches."""
        return ControllerParts(self.folder, kind, self.write)
