"""Checks of the option-like arguments of the library's functions (``runs``, ``seed``, ``confidence`` ...).

Each check returns the value as a plain Python number, or raises
:class:`~fuzzyhinf.errors.OptionError` naming the argument, the value and
what was expected (exit 2 on the command line, which names its own
options).  A bool is never a number here (``True`` is not 1 run).
"""
from __future__ import annotations

import math
import numbers
from collections.abc import Callable

from .errors import OptionError

__all__ = ["integer_argument", "number_argument", "SEED_MAX"]

SEED_MAX = 2**63 - 1
"""Largest noise seed: seeds are stored in result files as 64-bit integers (run i of a study uses seed + i)."""


def integer_argument(value, name: str, low: int = 0, expected: str | None = None) -> int:
    """``value`` as an int, refused unless it is an integer (Python or NumPy) ``>= low``.

    Raises
    ------
    OptionError
        Option ``name``, with ``expected`` (default ``"an integer >= low"``).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise OptionError(name, value, expected or f"an integer >= {low}")
    return int(value)


def number_argument(value, name: str, ok: Callable[[float], bool], expected: str) -> float:
    """``value`` as a float, refused unless it is a finite real number (not a bool) for which ``ok`` holds.

    Raises
    ------
    OptionError
        Option ``name``, with ``expected``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (
            math.isfinite(value) and ok(value)):
        raise OptionError(name, value, expected)
    return float(value)
