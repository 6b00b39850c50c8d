"""The exact SPR proof of ``G(s) = H(s)L(s) = L(s)/det(sI − A2)`` (docs/equations.md §7), and its realisation.

:func:`spr_proof` decides strict positive realness exactly (sympy, rationals
only): (i) ``D(s) = det(sI − A2)`` Hurwitz (Routh array on rationals), (ii)
``Re G(jω) > 0`` for every real ω, shown by ``p(0) > 0`` and the absence of a
non-negative real root of ``p(w) = Re[L(jω) D(−jω)]`` in ``w = ω²`` (exact
real-root isolation), (iii) ``lim_{ω→∞} ω² Re G(jω) > 0``.
:func:`filtered_realisation` and :func:`filtered_transfer_function` give
``(A2, B_c, C)`` and ``G(s)`` (python-control).  Conventions: see
:mod:`fuzzyhinf.spr`.
"""
from __future__ import annotations

import dataclasses
import fractions
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy

from ..exact import as_rational, exact_gain_vector, filter_alpha, filter_polynomial_coefficients, to_sympy
from ..formatting import expression_text, number_text
from ..linear import observer_matrix

__all__ = ["is_hurwitz_exact", "SPRProof", "spr_proof", "hurwitz_and_re_numerator", "filtered_realisation", "filtered_transfer_function", "W",
           "exact_text", "re_numerator_text"]

W = sympy.Symbol("w")
_S = sympy.Symbol("s")

# ---------------------------------------------------------------------------
# Exact polynomial helpers
# ---------------------------------------------------------------------------

def _even_odd(desc: Sequence) -> tuple:
    """``f(jω) = R(w) + j ω I(w)`` for ``f`` with descending coefficients ``desc``.

    Returns the exact polynomials ``R`` and ``I`` in ``w = ω²``.
    """
    asc = list(reversed(desc))
    re = {}
    im = {}
    for k, c in enumerate(asc):
        if k % 2 == 0:
            re[(k // 2,)] = c * (-1) ** (k // 2)
        else:
            im[((k - 1) // 2,)] = c * (-1) ** ((k - 1) // 2)
    R = sympy.Poly.from_dict(re or {(0,): 0}, W, domain="QQ")
    I = sympy.Poly.from_dict(im or {(0,): 0}, W, domain="QQ")
    return R, I


def _routh_first_column(desc: Sequence) -> tuple:
    """Exact Routh array first column of a polynomial with leading coefficient > 0.

    Returns ``(hurwitz, column)``.  ``hurwitz`` is True iff all ``deg + 1``
    entries are strictly positive, which for a positive leading coefficient
    is equivalent to all roots lying in the open left half-plane.  The
    computation stops at the first zero entry (the polynomial is then not
    Hurwitz: it has a root on the imaginary axis or in the right half-plane),
    so ``column`` may be shorter than ``deg + 1``.
    """
    deg = len(desc) - 1
    rows = [list(desc[0::2]), list(desc[1::2])]
    width = len(rows[0])
    rows = [r + [sympy.Integer(0)] * (width - len(r)) for r in rows]
    column = [rows[0][0]]
    prev, cur = rows
    for _ in range(deg):
        column.append(cur[0])
        if cur[0] == 0:
            return False, tuple(column)
        nxt = [(cur[0] * prev[j + 1] - prev[0] * cur[j + 1]) / cur[0] for j in range(width - 1)]
        nxt.append(sympy.Integer(0))
        prev, cur = cur, nxt
    return all(c > 0 for c in column), tuple(column)


def is_hurwitz_exact(coefficients: Sequence) -> bool:
    """Exact Hurwitz test of a polynomial (Routh array on rationals).

    Parameters
    ----------
    coefficients : sequence
        Coefficients in descending powers of s, leading coefficient > 0
        (exact values, decimal strings or Fractions; see :func:`as_rational`).

    Returns
    -------
    bool
        True iff every root has a strictly negative real part; a root on the
        imaginary axis gives False.
    """
    desc = [to_sympy(as_rational(c, "coefficient")) for c in coefficients]
    if not desc or desc[0] <= 0:
        raise ValueError(f"coefficients: got {list(coefficients)!r}; expected a leading coefficient > 0")
    return _routh_first_column(desc)[0]


def _nonnegative_real_roots(poly: sympy.Poly) -> tuple:
    """Distinct real roots ``>= 0`` of a non-zero polynomial, sorted, exact.

    Rational roots come back as :class:`sympy.Rational`, irrational roots of
    quadratic factors as radicals, the others as :class:`sympy.CRootOf`
    (an exact, isolated algebraic number).
    """
    if poly.degree() <= 0 or not poly.intervals(inf=0):  # isolating intervals on [0, ∞): cheap when none
        return ()
    roots = []
    for r, _mult in poly.real_roots(multiple=False):
        if r == 0 or bool(r > 0):
            roots.append(r)
    return tuple(roots)


def _poly_str(desc: Sequence, var: sympy.Symbol = _S) -> str:
    return str(sympy.Poly(list(desc), var).as_expr())


def _as_str(x: Any) -> str:
    """The exact text of a number: ``"p/q"`` or an integer for a rational, sympy's text otherwise."""
    return str(fractions.Fraction(x)) if isinstance(x, fractions.Fraction) else str(x)


def _poly_text(desc: Sequence, var: sympy.Symbol = _S) -> str:
    """A polynomial for reading: sympy's order of terms, its rational coefficients as decimals."""
    return expression_text(sympy.Poly(list(desc), var).as_expr())


def re_numerator_text(proof: SPRProof) -> str:
    """``p(w)`` of a proof for reading: :attr:`SPRProof.re_numerator_expr` with decimal coefficients."""
    return _poly_text(proof.re_numerator[::-1], W)


def exact_text(value: Any) -> str:
    """An exact number for reading: its decimal, and the exact ratio beside it when that is short.

    ``40/19`` → ``"2.1052631578947367 (= 40/19)"``; an integer as it is; a
    long ratio or an algebraic root only as its decimal
    (:func:`fuzzyhinf.formatting.number_text`).
    """
    text = number_text(value)
    exact = str(value)
    if isinstance(value, sympy.Rational) and not value.is_Integer and len(exact) <= 11:
        return f"{text} (= {exact})"
    return text


# ---------------------------------------------------------------------------
# Exact proof
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SPRProof:
    """Exact SPR proof (or refutation) of ``G(s) = L(s)/det(sI - A2)``.

    Attributes
    ----------
    spr : bool
        ``hurwitz and re_positive and high_frequency_positive``.
    hurwitz : bool
        Condition (i): ``D(s) = det(sI - A2)`` has all roots in the open left
        half-plane (exact Routh test; a root on the imaginary axis makes it
        False).
    re_positive : bool
        Condition (ii): ``p(0) > 0`` and ``p`` has no real root ``w >= 0``,
        i.e. ``Re G(jω) > 0`` for every real ω.
    high_frequency_positive : bool
        Condition (iii): ``high_frequency_limit > 0``.
    observer_gain : tuple of sympy.Rational, length n
        ``K0``.
    alpha : sympy.Rational
        Filter parameter α (rad/s).
    numerator : tuple of sympy.Rational, length n
        ``L(s)`` coefficients in descending powers of ``s`` (this is ``B_c``).
    denominator : tuple of sympy.Rational, length n + 1
        ``D(s)`` coefficients, monic, descending: ``(1, K0[0], ..., K0[n-1])``.
    routh_column : tuple of sympy.Rational
        First column of the Routh array of ``D`` (stops at a zero entry).
    re_numerator : tuple of sympy.Rational, length n
        Coefficients of ``p(w) = Re[L(jω) D(-jω)]`` in **ascending** powers
        of ``w = ω²``: ``p(w) = Σ re_numerator[i] w^i``.  The degree of
        ``p`` is at most ``n - 1``; ``Re G(jω) = p(ω²)/|D(jω)|²``.
    re_numerator_expr : str
        ``p`` as a sympy string in the symbol ``w``, e.g. ``"41*w + 21240"``.
    value_at_zero : sympy.Rational
        ``p(0) = α^(n-1) K0[n-1] = |D(0)|² G(0)``.
    witnesses : tuple of sympy numbers
        The distinct non-negative real roots of ``p`` (in ``w``, rad²/s²),
        sorted ascending; each is a frequency ``ω = sqrt(w)`` where
        ``Re G(jω) = 0`` (or ``D(jω) = 0``).  ``0`` is included when it is a
        root (``p(0) = 0``).  Exact objects: Rationals, radicals or
        :class:`sympy.CRootOf` (an isolated root of an irreducible factor of
        ``p``; sympy prints its polynomial in a generic variable ``x``).
        ``(0,)`` if ``p`` is identically zero.
    witness_omegas : tuple of float
        ``sqrt(witness)`` in rad/s, parallel to ``witnesses`` (display only).
    high_frequency_limit : sympy.Rational
        ``lim_{ω→∞} ω² Re G(jω)``, which equals the coefficient of
        ``w^(n-1)`` in ``p`` because ``|D(jω)|² = w^n + ...``.
    reasons : tuple of str
        One human-readable sentence per failed condition; empty when SPR.
    """

    spr: bool
    hurwitz: bool
    re_positive: bool
    high_frequency_positive: bool
    observer_gain: tuple
    alpha: sympy.Rational
    numerator: tuple
    denominator: tuple
    routh_column: tuple
    re_numerator: tuple
    re_numerator_expr: str
    value_at_zero: sympy.Rational
    witnesses: tuple
    witness_omegas: tuple
    high_frequency_limit: sympy.Rational
    reasons: tuple

    @property
    def n(self) -> int:
        """Plant order."""
        return len(self.observer_gain)

    def to_dict(self) -> dict:
        """JSON-ready summary.

        Exact numbers become strings (``"40/19"``, ``"21240"``, radicals or
        ``CRootOf(...)``); display floats are added under ``*_float`` keys and
        ``witness_omegas`` (rad/s).
        """
        return {
            "spr": bool(self.spr),
            "hurwitz": bool(self.hurwitz),
            "re_positive": bool(self.re_positive),
            "high_frequency_positive": bool(self.high_frequency_positive),
            "n": self.n,
            "observer_gain": [_as_str(x) for x in self.observer_gain],
            "alpha": _as_str(self.alpha),
            "numerator": [_as_str(x) for x in self.numerator],
            "denominator": [_as_str(x) for x in self.denominator],
            "numerator_expr": _poly_str(self.numerator),
            "denominator_expr": _poly_str(self.denominator),
            "routh_column": [_as_str(x) for x in self.routh_column],
            "re_numerator": [_as_str(x) for x in self.re_numerator],
            "re_numerator_order": "ascending powers of w = omega^2",
            "re_numerator_expr": self.re_numerator_expr,
            "value_at_zero": _as_str(self.value_at_zero),
            "witnesses": [_as_str(x) for x in self.witnesses],
            "witnesses_float": [float(x) for x in self.witnesses],
            "witness_omegas": [float(x) for x in self.witness_omegas],
            "high_frequency_limit": _as_str(self.high_frequency_limit),
            "high_frequency_limit_float": float(self.high_frequency_limit),
            "reasons": list(self.reasons),
        }


def _join(values: Sequence) -> str:
    return ", ".join(v if isinstance(v, str) else number_text(v) for v in values)


def spr_proof(observer_gain: Sequence, alpha: Any) -> SPRProof:
    """Exact SPR test of ``G(s) = (s + α)^(n-1) / det(sI - A2)``.

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` in the realisable convention (``A2 = A0 - K0 Cᵀ``), so that
        ``det(sI - A2) = s^n + K0[0] s^(n-1) + ... + K0[n-1]``; ``n`` is the
        plant order.  Entries are converted with :func:`as_rational`.
    alpha : exact number
        Filter parameter α > 0 (rad/s) of ``L(s) = (s + α)^(n-1)``.

    Returns
    -------
    SPRProof
        The verdict with every intermediate object.  ``G`` is SPR iff
        (i) ``D`` is Hurwitz, (ii) ``p(0) > 0`` and ``p(w)`` has no real root
        ``w >= 0`` (so ``Re G(jω) = p(ω²)/|D(jω)|² > 0`` for all real ω) and
        (iii) ``lim_{ω→∞} ω² Re G(jω) > 0``.  All arithmetic is on rationals;
        no floating point enters the verdict.

    Raises
    ------
    ValueError
        For a malformed gain or ``alpha <= 0``.

    Examples
    --------
    >>> proof = spr_proof([61, 1062], 20)
    >>> proof.spr, proof.re_numerator_expr, proof.high_frequency_limit
    (True, '41*w + 21240', 41)
    >>> spr_proof([1, 2], 20).witnesses
    (40/19,)
    """
    k0, a, num, den, hurwitz, column, p, re_numerator = _hurwitz_and_real_part(observer_gain, alpha)
    witnesses = (sympy.Integer(0),) if p.is_zero else _nonnegative_real_roots(p)
    re_positive = bool(re_numerator[0] > 0) and not witnesses
    hf_positive = bool(re_numerator[-1] > 0)
    proof = SPRProof(
        spr=bool(hurwitz and re_positive and hf_positive), hurwitz=bool(hurwitz), re_positive=re_positive,
        high_frequency_positive=hf_positive, observer_gain=k0, alpha=a, numerator=num, denominator=den,
        routh_column=column, re_numerator=re_numerator, re_numerator_expr=str(p.as_expr()),
        value_at_zero=re_numerator[0], witnesses=witnesses,
        witness_omegas=tuple(math.sqrt(float(r)) for r in witnesses),
        high_frequency_limit=re_numerator[-1], reasons=(),
    )
    return dataclasses.replace(proof, reasons=_failure_reasons(proof))


def _hurwitz_and_real_part(observer_gain: Sequence, alpha: Any) -> tuple:
    """``(K0, α, L, D, hurwitz, routh column, p, p's ascending coefficients)``: conditions (i) and the
    polynomial of (ii) of :func:`spr_proof`, without its root isolation (exact, as in the proof)."""
    k0 = tuple(to_sympy(k) for k in exact_gain_vector(observer_gain))
    a = to_sympy(filter_alpha(alpha))
    num = tuple(to_sympy(c) for c in filter_polynomial_coefficients(a, len(k0)))
    den = (sympy.Integer(1),) + k0
    hurwitz, column = _routh_first_column(den)
    p = _real_part_numerator(num, den)
    return k0, a, num, den, hurwitz, column, p, _ascending_coefficients(p, len(k0))


def hurwitz_and_re_numerator(observer_gain: Sequence, alpha: Any) -> tuple:
    """Condition (i) of :func:`spr_proof` and its ``p(w)``, without the proof's root isolation.

    The same exact computation as :attr:`SPRProof.hurwitz` and
    :attr:`SPRProof.re_numerator` of ``spr_proof(observer_gain, alpha)``, for a
    caller that needs only these (the repair search of :mod:`fuzzyhinf.repair`
    evaluates thousands of candidates).

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` (realisable convention), as for :func:`spr_proof`.
    alpha : exact number
        Filter parameter α > 0 (rad/s).

    Returns
    -------
    hurwitz : bool
        ``D(s) = det(sI − A2)`` Hurwitz (exact Routh test).
    re_numerator : tuple of sympy.Rational, length n
        Coefficients of ``p(w) = Re[L(jω) D(−jω)]`` in ascending powers of ``w = ω²``.
    """
    parts = _hurwitz_and_real_part(observer_gain, alpha)
    return bool(parts[4]), parts[7]


def _real_part_numerator(num: Sequence, den: Sequence) -> sympy.Poly:
    """``p(w) = Re[L(jω) D(−jω)] = R_L R_D + w I_L I_D`` (exact, in ``w = ω²``)."""
    RL, IL = _even_odd(num)
    RD, ID = _even_odd(den)
    return RL * RD + sympy.Poly(W, W, domain="QQ") * IL * ID


def _ascending_coefficients(p: sympy.Poly, n: int) -> tuple:
    """The n coefficients of ``p`` in ascending powers of ``w`` (zeros padded; ``deg p <= n − 1``)."""
    asc = list(reversed(p.all_coeffs())) if not p.is_zero else []
    if len(asc) > n:  # cannot happen: deg p <= n - 1
        raise AssertionError("degree of the real-part numerator exceeds n - 1")
    return tuple(sympy.Rational(c) for c in asc) + (sympy.Integer(0),) * (n - len(asc))


def _failure_reasons(proof: SPRProof) -> tuple:
    """One sentence per failed condition (i)–(iii) of an :class:`SPRProof`."""
    reasons = []
    if not proof.hurwitz:
        reasons.append(_hurwitz_reason(proof.denominator, proof.routh_column, *_even_odd(proof.denominator)))
    p0, n = proof.value_at_zero, proof.n
    if not any(proof.re_numerator):
        reasons.append("(ii) Re G(jω) is identically zero: p(w) ≡ 0")
    else:
        if p0 <= 0:
            reasons.append(
                f"(ii) p(0) = {number_text(p0)} <= 0, so Re G(j0) = G(0) = p(0)/D(0)^2 is not positive"
            )
        if proof.witnesses:
            ws = _join(exact_text(w) for w in proof.witnesses)
            om = _join(f"{x:.6g}" for x in proof.witness_omegas)
            reasons.append(
                f"(ii) p(w) = {re_numerator_text(proof)} has the non-negative real root(s) w = {ws} "
                f"(ω ≈ {om} rad/s), where Re G(jω) = 0"
            )
    if not proof.high_frequency_positive:
        reasons.append(
            f"(iii) lim_{{ω→∞}} ω² Re G(jω) = {number_text(proof.high_frequency_limit)} is not positive "
            f"(coefficient of w^{n - 1} in p)"
        )
    return tuple(reasons)


def _hurwitz_reason(den, column, RD, ID) -> str:
    text = (
        f"(i) det(sI - A2) = {_poly_text(den)} is not Hurwitz: the Routh first column "
        f"({_join(column)}) has a non-positive entry"
    )
    # Roots on the imaginary axis s = ±jω are the common roots w = ω² >= 0 of R_D and I_D.
    # (At w = 0 only R_D(0) = D(0) has to vanish, since Im D(j0) = 0 always.)
    g = sympy.gcd(RD, ID)
    axis = set(_nonnegative_real_roots(g)) if not g.is_zero else set()
    if RD.eval(0) == 0:
        axis.add(sympy.Integer(0))
    axis = sorted(axis, key=lambda r: float(r))
    if axis:
        where = _join("0" if r == 0 else f"±{math.sqrt(float(r)):.6g}j (ω² = {exact_text(r)})" for r in axis)
        text += f"; it has root(s) on the imaginary axis at s = {where}"
    elif 0 not in column:
        changes = sum(1 for x, y in zip(column, column[1:]) if (x > 0) != (y > 0))
        text += f"; {changes} root(s) in the open right half-plane"
    return text


# ---------------------------------------------------------------------------
# Float realisation and transfer function
# ---------------------------------------------------------------------------

def filtered_realisation(observer_gain: Sequence, alpha: Any, exact: bool = False):
    """State-space data ``(A2, B_c, C)`` of ``G(s) = Cᵀ (sI - A2)⁻¹ B_c``.

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` (realisable convention).
    alpha : exact number
        Filter parameter α > 0 (rad/s).
    exact : bool, optional
        If True return :class:`sympy.Matrix` objects with Rational entries,
        otherwise float64 arrays.

    Returns
    -------
    A2 : (n, n)
        ``A0 - K0 Cᵀ`` (first column ``-K0``, ones on the superdiagonal).
    B_c : (n, 1)
        Coefficients of ``(s + α)^(n-1)``, descending.
    C : (n, 1)
        ``e_1``.
    """

    k0 = exact_gain_vector(observer_gain)
    n = len(k0)
    bc = [to_sympy(c) for c in filter_polynomial_coefficients(alpha, n)]
    A = observer_matrix(k0, exact=True)
    Bm = sympy.Matrix(n, 1, list(bc))
    Cm = sympy.zeros(n, 1)
    Cm[0, 0] = 1
    if exact:
        return A, Bm, Cm
    f = lambda M: np.array([[float(x) for x in row] for row in M.tolist()], dtype=float)  # noqa: E731
    return f(A), f(Bm), f(Cm)


def filtered_transfer_function(observer_gain: Sequence, alpha: Any):
    """``G(s) = H(s) L(s) = (s + α)^(n-1) / det(sI - A2)`` as a TransferFunction.

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` (realisable convention).
    alpha : exact number
        Filter parameter α > 0 (rad/s).

    Returns
    -------
    control.TransferFunction
        Continuous-time SISO transfer function with float64 coefficients
        (numerator ``B_c``, denominator ``(1, K0[0], ..., K0[n-1])``).
    """
    import control

    k0 = exact_gain_vector(observer_gain)
    num = [float(c) for c in filter_polynomial_coefficients(alpha, len(k0))]
    den = [1.0] + [float(c) for c in k0]
    return control.TransferFunction(num, den)
