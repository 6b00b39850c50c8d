"""Requirements on the metrics of a run (docs/equations.md §13.1): ``METRIC<=X, ...`` parsed by a strict grammar.

Grammar (whitespace between tokens is ignored)::

    requirement := [cases ":"] bound ("," bound)*
    cases       := CASE ("+" CASE)*          e.g. D or D+F: the bounds hold for that case only
    bound       := METRIC "<=" limit
    limit       := decimal number > 0, e.g. 0.2, 1.5, 5, 1e-3
    METRIC      := MSE | MSEhat | MSEtilde | J1 | J2 | Ts | max_abs_u | max_abs_v

``max_abs_u`` is the largest |u| on the grid, ``max_abs_v`` the largest
|u^(m)| (the limits of docs/equations.md §12); the others are the §9 metrics (``Ts`` in s).
A requirement without a case prefix holds in every case.  As for objectives
(:mod:`fuzzyhinf.objective`) nothing is evaluated: one regular expression
splits the text into tokens and a small parser reads them; anything else (an
unknown metric, ``<``, ``>=``, a limit of 0, a bound given twice for the same
case) raises :class:`RequirementError`, an :class:`~fuzzyhinf.errors.OptionError`
naming the token and its position (0-based character offset in the text).

A run *meets* a bound ``METRIC <= X`` when its value is at most X.  A run
that diverged has no metric and violates every bound; a run that did not
settle has no ``Ts`` and violates every bound on ``Ts`` (the bounds that
involve it).  :meth:`Requirement.assess` scores runs by the largest
normalised metric ``max_j value_j / X_j`` (1 on the bound, > 1 a violation,
infinite for a violation without a value): the quantity the worst-case
search of :mod:`fuzzyhinf.certificates` maximises.
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import OptionError
from .grammar import Grammar
from .objective import METRICS as RUN_METRICS

__all__ = ["METRICS", "Bound", "Requirement", "RequirementError", "parse_requirements"]

#: Metric names of the grammar: the §9 metrics and the actuator limits (columns of an ensemble's table).
METRICS = (*RUN_METRICS, "max_abs_u", "max_abs_v")

_TOKEN = re.compile(r"\s*(?:(?P<number>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op><=|[,:+])|(?P<other>\S))")
_CASE = re.compile(r"^[A-Ja-j]$")


class RequirementError(OptionError):
    """A bad requirement text; ``option`` is the option (``--require``), the message names the token."""


_GRAMMAR = Grammar(_TOKEN, RequirementError, f"bounds METRIC<=X separated by commas, X > 0 and METRIC one of "
                                             f"{', '.join(METRICS)}, optionally after a case and a colon "
                                             "(e.g. 'MSE<=0.2, Ts<=1.5' or 'D: MSE<=0.3')")


@dataclass(frozen=True)
class Bound:
    """One bound ``metric <= limit``, for one case label or (``case`` None) for every case."""

    metric: str
    limit: float
    case: str | None = None

    @property
    def text(self) -> str:
        return f"{self.metric}<={self.limit:g}"


@dataclass(frozen=True)
class Requirement:
    """Bounds on the metrics of a run (see the module docstring)."""

    bounds: tuple

    @property
    def text(self) -> str:
        """Canonical text, e.g. ``"MSE<=0.2, Ts<=1.5, D: MSE<=0.3"``."""
        common = [b.text for b in self.bounds if b.case is None]
        cased: dict = {}
        for b in self.bounds:
            if b.case is not None:
                cased.setdefault(b.case, []).append(b.text)
        return "; ".join([", ".join(common)] * bool(common) + [f"{c}: {', '.join(t)}" for c, t in cased.items()])

    def __str__(self) -> str:
        return self.text

    def for_case(self, case: str) -> tuple:
        """The bounds that hold in ``case``: those without a case and those of ``case`` (which replace a
        common bound on the same metric)."""
        own = {b.metric: b for b in self.bounds if b.case == case}
        return tuple([b for b in self.bounds if b.case is None and b.metric not in own] + list(own.values()))

    def check_cases(self, cases: Sequence[str], field: str = "--require") -> None:
        """Refuse a bound for a case that is not run, and a case that no bound applies to."""
        for b in self.bounds:
            if b.case is not None and b.case not in cases:
                raise RequirementError(field, self.text, f"bounds for the cases that are run ({', '.join(cases)}); "
                                                         f"case {b.case} is not among them (--cases)")
        for case in cases:
            if not self.for_case(case):
                raise RequirementError(field, self.text, f"at least one bound that holds in case {case}")

    def check_metrics(self, kind: str, field: str = "--require") -> None:
        """Refuse a bound on MSÊ or MSẼ for a controller without an observer (pid, fl: docs/equations.md §15), which has
        neither."""
        from .kinds import kind_facts
        absent = [b.metric for b in self.bounds if b.metric in ("MSEhat", "MSEtilde")]
        if absent and not kind_facts(kind).observer:
            raise RequirementError(field, self.text, f"bounds on metrics controller.kind {kind!r} has ({absent[0]} "
                                   "is absent: it has no observer)")

    def assess(self, table, case: str) -> dict:
        """Score the runs of ``table`` (one row per run, the metric columns and ``diverged``) in ``case``.

        Returns
        -------
        dict
            ``value`` ndarray (R,): ``max_j metric_j / limit_j``, ``inf`` for a
            violation without a value (diverged; Ts not settled);
            ``metric`` list of R str: the bound attaining it (``"diverged"``
            for a diverged run); ``violated`` ndarray (R,) of bool:
            ``value > 1``; ``violations`` ndarray (R, B) of bool per bound.
        """
        bounds = self.for_case(case)
        R = len(table)
        ratios = np.empty((R, len(bounds)))
        for j, b in enumerate(bounds):
            values = np.asarray(table[b.metric], dtype=float)
            with np.errstate(invalid="ignore"):
                ratios[:, j] = np.where(np.isnan(values), math.inf, values / b.limit)
        diverged = np.asarray(table["diverged"], dtype=bool) if "diverged" in table else np.zeros(R, bool)
        ratios[diverged] = math.inf
        best = np.argmax(ratios, axis=1) if len(bounds) else np.zeros(R, int)
        value = ratios[np.arange(R), best]
        metric = ["diverged" if diverged[r] else bounds[best[r]].metric for r in range(R)]
        return {"value": value, "metric": metric, "violated": value > 1, "violations": ratios > 1}


def _at(tokens: list, i: int):
    return tokens[i] if i < len(tokens) else None


def _case_prefix(field: str, text: str, tokens: list) -> tuple:
    """``(case label or None, index of the first bound)``: a leading ``CASE(+CASE)*:``."""
    colon = next((i for i, t in enumerate(tokens) if t[1] == ":"), None)
    if colon is None:
        return None, 0
    letters = tokens[:colon]
    for k, tok in enumerate(letters):
        wanted = "'+'" if k % 2 else "a case letter A-J"
        ok = tok[1] == "+" if k % 2 else (tok[0] == "name" and _CASE.match(tok[1]))
        if not ok:
            raise _GRAMMAR.unexpected(field, text, tok, wanted)
    if not letters or len(letters) % 2 == 0:
        raise _GRAMMAR.unexpected(field, text, _at(tokens, colon), "a case letter A-J")
    return "+".join(t[1].upper() for t in letters[::2]), colon + 1


def _bound(field: str, text: str, tokens: list, i: int, case) -> tuple:
    """``(Bound, next index)`` of the bound starting at ``tokens[i]``."""
    tok = _at(tokens, i)
    if tok is None or tok[0] != "name":
        raise _GRAMMAR.unexpected(field, text, tok, "a metric name")
    if tok[1] not in METRICS:
        raise _GRAMMAR.refused(field, text, f"unknown metric {tok[1]!r} at position {tok[2]}")
    op = _at(tokens, i + 1)
    if op is None or op[1] != "<=":
        raise _GRAMMAR.unexpected(field, text, op, "'<=' (a requirement is an upper bound)")
    num = _at(tokens, i + 2)
    if num is None or num[0] != "number":
        raise _GRAMMAR.unexpected(field, text, num, "a number")
    limit = float(num[1])
    if not (math.isfinite(limit) and limit > 0):
        raise _GRAMMAR.refused(field, text, f"limit {num[1]!r} at position {num[2]} (must be a finite "
                                            "number > 0)")
    return Bound(tok[1], limit, case), i + 3


def _parse_one(text: str, field: str) -> list:
    """``[(Bound, position)]`` of one requirement text."""
    if not isinstance(text, str):
        raise _GRAMMAR.refused(field, text, f"a {type(text).__name__}, not text")
    tokens = _GRAMMAR.tokens(text, field)
    case, i = _case_prefix(field, text, tokens)
    out = []
    while True:
        position = _at(tokens, i)[2] if _at(tokens, i) is not None else len(text)
        bound, i = _bound(field, text, tokens, i, case)
        out.append((bound, position))
        if i == len(tokens):
            return out
        if tokens[i][1] != ",":
            raise _GRAMMAR.unexpected(field, text, tokens[i], "',' or the end")
        i += 1


def parse_requirements(texts, field: str = "--require") -> Requirement:
    """Parse one requirement text or several (see the module docstring for the grammar).

    Parameters
    ----------
    texts : str or sequence of str
        E.g. ``"MSE<=0.2, Ts<=1.5"`` or ``["MSE<=0.2", "D: max_abs_u<=5"]``
        (each ``--require`` of the command line is one text).
    field : str, default "--require"
        Named in errors.

    Returns
    -------
    Requirement

    Raises
    ------
    RequirementError
        Naming the offending token and its position in its text, or a bound
        given twice for the same metric and case.
    """
    texts = [texts] if isinstance(texts, str) else list(texts)
    if not texts:
        raise RequirementError(field, texts, "at least one bound, e.g. 'MSE<=0.2'")
    seen: dict = {}
    bounds = []
    for text in texts:
        for bound, position in _parse_one(text, field):
            key = (bound.metric, bound.case)
            if key in seen:
                where = "" if bound.case is None else f" in case {bound.case}"
                raise _GRAMMAR.refused(field, text, f"a second bound on {bound.metric}{where} at position "
                                                    f"{position} (first: {seen[key]})")
            seen[key] = f"{seen.get(key, bound.text)}"
            bounds.append(bound)
    return Requirement(tuple(bounds))
