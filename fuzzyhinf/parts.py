"""Batches of runs kept as part files, so that an interrupted study continues where it stopped.

:class:`PartStore` keeps the results table of each batch of runs of a long
computation (:func:`fuzzyhinf.certificates.robustness`) as
``FOLDER/parts/KEY.parquet``, laid out like the parts of ``fuzzyhinf
montecarlo`` (``parts/CASE-00000.parquet``: one row per run, ``run``,
``case``, the inputs, ``seed``, the metrics, ``settled``, ``diverged``,
``t_diverged``, ``diverged_state``).  Every computation that uses it is
deterministic given its inputs, so on a second call it asks for the same
batches under the same keys in the same order: a batch whose part exists is
read instead of run (after checking that the part holds the very inputs
asked for), the others are run and written.  A part is written atomically,
through the ``write`` function given (the command line passes
:meth:`fuzzyhinf.files.OutputFolder.write_bytes`, which records it in the
folder's journal first), so a kill loses at most the batches in flight.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Callable

import numpy as np

from .design import DesignError
from .extras import require
from .files import atomic_write_bytes

__all__ = ["PartStore"]


class PartStore:
    """Part files ``FOLDER/parts/KEY.parquet`` of batches of runs (see the module docstring).

    Parameters
    ----------
    folder : path-like
        The output folder (``parts/`` is created in it when the first part is written).
    write : callable(path, bytes), optional
        How a file is written (default :func:`fuzzyhinf.files.atomic_write_bytes`).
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
        DesignError
            Field ``--resume``: the part holds other runs than those asked for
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
            raise DesignError("--resume", str(path), "parts written by the same computation (this part holds "
                                                     "other runs; start afresh without --resume)")
        self.read += 1
        return table

    def save(self, key: str, table) -> Path:
        """Write the results table of batch ``key`` (atomically, with ``write``)."""
        buffer = io.BytesIO()
        table.to_parquet(buffer, index=False)
        path = self.path(key)
        self.write(path, buffer.getvalue())
        return path
