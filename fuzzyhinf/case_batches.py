"""The runs of one case of the robustness certificates, batch by batch: :class:`CaseBatches`.

Runs tables go through :func:`fuzzyhinf.ensemble`; each batch is kept in a
store (:class:`fuzzyhinf.study_folder.PartStore`) under a key, its part file, and
read from it when it is there, so an interrupted computation continues.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .design import Design
from .extras import require
from .sampling import Distribution, table_of_draws

__all__ = ["CaseBatches"]


class CaseBatches:
    """The runs of one case: runs tables through :func:`fuzzyhinf.ensemble`, batch by batch, each kept in
    the store under a key (its part file) and read from it when it is there."""

    def __init__(self, design: Design, case: str, inputs: tuple, store, where: dict, chunk_size: int, report):
        self.design, self.case, self.inputs, self.store = design, case, inputs, store
        self.where, self.chunk_size, self.report = where, chunk_size, report
        self.tag = case.replace("+", "_")
        self.evaluations = 0
        self.checked: set = set()  # distribution sets whose domain was checked

    def rows(self, distributions: Sequence[Distribution], u: np.ndarray, seeds) -> Any:
        """The runs table of unit points ``u`` (R, d) under ``distributions``, with a ``seed`` column (the
        domain of a set of distributions is checked once: every value lies in the supports checked)."""
        vary = {x.path: d for x, d in zip(self.inputs, distributions)}
        key = tuple(distributions)
        if key not in self.checked:
            table_of_draws(self.design, vary, np.asarray(u, dtype=float)[:1])  # DesignError outside the domain
            self.checked.add(key)
        table = table_of_draws(self.design, vary, u, check_domain=False)
        table["seed"] = [int(s) for s in np.broadcast_to(np.asarray(seeds, dtype=np.int64), (len(table),))]
        return table

    def run(self, keys: Sequence[str], blocks: Sequence, first: Sequence[int] | None = None) -> list:
        """The results table of each runs table in ``blocks`` (stored under ``keys``; its ``run`` column
        numbered from ``first``, default 0), the missing ones run in one ensemble call (chunk by chunk on
        Dask)."""
        pd = require("pandas")

        out = [self.store.load(k, b) if self.store is not None else None for k, b in zip(keys, blocks)]
        todo = [i for i, t in enumerate(out) if t is None]
        if todo:
            rows = pd.concat([blocks[i] for i in todo], ignore_index=True)
            result = self._ensemble(rows)
            start = 0
            for i in todo:
                table = result.iloc[start:start + len(blocks[i])].reset_index(drop=True)
                offset = 0 if first is None else int(first[i])
                table["run"] = list(range(offset, offset + len(table)))
                start += len(blocks[i])
                if self.store is not None:
                    self.store.save(keys[i], table)
                out[i] = table
        self.evaluations += sum(len(b) for b in blocks)
        return out

    def _ensemble(self, rows):
        from .ensembles import ensemble

        result = ensemble(self.design, rows, case=self.case, signals=(), progress=False, chunk_size=self.chunk_size,
                          **self.where)
        table = result.table.drop(columns=["wall_time"])
        table.insert(1, "case", self.case)
        return table

    def run_chunked(self, prefix: str, rows, label: str, group: int = 1):
        """``rows`` in parts of ``chunk_size`` (keys ``prefix00000`` ...), ``group`` parts per call; the
        results in one table with ``run`` the row number."""
        pd = require("pandas")

        size, n = self.chunk_size, len(rows)
        starts = list(range(0, n, size))
        tables = []
        for g in range(0, len(starts), group):
            if self.report:
                self.report(starts[g], n, label)
            chunk = starts[g:g + group]
            blocks = [rows.iloc[k:k + size].reset_index(drop=True) for k in chunk]
            tables += self.run([f"{prefix}{k // size:05d}" for k in chunk], blocks, chunk)
        if self.report:
            self.report(n, n, label)
        return pd.concat(tables, ignore_index=True)
