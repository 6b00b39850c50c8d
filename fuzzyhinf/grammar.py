"""The tokens and the error messages of the small text grammars (objectives, requirements).

:mod:`fuzzyhinf.objective` (``"MSE + 0.1*J2"``) and :mod:`fuzzyhinf.requirements`
(``"D: MSE<=0.3"``) each read their text with one regular expression and a
small parser; nothing is evaluated.  :class:`Grammar` holds what they share:
the scanner (:func:`scan_tokens`) and the messages, which say what a text
of the grammar is and what was found instead, naming the token and its
position (0-based character offset in the text).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["Grammar", "scan_tokens"]


def scan_tokens(text: str, pattern: re.Pattern, error) -> list:
    """``[(kind, value, position)]`` of ``text`` by ``pattern`` (named groups, ``other`` for a bad character).

    ``error(what)`` builds the exception raised for a character of group
    ``other``; ``what`` names it and its position.
    """
    out, pos = [], 0
    while pos < len(text):
        if text[pos:].strip() == "":
            break
        match = pattern.match(text, pos)
        kind = match.lastgroup
        start = match.start(kind)
        if kind == "other":
            raise error(f"character {match.group(kind)!r} at position {start}")
        out.append((kind, match.group(kind), start))
        pos = match.end()
    return out


@dataclass(frozen=True)
class Grammar:
    """The scanner and the error messages of one grammar.

    Attributes
    ----------
    pattern : re.Pattern
        The token expression: named groups, ``other`` for a character outside the grammar.
    error : type
        The exception raised, built as ``error(field, text, expected)`` (an
        :class:`~fuzzyhinf.errors.OptionError` subclass).
    description : str
        What a text of the grammar is, with an example (the start of every message).
    """

    pattern: re.Pattern
    error: type
    description: str

    def expected(self, what: str) -> str:
        """The message: what a text of the grammar is, then ``got`` ``what``."""
        return f"{self.description}; got {what}"

    def refused(self, field: str, text, what: str) -> Exception:
        """The error for ``text`` (named ``field``) where ``what`` was found."""
        return self.error(field, text, self.expected(what))

    def unexpected(self, field: str, text: str, token, wanted: str) -> Exception:
        """The error for ``token`` (None: the end of the text) where ``wanted`` was expected."""
        got = "the end of the text" if token is None else f"{token[1]!r} at position {token[2]}"
        return self.refused(field, text, f"{got}, where {wanted} was expected")

    def tokens(self, text: str, field: str) -> list:
        """``[(kind, value, position)]`` of ``text``; a character outside the grammar raises."""
        return scan_tokens(text, self.pattern, lambda what: self.refused(field, text, what))
