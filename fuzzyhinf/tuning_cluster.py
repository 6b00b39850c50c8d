"""Tuning on a Dask cluster: the fixed batches of :func:`fuzzyhinf.tune` evaluated by the workers.

:func:`fuzzyhinf.tune` asks its trials in fixed batches and runs the batch's
candidates case by case, one compiled batch call per structure (α).  With
``scheduler=`` or ``dask_workers=`` (``fuzzyhinf tune --scheduler ADDRESS |
--dask-workers W``) each such call is split into one task per worker
(:func:`fuzzyhinf.scaleout.map_chunks`): a task gets the candidates' design
documents, the case and the seed, and the worker runs them through its own
build of the closed loop (compiled once, or loaded from the library cache,
and kept for the worker's life), with the noise and arrival draws of the
seed, as the in-process evaluator does.  Each row of a batch call is the
single run of its design, bit for bit, whatever rows share the call, so the
metrics, the pruning, the sampler's decisions and the tuned design are those
of an in-process tuning with the same seed.  The sampler, the study and the
checks stay in the calling process.

A worker that dies costs only time: the scheduler runs its task again on
another worker (``distributed.scheduler.allowed-failures``); the result does
not change.
"""
from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence

from .memo import LRU
from .trial_runs import Evaluator

__all__ = ["ClusterEvaluator", "cluster_evaluator", "run_designs"]

RUNNERS_KEPT = 16
"""Closed loops (one per structure, case and seed) a worker process keeps built."""
_RUNNERS = LRU(RUNNERS_KEPT)


def run_designs(documents: Sequence[Mapping], case: str, seed: int, threads: int | None) -> list:
    """Run designs of one structure under one case in one batch call: the task of a worker.

    Returns what :meth:`fuzzyhinf.trial_runs.CaseRunner.run` returns for them (the §9 metrics,
    ``max_u``, ``max_v``, or ``{"diverged": message}`` per design).  The closed loop of a
    (structure, case, seed) is built once per worker process (the :data:`RUNNERS_KEPT` most
    recently used are kept, :class:`fuzzyhinf.memo.LRU`).
    """
    from .closedloop import structure_key
    from .design import parse_design
    from .trial_runs import CaseRunner

    designs = [parse_design(doc) for doc in documents]
    key = (structure_key(designs[0]), case, int(seed))
    runner = _RUNNERS.get(key, lambda: CaseRunner(designs[0], case, seed))
    return runner.run(designs, threads)


class ClusterEvaluator(Evaluator):
    """The evaluator of :func:`fuzzyhinf.tune` whose batch calls run on a Dask client's workers."""

    def __init__(self, cases, seed: int, threads, bounds, client):
        super().__init__(cases, seed, threads, bounds)
        self.client = client

    def _width(self) -> int:
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:  # noqa: BLE001 -- a client without the query: one task per call
            return 1

    def prebuild(self, design, progress=None) -> None:
        """Nothing here: each worker builds (or loads) its closed loops on its first task."""

    def run_group(self, designs: Sequence, case: str) -> list:
        from .scaleout import map_chunks

        start = time.perf_counter()
        parts = min(len(designs), self._width())
        size = -(-len(designs) // parts)
        chunks = [([d.document for d in designs[i:i + size]], case, self.seed, self.threads)
                  for i in range(0, len(designs), size)]
        results = map_chunks(run_designs, chunks, scheduler=self.client)
        self.time["simulation"] += time.perf_counter() - start
        return [values for chunk in results for values in chunk]


@contextlib.contextmanager
def cluster_evaluator(cases, seed: int, threads, bounds, scheduler=None, dask_workers: int | None = None):
    """A :class:`ClusterEvaluator` on a cluster connected (or a LocalCluster started) for the block."""
    from .scaleout import cluster

    with cluster(scheduler, dask_workers) as client:
        yield ClusterEvaluator(cases, seed, threads, bounds, client)
