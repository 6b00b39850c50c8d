"""Property tests: exact SPR proof vs. float frequency sweep vs. KYP certificate.

Random stable observer designs of order 2..4 are drawn as exact rational poles
(real poles and complex pairs with real parts in [-50, -0.5]), so the monic
denominator has exact rational coefficients with bounded denominators; the
filter parameter α is a rational in [0.5, 50].  For every design

(a) the exact verdict of ``spr_proof`` agrees with the dense float64 sweep
    wherever the sweep is conclusive, and
(b) a KYP certificate exists exactly when the design is SPR — asserted only
    for designs clearly away from the SPR boundary (scale-free margin, see
    ``_margin``), the others are skipped with ``hypothesis.assume``.

The tests are derandomised and carry no wall-clock limit; a counter checks
that both SPR and non-SPR designs were exercised and most were not skipped.
"""
from __future__ import annotations

import math
from collections import Counter
from fractions import Fraction

import numpy as np
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fuzzyhinf.spr import kyp_certificate_for, spr_frequency_sweep, spr_proof

S = sp.Symbol("s")
W = sp.Symbol("w")
OMEGA = sp.Symbol("omega", real=True)

BOUNDARY = Fraction(1, 1000)


# ---------------------------------------------------------------------------
# independent exact helpers (no call into fuzzyhinf.spr)
# ---------------------------------------------------------------------------

def _q(x: Fraction) -> sp.Rational:
    return sp.Rational(x.numerator, x.denominator)


def _even_odd(poly_s: sp.Poly):
    """f(jω) = R(ω²) + jω I(ω²), by substituting s = jω symbolically.

    The polynomial in ω that the substitution gives has Gaussian-rational
    coefficients; the even powers hold the real ones, the odd powers the
    imaginary ones (splitting the numbers, not the expression: sympy's
    ``re``/``im`` of the whole expression gave the same polynomials three
    times slower).
    """
    f = sp.Poly(sp.expand(poly_s.as_expr().subs(S, sp.I * OMEGA)), OMEGA)
    R, I = sp.Poly(0, W), sp.Poly(0, W)
    for (k,), c in f.terms():
        re, im = c.as_real_imag()
        assert (im if k % 2 == 0 else re) == 0  # i^k is real for even k, imaginary for odd k
        if k % 2 == 0:
            R += sp.Poly(re * W ** (k // 2), W)
        else:
            I += sp.Poly(im * W ** ((k - 1) // 2), W)
    return R, I


def _independent(K0, alpha):
    """p (Poly in w), margin ρ_min, limit, via a separate derivation.

    ρ(w) = p(w)/p̄(w) with p̄ = |R_L||R_D| + w|I_L||I_D| (absolute coefficients)
    is scale free, in [-1, 1] and > 0 exactly where Re G(jω) > 0; its infimum
    over [0, ∞] is found from the real roots of (p'p̄ - p p̄').
    """
    n = len(K0)
    D = sp.Poly(S**n + sum(_q(k) * S ** (n - 1 - i) for i, k in enumerate(K0)), S)
    L = sp.Poly((S + _q(alpha)) ** (n - 1), S)
    RL, IL = _even_odd(L)
    RD, ID = _even_odd(D)
    wp = sp.Poly(W, W)
    p = RL * RD + wp * IL * ID
    absolute = lambda P: sp.Poly(sum(abs(c) * W**k for (k,), c in P.terms()) or 0, W)  # noqa: E731
    pbar = absolute(RL) * absolute(RD) + wp * absolute(IL) * absolute(ID)
    limit = p.coeff_monomial(W ** (n - 1))
    crit = p.diff(W) * pbar - p * pbar.diff(W)
    candidates = [sp.Float(0)]
    if not crit.is_zero and crit.degree() > 0:
        candidates += [r for r in crit.real_roots() if r.evalf(30) > 0]
    values = [(p.as_expr() / pbar.as_expr()).subs(W, sp.Float(r.evalf(40), 40)).evalf(30) for r in candidates]
    values.append(sp.Float(limit / pbar.coeff_monomial(W ** (n - 1)), 30))  # ρ(∞)
    rho_min = min(values)
    return p, rho_min, limit


def _hurwitz_by_minors(K0) -> bool:
    a = [sp.Integer(1)] + [_q(k) for k in K0]          # a_0 s^n + a_1 s^(n-1) + ...
    n = len(K0)
    H = sp.Matrix(n, n, lambda i, j: a[2 * j - i + 1] if 0 <= 2 * j - i + 1 <= n else 0)
    return all(H[:k, :k].det() > 0 for k in range(1, n + 1))


def _exact_verdict(p: sp.Poly, limit) -> bool:
    return bool(p.eval(0) > 0 and p.count_roots(0, None) == 0 and limit > 0)


# ---------------------------------------------------------------------------
# strategies
# ---------------------------------------------------------------------------

tenths = st.integers(5, 500).map(lambda k: Fraction(k, 10))        # 0.5 .. 50


@st.composite
def stable_designs(draw):
    n = draw(st.integers(2, 4))
    pairs = draw(st.integers(0, n // 2))
    poly = sp.Integer(1)
    poles = []
    for _ in range(pairs):
        a = draw(tenths)
        b = a * Fraction(draw(st.integers(1, 100)), 10)             # damping ratio ≳ 0.1
        poly *= S**2 + 2 * _q(a) * S + _q(a * a + b * b)
        poles += [-_q(a) + sp.I * _q(b), -_q(a) - sp.I * _q(b)]
    for _ in range(n - 2 * pairs):
        a = draw(tenths)
        poly *= S + _q(a)
        poles.append(-_q(a))
    coeffs = sp.Poly(sp.expand(poly), S).all_coeffs()[1:]
    K0 = tuple(Fraction(int(c.p), int(c.q)) for c in coeffs)
    alpha = draw(tenths)
    style = draw(st.sampled_from(["fraction", "string", "sympy"]))
    if style == "string":
        gain = [f"{k.numerator}/{k.denominator}" for k in K0]
    elif style == "sympy":
        gain = [sp.Rational(k.numerator, k.denominator) for k in K0]
    else:
        gain = list(K0)
    return n, K0, gain, alpha, poles


# ---------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------

def test_exact_sweep_and_kyp_agree_on_random_stable_designs():
    counts = Counter()

    @settings(max_examples=400, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
    @given(stable_designs())
    def prop(design):
        n, K0, gain, alpha, poles = design
        counts["examples"] += 1
        proof = spr_proof(gain, f"{alpha.numerator}/{alpha.denominator}")
        p, rho_min, limit = _independent(K0, alpha)

        # exact proof vs. the independent exact derivation
        assert proof.hurwitz is True  # stable by construction
        assert proof.re_numerator == tuple(p.coeff_monomial(W**i) for i in range(n))
        assert proof.high_frequency_limit == limit
        assert proof.spr is _exact_verdict(p, limit)
        assert (proof.reasons == ()) is proof.spr
        # the gains really place the drawn poles (exact check)
        D = S**n + sum(_q(k) * S ** (n - 1 - i) for i, k in enumerate(K0))
        assert all(sp.expand(D.subs(S, pole)) == 0 for pole in poles)
        counts["spr" if proof.spr else "not_spr"] += 1

        # (a) exact verdict vs. float sweep, wherever the sweep is conclusive
        sweep = spr_frequency_sweep(gain, alpha)
        if sweep.verdict is not None:
            counts["sweep_conclusive"] += 1
            assert sweep.verdict is proof.spr, (sweep.reasons, proof.reasons)
        else:
            # inconclusive only near the boundary
            assert abs(float(rho_min)) < 1e-3

        # witnesses: exact non-negative roots of p, with Re G = 0 there
        for r, om in zip(proof.witnesses, proof.witness_omegas):
            x = float(r)
            assert x >= 0 and math.isclose(om, math.sqrt(x), rel_tol=1e-12)
            scale = sum(abs(float(c)) * x**k for (k,), c in p.terms())
            assert abs(float(p.eval(sp.Float(x, 40)))) <= 1e-8 * scale

        # (b) KYP certificate exists iff SPR, clearly away from the boundary
        clear = rho_min > BOUNDARY if proof.spr else rho_min < -BOUNDARY
        assume(bool(clear))
        counts["kyp_checked_spr" if proof.spr else "kyp_checked_not_spr"] += 1
        cert = kyp_certificate_for(gain, alpha)
        assert (cert is not None) is proof.spr
        if cert is not None:
            A2 = np.eye(n, k=1)
            A2[:, 0] -= np.array([float(k) for k in K0])
            Bc = np.array([math.comb(n - 1, i) * float(alpha) ** i for i in range(n)])
            assert np.all(np.linalg.eigvalsh(cert.P) > 0)
            assert np.all(np.linalg.eigvalsh(A2.T @ cert.P + cert.P @ A2) < 0)
            assert np.allclose(cert.P @ Bc, np.eye(n)[0], rtol=0, atol=1e-8)

    prop()
    total = counts["examples"]
    checked = counts["kyp_checked_spr"] + counts["kyp_checked_not_spr"]
    assert counts["spr"] >= 0.15 * total and counts["not_spr"] >= 0.15 * total, counts
    assert counts["kyp_checked_spr"] >= 20 and counts["kyp_checked_not_spr"] >= 20, counts
    assert checked >= 0.8 * total, counts
    assert counts["sweep_conclusive"] >= 0.9 * total, counts


gains_any = st.lists(st.integers(-60, 60).map(lambda k: Fraction(k, 2)), min_size=1, max_size=5)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(gains_any, tenths)
def test_exact_hurwitz_and_sweep_on_arbitrary_gains(K0, alpha):
    """Arbitrary (often unstable, sometimes marginal) gains: exact Hurwitz vs.
    float roots where the float answer is clear, and sweep vs. exact verdict
    where the sweep is conclusive."""
    proof = spr_proof(K0, alpha)
    roots = np.roots([1.0, *map(float, K0)])
    ratio = max(r.real / abs(r) if abs(r) > 0 else 0.0 for r in roots)
    if ratio < -1e-6:
        assert proof.hurwitz is True
    elif ratio > 1e-6:
        assert proof.hurwitz is False
    if not proof.hurwitz:
        assert proof.spr is False and proof.reasons[0].startswith("(i)")
    # exact cross-check by the Hurwitz determinants (independent of the Routh
    # array): D is Hurwitz iff all leading principal minors of its Hurwitz
    # matrix are > 0; this is exact also on the boundary.
    assert proof.hurwitz is _hurwitz_by_minors(K0)
    sweep = spr_frequency_sweep(K0, alpha)
    if sweep.verdict is not None:
        assert sweep.verdict is proof.spr, (K0, alpha, sweep.reasons, proof.reasons)


@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(stable_designs())
def test_sweep_and_kyp_never_contradict_the_proof_near_the_boundary(design):
    """Locate an SPR boundary in α exactly (bisection on the exact verdict) and
    probe α*(1 ± 10^-k): the sweep may become inconclusive but must never
    contradict the exact verdict; a KYP certificate must never be returned
    for a non-SPR design, and must be found for SPR designs at 10^-2 and
    10^-4 relative distance."""
    n, K0, gain, _alpha, _poles = design
    lo, hi = Fraction(1, 2), Fraction(200)
    v_lo = spr_proof(K0, lo).spr
    assume(spr_proof(K0, hi).spr is not v_lo)
    for _ in range(40):
        mid = (lo + hi) / 2
        if spr_proof(K0, mid).spr is v_lo:
            lo = mid
        else:
            hi = mid
    for k in (2, 4, 6, 8):
        for sign in (1, -1):
            alpha = lo * (1 + sign * Fraction(1, 10**k))
            exact = spr_proof(K0, alpha).spr
            sweep = spr_frequency_sweep(K0, alpha)
            if sweep.verdict is not None:
                assert sweep.verdict is exact, (K0, alpha, sweep.reasons)
            if k <= 6:
                cert = kyp_certificate_for(K0, alpha)
                if not exact:
                    assert cert is None, (K0, alpha)
                elif k <= 4:
                    assert cert is not None, (K0, alpha)
