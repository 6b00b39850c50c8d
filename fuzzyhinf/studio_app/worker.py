"""A background thread that runs only the latest job: the studio's simulation and proof workers.

While the user moves a control, states arrive faster than a run or a proof
ends.  :class:`LatestJob` keeps one pending job: a job submitted while
another one waits replaces it (the older state no longer matters), and the
running job finishes undisturbed (its result is dropped by the page when a
newer state has been shown since).
"""
from __future__ import annotations

import logging
import threading
from collections.abc import Callable

__all__ = ["LatestJob"]

_log = logging.getLogger("fuzzyhinf.studio")


class LatestJob:
    """One daemon thread running the most recently submitted job.

    Parameters
    ----------
    name : str
        Thread name (shown in debuggers and logs).
    """

    def __init__(self, name: str):
        self._name = name
        self._pending: Callable[[], None] | None = None
        self._closed = False
        self._busy = False
        self._wake = threading.Condition()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None]) -> None:
        """Run ``job()`` on the thread after the running one; replaces a job still waiting.

        ``job`` must handle its own errors; one that escapes is logged in one line and dropped.
        """
        with self._wake:
            if self._closed:
                return
            self._pending = job
            self._wake.notify()

    def idle(self) -> bool:
        """Whether no job is running or waiting."""
        with self._wake:
            return self._pending is None and not self._busy

    def close(self) -> None:
        """Drop the waiting job and end the thread after the running one."""
        with self._wake:
            self._closed = True
            self._pending = None
            self._wake.notify()

    def _loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                job, self._pending = self._pending, None
                self._busy = True
            try:
                job()
            except Exception as exc:  # noqa: BLE001 -- a worker must outlive a bad job
                _log.error("%s: %s: %s", self._name, type(exc).__name__, exc)
            finally:
                with self._wake:
                    self._busy = False
