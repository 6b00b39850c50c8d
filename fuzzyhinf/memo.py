"""The package's one memo: a thread-safe store of the most recently used values (LRU)."""
from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

__all__ = ["LRU"]


class LRU:
    """The ``size`` most recently used values of a function of a key.

    :meth:`get` returns the value kept for ``key`` or computes it with
    ``compute()`` outside the lock (two threads asking for the same new key
    may both compute it; the first value stored is kept and returned to
    both, so ``compute`` should be deterministic).

    Parameters
    ----------
    size : int
        How many values are kept (the least recently used is dropped first).
    """

    def __init__(self, size: int):
        if size < 1:
            raise ValueError(f"size = {size}: expected at least 1")
        self.size = int(size)
        self._values: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, compute: Callable):
        """The value of ``key``: kept, or ``compute()`` (then kept)."""
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                return self._values[key]
        value = compute()
        with self._lock:
            value = self._values.setdefault(key, value)
            self._values.move_to_end(key)
            while len(self._values) > self.size:
                self._values.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._values.clear()

    def __len__(self) -> int:
        with self._lock:
            return len(self._values)
