"""Tests of fuzzyhinf.spr: exact SPR proof, frequency sweep, KYP certificate.

The reference values are re-derived inside the tests by an independent few-line
sympy computation (``Re[L(jω) D(-jω)]`` expanded symbolically with a real ω)
or by hand, never by calling the function under test twice.
"""
from __future__ import annotations

import dataclasses
import decimal
import json
import math
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from fuzzyhinf.spr import (
    KYPCertificate,
    SPRProof,
    as_rational,
    filter_polynomial_coefficients,
    filtered_realisation,
    filtered_transfer_function,
    hurwitz_and_re_numerator,
    kyp_certificate,
    kyp_certificate_for,
    spr_frequency_sweep,
    spr_proof,
)

OMEGA = sp.Symbol("omega", real=True)
S = sp.Symbol("s")
W = sp.Symbol("w")


# ---------------------------------------------------------------------------
# independent derivations (no call into fuzzyhinf.spr)
# ---------------------------------------------------------------------------

def _exact(x):
    if isinstance(x, Fraction):
        return sp.Rational(x.numerator, x.denominator)
    return sp.Rational(x)


def independent_re_numerator(K0, alpha):
    """(p ascending in w, limit ω² Re G, |D(jω)|²) from a direct symbolic expansion."""
    n = len(K0)
    D = S**n + sum(_exact(k) * S ** (n - 1 - i) for i, k in enumerate(K0))
    L = (S + _exact(alpha)) ** (n - 1)
    prod = sp.expand(L.subs(S, sp.I * OMEGA) * D.subs(S, -sp.I * OMEGA))
    re = sp.expand(sp.re(prod))
    poly = sp.Poly(re, OMEGA)
    coeffs = {}
    for (k,), c in poly.terms():
        assert k % 2 == 0, "Re[L(jω)D(-jω)] must be even in ω"
        coeffs[k // 2] = c
    asc = tuple(sp.Rational(coeffs.get(i, 0)) for i in range(n))
    d2 = sp.expand(D.subs(S, sp.I * OMEGA) * D.subs(S, -sp.I * OMEGA))
    limit = sp.limit(OMEGA**2 * re / d2, OMEGA, sp.oo)
    return asc, sp.Rational(limit), d2


def observer_matrices(K0, alpha):
    """A2 = A0 - K0 Cᵀ, B_c, C in float, written out directly."""
    n = len(K0)
    A2 = np.eye(n, k=1)
    A2[:, 0] -= np.array([float(_exact(k)) for k in K0])
    a = float(_exact(alpha))
    Bc = np.array([math.comb(n - 1, i) * a**i for i in range(n)])
    C = np.zeros(n)
    C[0] = 1.0
    return A2, Bc, C


SPR_REFERENCES = [
    ((61, 1062), 20),
    ((150, 5700, 52100), 7),
    ((50, 300, 1500), 7),
]


# ---------------------------------------------------------------------------
# as_rational
# ---------------------------------------------------------------------------

@pytest.mark.parametrize(
    "value, expected",
    [
        (1062, sp.Integer(1062)),
        ("1062", sp.Integer(1062)),
        ("0.01", sp.Rational(1, 100)),
        (" 1/3 ", sp.Rational(1, 3)),
        ("-2.5e3", sp.Integer(-2500)),
        (Fraction(7, 3), sp.Rational(7, 3)),
        (sp.Rational(5, 9), sp.Rational(5, 9)),
        (np.int64(12), sp.Integer(12)),
        (decimal.Decimal("0.125"), sp.Rational(1, 8)),
        (0.1, sp.Rational(1, 10)),  # shortest repr, not the binary value
        (np.float64(2.5), sp.Rational(5, 2)),
    ],
)
def test_as_rational_accepts_exact_values(value, expected):
    r = as_rational(value)
    assert type(r) is Fraction  # the package's exact number: loading a design needs no sympy
    assert sp.Rational(r.numerator, r.denominator) == expected


@pytest.mark.parametrize(
    "value",
    [float("nan"), float("inf"), -float("inf"), "abc", "", "1/0", "nan", True, False,
     np.bool_(True), None, 1 + 2j, sp.sqrt(2), sp.oo, [1], decimal.Decimal("NaN")],
)
def test_as_rational_rejects(value):
    with pytest.raises(ValueError) as info:
        as_rational(value, "K0[1]")
    msg = str(info.value)
    assert "K0[1]" in msg
    assert repr(value) in msg
    assert "expected" in msg


def test_spr_proof_rejects_bad_inputs():
    with pytest.raises(ValueError, match=r"observer_gain\[1\]"):
        spr_proof([61, float("nan")], 20)
    with pytest.raises(ValueError, match=r"observer_gain\[0\]"):
        spr_proof(["abc", 2], 20)
    with pytest.raises(ValueError, match=r"observer_gain\[0\]"):
        spr_proof([True, 2], 20)
    with pytest.raises(ValueError, match="alpha"):
        spr_proof([61, 1062], 0)
    with pytest.raises(ValueError, match="alpha"):
        spr_proof([61, 1062], "-1")
    with pytest.raises(ValueError, match="alpha"):
        spr_proof([61, 1062], float("nan"))
    with pytest.raises(ValueError, match="observer_gain"):
        spr_proof([], 20)
    with pytest.raises(ValueError, match="observer_gain"):
        spr_proof("61,1062", 20)
    with pytest.raises(ValueError, match="observer_gain"):
        spr_proof(61, 20)


# ---------------------------------------------------------------------------
# filter polynomial
# ---------------------------------------------------------------------------

def test_filter_polynomial_coefficients_values():
    assert filter_polynomial_coefficients(20, 2) == (1, 20)
    assert filter_polynomial_coefficients(7, 3) == (1, 14, 49)
    assert filter_polynomial_coefficients("0.5", 1) == (1,)
    assert all(type(c) is Fraction for c in filter_polynomial_coefficients("1/3", 4))


@pytest.mark.parametrize("n", range(1, 7))
def test_filter_polynomial_matches_expansion(n):
    a = sp.Rational(7, 3)
    expected = tuple(sp.Poly(sp.expand((S + a) ** (n - 1)), S).all_coeffs())
    assert filter_polynomial_coefficients("7/3", n) == expected


@pytest.mark.parametrize("n", [0, -1, 2.0, True])
def test_filter_polynomial_rejects_bad_order(n):
    with pytest.raises(ValueError):
        filter_polynomial_coefficients(1, n)


# ---------------------------------------------------------------------------
# exact proof: reference values
# ---------------------------------------------------------------------------

def test_reference_n2_spr():
    proof = spr_proof((61, 1062), 20)
    assert isinstance(proof, SPRProof)
    # By hand: L(jω) = 20 + jω, D(-jω) = (1062 - ω²) - 61jω,
    # Re[L D(-jω)] = 20(1062 - ω²) + 61ω² = 21240 + 41ω².
    assert proof.numerator == (1, 20)
    assert proof.denominator == (1, 61, 1062)
    assert proof.re_numerator == (21240, 41)
    assert proof.re_numerator_expr == "41*w + 21240"
    assert proof.value_at_zero == 21240
    assert proof.high_frequency_limit == 41
    assert proof.hurwitz and proof.re_positive and proof.high_frequency_positive
    assert proof.spr is True
    assert proof.witnesses == () and proof.witness_omegas == ()
    assert proof.reasons == ()
    # the same from an independent symbolic expansion
    p, limit, _ = independent_re_numerator((61, 1062), 20)
    assert p == (21240, 41) and limit == 41


def test_reference_n2_not_spr_witness():
    proof = spr_proof((1, 2), 20)
    # By hand: Re[(20 + jω)((2 - ω²) - jω)] = 40 - 20ω² + ω² = 40 - 19ω².
    assert proof.re_numerator == (40, -19)
    assert proof.re_numerator_expr == "40 - 19*w"
    assert proof.hurwitz is True  # s² + s + 2
    assert proof.spr is False
    assert proof.re_positive is False and proof.high_frequency_positive is False
    assert proof.witnesses == (sp.Rational(40, 19),)
    assert proof.witness_omegas == pytest.approx((math.sqrt(40 / 19),), rel=1e-15)
    assert proof.high_frequency_limit == -19
    assert len(proof.reasons) == 2
    assert proof.reasons[0].startswith("(ii)") and "40/19" in proof.reasons[0]
    assert proof.reasons[1].startswith("(iii)") and "-19" in proof.reasons[1]

    p, limit, _ = independent_re_numerator((1, 2), 20)
    assert p == (40, -19) and limit == -19
    # Re G vanishes exactly at ω = sqrt(40/19) and is negative beyond.
    G = (S + 20) / (S**2 + S + 2)
    at = sp.re(sp.expand_complex(G.subs(S, sp.I * sp.sqrt(sp.Rational(40, 19)))))
    assert sp.simplify(at) == 0
    beyond = sp.re(sp.expand_complex(G.subs(S, 2 * sp.I)))
    assert beyond < 0


@pytest.mark.parametrize("K0, alpha", SPR_REFERENCES)
def test_references_spr_match_independent_derivation(K0, alpha):
    proof = spr_proof(K0, alpha)
    p, limit, _ = independent_re_numerator(K0, alpha)
    assert proof.re_numerator == p
    assert proof.high_frequency_limit == limit
    assert proof.value_at_zero == p[0] == sp.Integer(alpha) ** (len(K0) - 1) * K0[-1]
    assert proof.spr is True and proof.reasons == ()
    # independent confirmation: D Hurwitz (numerically, well away from the axis),
    # p has no root in [0, ∞) (Sturm count) and positive ends.
    assert np.all(np.roots([1.0, *map(float, K0)]).real < -1.0)
    assert sp.Poly(sum(c * W**i for i, c in enumerate(p)), W).count_roots(0, None) == 0
    assert p[0] > 0 and limit > 0


@pytest.mark.parametrize("K0, alpha", [*SPR_REFERENCES, ((1, 2), 20), ((-1, 2), 3), (("1/10", "29/4", "1/100"), "1/7")])
def test_hurwitz_and_re_numerator_is_the_proofs_without_the_roots(K0, alpha):
    hurwitz, p = hurwitz_and_re_numerator(K0, alpha)
    assert p == independent_re_numerator(K0, alpha)[0]
    assert hurwitz is bool(np.all(np.roots([1.0, *(float(_exact(k)) for k in K0)]).real < 0))
    proof = spr_proof(K0, alpha)
    assert (hurwitz, p) == (proof.hurwitz, proof.re_numerator)


def test_reference_n3_values():
    # 136 w² + 20350 w + 2552900 and 36 w² + 250 w + 73500, worked out independently.
    assert spr_proof((150, 5700, 52100), 7).re_numerator == (2552900, 20350, 136)
    assert spr_proof((50, 300, 1500), 7).re_numerator == (73500, 250, 36)


@pytest.mark.parametrize(
    "K0, alpha",
    [((Fraction(61), "1062"), "20"), (("61", sp.Integer(1062)), Fraction(40, 2)), ((61.0, 1062.0), 20.0)],
)
def test_exact_input_types_give_the_same_proof(K0, alpha):
    proof = spr_proof(K0, alpha)
    assert proof.re_numerator == (21240, 41)
    assert proof.observer_gain == (61, 1062) and proof.alpha == 20


def test_rational_gains_stay_exact():
    proof = spr_proof(("1/3", "0.01"), "1/7")
    p, limit, _ = independent_re_numerator((Fraction(1, 3), Fraction(1, 100)), Fraction(1, 7))
    assert proof.re_numerator == p and proof.high_frequency_limit == limit
    assert proof.high_frequency_limit == sp.Rational(1, 3) - sp.Rational(1, 7)
    assert all(isinstance(c, sp.Rational) for c in proof.re_numerator)


# ---------------------------------------------------------------------------
# exact proof: failures and boundaries
# ---------------------------------------------------------------------------

def test_non_hurwitz_denominator():
    proof = spr_proof((-1, 2), 20)
    assert proof.hurwitz is False and proof.spr is False
    assert proof.reasons[0].startswith("(i)") and "not Hurwitz" in proof.reasons[0]
    assert "right half-plane" in proof.reasons[0]
    assert np.any(np.roots([1, -1, 2]).real > 0)


@pytest.mark.parametrize(
    "K0",
    [(0, 4),          # s² + 4: poles ±2j
     (3, 0),          # s(s + 3): pole at 0
     (1, 1, 1),       # (s + 1)(s² + 1): poles ±j
     (0,)],           # s
)
def test_marginal_denominator_is_not_hurwitz(K0):
    proof = spr_proof(K0, 20)
    assert proof.hurwitz is False
    assert proof.spr is False
    assert "imaginary axis" in proof.reasons[0]


def test_marginal_imaginary_axis_pole_is_a_witness():
    # D(±2j) = 0 makes p(4) = Re[L(2j) D(-2j)] = 0.
    proof = spr_proof((0, 4), 20)
    assert sp.Integer(4) in proof.witnesses


@pytest.mark.parametrize("k", [5, "1/3", "0.01", 0, -2, "-1/1000"])
def test_first_order(k):
    kk = as_rational(k)
    proof = spr_proof([k], 3)
    # G = 1/(s + k): Re G(jω) = k/(ω² + k²), ω² Re G → k.
    assert proof.numerator == (1,)
    assert proof.denominator == (1, kk)
    assert proof.re_numerator == (kk,)
    assert proof.high_frequency_limit == kk
    assert proof.spr is bool(kk > 0)
    assert proof.hurwitz is bool(kk > 0)
    p, limit, _ = independent_re_numerator([kk], 3)
    assert p == (kk,) and limit == kk
    if kk == 0:
        assert proof.witnesses == (0,)  # p ≡ 0
    if kk < 0:
        assert any(r.startswith("(ii) p(0)") for r in proof.reasons)


def test_zero_at_origin_is_a_witness():
    # K0[n-1] = 0: p(0) = 0, so 0 must be listed.
    proof = spr_proof((5, 0), 1)
    assert proof.value_at_zero == 0
    assert proof.witnesses[0] == 0
    assert proof.witness_omegas[0] == 0.0


def test_irrational_witnesses_are_exact_roots():
    # poles -1, -10, -100, -1000 and alpha = 1/2: not SPR, p is a cubic.
    K0 = tuple(sp.Poly(sp.expand((S + 1) * (S + 10) * (S + 100) * (S + 1000)), S).all_coeffs()[1:])
    proof = spr_proof(K0, "1/2")
    p, _, _ = independent_re_numerator(K0, Fraction(1, 2))
    assert proof.re_numerator == p
    pw = sp.Poly(sum(c * W**i for i, c in enumerate(p)), W)
    assert proof.spr is False
    assert len(proof.witnesses) == pw.count_roots(0, None) > 0
    scale = sum(abs(float(c)) for c in p)
    for r, om in zip(proof.witnesses, proof.witness_omegas):
        x = float(r)
        assert x >= 0 and om == pytest.approx(math.sqrt(x), rel=1e-12)
        # p changes sign (or vanishes) at the root
        assert abs(float(pw.eval(sp.Float(x, 30)))) <= 1e-9 * scale * max(1.0, x) ** 3
        assert sp.Poly(pw).count_roots(sp.Rational(x) * (1 - sp.Rational(1, 10**9)),
                                      sp.Rational(x) * (1 + sp.Rational(1, 10**9)) + sp.Rational(1, 10**30)) >= 1
    assert list(proof.witnesses) == sorted(proof.witnesses, key=float)


@pytest.mark.parametrize("n", [4, 5, 6])
def test_higher_orders_match_independent_derivation(n):
    alpha = sp.Rational(20)
    poles = [sp.Rational(18 + 2 * i) for i in range(n - 1)] + [sp.Rational(60)]
    K0 = tuple(sp.Poly(sp.expand(sp.prod([S + p for p in poles])), S).all_coeffs()[1:])
    proof = spr_proof(K0, alpha)
    p, limit, _ = independent_re_numerator(K0, alpha)
    assert proof.re_numerator == p and proof.high_frequency_limit == limit
    pw = sp.Poly(sum(c * W**i for i, c in enumerate(p)), W)
    expected = bool(pw.count_roots(0, None) == 0 and p[0] > 0 and limit > 0)
    assert proof.spr is expected
    assert proof.hurwitz is True


def test_proof_is_frozen_and_json_ready():
    proof = spr_proof((1, 2), 20)
    with pytest.raises(dataclasses.FrozenInstanceError):
        proof.spr = True  # type: ignore[misc]
    d = proof.to_dict()
    text = json.dumps(d)
    back = json.loads(text)
    assert back["spr"] is False
    assert back["witnesses"] == ["40/19"]
    assert back["witness_omegas"] == pytest.approx([math.sqrt(40 / 19)])
    assert back["re_numerator"] == ["40", "-19"]
    assert back["re_numerator_expr"] == "40 - 19*w"
    assert back["high_frequency_limit"] == "-19"
    assert back["denominator"] == ["1", "1", "2"]
    assert len(back["reasons"]) == 2
    assert json.loads(json.dumps(spr_proof((61, 1062), 20).to_dict()))["reasons"] == []


# ---------------------------------------------------------------------------
# transfer function and realisation
# ---------------------------------------------------------------------------

def test_filtered_transfer_function_and_realisation_agree():
    K0, alpha = (150, 5700, 52100), 7
    G = filtered_transfer_function(K0, alpha)
    num = np.ravel(G.num[0][0])
    den = np.ravel(G.den[0][0])
    assert np.allclose(num, [1, 14, 49]) and np.allclose(den, [1, 150, 5700, 52100])
    A2, Bc, C = filtered_realisation(K0, alpha)
    A2_ref, Bc_ref, C_ref = observer_matrices(K0, alpha)
    assert np.array_equal(A2, A2_ref) and np.array_equal(Bc.ravel(), Bc_ref) and np.array_equal(C.ravel(), C_ref)
    for w in [0.0, 0.3, 7.0, 55.0, 1e3]:
        s = 1j * w
        g_ss = (C.T @ np.linalg.solve(s * np.eye(3) - A2, Bc)).item()
        assert g_ss == pytest.approx(complex(G(s)), rel=1e-10)
    A2e, Bce, Ce = filtered_realisation(K0, alpha, exact=True)
    assert sp.simplify((Ce.T * (S * sp.eye(3) - A2e).inv() * Bce)[0] - (S + 7) ** 2 / (S**3 + 150 * S**2 + 5700 * S + 52100)) == 0


# ---------------------------------------------------------------------------
# numerical sweep
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("K0, alpha", SPR_REFERENCES)
def test_sweep_agrees_on_spr_references(K0, alpha):
    sweep = spr_frequency_sweep(K0, alpha)
    assert sweep.verdict is True
    assert sweep.omega[0] == 0.0 and np.all(np.diff(sweep.omega) > 0)
    assert sweep.omega.shape == sweep.re_g.shape and sweep.omega.size >= 20001
    assert np.all(sweep.re_g > 0)
    assert sweep.min_re_g > 0
    _, limit, _ = independent_re_numerator(K0, alpha)
    assert sweep.high_frequency_product == pytest.approx(float(limit), rel=1e-6)
    # Re G(0) = G(0) = alpha^(n-1)/K0[n-1]
    assert sweep.re_g[0] == pytest.approx(alpha ** (len(K0) - 1) / K0[-1], rel=1e-12)
    # values against python-control's evaluation of the transfer function
    G = filtered_transfer_function(K0, alpha)
    idx = np.linspace(0, sweep.omega.size - 1, 25).astype(int)
    for i in idx:
        w = sweep.omega[i]
        if w < 1e4:
            assert sweep.re_g[i] == pytest.approx(complex(G(1j * w)).real, rel=1e-8)


def test_sweep_agrees_on_non_spr_reference():
    sweep = spr_frequency_sweep((1, 2), 20)
    assert sweep.verdict is False
    assert sweep.min_re_g < 0
    assert sweep.high_frequency_product == pytest.approx(-19, rel=1e-6)
    # Re G > 0 below ω = sqrt(40/19) and < 0 above (by hand: p = 40 - 19ω²).
    w0 = math.sqrt(40 / 19)
    below = sweep.omega < w0 * (1 - 1e-6)
    above = sweep.omega > w0 * (1 + 1e-6)
    assert np.all(sweep.re_g[below] > 0) and np.all(sweep.re_g[above] < 0)


def test_sweep_non_hurwitz_and_user_grid():
    assert spr_frequency_sweep((-1, 2), 20).verdict is False
    sweep = spr_frequency_sweep((61, 1062), 20, omega=[0, 1, 10, 100, 1e3, 1e4, 1e5, 1e6])
    assert sweep.omega.tolist() == [0, 1, 10, 100, 1e3, 1e4, 1e5, 1e6]
    assert sweep.verdict is True
    # hand values: Re G = (21240 + 41ω²)/((1062 - ω²)² + 3721ω²)
    for w, r in zip(sweep.omega, sweep.re_g):
        assert r == pytest.approx((21240 + 41 * w**2) / ((1062 - w**2) ** 2 + 3721 * w**2), rel=1e-12)
    with pytest.raises(ValueError):
        spr_frequency_sweep((61, 1062), 20, omega=[-1.0, 2.0])


def test_sweep_boundary_is_inconclusive():
    # K0[0] = alpha: the limit ω² Re G is exactly 0 (not SPR); float cannot settle it.
    assert spr_proof((20, 1062), 20).spr is False
    assert spr_frequency_sweep((20, 1062), 20).verdict is None


# ---------------------------------------------------------------------------
# KYP certificate
# ---------------------------------------------------------------------------

def _check_kyp(P, A2, Bc, C):
    assert P.shape == A2.shape
    assert np.allclose(P, P.T, rtol=0, atol=1e-14 * np.abs(P).max())
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(np.linalg.eigvalsh(A2.T @ P + P @ A2) < 0)
    assert np.allclose(P @ Bc, C, rtol=0, atol=1e-9)


@pytest.mark.parametrize("K0, alpha", SPR_REFERENCES)
def test_kyp_certificate_for_spr_references(K0, alpha):
    A2, Bc, C = observer_matrices(K0, alpha)
    cert = kyp_certificate_for(K0, alpha)
    assert isinstance(cert, KYPCertificate)
    _check_kyp(cert.P, A2, Bc, C)
    assert cert.min_eig_P > 0 and cert.max_eig_lyap < 0
    assert cert.min_eig_P == pytest.approx(np.linalg.eigvalsh(cert.P).min(), rel=1e-6)
    assert cert.residual == pytest.approx(np.linalg.norm(cert.P @ Bc - C), abs=1e-12)
    assert cert.status.startswith("optimal")
    assert cert.exactly_verified
    json.dumps(cert.to_dict())
    # the generic entry point with plain float arrays (column shapes) works too
    cert2 = kyp_certificate(A2, Bc.reshape(-1, 1), C.reshape(-1, 1))
    assert cert2 is not None
    _check_kyp(cert2.P, A2, Bc, C)


@pytest.mark.parametrize("K0, alpha", [((1, 2), 20), ((-1, 2), 20), ((0, 4), 20), ((20, 1062), 20)])
def test_kyp_certificate_none_when_not_spr(K0, alpha):
    assert kyp_certificate_for(K0, alpha) is None
    A2, Bc, C = observer_matrices(K0, alpha)
    assert kyp_certificate(A2, Bc, C) is None


def test_kyp_badly_scaled_high_order():
    # n = 6, poles around -1000, alpha = 1000 (gains up to ~1e18): SPR by construction
    alpha = 1000
    poles = [950, 980, 1000, 1020, 1050, 3000]
    K0 = tuple(sp.Poly(sp.expand(sp.prod([S + p for p in poles])), S).all_coeffs()[1:])
    assert spr_proof(K0, alpha).spr is True
    cert = kyp_certificate_for(K0, alpha)
    assert cert is not None and cert.exactly_verified
    assert cert.min_eig_P > 0 and cert.max_eig_lyap < 0
    A2, Bc, C = observer_matrices(K0, alpha)
    assert np.allclose(cert.P @ Bc, C, rtol=0, atol=1e-6)


def test_kyp_margin_threshold():
    cert = kyp_certificate_for((61, 1062), 20)
    assert cert is not None and 0 < cert.margin <= 1
    assert kyp_certificate_for((61, 1062), 20, margin=cert.margin * 0.5) is not None
    assert kyp_certificate_for((61, 1062), 20, margin=min(1.0, cert.margin * 1.5) + 1e-3) is None


def test_kyp_rejects_bad_shapes():
    A2, Bc, C = observer_matrices((61, 1062), 20)
    with pytest.raises(ValueError):
        kyp_certificate(A2[:, :1], Bc, C)
    with pytest.raises(ValueError):
        kyp_certificate(A2, Bc[:1], C)
    with pytest.raises(ValueError):
        kyp_certificate(A2, Bc, [1.0, float("nan")])
