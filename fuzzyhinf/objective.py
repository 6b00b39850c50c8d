"""Tuning objectives (docs/equations.md §12): ``w*METRIC + ...`` parsed by a strict grammar.

Grammar (whitespace between tokens is ignored)::

    objective := term ("+" term)*
    term      := [weight "*"] METRIC
    weight    := decimal number > 0, e.g. 0.1, 2, 1e-3
    METRIC    := MSE | MSEhat | MSEtilde | J1 | J2 | Ts

Nothing is evaluated: the text is split into tokens by one regular
expression and read by a small recursive-descent parser.  Anything else
(an unknown name, ``-``, ``(``, a missing term, a repeated metric, a weight
of 0) raises :class:`ObjectiveError`, an :class:`~fuzzyhinf.errors.OptionError`
naming the offending token and its position (0-based character offset), so
the command line exits 2 with that message.

The value of an objective for a candidate over a scenario set is
``Σ_cases Σ_terms w · metric(case) / metric_start(case)``: each metric of
each case is normalised by the starting design's value of the same metric
in the same case (:func:`normalised_value`); a run that does not settle has
``Ts = T`` (the horizon).
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .errors import OptionError
from .grammar import Grammar

__all__ = ["METRICS", "Objective", "ObjectiveError", "parse_objective", "parse_pareto", "normalised_value"]

#: Metric names of the grammar (the §9 metrics, as in :data:`fuzzyhinf.ensembles.METRICS`).
METRICS = ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts")

_TOKEN = re.compile(r"\s*(?:(?P<number>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op>[+*])|(?P<other>\S))")


class ObjectiveError(OptionError):
    """A bad objective text; ``option`` is the option (``objective``), the message names the token."""


_GRAMMAR = Grammar(_TOKEN, ObjectiveError, f"a sum of terms w*METRIC with w > 0 and METRIC one of "
                                           f"{', '.join(METRICS)} (e.g. 'MSE + 0.1*J2')")


@dataclass(frozen=True)
class Objective:
    """A parsed objective: ``terms`` is a tuple of ``(weight, metric)`` pairs, ``text`` the canonical form."""

    terms: tuple

    @property
    def metrics(self) -> tuple:
        """The metrics the objective uses, in the order written."""
        return tuple(m for _, m in self.terms)

    @property
    def text(self) -> str:
        """Canonical text, e.g. ``"MSE + 0.1*J2"`` (a weight of 1 is left out)."""
        return " + ".join(m if w == 1 else f"{w:g}*{m}" for w, m in self.terms)

    def __str__(self) -> str:
        return self.text


def _metric(field: str, text: str, token) -> str:
    if token is None or token[0] != "name":
        raise _GRAMMAR.unexpected(field, text, token, "a metric name")
    if token[1] not in METRICS:
        raise _GRAMMAR.refused(field, text, f"unknown metric {token[1]!r} at position {token[2]}")
    return token[1]


def _term(field: str, text: str, tokens: list, i: int) -> tuple:
    """``((weight, metric), next index)`` of the term starting at ``tokens[i]``."""
    tok = tokens[i] if i < len(tokens) else None
    if tok is not None and tok[0] == "number":
        weight = float(tok[1])
        if not (math.isfinite(weight) and weight > 0):
            raise _GRAMMAR.refused(field, text, f"weight {tok[1]!r} at position {tok[2]} (must be a "
                                                "finite number > 0)")
        star = tokens[i + 1] if i + 1 < len(tokens) else None
        if star is None or star[1] != "*":
            raise _GRAMMAR.unexpected(field, text, star, "'*'")
        nxt = tokens[i + 2] if i + 2 < len(tokens) else None
        return (weight, _metric(field, text, nxt)), i + 3
    return (1.0, _metric(field, text, tok)), i + 1


def parse_objective(text: str, field: str = "objective") -> Objective:
    """Parse ``text`` (see the module docstring for the grammar).

    Parameters
    ----------
    text : str
        E.g. ``"MSE + 0.1*J2"``.
    field : str, default "objective"
        Named in errors (the command line passes ``"--objective"``).

    Returns
    -------
    Objective

    Raises
    ------
    ObjectiveError
        Naming the offending token and its position.
    """
    if not isinstance(text, str):
        raise _GRAMMAR.refused(field, text, f"a {type(text).__name__}, not text")
    tokens = _GRAMMAR.tokens(text, field)
    terms, seen, i = [], {}, 0
    while True:
        start = tokens[i] if i < len(tokens) else None
        term, i = _term(field, text, tokens, i)
        if term[1] in seen:
            raise _GRAMMAR.refused(field, text, f"metric {term[1]!r} a second time at position "
                                                f"{tokens[i - 1][2]} (first at {seen[term[1]]})")
        seen[term[1]] = tokens[i - 1][2] if start is not None else 0
        terms.append(term)
        if i == len(tokens):
            return Objective(tuple(terms))
        if tokens[i][1] != "+":
            raise _GRAMMAR.unexpected(field, text, tokens[i], "'+' or the end")
        i += 1


def parse_pareto(text: str, field: str = "pareto") -> tuple:
    """Two objectives separated by a comma, e.g. ``"MSE,J2"`` or ``"MSE + MSEhat, J1"``.

    Returns
    -------
    tuple of Objective, length 2

    Raises
    ------
    ObjectiveError
        Not exactly two parts, or a part that :func:`parse_objective` refuses
        (positions are offsets in the whole text).
    """
    if not isinstance(text, str):
        raise ObjectiveError(field, text, "two objectives separated by a comma, e.g. 'MSE,J2'")
    parts = text.split(",")
    if len(parts) != 2:
        raise ObjectiveError(field, text, f"exactly two objectives separated by one comma, e.g. 'MSE,J2' "
                                          f"(got {len(parts)} part(s))")
    out, offset = [], 0
    for part in parts:
        try:
            out.append(parse_objective(part, field))
        except ObjectiveError:
            # re-parse with the part padded to its place so that positions refer to the whole text
            parse_objective(" " * offset + part, field)
            raise
        offset += len(part) + 1
    return tuple(out)


def normalised_value(objective: Objective, values: Mapping[str, Mapping[str, float]],
                     start: Mapping[str, Mapping[str, float]], cases: Sequence[str] | None = None) -> float:
    """``Σ_cases Σ_terms w · values[case][metric] / start[case][metric]``.

    Parameters
    ----------
    objective : Objective
    values, start : mapping case -> (mapping metric -> float)
        A candidate's metrics and the starting design's (``Ts`` already T
        when a run did not settle).
    cases : sequence of str, optional
        The cases to sum over (default: those of ``values``); a partial sum
        when it is a prefix of the scenario set.

    Returns
    -------
    float
    """
    total = 0.0
    for case in (values if cases is None else cases):
        for weight, metric in objective.terms:
            total += weight * values[case][metric] / start[case][metric]
    return total
