"""The sampled-data check (spec §7 with the §14 hold; docs/guarantees.md "Sampled data").

The period map Φ is rebuilt here independently from its written model: the plant and the input
chain with v held are a zero-order-hold discretisation (``scipy.signal.cont2discrete``), the
controller's observer is stepped with an explicit RK4 loop, the operating point and the Jacobian of
the third-order stand-in come from its formula in spec §10 (SciPy's ``brentq`` for u*), and P0 from
a Kronecker-product Lyapunov solve.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest
from reference_linear import companion, lyapunov
from scipy.optimize import brentq
from scipy.signal import cont2discrete

from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "design"


def third_order_point():
    """x* = (1, 0, 0), u* with f(x*, u*) = 0 and J = ∂(f + g v)/∂(x, u) at v* = 0, from spec §10."""
    f = lambda x1, x2, x3, u: -x1 - 2 * x2 - 3 * x3 + 0.5 * math.sin(x1 * x2) + (1 + 0.2 * math.cos(x1)) * u  # noqa: E731
    u_star = brentq(lambda u: f(1, 0, 0, u), -10, 10, xtol=1e-15)
    J = np.array([-1 - 0.2 * math.sin(1) * u_star + 0.5 * 0,   # ∂f/∂x1 (x2 = 0: the sin term's derivative is 0)
                  -2 + 0.5 * 1.0,                              # ∂f/∂x2 = −2 + 0.5 x1 cos(x1 x2)
                  -3.0,
                  1 + 0.2 * math.cos(1)])                       # ∂f/∂u
    g_star = 1 + 0.5 / (1 + 1 + u_star ** 2)
    return u_star, J, g_star


def reference_period_map(K, K0, lam, Ts, q, J, g, form, controller=None):
    """Φ for n = 3, m = 1 written from the model: s = (δx, δx̂, δu).  ``controller = (Jc, gc)``: the
    controller's ∂(f̂ + ĝv) and ĝ (default the plant's J, g: θ at θ*; (0, θ_g0) for θ frozen at θ(0))."""
    Jc, gc = (J, g) if controller is None else controller
    n, N = 3, 7
    K, K0 = np.asarray(K, float), np.asarray(K0, float)
    A1 = companion(K)
    comp = lyapunov(A1, np.eye(n)) @ K0
    Jx, Ju = J[:3], J[3]

    def law(s):
        x, xh = s[:3], s[3:6]
        w = -(K + comp) @ xh + (xh[0] - x[0]) / lam
        v = (w - Jc[:3] @ x - Jc[3] * s[6]) / gc
        return w, v

    # plant + chain with v held: (x, u)' = A (x, u) + Bv v, ZOH over Ts
    A = np.zeros((4, 4))
    A[:3, :3] = np.eye(3, k=1)
    A[2, :3] += Jx
    A[2, 3] = Ju
    Bv = np.array([[0], [0], [g], [1.0]])
    Ad, Bd, *_ = cont2discrete((A, Bv, np.eye(4), np.zeros((4, 1))), Ts, method="zoh")
    h = Ts / q
    Phi = np.zeros((N, N))
    for j in range(N):
        s = np.zeros(N)
        s[j] = 1.0
        w, v = law(s)
        plant = Ad @ np.r_[s[:3], s[6]] + Bd[:, 0] * v
        xh, u = s[3:6].copy(), s[6]

        def rhs(xh, u, s=s, w=w):
            if form == "error":
                return A1 @ xh - K0 * (xh[0] - s[0])
            drive = w + Jc[:3] @ (xh - s[3:6]) + Jc[3] * (u - s[6])
            return np.eye(3, k=1) @ xh + np.array([0, 0, drive]) - K0 * (xh[0] - s[0])

        for _ in range(q):  # RK4 of (x̂, u), u' = v
            k1 = rhs(xh, u)
            k2 = rhs(xh + h / 2 * k1, u + h / 2 * v)
            k3 = rhs(xh + h / 2 * k2, u + h / 2 * v)
            k4 = rhs(xh + h * k3, u + h * v)
            xh = xh + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            u = u + h * v
        assert u == pytest.approx(plant[3], abs=1e-12)
        Phi[:3, j], Phi[3:6, j], Phi[6, j] = plant[:3], xh, u
    return Phi


@pytest.mark.parametrize("form", ["model", "error"])
@pytest.mark.parametrize("multiple", [1, 4, 20])
def test_period_map_against_an_independent_construction(form, multiple):
    from fuzzyhinf.sampled_check import operating_point, sampled_loop_matrix

    d = load_design(DESIGNS / "third_order.json").with_changes({"controller": {"observer_form": form}})
    u_star, J, g_star = third_order_point()
    point = operating_point(d)
    assert point.ubar[0] == pytest.approx(u_star, rel=1e-12) and point.g == pytest.approx(g_star, rel=1e-12)
    assert np.allclose(point.jacobian, J, rtol=1e-12, atol=1e-14)
    Ts = multiple * d.dt
    ref = reference_period_map((600, 400, 100), (150, 5700, 52100), 4e-5, Ts, multiple, J, g_star, form)
    got = sampled_loop_matrix(d, Ts)
    assert np.allclose(got, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


@pytest.mark.parametrize("form", ["model", "error"])
def test_period_map_with_theta_frozen_at_theta0(form):
    """θ(0) = (0, 1): f̂ = 0 and ĝ = θ_g0 = 1 constant, so v_k = w_k/θ_g0 and no cancellation."""
    from fuzzyhinf.sampled_check import sampled_loop_matrix

    d = load_design(DESIGNS / "third_order.json").with_changes({"controller": {"observer_form": form}})
    u_star, J, g_star = third_order_point()
    ref = reference_period_map((600, 400, 100), (150, 5700, 52100), 4e-5, 0.004, 4, J, g_star, form,
                               controller=(np.zeros(4), 1.0))
    got = sampled_loop_matrix(d, 0.004, frozen_theta="initial")
    assert np.allclose(got, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


def test_trolley_30ms_depends_on_where_theta_is_frozen(capsys):
    """At θ* the check cancels the trolley's damping (f/m = 200) and is unstable at 30 ms; at θ(0) (f̂ = 0) not."""
    path = str(DESIGNS / "trolley.json")
    assert main(["check-spr", path, "--no-kyp", "--sample-time", "0.03"]) == 1
    assert main(["check-spr", path, "--no-kyp", "--sample-time", "0.03", "--frozen-theta", "initial"]) == 0
    capsys.readouterr()


def test_theta0_per_rule_is_refused(tmp_path, capsys):
    from fuzzyhinf.design import save_design

    d = load_design(DESIGNS / "trolley.json").with_changes({"adaptation": {"theta_f0": [0.5] * 27}})
    path = save_design(d, tmp_path / "per_rule.json")
    assert main(["check-spr", str(path), "--no-kyp", "--sample-time", "0.001", "--frozen-theta", "initial"]) == 2
    assert "--frozen-theta" in capsys.readouterr().err


def test_continuous_limit_is_section7_plus_the_chain():
    """T_s → 0: ln(eig Φ)/T_s → §7's loop eigenvalues and the input chain's zero dynamics."""
    from fuzzyhinf.checks import check_design
    from fuzzyhinf.sampled_check import check_sampled_loop

    d = load_design(DESIGNS / "third_order.json")
    u_star, J, g_star = third_order_point()
    s = check_sampled_loop(d, 1e-7, substeps=1)
    rates = np.sort_complex(np.log(s.eigenvalues.astype(complex)) / 1e-7)
    zero_dynamics = -J[3] / g_star  # u' = (w − J·(x, u))/g*: the u block's own rate
    loop = check_design(d, kyp=False).error_loop_eigenvalues["model"]
    want = np.sort_complex(np.r_[loop, zero_dynamics])
    assert np.allclose(rates, want, rtol=1e-3)


def test_verdicts_third_order():
    from fuzzyhinf.sampled_check import check_sampled_loop

    d = load_design(DESIGNS / "third_order.json")
    for Ts, stable in ((0.001, True), (0.003, True), (0.004, True), (0.005, False), (0.02, False)):
        s = check_sampled_loop(d, Ts)
        assert s.stable is stable and (s.spectral_radius < 1) is stable, Ts
        assert s.spectral_radius == pytest.approx(max(abs(np.linalg.eigvals(s.matrix))))


def test_check_spr_sample_time_exit_codes(capsys):
    path = str(DESIGNS / "third_order.json")
    assert main(["check-spr", path, "--no-kyp", "--sample-time", "0.02"]) == 1
    out = capsys.readouterr().out
    assert "Sampled-data loop at T_s = 0.02 s" in out and "UNSTABLE" in out and "spectral radius" in out
    assert "the sampled-data loop at T_s = 0.02 s is unstable" in out
    assert main(["check-spr", path, "--no-kyp", "--sample-time", "0.001"]) == 0
    assert "sampled loop stable at T_s = 0.001 s" in capsys.readouterr().out
    assert main(["check-spr", path, "--no-kyp", "--sample-time", "0.02", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["sampled_data"]["spectral_radius"] > 1 and data["passed"] is False
    assert main(["check-spr", path, "--sample-time", "0.0015"]) == 2
    err = capsys.readouterr().err
    assert "--sample-time" in err and "substeps" not in err  # no option the command does not have


def test_pendulum_m0_point():
    """m = 0: u* = v* = a sin(y*)/(c0 + c1 cos y*), J = ∂(f + g u*)/∂x (spec §10.4)."""
    from fuzzyhinf.sampled_check import check_sampled_loop, operating_point

    d = load_design(DESIGNS / "pendulum.json")
    p = operating_point(d)
    y = 0.5
    u = 9.81 * math.sin(y) / (2 + 0.5 * math.cos(y))
    assert p.v == pytest.approx(u, rel=1e-12) and p.ubar.size == 0
    assert np.allclose(p.jacobian, [-9.81 * math.cos(y) - 0.5 * math.sin(y) * u, -0.5], rtol=1e-12)
    assert check_sampled_loop(d, d.dt).matrix.shape == (4, 4)
