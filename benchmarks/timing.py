"""Timing helper shared by the benchmark scripts (run them from the repository root)."""
from __future__ import annotations

import statistics
import time


def median_time(fun, repeat: int, warmup: int = 1):
    """Median wall time (s) of ``repeat`` calls of ``fun`` after ``warmup`` calls, and its last result."""
    for _ in range(warmup):
        fun()
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def median_cpu_time(fun, repeat: int, warmup: int = 1):
    """Median CPU time of this thread (s) of ``repeat`` calls of ``fun`` after ``warmup`` calls, and its last
    result: on a shared machine the time the call itself used, not that of the other tenants."""
    for _ in range(warmup):
        fun()
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.thread_time()
        out = fun()
        times.append(time.thread_time() - t0)
    return statistics.median(times), out
