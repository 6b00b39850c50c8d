"""Reference verdicts of spec §7, computed by the code and checked against independent derivations."""
import json
import subprocess
import sys

import control
import numpy as np
import pytest
import sympy
from conftest import DESIGNS

from fuzzyhinf.checks import check_design, hurwitz_exact
from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design

w = sympy.Symbol("w", real=True)


def re_numerator_by_hand(L, D):
    """Independent: numerator of Re[L(jw)/D(jw)] = Re[L(jw) D(-jw)] as a polynomial in w^2."""
    s = sympy.Symbol("s")
    Lj = sympy.Poly(L, s).as_expr().subs(s, sympy.I * w)
    Dm = sympy.Poly(D, s).as_expr().subs(s, -sympy.I * w)
    re = sympy.expand(sympy.re(sympy.expand(Lj * Dm)))
    W = sympy.Symbol("W")
    return sympy.Poly(re.subs(w, sympy.sqrt(W)), W)


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json")


@pytest.fixture(scope="module")
def third():
    return load_design(DESIGNS / "third_order.json")


def test_trolley_paper_convention_is_spr(trolley):
    c = check_design(trolley)
    assert c.convention == "paper"
    assert c.K0_realizable == (61, 1062)
    assert c.A1_hurwitz and c.A2_hurwitz and c.paper_A2_hurwitz
    assert c.spr and c.passed
    s = sympy.Symbol("s")
    ref = re_numerator_by_hand(s + 20, s**2 + 61 * s + 1062)
    assert ref.as_expr() == 41 * sympy.Symbol("W") + 21240  # by hand: 20*1062 + (61 - 20) w^2
    assert [sympy.Rational(x) for x in c.proof.re_numerator] == [21240, 41]
    assert c.proof.high_frequency_limit == 41
    assert c.proof.witnesses == ()
    assert c.sweep_agrees is True
    P = c.kyp.P
    A2 = c.A2.A
    Bc = np.array([[1.0], [20.0]])
    assert np.all(np.linalg.eigvalsh(P) > 0)
    assert np.all(np.linalg.eigvalsh(A2.T @ P + P @ A2) < 0)
    np.testing.assert_allclose(P @ Bc, [[1.0], [0.0]], atol=1e-6)


def test_trolley_realizable_reading_is_not_spr(trolley):
    c = check_design(trolley, convention="realizable")
    assert c.K0_realizable == (1, 2)
    assert c.A1_hurwitz and c.A2_hurwitz
    assert not c.spr and not c.passed
    s = sympy.Symbol("s")
    ref = re_numerator_by_hand(s + 20, s**2 + s + 2)
    assert ref.as_expr() == 40 - 19 * sympy.Symbol("W")  # spec: 40 - 19 w^2
    assert [sympy.Rational(x) for x in c.proof.re_numerator] == [40, -19]
    assert [sympy.nsimplify(x) for x in c.proof.witnesses] == [sympy.Rational(40, 19)]
    assert c.proof.witness_omegas[0] == pytest.approx(np.sqrt(40 / 19))
    assert c.kyp is None
    assert c.sweep_agrees is True


@pytest.mark.parametrize("convention", ["paper", "realizable"])
def test_third_order_is_spr_either_way(third, convention):
    c = check_design(third, convention=convention)
    assert c.spr and c.A1_hurwitz and c.A2_hurwitz
    s = sympy.Symbol("s")
    k0 = c.K0_realizable
    ref = re_numerator_by_hand((s + 7) ** 2, s**3 + k0[0] * s**2 + k0[1] * s + k0[2])
    W = sympy.Symbol("W")
    assert ref.as_expr().subs(W, 0) > 0
    assert sympy.Poly(ref, W).count_roots(0, sympy.oo) == 0
    assert [sympy.Rational(x) for x in c.proof.re_numerator] == ref.all_coeffs()[::-1]


def _linearised_loop_by_jacobian(design, form):
    """Independent reference for the error loop (spec §7): linearise the actual
    plant + observer + control law in (x, x̂) with f̂ = f, ĝ = g, y_d ≡ 0, r = 0."""
    n = design.n
    xs = sympy.symbols(f"x1:{n + 1}")
    xh = sympy.symbols(f"h1:{n + 1}")
    fsym, gsym = sympy.Symbol("f"), sympy.Symbol("g", positive=True)
    K = [sympy.Rational(k) for k in design.K]
    K0 = [sympy.Rational(k) for k in design.observer_gain]
    lam = sympy.Rational(design.lam)
    A1 = sympy.Matrix(n, n, lambda i, j: 1 if j == i + 1 else 0)
    A1[n - 1, :] = -sympy.Matrix([K])
    P0 = sympy.Matrix(n, n, lambda i, j: sympy.Symbol(f"p{min(i, j)}{max(i, j)}"))
    sol = sympy.solve(list(A1.T * P0 + P0 * A1 + sympy.eye(n)), list(P0.free_symbols), dict=True)[0]
    P0 = P0.subs(sol)
    ehat = [-h for h in xh]                   # Y_d = 0
    et1 = xh[0] - xs[0]                        # ẽ1 = x̂1 - y
    uh = -et1 / lam
    us = -(P0 * sympy.Matrix(K0)).dot(sympy.Matrix(ehat))
    Ke = sum(k * e for k, e in zip(K, ehat))
    v = (-fsym + Ke - uh - us) / gsym
    xdot = list(xs[1:]) + [fsym + gsym * v]
    if form == "error":
        last = Ke
    else:
        last = fsym + gsym * v
    hdot = [xh[i + 1] - K0[i] * et1 for i in range(n - 1)] + [last - K0[n - 1] * et1]
    F = sympy.Matrix(xdot + hdot)
    J = F.jacobian(list(xs) + list(xh))
    J = sympy.simplify(J)
    assert not J.free_symbols  # f and g cancel exactly
    return np.array(J.evalf(), dtype=float)


def test_third_order_error_loop_verdicts(third):
    c_model = check_design(third)
    c_error = check_design(third.with_changes({"controller": {"observer_form": "error"}}))
    assert c_model.error_loop_stable is True and c_model.passed
    assert c_error.error_loop_stable is False and not c_error.passed
    for form, c in (("model", c_model), ("error", c_error)):
        J = _linearised_loop_by_jacobian(third, form)
        ref = np.sort_complex(np.linalg.eigvals(J))
        got = np.sort_complex(c.error_loop_eigenvalues[form])
        np.testing.assert_allclose(np.poly(got), np.poly(ref), rtol=1e-7)
        assert bool(np.all(ref.real < 0)) == (form == "model")
    # docs/checks.md: the unstable pair is near 38.6 ± 70.6j (paper convention) ...
    ref = np.linalg.eigvals(_linearised_loop_by_jacobian(third, "error"))
    assert np.any(np.abs(ref - (38.6 + 70.6j)) < 0.1) and np.any(np.abs(ref - (38.6 - 70.6j)) < 0.1)
    # ... and near 7.0 ± 23.1j with K0 = (50, 300, 1500) read as the realisable gain
    real = check_design(third.with_changes({"controller": {"observer_form": "error"}}), "realizable")
    eigs = real.error_loop_eigenvalues["error"]
    assert not real.error_loop_stable
    assert np.any(np.abs(eigs - (7.0 + 23.1j)) < 0.1) and np.any(np.abs(eigs - (7.0 - 23.1j)) < 0.1)


def test_trolley_error_loop_matches_jacobian(trolley):
    c = check_design(trolley)
    J = _linearised_loop_by_jacobian(trolley, "error")
    np.testing.assert_allclose(np.poly(np.linalg.eigvals(J)), np.poly(c.error_loop_eigenvalues["error"]), rtol=1e-8)
    assert c.error_loop_stable


def test_python_control_objects(trolley):
    c = check_design(trolley)
    assert isinstance(c.A1, control.StateSpace) and isinstance(c.A2, control.StateSpace)
    assert isinstance(c.HL, control.TransferFunction)
    np.testing.assert_allclose(np.sort(c.A1.poles().real), np.sort(np.roots([1, 60, 1000]).real))
    # H(s)L(s) at s = 1j by hand: (1j + 20)/(-1 + 61j + 1062)
    assert complex(c.HL(1j)) == pytest.approx((1j + 20) / (1061 + 61j))
    # G(s) = C^T (sI - A2)^-1 B_c with the state-space object
    G = control.ss(c.A2.A, np.array([[1.0], [20.0]]), c.A2.C, 0)
    assert complex(G(3j)) == pytest.approx(complex(c.HL(3j)))


def test_hurwitz_exact_boundary():
    assert hurwitz_exact([3, 2])          # s^2 + 3 s + 2
    assert not hurwitz_exact([0, 4])      # roots ±2j on the axis
    assert not hurwitz_exact([-1, 2])
    assert hurwitz_exact([sympy.Rational(1, 10**9)])
    assert not hurwitz_exact([1, 1, 1])   # s^3+s^2+s+1 has roots ±j


def test_cli_json_keys_and_exit_codes(capsys):
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("spr", "A1_hurwitz", "A2_hurwitz", "error_loop_stable"):
        assert isinstance(out[key], bool)
    assert out["convention"] == "paper" and out["K0_realizable"] == [61, 1062]
    assert out["re_numerator"] == ["21240", "41"] and out["witnesses"] == []
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--json", "--convention", "realizable"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["spr"] is False and out["K0_realizable"] == [1, 2]
    assert out["re_numerator"] == ["40", "-19"] and out["witnesses"] == ["40/19"]


def test_cli_report_subprocess():
    r = subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "check-spr", str(DESIGNS / "third_order.json")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "realisable observer gain K0' = (150, 5700, 52100)" in r.stdout
    assert "exact verdict: SPR" in r.stdout and "Verdict: PASS" in r.stdout


def test_competitor_error_loop_has_neither_uh_nor_us():
    """Spec §11: OIAFTSFC has no u_h and no u_s, so its linearised loop is block triangular."""
    from fuzzyhinf.comparison import competitor_of
    d = load_design("design/trolley.json")
    # a λ so small that the proposed controller's error-form loop is unstable
    d = d.with_changes({"controller": {"lambda": 1e-7, "K0": [1, 2], "observer_convention": "realizable"}})
    comp = competitor_of(d)
    check = check_design(comp, kyp=False)
    A1 = np.array([[0, 1], [-1000, -60]], float)
    A2 = np.array([[-1, 1], [-2, 0]], float)
    expected = np.sort_complex(np.concatenate([np.linalg.eigvals(A1), np.linalg.eigvals(A2)]))
    got = np.sort_complex(check.error_loop_eigenvalues[comp.observer_form])
    assert np.allclose(got, expected, rtol=1e-9, atol=1e-9)
    assert check.error_loop_stable
