"""Strict positive realness of the filtered observer transfer function (spec §6).

The stability proof of the controller needs the filtered observer error
transfer function

.. math::

    G(s) = H(s)\\,L(s) = \\frac{L(s)}{\\det(sI - A_2)}
         = C^\\top (sI - A_2)^{-1} B_c

to be *strictly positive real* (SPR).  This module decides that question
exactly and cross-checks the answer numerically.

Conventions (spec notation)
---------------------------
* ``n`` plant order; ``A0`` the n×n shift matrix (ones on the superdiagonal),
  ``B = e_n``, ``C = e_1`` (columns).
* ``K0`` the realisable observer gain, ``A2 = A0 - K0 Cᵀ`` (observer
  canonical form: first column ``-K0``), so
  ``D(s) = det(sI - A2) = s^n + K0[0] s^(n-1) + ... + K0[n-1]`` and
  ``H(s) = Cᵀ (sI - A2)⁻¹ B = 1 / D(s)``.
* ``L(s) = (s + α)^(n-1)``, ``α > 0``;
  ``B_c = (1, C(n-1,1) α, ..., α^(n-1))`` its coefficients in descending
  powers, so that ``G(s) = L(s)/D(s) = Cᵀ (sI - A2)⁻¹ B_c`` has relative
  degree 1.
* Frequencies ``ω`` are in rad/s; ``w = ω²`` (rad²/s²) is the variable of the
  real-part numerator polynomial ``p``.

What is here
------------
:func:`spr_proof`
    The exact proof (sympy, rationals only): (i) ``D`` Hurwitz (Routh array on
    rationals), (ii) ``Re G(jω) > 0`` for every real ω, shown by
    ``p(0) > 0`` and the absence of a non-negative real root of
    ``p(w) = Re[L(jω) D(-jω)]`` (exact real-root isolation), (iii)
    ``lim_{ω→∞} ω² Re G(jω) > 0``.
:func:`spr_frequency_sweep`
    A float64 frequency sweep giving a numerical verdict (or "inconclusive").
:func:`kyp_certificate`, :func:`kyp_certificate_for`
    A numerical Kalman–Yakubovich–Popov certificate ``P = Pᵀ > 0`` with
    ``A2ᵀP + P A2 < 0`` and ``P B_c = C`` (cvxpy + Clarabel), verified after
    the solve.
:func:`filtered_transfer_function`
    ``H(s) L(s)`` as a :class:`control.TransferFunction`.

Only :func:`spr_proof` is a proof.  The sweep and the KYP certificate are
floating-point evidence that must agree with it away from the boundary.
"""
from __future__ import annotations

import dataclasses
import fractions
import math
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import sympy

from .formatting import expression_text, number_text
from .exact import as_rational, exact_gain_vector, filter_alpha, filter_polynomial_coefficients
from .linear import observer_matrix

__all__ = [
    "as_rational",
    "exact_text",
    "re_numerator_text",
    "filter_polynomial_coefficients",
    "is_hurwitz_exact",
    "filtered_realisation",
    "SPRProof",
    "spr_proof",
    "SPRSweep",
    "spr_frequency_sweep",
    "KYPCertificate",
    "kyp_certificate",
    "kyp_certificate_for",
    "filtered_transfer_function",
]

#: The symbol ``w = ω²`` of the real-part numerator polynomial ``p(w)``.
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
    desc = [as_rational(c, "coefficient") for c in coefficients]
    if not desc or desc[0] <= 0:
        raise ValueError(f"coefficients: got {list(coefficients)!r}; expected a leading coefficient > 0")
    return _routh_first_column(desc)[0]


def _nonnegative_real_roots(poly: sympy.Poly) -> tuple:
    """Distinct real roots ``>= 0`` of a non-zero polynomial, sorted, exact.

    Rational roots come back as :class:`sympy.Rational`, irrational roots of
    quadratic factors as radicals, the others as :class:`sympy.CRootOf`
    (an exact, isolated algebraic number).
    """
    if poly.degree() <= 0:
        return ()
    roots = []
    for r, _mult in poly.real_roots(multiple=False):
        if r == 0 or bool(r > 0):
            roots.append(r)
    return tuple(roots)


def _poly_str(desc: Sequence, var: sympy.Symbol = _S) -> str:
    return str(sympy.Poly(list(desc), var).as_expr())


def _as_str(x: Any) -> str:
    return str(x)


def _poly_text(desc: Sequence, var: sympy.Symbol = _S) -> str:
    """A polynomial for reading: sympy's order of terms, its rational coefficients as decimals."""
    return expression_text(sympy.Poly(list(desc), var).as_expr())


def re_numerator_text(proof: "SPRProof") -> str:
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
    k0 = exact_gain_vector(observer_gain)
    a = filter_alpha(alpha)
    num = filter_polynomial_coefficients(a, len(k0))
    den = (sympy.Integer(1),) + k0
    hurwitz, column = _routh_first_column(den)
    p = _real_part_numerator(num, den)
    re_numerator = _ascending_coefficients(p, len(k0))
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
    bc = filter_polynomial_coefficients(alpha, n)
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


# ---------------------------------------------------------------------------
# Numerical frequency sweep
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SPRSweep:
    """Float64 frequency sweep of ``Re G(jω)``.

    Attributes
    ----------
    omega : ndarray, shape (N,)
        Frequencies, rad/s, ascending (includes ω = 0 for the default grid).
    re_g : ndarray, shape (N,)
        ``Re G(jω)`` at ``omega`` (inf/nan where ``D(jω) = 0``).
    min_re_g : float
        Minimum of ``re_g`` (for an SPR ``G`` this is the tiny positive value
        at the largest ω, since ``Re G → 0⁺``).
    omega_at_min : float
        Frequency (rad/s) of ``min_re_g``.
    high_frequency_product : float
        ``ω² Re G(jω)`` at the largest ω of the grid (≈ the limit of
        condition (iii)).
    high_frequency_settled : bool
        Whether ``ω² Re G`` at the largest ω agrees with its value a decade
        lower to 1 % (the limit is settled, not still decaying to 0).
    min_relative : float
        Minimum over the grid of the scale-free ratio
        ``r(ω) = p(ω²) / p̄(ω²) ∈ [-1, 1]``, where
        ``p = R_L R_D + w I_L I_D`` (``f(jω) = R_f(w) + jω I_f(w)``) and
        ``p̄`` is the same expression with every coefficient of ``R_L``,
        ``I_L``, ``R_D``, ``I_D`` replaced by its absolute value.
        ``r > 0 ⇔ Re G(jω) > 0``; ``r`` stays O(1) at high frequency.
    omega_at_min_relative : float
        Frequency (rad/s) of ``min_relative``.
    max_pole_real_ratio : float
        ``max Re(λ)/|λ|`` over the roots λ of ``D`` (``< 0`` for a stable ``D``).
    verdict : bool or None
        True: clearly stable poles, ``min_relative > rtol`` and a settled
        positive high-frequency product.  False: a clearly unstable pole, a
        clearly negative ``Re G`` somewhere (``min_relative < -rtol``), or a
        settled negative high-frequency product.  None: inconclusive (near
        the boundary at float64 precision).
    reasons : tuple of str
        Why the verdict is False or None.
    """

    omega: np.ndarray
    re_g: np.ndarray
    min_re_g: float
    omega_at_min: float
    high_frequency_product: float
    high_frequency_settled: bool
    min_relative: float
    omega_at_min_relative: float
    max_pole_real_ratio: float
    verdict: bool | None
    reasons: tuple


def _even_odd_float(desc: np.ndarray) -> tuple:
    """Float analogue of :func:`_even_odd`; returns descending arrays for ``np.polyval``."""
    asc = desc[::-1]
    re = np.array([c * (-1) ** (k // 2) for k, c in enumerate(asc) if k % 2 == 0] or [0.0])
    im = np.array([c * (-1) ** ((k - 1) // 2) for k, c in enumerate(asc) if k % 2 == 1] or [0.0])
    return re[::-1], im[::-1]


class _FloatG:
    def __init__(self, num: np.ndarray, den: np.ndarray):
        self.rl, self.il = _even_odd_float(num)
        self.rd, self.id = _even_odd_float(den)

    def parts(self, omega: np.ndarray):
        w = omega * omega
        pv = np.polyval
        # R(w), I(w) are polynomials in w whose coefficients already carry the
        # signs (-1)^k; evaluate them at +w.
        rl, il, rd, id_ = pv(self.rl, w), pv(self.il, w), pv(self.rd, w), pv(self.id, w)
        arl, ail = pv(np.abs(self.rl), w), pv(np.abs(self.il), w)
        ard, aid = pv(np.abs(self.rd), w), pv(np.abs(self.id), w)
        num = rl * rd + w * il * id_
        mag = arl * ard + w * ail * aid
        d2 = rd * rd + w * id_ * id_
        with np.errstate(divide="ignore", invalid="ignore"):
            re_g = num / d2
            rel = np.where(mag > 0, num / np.where(mag > 0, mag, 1.0), 0.0)
        return re_g, rel


def spr_frequency_sweep(observer_gain: Sequence, alpha: Any, omega: Any = None,
                        rtol: float = 1e-6) -> SPRSweep:
    """Numerical (float64) SPR check of ``G(s) = (s + α)^(n-1)/det(sI - A2)``.

    Parameters
    ----------
    observer_gain : sequence of n numbers
        ``K0`` (realisable convention); converted exactly, then to float64.
    alpha : number
        Filter parameter α > 0 (rad/s).
    omega : array_like, optional
        Frequencies in rad/s (finite, ``>= 0``).  By default ω = 0 plus
        20000 log-spaced points from ``1e-4·ω_lo`` to ``1e6·ω_hi``, where
        ``ω_lo``/``ω_hi`` are the smallest/largest of the non-zero pole
        magnitudes of ``D`` and α; around the smallest local minima of
        ``r(ω)`` (see :class:`SPRSweep`) the grid is refined.  A given grid is
        used as is.
    rtol : float, optional
        Relative tolerance of the verdict (on ``r`` and on the pole ratio).

    Returns
    -------
    SPRSweep

    Notes
    -----
    ``G(jω)`` is evaluated through the even/odd split
    ``f(jω) = R_f(ω²) + jω I_f(ω²)`` of numerator and denominator, with real
    Horner evaluations only, so ``Re G = (R_L R_D + ω² I_L I_D)/(R_D² + ω² I_D²)``
    keeps its relative accuracy up to very high ω.  This is evidence, not a
    proof; see :func:`spr_proof`.
    """
    k0 = exact_gain_vector(observer_gain)
    a = filter_alpha(alpha)
    n = len(k0)
    num = np.array([float(c) for c in filter_polynomial_coefficients(a, n)])
    den = np.array([1.0] + [float(c) for c in k0])
    g = _FloatG(num, den)
    poles = np.roots(den)
    max_ratio = _max_pole_real_ratio(poles)
    if omega is None:
        scales = [float(mag) for mag in np.abs(poles) if mag > 0] + ([float(a)] if n > 1 else [])
        grid, re_g, rel = _default_grid(g, scales)
    else:
        grid = np.sort(np.asarray(omega, dtype=float).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or grid[0] < 0:
            raise ValueError("omega: expected a non-empty array of finite frequencies >= 0 (rad/s)")
        re_g, rel = g.parts(grid)

    min_re_g, omega_at_min = _finite_minimum(re_g, grid)
    j_min = int(np.argmin(rel))
    hf, settled = _high_frequency_product(g, grid, re_g, given_grid=omega is not None)
    verdict, reasons = _sweep_verdict(max_ratio, float(rel[j_min]), float(grid[j_min]), hf, settled,
                                      float(rel[-1]), float(grid[-1]), rtol)
    return SPRSweep(
        omega=grid, re_g=re_g, min_re_g=min_re_g, omega_at_min=omega_at_min,
        high_frequency_product=hf, high_frequency_settled=settled,
        min_relative=float(rel[j_min]), omega_at_min_relative=float(grid[j_min]),
        max_pole_real_ratio=max_ratio, verdict=verdict, reasons=reasons,
    )


def _finite_minimum(values: np.ndarray, grid: np.ndarray) -> tuple:
    """``(min, ω at the min)`` over the finite ``values`` (NaNs when none is finite)."""
    finite = np.isfinite(values)
    if not finite.any():
        return float("nan"), float("nan")
    i_min = int(np.argmin(np.where(finite, values, np.inf)))
    return float(values[i_min]), float(grid[i_min])


def _max_pole_real_ratio(poles: np.ndarray) -> float:
    """``max Re(λ)/|λ|`` over the roots λ of ``D`` (a root at 0 counts as 0; −1 when there is none)."""
    mags = np.abs(poles)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(mags > 0, poles.real / np.where(mags > 0, mags, 1.0), 0.0)
    return float(np.max(ratios)) if ratios.size else -1.0


def _default_grid(g: "_FloatG", scales: list) -> tuple:
    """ω = 0 and 20000 log-spaced ω from 1e-4·min(scales) to 1e6·max(scales), refined at the minima.

    Returns ``(omega, re_g, rel)``, each of shape (N,).
    """
    lo = min(scales) if scales else 1.0
    hi = max(scales) if scales else 1.0
    grid = np.concatenate([[0.0], np.logspace(np.log10(lo) - 4, np.log10(hi) + 6, 20000)])
    re_g, rel = g.parts(grid)
    return _refine(g, grid, re_g, rel)


def _high_frequency_product(g: "_FloatG", grid, re_g, given_grid: bool) -> tuple:
    """``(ω² Re G at the top ω, settled)``: settled when it matches its value a decade lower to 1 %."""
    w_top = grid[-1]
    hf = float(w_top**2 * re_g[-1])
    if not given_grid:
        w_prev = np.array([w_top / 10.0])
        re_prev, _ = g.parts(w_prev)
        hf_prev = float(w_prev[0] ** 2 * re_prev[0])
    else:
        below = np.nonzero(grid <= w_top / 10.0)[0]
        hf_prev = float(grid[below[-1]] ** 2 * re_g[below[-1]]) if below.size and grid[below[-1]] > 0 else float("nan")
    settled = bool(np.isfinite(hf) and np.isfinite(hf_prev) and abs(hf - hf_prev) <= 1e-2 * abs(hf))
    return hf, settled


def _sweep_verdict(max_ratio, min_rel, omega_at_min_rel, hf, settled, r_top, w_top, rtol) -> tuple:
    """``(verdict, reasons)`` of :class:`SPRSweep` from the sweep's extreme values."""
    false_reasons, none_reasons = [], []
    if max_ratio > rtol:
        false_reasons.append(f"D has a root with Re λ/|λ| = {max_ratio:.3g} > 0 (unstable)")
    elif max_ratio >= -rtol:
        none_reasons.append(f"D has a root with Re λ/|λ| = {max_ratio:.3g}, within rtol of the imaginary axis")
    if min_rel < -rtol:
        false_reasons.append(f"Re G(jω) < 0 at ω ≈ {omega_at_min_rel:.6g} rad/s (relative {min_rel:.3g})")
    elif min_rel <= rtol:
        none_reasons.append(f"Re G(jω) is within rtol of 0 at ω ≈ {omega_at_min_rel:.6g} rad/s (relative {min_rel:.3g})")
    if settled and hf < 0 and r_top < -rtol:
        false_reasons.append(f"ω² Re G(jω) → {hf:.6g} < 0 at high frequency")
    elif not (settled and hf > 0 and r_top > rtol):
        none_reasons.append(f"ω² Re G(jω) = {hf:.6g} at ω = {w_top:.3g} rad/s is not clearly settled positive")
    if false_reasons:
        return False, tuple(false_reasons)
    if none_reasons:
        return None, tuple(none_reasons)
    return True, ()


def _refine(g: _FloatG, grid, re_g, rel, count: int = 8, points: int = 64, levels: int = 3):
    """Zoom into the ``count`` smallest interior local minima of ``rel``."""
    extra_w, extra_re, extra_rel = [], [], []
    interior = np.nonzero((rel[1:-1] <= rel[:-2]) & (rel[1:-1] <= rel[2:]))[0] + 1
    if interior.size:
        picks = interior[np.argsort(rel[interior])[:count]]
        for i in picks:
            lo, hi = grid[i - 1], grid[i + 1]
            for _ in range(levels):
                sub = np.linspace(lo, hi, points)
                sre, srel = g.parts(sub)
                extra_w.append(sub)
                extra_re.append(sre)
                extra_rel.append(srel)
                k = int(np.argmin(srel))
                lo, hi = sub[max(k - 1, 0)], sub[min(k + 1, points - 1)]
    if not extra_w:
        return grid, re_g, rel
    allw = np.concatenate([grid] + extra_w)
    allre = np.concatenate([re_g] + extra_re)
    allrel = np.concatenate([rel] + extra_rel)
    order = np.argsort(allw, kind="stable")
    allw, allre, allrel = allw[order], allre[order], allrel[order]
    keep = np.concatenate([[True], np.diff(allw) > 0])
    return allw[keep], allre[keep], allrel[keep]


# ---------------------------------------------------------------------------
# KYP certificate
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class KYPCertificate:
    """Numerical Kalman–Yakubovich–Popov certificate for ``(A2, B_c, C)``.

    ``P = Pᵀ > 0`` with ``A2ᵀ P + P A2 < 0`` and ``P B_c = C``.  By the KYP
    (Meyer–Kalman–Yakubovich) lemma its existence for a minimal realisation
    is equivalent to ``G`` being SPR; this object is floating-point evidence,
    :func:`spr_proof` is the exact proof.

    Attributes
    ----------
    P : ndarray, shape (n, n)
        The symmetric matrix in the original coordinates.
    min_eig_P : float
        Smallest eigenvalue of ``P`` (> 0).
    max_eig_lyap : float
        Largest eigenvalue of ``A2ᵀ P + P A2`` (< 0).
    residual : float
        ``‖P B_c − C‖₂``.
    status : str
        cvxpy/Clarabel status of the accepted solve (``"optimal"`` or
        ``"optimal_inaccurate"``).
    margin : float
        Optimal ``t`` of the normalised problem (``P̂ ⪰ tI``,
        ``ÂᵀP̂ + P̂Â ⪯ −tI``), a scale-free measure of how strictly the
        inequalities hold.
    scaling : ndarray, shape (n,)
        Diagonal ``T`` of the state scaling ``x = diag(T) x̂`` used for the solve.
    frequency_scale : float
        ``ω0`` (rad/s) by which ``A`` was divided for the solve.
    exactly_verified : bool
        True: the float64 entries of ``P`` (read as exact binary rationals)
        were checked to satisfy ``P > 0`` and ``A2ᵀP + PA2 < 0`` exactly
        (rational ``LDLᵀ`` pivots), in addition to the float64 checks.
    """

    P: np.ndarray
    min_eig_P: float
    max_eig_lyap: float
    residual: float
    status: str
    margin: float
    scaling: np.ndarray
    frequency_scale: float
    exactly_verified: bool

    def to_dict(self) -> dict:
        """JSON-ready summary (floats and nested lists)."""
        return {
            "P": self.P.tolist(),
            "min_eig_P": float(self.min_eig_P),
            "max_eig_lyap": float(self.max_eig_lyap),
            "residual": float(self.residual),
            "status": self.status,
            "margin": float(self.margin),
            "scaling": self.scaling.tolist(),
            "frequency_scale": float(self.frequency_scale),
            "exactly_verified": bool(self.exactly_verified),
        }


def _to_float_and_exact(x: Any, name: str, shape: tuple | None = None):
    """Float64 array and an exact Fraction nested list of the same data."""
    if isinstance(x, sympy.MatrixBase):
        x = x.tolist()
    arr = np.asarray(x, dtype=object)
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise ValueError(f"{name}: expected {shape[0]} entries (shape {shape}), got shape {arr.shape}")
        arr = arr.reshape(shape)
    exact = np.empty(arr.shape, dtype=object)
    flt = np.empty(arr.shape, dtype=float)
    for idx, v in np.ndenumerate(arr):
        if isinstance(v, (float, np.floating)) and not isinstance(v, bool):
            if not math.isfinite(float(v)):
                raise ValueError(f"{name}{list(idx)}: got {number_text(v)}; expected a finite number")
            exact[idx] = fractions.Fraction(float(v))
        else:
            r = as_rational(v, f"{name}{list(idx)}")
            exact[idx] = fractions.Fraction(int(r.p), int(r.q))
        flt[idx] = float(exact[idx])
    return flt, exact


def _exact_positive_definite(M) -> bool:
    """Exact test that a symmetric matrix of Fractions is positive definite (LDLᵀ pivots > 0)."""
    A = [list(row) for row in M]
    n = len(A)
    for k in range(n):
        piv = A[k][k]
        if piv <= 0:
            return False
        for i in range(k + 1, n):
            f = A[i][k] / piv
            if f:
                for j in range(k + 1, n):
                    A[i][j] -= f * A[k][j]
    return True


def _equilibrated_extreme_eig(M: np.ndarray, sign: int) -> float:
    """Extreme eigenvalue of ``D M D`` with ``D = diag(|M_ii|^-1/2)`` (Sylvester congruence)."""
    d = np.abs(np.diag(M))
    if np.any(d <= 0) or np.any(np.sign(np.diag(M)) != sign):
        return -np.inf if sign > 0 else np.inf
    s = 1.0 / np.sqrt(d)
    E = (M * s[:, None]) * s[None, :]
    ev = np.linalg.eigvalsh(0.5 * (E + E.T))
    return float(ev.min()) if sign > 0 else float(ev.max())


def _accurate_eigs(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of the float64 symmetric matrix ``M`` computed in 50-digit arithmetic."""
    import mpmath

    with mpmath.workdps(50):
        ev = mpmath.eigsy(mpmath.matrix(M.tolist()), eigvals_only=True)
        return np.array(sorted(float(e) for e in ev))


def _balancings(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    import scipy.linalg

    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B
    aug[n, :n] = C
    seen = []
    for M in (aug, A):
        try:
            _, (scale, _perm) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
            t = np.asarray(scale[:n], dtype=float)
        except Exception:  # pragma: no cover - defensive
            continue
        if np.all(np.isfinite(t)) and np.all(t > 0) and not any(np.array_equal(t, u) for u in seen):
            seen.append(t)
    ident = np.ones(n)
    if not any(np.array_equal(ident, u) for u in seen):
        seen.append(ident)
    return seen


def _solve_scaled(Ah: np.ndarray, bh: np.ndarray, ch: np.ndarray):
    import cvxpy as cp

    n = Ah.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    I = np.eye(n)
    lyap = Ah.T @ P + P @ Ah
    cons = [
        P >> t * I,
        0.5 * (lyap + lyap.T) << -t * I,
        P @ bh == ch,
        t <= 1,
    ]
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": every solution is verified afterwards.
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None, "solver_error", float("nan")
    if P.value is None or t.value is None:
        return None, str(prob.status), float("nan")
    return np.array(P.value, dtype=float), str(prob.status), float(t.value)


def kyp_certificate(A2: Any, B_c: Any, C: Any, margin: float | None = None) -> KYPCertificate | None:
    """Numerical KYP certificate ``P`` for ``G(s) = Cᵀ (sI − A2)⁻¹ B_c``.

    Solves, with cvxpy and Clarabel, the semidefinite programme

        maximise t  s.t.  P̂ ⪰ t I,  ÂᵀP̂ + P̂Â ⪯ −t I,  P̂ b̂ = ĉ,  t ≤ 1

    in scaled coordinates: a diagonal state scaling ``x = diag(T) x̂``
    (LAPACK balancing of ``[[A2, B_c], [Cᵀ, 0]]``, then of ``A2``, then none),
    a frequency normalisation ``Â = T⁻¹ A2 T / ω0`` with ``ω0`` the spectral
    radius, and unit-norm ``b̂ ∝ T⁻¹B_c``, ``ĉ ∝ T C``.  The solution is
    mapped back, ``P = T⁻¹ P_b T⁻¹``, and then **verified**: in float64
    (eigenvalues of the Jacobi-equilibrated ``P`` and ``A2ᵀP + PA2`` — by
    Sylvester's law of inertia these have the signs of the originals — and
    the residual ``‖P B_c − C‖`` relative to ``‖P‖‖B_c‖ + ‖C‖``), and exactly
    on the float64 entries (rational ``LDLᵀ``).  The first scaling whose
    solution passes is returned.

    Parameters
    ----------
    A2 : array_like, shape (n, n)
        State matrix (Hurwitz for a certificate to exist).  Exact entries
        (Rationals, Fractions, strings) are used exactly in the verification.
    B_c : array_like, shape (n,) or (n, 1)
        Input vector.
    C : array_like, shape (n,) or (n, 1)
        Output vector (``y = Cᵀ x``).
    margin : float, optional
        Minimum accepted optimal ``t`` of the normalised problem (default:
        any ``t > 0``).

    Returns
    -------
    KYPCertificate or None
        None when the programme has no strictly feasible solution (``G`` not
        SPR), the solver fails, or no solution passes the verification.

    Notes
    -----
    This is a numerical certificate: near the SPR boundary it may be None
    even though ``G`` is SPR.  :func:`spr_proof` is the exact decision.
    """
    A, A_ex = _to_float_and_exact(A2, "A2")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A2: expected a square matrix, got shape {A.shape}")
    n = A.shape[0]
    B, B_ex = _to_float_and_exact(B_c, "B_c", (n,))
    Cv, C_ex = _to_float_and_exact(C, "C", (n,))
    if not np.any(B) or not np.any(Cv):
        return None
    floor = 0.0 if margin is None else float(margin)

    for T in _balancings(A, B, Cv):
        P, status, t, w0 = _solve_in_scaling(A, B, Cv, T)
        if P is None or not status.startswith("optimal") or not (t > floor):
            continue
        cert = _verify(A, B, Cv, A_ex, P, status, t, T, w0)
        if cert is not None:
            return cert
    return None


def _solve_in_scaling(A: np.ndarray, B: np.ndarray, Cv: np.ndarray, T: np.ndarray) -> tuple:
    """Solve the KYP programme in the coordinates ``x = diag(T) x̂``, frequency-normalised.

    Returns ``(P, status, t, ω0)``: ``P`` mapped back to the original
    coordinates (None when the solver gives nothing), the solver status, the
    optimal margin ``t`` and the frequency scale ``ω0`` (rad/s).
    """
    Ab = A * T[None, :] / T[:, None]
    w0 = float(np.max(np.abs(np.linalg.eigvals(Ab))))
    if not np.isfinite(w0) or w0 <= 0:
        w0 = float(np.linalg.norm(Ab, 2)) or 1.0
    b, c = B / T, Cv * T
    beta, gamma = np.linalg.norm(b), np.linalg.norm(c)
    bh, ch = b / beta, c / gamma
    Ph, status, t = _solve_scaled(Ab / w0, bh, ch)
    if Ph is None:
        return None, status, t, w0
    Ph = 0.5 * (Ph + Ph.T)
    r = ch - Ph @ bh  # make P̂ b̂ = ĉ hold to rounding
    Ph = Ph + np.outer(r, bh) + np.outer(bh, r) - float(bh @ r) * np.outer(bh, bh)
    P = (Ph * (gamma / beta)) / T[:, None] / T[None, :]
    return 0.5 * (P + P.T), status, t, w0


def _verify(A, B, Cv, A_ex, P, status, t, T, w0) -> KYPCertificate | None:
    if not np.all(np.isfinite(P)):
        return None
    M = A.T @ P + P @ A
    M = 0.5 * (M + M.T)
    tol = 1e-10
    if _equilibrated_extreme_eig(P, +1) <= tol:
        return None
    if _equilibrated_extreme_eig(M, -1) >= -tol:
        return None
    residual = float(np.linalg.norm(P @ B - Cv))
    if residual > 1e-8 * (np.linalg.norm(P, 2) * np.linalg.norm(B) + np.linalg.norm(Cv)):
        return None
    n = P.shape[0]
    P_ex = [[fractions.Fraction(float(P[i, j])) for j in range(n)] for i in range(n)]
    M_ex = [[-sum(A_ex[k, i] * P_ex[k][j] + P_ex[i][k] * A_ex[k, j] for k in range(n))
             for j in range(n)] for i in range(n)]
    if not (_exact_positive_definite(P_ex) and _exact_positive_definite(M_ex)):
        return None
    eig_P = _accurate_eigs(P)
    eig_M = _accurate_eigs(M)
    if not (eig_P[0] > 0 and eig_M[-1] < 0):
        return None
    return KYPCertificate(
        P=P,
        min_eig_P=float(eig_P[0]),
        max_eig_lyap=float(eig_M[-1]),
        residual=residual,
        status=status,
        margin=float(t),
        scaling=np.asarray(T, dtype=float).copy(),
        frequency_scale=float(w0),
        exactly_verified=True,
    )


def kyp_certificate_for(observer_gain: Sequence, alpha: Any, margin: float | None = None) -> KYPCertificate | None:
    """:func:`kyp_certificate` for ``A2 = A0 − K0 Cᵀ``, ``B_c`` of ``(s + α)^(n-1)``, ``C = e_1``.

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` (realisable convention).
    alpha : exact number
        Filter parameter α > 0 (rad/s).
    margin : float, optional
        See :func:`kyp_certificate`.

    Returns
    -------
    KYPCertificate or None
    """
    A, Bm, Cm = filtered_realisation(observer_gain, alpha, exact=True)
    return kyp_certificate(A, Bm, Cm, margin=margin)
