"""Scale out on Dask: call a function on chunks of work on a cluster.

:func:`map_chunks` hands chunks of work to a ``dask.distributed`` cluster — a
:class:`distributed.LocalCluster` of worker processes started for the call,
or a running cluster given by its scheduler address (or a
:class:`distributed.Client`) — and returns the results in the order of the
chunks, each chunk's result exactly once.  Dask is the scheduler; this
module only submits, gathers and cleans up.  ``distributed`` is imported on
first use, so ``import fuzzyhinf`` stays light.

Robustness
----------
A worker that dies (killed, out of memory, its machine lost) costs only
time: the scheduler runs its tasks again on the other workers (a task whose
run killed ``distributed.scheduler.allowed-failures`` + 1 workers, default
4, is given up with :class:`distributed.KilledWorker`).  An exception
raised by ``fn`` itself is not retried (fuzzyhinf's work is deterministic,
so a retry would fail again): it cancels the remaining chunks and is raised
in the caller.  On any error, and on ``KeyboardInterrupt``, the chunks still
pending are cancelled and a cluster started by the call is closed.

What travels
------------
``fn`` is pickled (by reference when it is a module-level function, as it
should be: the workers import its module, so it must be importable there)
and each chunk's arguments go with its task.  That is cheap for chunks of a
few kB (a design document and a few hundred run rows).  A large argument
shared by all chunks (MBs) is better sent once: ``client.scatter(value,
broadcast=True)`` on a client of the same cluster, and the returned future in
the chunks instead of the value (Dask replaces it by the value on the worker).
Whatever ``fn`` keeps in its process between calls (the in-process build memo
of :mod:`fuzzyhinf.simulation`) lives once per worker process, so each worker
builds or loads a compiled closed loop once; workers inherit the environment
(``FUZZYHINF_CACHE`` …) of the process that starts them.

A script that calls :func:`map_chunks` with ``workers`` must do so under
``if __name__ == "__main__":`` (the worker processes are spawned and import
the main module).
"""
from __future__ import annotations

import contextlib
import logging
import socket
import uuid
from collections.abc import Callable, Sequence
from typing import Any

from .errors import OptionError
from .extras import require

__all__ = ["map_chunks", "cluster", "CONNECT_TIMEOUT"]

#: Seconds to wait for the scheduler given by ``scheduler="tcp://HOST:PORT"`` to answer.
CONNECT_TIMEOUT = 10.0


def map_chunks(fn: Callable, chunks: Sequence[tuple], *, scheduler: Any = None, workers: int | None = None,
               progress: Callable[[int, int], Any] | None = None) -> list:
    """Call ``fn(*chunk)`` for every chunk on a Dask cluster; the results in chunk order.

    Parameters
    ----------
    fn : callable
        A picklable function, best defined at module level (see the module
        docstring); it runs in the worker processes.
    chunks : sequence of tuple
        The positional arguments of each call, one tuple per chunk.
    scheduler : str or distributed.Client, optional
        A running cluster: its scheduler address ``"tcp://HOST:PORT"`` (the
        client made for it is closed before returning) or a client of it
        (left open).  Exclusive with ``workers``.
    workers : int, optional
        Start a ``LocalCluster`` of this many worker processes, one thread
        each, bound to 127.0.0.1 and without dashboard, for this call only
        (closed before returning, also on errors).
    progress : callable(done, total), optional
        Called with ``(0, total)`` first, then after each chunk finishes.

    Returns
    -------
    list
        ``[fn(*chunks[0]), fn(*chunks[1]), ...]``.

    Raises
    ------
    OptionError
        Neither or both of ``scheduler`` and ``workers`` given (running in
        the caller's process is the caller's path), ``workers`` not a
        positive integer, a malformed scheduler address or a ``scheduler``
        of another type.
    TypeError
        ``fn`` not callable, a chunk not a tuple.
    OSError
        No scheduler answers at the address within :data:`CONNECT_TIMEOUT`.
    Exception
        What ``fn`` raised for a chunk; ``distributed.KilledWorker`` when one
        chunk killed several workers in turn.
    """
    chunks = _checked_chunks(fn, chunks)
    _check_target(scheduler, workers)
    if not chunks:
        return []
    with _client_for(scheduler, workers) as client:
        return _run(client, fn, chunks, progress)


def cluster(scheduler: Any = None, workers: int | None = None):
    """A context manager giving a ``distributed.Client`` for many :func:`map_chunks` calls.

    ``workers``: a ``LocalCluster`` of that many worker processes (one thread
    each, on 127.0.0.1, no dashboard), started on entry and closed on exit;
    ``scheduler``: a running cluster's address (a client connected for the
    block) or a client (used as it is, left open).  Exactly one of them, as
    for :func:`map_chunks`; pass the client as ``scheduler=`` to the calls.
    """
    _check_target(scheduler, workers)
    return _client_for(scheduler, workers)


def _checked_chunks(fn, chunks) -> list:
    if not callable(fn):
        raise TypeError(f"map_chunks: fn = {fn!r} is not callable")
    chunks = list(chunks)
    for i, chunk in enumerate(chunks):
        if not isinstance(chunk, tuple):
            raise TypeError(f"map_chunks: chunks[{i}] is a {type(chunk).__name__}; expected a tuple of arguments")
    return chunks


def _check_target(scheduler, workers) -> None:
    if scheduler is None and workers is None:
        raise OptionError("scheduler", None, "give scheduler (an address tcp://HOST:PORT or a distributed.Client) "
                                             "or workers (a number of local worker processes)")
    if scheduler is not None and workers is not None:
        raise OptionError("workers", workers, f"one of scheduler and workers, not both (scheduler = {scheduler!r} "
                                              "is given too)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise OptionError("workers", workers, "a positive integer (number of worker processes)")
    if scheduler is not None and not isinstance(scheduler, str):
        Client = require("distributed", "Client")
        if not isinstance(scheduler, Client):
            raise OptionError("scheduler", scheduler, "an address 'tcp://HOST:PORT' or a distributed.Client")


@contextlib.contextmanager
def _client_for(scheduler, workers):
    """A ``distributed.Client`` for the call; closes what it started (cluster, client) on the way out."""
    Client, LocalCluster = require("distributed", "Client", "LocalCluster")
    if workers is not None:
        # No dashboard; the scheduler's small HTTP server (health, metrics) on a free loopback port, not 8787.
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                          silence_logs=logging.WARNING) as cluster, \
                Client(cluster, set_as_default=False) as client:
            yield client
    elif isinstance(scheduler, str):
        with _connect(scheduler) as client:
            yield client
    else:
        yield scheduler


def _connect(address: str):
    """A client of the scheduler at ``address`` (ValueError when malformed, OSError when nobody answers)."""
    Client = require("distributed", "Client")
    parse_address = require("distributed.comm", "parse_address")
    parse_host_port = require("distributed.comm.addressing", "parse_host_port")
    try:
        scheme, location = parse_address(address, strict=True)
        if scheme != "inproc":
            host, port = parse_host_port(location)
        if scheme == "tcp":  # a refused port fails at once instead of after the timeout
            socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except ValueError as exc:
        raise OptionError("scheduler", address, f"an address tcp://HOST:PORT ({exc})") from None
    except (OSError, TimeoutError) as exc:
        raise OSError(f"scheduler = {address!r}: no Dask scheduler answers there ({exc}; "
                      f"waited at most {CONNECT_TIMEOUT:g} s)") from None


def _call(chunk: tuple, fn: Callable):
    """The task run on a worker: ``fn(*chunk)``."""
    return fn(*chunk)


def _run(client, fn, chunks: list, progress) -> list:
    """Submit every chunk, gather as they finish (driving ``progress``), cancel what is left on the way out."""
    as_completed = require("distributed", "as_completed")
    total = len(chunks)
    name = getattr(fn, "__name__", "chunk").replace("<", "").replace(">", "") or "chunk"
    run_id = uuid.uuid4().hex
    keys = [f"{name}-{run_id}-{i}" for i in range(total)]
    index = {key: i for i, key in enumerate(keys)}
    futures = client.map(_call, chunks, fn=fn, key=keys, pure=False)
    results, filled = [None] * total, [False] * total
    try:
        if progress is not None:
            progress(0, total)
        done = 0
        for future, result in as_completed(futures, loop=client.loop, with_results=True):
            i = index[future.key]
            if filled[i]:
                continue
            results[i], filled[i] = result, True
            done += 1
            if progress is not None:
                progress(done, total)
    finally:
        if not all(filled):
            client.cancel(futures)
    return results
