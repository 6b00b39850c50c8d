"""The studio's design state, its strict parsing and its URL query.

A :class:`StudioState` holds what the page's controls say: the poles of A1
(they give K) and of the observer (they give K0), α, λ, γ1, γ2, the case and
the controller, each number as the text it was typed as, so that the design
built from it (:func:`fuzzyhinf.placement.place_design`, the same function
``fuzzyhinf design place`` calls) is exact and records the poles as written.

The query of the page's URL carries the same state::

    ?poles=-10,-12&observer_poles=-30,-40&alpha=20&lambda=0.01&gamma=1,2&case=A&controller=proposed&sample_time=

Every value is read with a strict grammar (decimal numbers, complex poles
``a+bj``), never evaluated as code; ``+`` stays a plus sign (a pole
``-3+4j`` may be written as is or as ``-3%2B4j``).  What cannot be read is
reported by name, value and what was expected, and the field keeps its
previous value.
"""
from __future__ import annotations

import dataclasses
import re
import urllib.parse
from dataclasses import dataclass

__all__ = ["StudioState", "QUERY_KEYS", "CASE_LETTERS", "CONTROLLERS", "StateError", "parse_query",
           "parse_number", "parse_pole", "parse_pole_list", "parse_number_list", "parse_sample_time", "initial_state",
           "format_number", "format_pole", "number_text", "MAX_QUERY_LENGTH"]

#: The cases of docs/equations.md §8 the page offers.
CASE_LETTERS = tuple("ABCDEFGHIJ")
#: The controllers: the paper's OH∞IAZTSFC, the OIAFTSFC competitor of docs/equations.md §11 and the baselines of
#: docs/equations.md §15 (``pid``, ``smc``, ``fl``: :func:`fuzzyhinf.baseline_design` of the placed design).
CONTROLLERS = ("proposed", "competitor", "pid", "smc", "fl")
#: Keys of the URL query, in the order the page writes them.
QUERY_KEYS = ("poles", "observer_poles", "alpha", "lambda", "gamma", "case", "controller", "sample_time")
#: A longer query is refused whole (no design needs more).
MAX_QUERY_LENGTH = 2000
#: Largest number of entries of one list (poles, gains): more than any design the page can place.
MAX_LIST_LENGTH = 16

_REAL = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d{1,3})?"
_UNSIGNED = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d{1,3})?"
_REAL_RE = re.compile(rf"^{_REAL}$")
_POLE_RE = re.compile(rf"^({_REAL})(?:([+-]){_UNSIGNED}j)?$")
_SEPARATORS = re.compile(r"[,\s]+")


class StateError(ValueError):
    """A value of the page or of the URL query that cannot be read.

    Attributes
    ----------
    field : str
        The control or query key (``"poles"``, ``"alpha"`` ...).
    value : str
        The text as given (cut to 60 characters).
    expected : str
        What the field takes.
    """

    def __init__(self, field: str, value, expected: str):
        self.field, self.value, self.expected = field, _shown(value), expected
        super().__init__(f"{field}: got {self.value!r}; expected {expected}")


def _shown(value) -> str:
    text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class StudioState:
    """What the page's controls hold (every number as its text).

    Attributes
    ----------
    poles : tuple of str, length n
        Eigenvalues of ``A1 = A0 - B Kᵀ``, 1/s (``"-10"``, ``"-3+4j"``).
    observer_poles : tuple of str, length n
        Eigenvalues of ``A2 = A0 - K0 Cᵀ``, 1/s.
    alpha : str
        α of ``L(s) = (s + α)^(n-1)``, 1/s.
    lam : str
        H∞ parameter λ (``u_h = -ẽ1/λ``).
    gamma : tuple of str, length 2
        Adaptation gains ``(γ1, γ2)``.
    case : str
        One of :data:`CASE_LETTERS`.
    controller : str
        One of :data:`CONTROLLERS`.
    sample_time : str
        The sampled-data controller's period T_s, s (docs/equations.md §14), for the run and the sampled-data
        check; ``""`` for continuous control.
    """

    poles: tuple
    observer_poles: tuple
    alpha: str
    lam: str
    gamma: tuple
    case: str = "A"
    controller: str = "proposed"
    sample_time: str = ""

    def replace(self, **changes) -> StudioState:
        """A copy with ``changes`` (lists become tuples)."""
        changes = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
        return dataclasses.replace(self, **changes)

    def query(self) -> str:
        """The URL query (without ``?``) that :func:`parse_query` reads back to this state."""
        values = {"poles": ",".join(self.poles), "observer_poles": ",".join(self.observer_poles),
                  "alpha": self.alpha, "lambda": self.lam, "gamma": ",".join(self.gamma),
                  "case": self.case, "controller": self.controller, "sample_time": self.sample_time}
        return "&".join(f"{k}={urllib.parse.quote(values[k], safe=',-.')}" for k in QUERY_KEYS)


def parse_number(text, field: str) -> str:
    """A real number's text, trimmed (``"20"``, ``"0.01"``, ``"1e-3"``); :class:`StateError` otherwise.

    Only decimal notation: no ``inf``, ``nan``, underscores, ratios or expressions.
    """
    value = str(text).strip()
    if not _REAL_RE.match(value):
        raise StateError(field, text, "a decimal number such as 20, 0.01 or 1e-3")
    return value


def parse_pole(text, field: str) -> str:
    """A pole's text (``"-10"``, ``"-3+4j"``, ``"-3-4.5j"``), trimmed; :class:`StateError` otherwise."""
    value = str(text).strip()
    if not _POLE_RE.match(value):
        raise StateError(field, text, "poles such as -10 or -3+4j (a real part, optionally +/- an imaginary part "
                                      "ending in j)")
    return value


def parse_sample_time(text, field: str) -> str:
    """A sample time's text: a decimal number (:func:`parse_number`), or ``""`` (continuous control)."""
    value = str(text).strip()
    if not value:
        return ""
    try:
        return parse_number(value, field)
    except StateError:
        raise StateError(field, text, "a sample time in seconds such as 0.005, or nothing for continuous "
                                      "control") from None


def _items(text, field: str) -> list:
    value = str(text).strip()
    items = [item for item in _SEPARATORS.split(value) if item]
    if not items:
        raise StateError(field, text, "a list of numbers separated by commas")
    if len(items) > MAX_LIST_LENGTH:
        raise StateError(field, text, f"at most {MAX_LIST_LENGTH} entries")
    return items


def parse_pole_list(text, field: str) -> tuple:
    """Poles separated by commas or spaces (``"-10, -12"``, ``"-3+4j,-3-4j"``) as a tuple of texts."""
    return tuple(parse_pole(item, field) for item in _items(text, field))


def parse_number_list(text, field: str, count: int) -> tuple:
    """``count`` numbers separated by commas or spaces, as a tuple of texts."""
    items = _items(text, field)
    if len(items) != count:
        raise StateError(field, text, f"{count} numbers separated by a comma")
    return tuple(parse_number(item, field) for item in items)


def _parse_value(key: str, text: str):
    """The state field and value for one query key (StateError when the value cannot be read)."""
    if key == "poles":
        return "poles", parse_pole_list(text, key)
    if key == "observer_poles":
        return "observer_poles", parse_pole_list(text, key)
    if key in ("alpha", "lambda"):
        return ("alpha" if key == "alpha" else "lam"), parse_number(text, key)
    if key == "gamma":
        return "gamma", parse_number_list(text, key, 2)
    if key == "sample_time":
        return "sample_time", parse_sample_time(text, key)
    if key == "case":
        value = text.strip().upper()
        if value not in CASE_LETTERS:
            raise StateError(key, text, "one of the case letters " + ", ".join(CASE_LETTERS))
        return "case", value
    value = text.strip().lower()
    if value not in CONTROLLERS:
        raise StateError(key, text, "'proposed' or 'competitor', or a baseline 'pid', 'smc' or 'fl'")
    return "controller", value


def parse_query(search: str, base: StudioState) -> tuple:
    """The state a URL query describes, on top of ``base``, and the messages about what was refused.

    Parameters
    ----------
    search : str
        ``window.location.search`` (with or without the leading ``?``).
    base : StudioState
        Values for the keys the query does not give or gives unreadably.

    Returns
    -------
    state : StudioState
    errors : list of str
        One sentence per refused part (an unknown or repeated key, a value that cannot be
        read, a query too long); each such part leaves the base's value in place.
    """
    text = (search or "").lstrip("?")
    if not text:
        return base, []
    if len(text) > MAX_QUERY_LENGTH:
        return base, [f"URL query: {len(text)} characters; expected at most {MAX_QUERY_LENGTH} (the whole "
                      f"query was ignored)"]
    changes, errors, seen = {}, [], set()
    for part in text.split("&"):
        if not part:
            continue
        key, sep, raw = part.partition("=")
        key = urllib.parse.unquote(key).strip()
        value = urllib.parse.unquote(raw, errors="replace")
        if key not in QUERY_KEYS:
            errors.append(f"URL query: unknown parameter {_shown(key)!r} ignored (known: {', '.join(QUERY_KEYS)})")
        elif key in seen:
            errors.append(f"URL query: parameter {key!r} given twice; the first one is used")
        elif not sep:
            seen.add(key)
            errors.append(f"URL query: parameter {key!r} has no value (write {key}=...); ignored")
        else:
            seen.add(key)
            try:
                name, parsed = _parse_value(key, value)
            except StateError as err:
                errors.append(f"URL query: {err}; ignored")
            else:
                changes[name] = parsed
    return base.replace(**changes), errors


def format_number(value, digits: int = 12) -> str:
    """A real number as short decimal text (``20``, ``0.01``, ``-30.5``), ``digits`` significant digits."""
    text = f"{float(value):.{digits}g}"
    return "0" if text == "-0" else text


def format_pole(value: complex, digits: int = 12) -> str:
    """A pole as text :func:`parse_pole` reads (``-30``, ``-30+10j``), ``digits`` significant digits."""
    z = complex(value)
    re_text = format_number(z.real, digits)
    if z.imag == 0:
        return re_text
    im_text = format_number(abs(z.imag), digits)
    return f"{re_text}{'-' if z.imag < 0 else '+'}{im_text}j"


def _roots(coefficients) -> list:
    """The roots of the monic polynomial ``s^n + c_1 s^(n-1) + ... + c_n`` (exact rationals), as complex.

    Found exactly by sympy (a repeated root comes out repeated, a real root with no imaginary
    rounding), then evaluated to 15 digits; sorted from the right half-plane side (the slowest first), a pair with its positive imaginary part first.
    """
    import sympy

    s = sympy.Symbol("s")
    poly = sympy.Poly([1, *coefficients], s)
    roots = [complex(sympy.N(r, 15)) for r in poly.all_roots()]
    return sorted(roots, key=lambda z: (-z.real, -z.imag))


def initial_state(design, digits: int = 15) -> StudioState:
    """The state that shows ``design``: its poles of A1 and A2, α, λ, γ, case A, its controller and
    its sample period (``simulation.sampling.period``; none: continuous).

    The poles are the exact roots of ``det(sI - A1)`` and ``det(sI - A2)`` written with
    ``digits`` significant digits; placing them again gives the design's K and K0 back to the
    12 digits :func:`fuzzyhinf.placement.feedback_gain` keeps (exactly for gains such as
    the trolley's).
    """
    poles = _roots(tuple(design.K[::-1]))
    observer = _roots(tuple(design.observer_gain))
    return StudioState(
        poles=tuple(format_pole(p, digits) for p in poles),
        observer_poles=tuple(format_pole(p, digits) for p in observer),
        alpha=number_text(design.alpha), lam=number_text(design.lam),
        gamma=tuple(number_text(g) for g in design.gamma), case="A",
        controller="competitor" if design.kind == "oiaftsfc" else "proposed",
        sample_time="" if design.sample_period is None else format_number(design.sample_period))


def number_text(value) -> str:
    """An exact design number as the decimal text the page shows (``20``, ``0.01``; a ratio such as 1/3 to 12 digits)."""
    from ..design import to_json_number

    number = to_json_number(value)
    return format_number(float(value)) if isinstance(number, str) else str(number)
