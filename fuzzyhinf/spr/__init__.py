"""Strict positive realness of the filtered observer transfer function (docs/equations.md §6).

The stability proof of the controller needs the filtered observer error
transfer function

.. math::

    G(s) = H(s)\\,L(s) = \\frac{L(s)}{\\det(sI - A_2)}
         = C^\\top (sI - A_2)^{-1} B_c

to be *strictly positive real* (SPR).  This package decides that question
exactly (:mod:`~fuzzyhinf.spr.proof`) and cross-checks the answer numerically
(:mod:`~fuzzyhinf.spr.sweep`, :mod:`~fuzzyhinf.spr.kyp`).

Conventions (the notation of docs/equations.md)
-----------------------------------------------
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
from ..exact import as_rational, filter_polynomial_coefficients
from .kyp import KYPCertificate, kyp_certificate, kyp_certificate_for
from .proof import (
    SPRProof,
    exact_text,
    filtered_realisation,
    filtered_transfer_function,
    hurwitz_and_re_numerator,
    is_hurwitz_exact,
    re_numerator_text,
    spr_proof,
)
from .sweep import SPRSweep, spr_frequency_sweep

__all__ = ["as_rational", "filter_polynomial_coefficients", "is_hurwitz_exact", "filtered_realisation", "SPRProof",
           "spr_proof", "hurwitz_and_re_numerator", "SPRSweep", "spr_frequency_sweep", "KYPCertificate", "kyp_certificate", "kyp_certificate_for",
           "filtered_transfer_function", "exact_text", "re_numerator_text"]
