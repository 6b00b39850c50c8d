"""Exact numbers: the one parser of the package, and L(s)'s exact coefficients.

:func:`as_rational` turns every number a user may give (ints, fractions,
decimals, finite floats, strings such as ``'0.01'`` or ``'1/3'``) into an
exact :class:`fractions.Fraction` (the standard library's rationals, so that
loading a design needs no computer algebra); the design loader, the SPR proof
and the linear objects all read numbers through it (the proof converts them
to sympy, :func:`to_sympy`).  :func:`filter_polynomial_coefficients`
is the one definition of ``B_c``, the coefficients of ``L(s) = (s + α)^(n-1)``
(docs/equations.md §6).
"""
from __future__ import annotations

import decimal
import fractions
import math
import numbers
from typing import Any

import numpy as np

from .formatting import number_text, shown

__all__ = ["ExactNumber", "as_rational", "to_sympy", "exact_gain_vector", "filter_alpha", "plant_order",
           "filter_polynomial_coefficients"]

_EXPECTED = (
    "an exact real number: int, fractions.Fraction, sympy.Rational, a finite "
    "float, or a string such as '1062', '0.01', '-2.5e3' or '1/3'"
)


# ---------------------------------------------------------------------------
# Exact input handling
# ---------------------------------------------------------------------------

class ExactNumber(fractions.Fraction):
    """An exact design number (a :class:`fractions.Fraction`) whose ``repr`` is a decimal.

    The gains, α, λ and γ of a :class:`~fuzzyhinf.design.Design` are exact (the
    SPR proof needs them so) and read as a person writes them: ``repr`` gives
    the shortest decimal that reads back to the same float64
    (:func:`fuzzyhinf.formatting.number_text`), so a tuple of them shows as
    ``(80, 1200)`` or ``(0.01,)`` in a notebook, never ``Fraction(1, 100)``,
    and ``str`` (so ``print``) gives the same.  The value stays exact: arithmetic
    gives plain Fractions, and ``Fraction(x)`` (or ``x.numerator``,
    ``x.denominator``) is the exact ratio for writing it out.

    Examples
    --------
    >>> ExactNumber(1, 100), ExactNumber(1062), str(ExactNumber(1, 3)), ExactNumber(1, 3) * 3
    (0.01, 1062, '0.3333333333333333', Fraction(1, 1))
    """

    __slots__ = ()

    def __repr__(self) -> str:
        return number_text(self)

    __str__ = __repr__


def _bad(field: str, value: Any, why: str = "") -> ValueError:
    detail = f" ({why})" if why else ""
    return ValueError(
        f"{field}: got {shown(value)} of type {type(value).__name__}{detail}; expected {_EXPECTED}"
    )


def as_rational(value: Any, field: str = "value") -> fractions.Fraction:
    """Convert a number to an exact :class:`fractions.Fraction`.

    Parameters
    ----------
    value : int, fractions.Fraction, sympy.Rational, decimal.Decimal, float or str
        The number.  Strings may be integers (``"1062"``), decimals
        (``"0.01"``, ``"-2.5e3"``) or ratios (``"1/3"``); surrounding
        whitespace is ignored.  A Python (or NumPy) float is converted through
        its shortest round-trip decimal ``repr`` (so ``0.1`` becomes
        ``1/10``, not the binary value ``3602879701896397/36028797018963968``);
        a :class:`sympy.Float` through its decimal string.
    field : str, optional
        Name of the quantity, used in the error message (e.g. ``"K0[1]"``).

    Returns
    -------
    fractions.Fraction
        The exact value.

    Raises
    ------
    ValueError
        For booleans, NaN or infinite floats, non-numeric or malformed strings
        (including a zero denominator), complex or irrational values and any
        other type.  The message names ``field``, the value and what was
        expected.

    Examples
    --------
    >>> as_rational("0.01"), as_rational("1/3"), as_rational(1062), as_rational(0.1)
    (Fraction(1, 100), Fraction(1, 3), Fraction(1062, 1), Fraction(1, 10))
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if type(value).__module__.startswith("sympy"):  # checked by module: sympy need not be imported
        return _from_sympy(value, field)
    for kinds, convert in _RATIONAL_READERS:
        if isinstance(value, kinds):
            return convert(value, field)
    raise _bad(field, value, "unsupported type")


def _from_bool(value, field):
    raise _bad(field, value, "booleans are not numbers here")


def _from_sympy(value, field) -> fractions.Fraction:
    """A sympy Rational as is, a finite sympy Float through its decimal string."""
    import sympy
    if isinstance(value, sympy.Rational):
        return fractions.Fraction(int(value.p), int(value.q))
    if isinstance(value, sympy.Float) and value.is_finite:
        return fractions.Fraction(str(value))
    raise _bad(field, value, "not a finite number" if isinstance(value, sympy.Float) else "not a rational number")


def _from_decimal(value: decimal.Decimal, field) -> fractions.Fraction:
    if not value.is_finite():
        raise _bad(field, value, "not a finite number")
    return fractions.Fraction(value)


def _from_float(value, field) -> fractions.Fraction:
    """A finite float through its shortest round-trip decimal ``repr`` (``0.1`` is 1/10)."""
    x = float(value)
    if not math.isfinite(x):
        raise _bad(field, value, "not a finite number")
    return fractions.Fraction(float.__repr__(x))


def _from_string(value: str, field) -> fractions.Fraction:
    """An integer, decimal or ratio string (``"1062"``, ``"-2.5e3"``, ``"1/3"``)."""
    try:
        return fractions.Fraction(value.strip())
    except (ValueError, ZeroDivisionError):
        raise _bad(field, value, "not a number") from None


#: ``(types, reader(value, field))`` tried in order by :func:`as_rational` (bool before Integral,
#: since ``bool`` is an Integral).
_RATIONAL_READERS = (
    ((bool, np.bool_), _from_bool),
    (numbers.Integral, lambda v, f: fractions.Fraction(int(v))),
    (fractions.Fraction, lambda v, f: v),
    (decimal.Decimal, _from_decimal),
    ((float, np.floating), _from_float),
    (numbers.Rational, lambda v, f: fractions.Fraction(int(v.numerator), int(v.denominator))),  # e.g. gmpy2.mpq
    (str, _from_string),
)


def to_sympy(value: Any):
    """An exact number (:func:`as_rational`) as a :class:`sympy.Rational` (for the exact proofs)."""
    import sympy
    r = as_rational(value)
    return sympy.Rational(r.numerator, r.denominator)


def exact_gain_vector(observer_gain: Any, field: str = "observer_gain") -> tuple:
    """A gain vector (sequence or 1-D / single-row array) as a tuple of exact Fractions (ValueError naming ``field``)."""
    if isinstance(observer_gain, (str, bytes)) or not hasattr(observer_gain, "__iter__"):
        raise ValueError(
            f"{field}: got {shown(observer_gain)}; expected a sequence of n >= 1 exact numbers "
            "K0 = (K0[0], ..., K0[n-1])"
        )
    if isinstance(observer_gain, np.ndarray):
        if observer_gain.ndim == 2 and 1 in observer_gain.shape:
            observer_gain = observer_gain.ravel()
        elif observer_gain.ndim != 1:
            raise ValueError(f"{field}: expected a vector, got an array of shape {observer_gain.shape}")
    values = tuple(as_rational(x, f"{field}[{i}]") for i, x in enumerate(observer_gain))
    if not values:
        raise ValueError(f"{field}: expected a sequence of n >= 1 numbers, got an empty one")
    return values


def filter_alpha(alpha: Any) -> fractions.Fraction:
    """The filter parameter α of ``L(s) = (s + α)^(n-1)`` as an exact Rational, > 0 (ValueError otherwise)."""
    a = as_rational(alpha, "alpha")
    if not a > 0:
        raise ValueError(f"alpha: got {shown(alpha)}; the filter L(s) = (s + alpha)^(n-1) needs alpha > 0")
    return a


def plant_order(n: Any) -> int:
    """The plant order n as an int >= 1 (ValueError otherwise)."""
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral) or int(n) < 1:
        raise ValueError(f"n: got {shown(n)}; expected the plant order, an integer >= 1")
    return int(n)


def filter_polynomial_coefficients(alpha: Any, n: int) -> tuple:
    """Coefficients ``B_c`` of ``L(s) = (s + α)^(n-1)`` in descending powers.

    Parameters
    ----------
    alpha : exact number (see :func:`as_rational`)
        Filter parameter α > 0 (rad/s).
    n : int
        Plant order, ``n >= 1``.

    Returns
    -------
    tuple of fractions.Fraction, length n
        ``(1, C(n-1,1) α, C(n-1,2) α², ..., α^(n-1))``; ``(1,)`` for ``n = 1``.

    Examples
    --------
    >>> [str(c) for c in filter_polynomial_coefficients(7, 3)]
    ['1', '14', '49']
    """
    a = filter_alpha(alpha)
    n = plant_order(n)
    return tuple(math.comb(n - 1, i) * a**i for i in range(n))
