"""How numbers are written for people: the one formatting function of every text, table, message and repr.

fuzzyhinf keeps design numbers exact (``fractions.Fraction`` read from the
decimal text of the file, :mod:`fuzzyhinf.exact`; the SPR proof's sympy
Rationals) and computes in float64.  Neither an
exact fraction such as ``12392340024892451/500000000000000000`` nor a NumPy
repr such as ``np.float64(0.5)`` is readable, so everything shown to a person
goes through :func:`number_text` (one number) or :func:`value_text` (numbers,
vectors, mappings, flags):

* integers, and floats or fractions with an integer value below 2⁵³, as
  integers (``1000``, not ``1000.0``);
* everything else as the shortest decimal that reads back to the same
  float64 (``0.0024003886179421662``), or with ``digits`` significant digits;
* ``inf``, ``-inf`` and ``nan`` as such; complex numbers as ``a+bj``.

Tables and summary lines round instead: :func:`short_text` (four significant
digits, ``—`` for a missing value), :func:`metric_text` (four significant
digits, trailing zeros kept: the studio's metrics), :func:`percent_text`, :func:`flag_text` (a
check's outcome), :func:`eigenvalues_text` and :func:`eigenvalue_pairs_text`
(a spectrum).

Machine-readable outputs (design files, ``--json``) keep their exact values;
only what is printed for reading is formatted here.  This module imports
nothing heavy (sympy numbers are recognised through :mod:`numbers`).
"""
from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

__all__ = ["number_text", "value_text", "shown", "expression_text", "json_default", "short_text", "metric_text",
           "flag_text", "percent_text", "eigenvalues_text", "eigenvalue_pairs_text"]

_INTEGER_LIMIT = 2 ** 53


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Number) and not isinstance(value, bool) and not _is_bool(value)


def _is_bool(value: Any) -> bool:
    return type(value).__name__ in ("bool", "bool_") and type(value).__module__ in ("builtins", "numpy")


def _real_text(x: float, digits: int | None) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if digits is not None:
        return f"{x:.{int(digits)}g}"
    if x.is_integer() and abs(x) < _INTEGER_LIMIT:
        return str(int(x))
    return repr(x)


def number_text(value: Any, digits: int | None = None) -> str:
    """One number as a person reads it: an integer or a decimal, never a fraction or a NumPy repr.

    Parameters
    ----------
    value : int, float, fractions.Fraction, sympy.Rational, NumPy scalar, complex ...
        Any real or complex number (a 0-d array is taken as its element).
    digits : int, optional
        Significant digits (``format(x, ".{digits}g")``); default: the
        shortest decimal that reads back to the same float64, and integers
        written as integers.

    Returns
    -------
    str

    Examples
    --------
    >>> from fractions import Fraction
    >>> number_text(Fraction(12392340024892451, 500000000000000000))
    '0.024784680049784902'
    >>> number_text(1000.0), number_text(1e-4), number_text(2 / 3, digits=4)
    ('1000', '0.0001', '0.6667')
    """
    if type(value).__name__ == "ndarray" and value.shape == ():  # a 0-d array: its element
        value = value[()]
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        value = int(value)
        if digits is not None and abs(value) >= 10 ** int(digits):
            return _real_text(float(value), digits)
        return str(value)
    if isinstance(value, numbers.Rational) and int(value.denominator) == 1:
        return number_text(int(value.numerator), digits)
    if isinstance(value, numbers.Real):
        if getattr(getattr(value, "dtype", None), "itemsize", 8) < 8:  # float16/32: its own shortest decimal
            return _real_text(float(str(value)), digits)
        return _real_text(float(value), digits)
    if isinstance(value, numbers.Complex):
        z = complex(value)
        if z.imag == 0:
            return _real_text(z.real, digits)
        sign = "-" if z.imag < 0 or (z.imag == 0 and math.copysign(1, z.imag) < 0) else "+"
        return f"{_real_text(z.real, digits)}{sign}{_real_text(abs(z.imag), digits)}j"
    try:  # sympy Float and other number-likes
        return _real_text(float(value), digits)
    except (TypeError, ValueError):
        return str(value)


def value_text(value: Any, digits: int | None = None) -> str:
    """A value of a design, a result or a message as text: numbers by :func:`number_text`.

    ``None`` → ``"—"``, booleans → ``"yes"``/``"no"``, strings as they are,
    sequences and arrays → ``"(a, b, c)"``, mappings → ``"k = v, k2 = v2"``.
    """
    if value is None:
        return "—"
    if _is_bool(value) or isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        return ", ".join(f"{k} = {value_text(v, digits)}" for k, v in value.items()) or "—"
    if type(value).__name__ == "ndarray" and value.shape != ():
        value = list(value)  # NumPy scalars (rows for a matrix), each formatted in its own precision
    if isinstance(value, (list, tuple)):
        return "(" + ", ".join(value_text(v, digits) for v in value) + ")"
    if _is_number(value) or hasattr(value, "item"):
        return number_text(value, digits)
    return str(value)


def shown(value: Any) -> str:
    """``repr(value)`` for a message, but numbers (exact, NumPy, complex) by :func:`number_text` and
    arrays as ``[a, b]``: what an error message shows of the value it refuses."""
    plain = type(value).__module__.split(".")[0] in ("builtins", "numpy", "fractions")
    if _is_number(value) and (plain or isinstance(value, numbers.Rational)):  # sympy's oo, sqrt(2) as sympy writes them
        text = number_text(value)
        return f"({text})" if text.endswith("j") else text  # a complex number as Python writes it
    if type(value).__name__ == "ndarray":
        return "[" + ", ".join(shown(v) for v in (value.ravel() if value.ndim > 1 else value)) + "]" \
            if value.shape != () else shown(value[()])
    if isinstance(value, (list, tuple)):
        inner = ", ".join(shown(v) for v in value)
        return f"[{inner}]" if isinstance(value, list) else f"({inner}{',' if len(value) == 1 else ''})"
    return repr(value)


def expression_text(expression: Any, digits: int | None = None) -> str:
    """A sympy expression (a polynomial of the SPR proof, say) with its rational numbers as decimals.

    ``sympy.sstr`` but every non-integer Rational written by
    :func:`number_text` (``162835475107/10000000`` → ``16283.5475107``);
    integers and the order of the terms are sympy's.  A string is returned
    as it is.
    """
    if isinstance(expression, str):
        return expression
    import sympy
    from sympy.printing.str import StrPrinter

    class _DecimalPrinter(StrPrinter):
        def _print_Float(self, expr):
            return number_text(float(expr), digits)

    decimal = sympy.sympify(expression).replace(lambda e: e.is_Rational and not e.is_Integer,
                                                lambda e: sympy.Float(e, 20))
    return _DecimalPrinter().doprint(decimal)


def json_default(value: Any):
    """``default=`` of :func:`json.dumps` for messages: exact numbers as floats, arrays as lists.

    A sympy Rational or a Fraction becomes its float (so a message shows
    ``0.0024`` and not ``"6/2500"``), a NumPy scalar or array its Python
    value, anything else its ``str``.
    """
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        x = float(value)
        return x if math.isfinite(x) else number_text(x)
    if isinstance(value, numbers.Complex):
        return number_text(value)
    return str(value)


def short_text(value: Any, digits: int = 4) -> str:
    """A value in a table cell or a summary line: reals to ``digits`` significant digits (``%.4g``).

    ``None`` and NaN → ``"—"``; a flag → ``"yes"``/``"no"``; a sequence or an
    array → ``"(a, b)"``; an integer, a string or anything else as ``str``.
    """
    if value is None:
        return "—"
    if _is_bool(value) or isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (list, tuple)) or type(value).__name__ == "ndarray":
        return "(" + ", ".join(short_text(v, digits) for v in value) + ")"
    if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
        x = float(value)
        return "—" if math.isnan(x) else f"{x:.{int(digits)}g}"
    return str(value)


def metric_text(value: Any) -> str:
    """A metric with four significant digits, trailing zeros kept (``0.1291``, ``1.000``, ``2.345e+04``);
    None: ``"not settled"`` (a settling time that never came)."""
    if value is None:
        return "not settled"
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:#.4g}".rstrip(".")


def percent_text(value: Any) -> str:
    """A change in percent with its sign and one decimal (``+12.3``); None → ``"—"``."""
    return "—" if value is None else f"{value:+.1f}"


def flag_text(flag: Any, no: str = "no") -> str:
    """A check's outcome: ``"yes"``, or ``no`` (a report whose failures must stand out passes ``"NO"``)."""
    return "yes" if flag else no


def _complex_text(z: complex, digits: int) -> str:
    if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.{digits}g}"
    return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"


def eigenvalues_text(values, digits: int = 6) -> str:
    """Eigenvalues sorted by real part, then imaginary part, each ``a`` or ``a+bj`` to ``digits``
    significant digits (a real one: imaginary part below 1e-12 of its size): ``-10-3j, -10+3j, -50``."""
    zs = sorted((complex(z) for z in values), key=lambda z: (z.real, z.imag))
    return ", ".join(_complex_text(z, digits) for z in zs)


def eigenvalue_pairs_text(values) -> str:
    """Eigenvalues with each conjugate pair joined, four significant digits, a true minus sign:
    ``−10.30±32.70j, −50.20`` (:func:`metric_text` of each part)."""
    zs = sorted((complex(v) for v in _flat(values)), key=lambda v: (v.real, -v.imag))
    out = []
    for v in zs:
        if v.imag < 0 and any(abs(w - v.conjugate()) < 1e-9 * (1 + abs(v)) for w in zs):
            continue
        re_text = metric_text(v.real).replace("-", "−")
        out.append(re_text if v.imag == 0 else f"{re_text}±{metric_text(abs(v.imag))}j")
    return ", ".join(out)


def _flat(values) -> list:
    if type(values).__name__ == "ndarray":
        return values.ravel().tolist()
    out = []
    for v in values:
        out += _flat(v) if isinstance(v, (list, tuple)) or type(v).__name__ == "ndarray" else [v]
    return out
