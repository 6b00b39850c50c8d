"""Settings read from the environment: one parser for every integer variable.

``$FUZZYHINF_THREADS`` (threads of a batch), ``$FUZZYHINF_CACHE_MAX``
(libraries the cache keeps), ``$FUZZYHINF_MAX_RUN_MEMORY`` (bytes one run may
use), ``$FUZZYHINF_MAX_ENSEMBLE_MEMORY`` (bytes an ensemble may use) are read
by :func:`env_int`; a bad value is an
:class:`~fuzzyhinf.errors.OptionError` naming the variable (exit 2 on the
command line).
"""
from __future__ import annotations

import os

from .errors import OptionError

__all__ = ["env_int"]


def env_int(name: str, default: int, what: str = "a positive integer") -> int:
    """The positive integer in the environment variable ``name``, or ``default`` when it is unset or empty.

    Raises
    ------
    OptionError
        Option ``$name`` when the value is not an integer >= 1 (``what`` says what it counts).
    """
    raw = os.environ.get(name, "").strip()
    if not raw:
        return default
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise OptionError(f"${name}", raw, what)
    return value
