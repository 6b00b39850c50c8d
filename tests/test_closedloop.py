"""The closed loop of spec §1, §4–§6, §11 against hand-written formulas."""
import itertools
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from fuzzyhinf.closedloop import SIGNALS, ClosedLoop, filter_bank_rhs
from fuzzyhinf.design import load_design, parse_design
from fuzzyhinf.linear import compensation_matrix, state_feedback_matrix
from fuzzyhinf.plants import Plant, register_plant
from fuzzyhinf.scenarios import build_scenario


@pytest.fixture(scope="module")
def trolley():
    # the hand formulas below are those of the v1 θ_g law (one shared filter bank); the v2 default
    # (φ_g = L⁻¹(ξ_g v)) has tests of its own at the end of the file
    return load_design("design/trolley.json").with_changes({"adaptation": {"g_regressor": "spec"}})


def naive_xi(inputs, z):
    lists = [np.linspace(fi.lo, fi.hi, fi.sets) for fi in inputs]
    mu = np.array([np.prod([math.exp(-((z[j] - c[j]) / inputs[j].width) ** 2) for j in range(len(z))])
                   for c in itertools.product(*lists)])
    return mu / mu.sum()


def filter_matrices(alpha, n):
    """(A, B, C) of one regressor component's filter, read off filter_bank_rhs by differentiation,
    with α a symbol given its value only at evaluation (the run-time entry of q)."""
    order = n - 1
    z, xi, a = ca.SX.sym("z", order), ca.SX.sym("xi"), ca.SX.sym("a")
    out, dz = filter_bank_rhs(z, xi, a, order)
    f = ca.Function("f", [z, xi, a], [ca.jacobian(dz, z), ca.jacobian(dz, xi), ca.jacobian(out, z)])
    return tuple(np.array(m) for m in f(np.zeros(order), 0.0, alpha))


@pytest.mark.parametrize("alpha", [7.0, 20.0, 0.35])
def test_filter_step_response_is_analytic(alpha):
    # 1/(s+α)²: step response (1 − e^{−αt}(1 + αt))/α²; 1/(s+α): (1 − e^{−αt})/α
    A, B, C = filter_matrices(alpha, 3)
    assert A.shape == (2, 2)
    for t in [0.01, 0.1, 0.3, 1.0]:
        y = (C @ np.linalg.solve(A, (scipy.linalg.expm(A * t) - np.eye(2)) @ B)).item()
        assert y == pytest.approx((1 - math.exp(-alpha * t) * (1 + alpha * t)) / alpha ** 2, rel=1e-10)
    A1, B1, C1 = filter_matrices(alpha, 2)
    for t in [0.01, 0.2]:
        y = (C1 @ np.linalg.solve(A1, (scipy.linalg.expm(A1 * t) - np.eye(1)) @ B1)).item()
        assert y == pytest.approx((1 - math.exp(-alpha * t)) / alpha, rel=1e-12)


def test_filter_is_the_cascade_of_first_order_lags():
    # z1' = −α z1 + ξ, z2' = −α z2 + z1, output z2: every entry of A is −α or 1, B = e1, C = e_last
    A, B, C = filter_matrices(7.0, 4)
    np.testing.assert_array_equal(A, [[-7, 0, 0], [1, -7, 0], [0, 1, -7]])
    np.testing.assert_array_equal(B.ravel(), [1, 0, 0])
    np.testing.assert_array_equal(C.ravel(), [0, 0, 1])
    xi = ca.SX.sym("xi", 3)
    out, dz = filter_bank_rhs(ca.SX(0, 1), xi, 7.0, 0)  # n = 1: no filter, ξ passes unchanged
    assert dz.numel() == 0 and out.numel() == 3


def random_state(cl, rng):
    s = np.zeros(cl.state_size)
    sl = cl.slices
    s[sl["x"]] = rng.uniform(-1, 2, cl.n)
    s[sl["xhat"]] = rng.uniform(-1, 2, cl.n)
    s[sl["ubar"]] = rng.uniform(-1, 1, cl.m)
    s[sl["theta_f"]] = rng.normal(size=cl.theta_f_size)
    s[sl["theta_g"]] = rng.uniform(5, 10, cl.theta_g_size)
    s[sl["zf"]] = rng.normal(size=sl["zf"].stop - sl["zf"].start) * 0.1
    return s


@pytest.mark.parametrize("form", ["error", "model"])
def test_trolley_rhs_against_hand_formulas(trolley, form):
    cl = ClosedLoop(trolley, observer_form=form)
    rng = np.random.default_rng(0)
    s = random_state(cl, rng)
    nu = 0.01
    ds = np.array(cl.rhs(0.3, s, [nu, 1, 0])).ravel()
    sl = cl.slices
    x, xh, ub = s[sl["x"]], s[sl["xhat"]], s[sl["ubar"]]
    thf, thg, zf = s[sl["theta_f"]], s[sl["theta_g"]], s[sl["zf"]]
    K, K0 = np.array([1000.0, 60.0]), np.array([61.0, 1062.0])
    lam, g1, g2 = 0.01, 1.0, 2.0
    ym = x[0] + nu
    et1 = xh[0] - ym
    ehat = np.array([1.0, 0.0]) - xh
    xi = naive_xi(trolley.fuzzy_inputs, np.array([xh[0], xh[1], ub[0]]))
    fhat, ghat = thf @ xi, thg @ xi
    P0 = compensation_matrix(state_feedback_matrix([1000, 60]))
    uh = -et1 / lam
    us = -(P0 @ K0) @ ehat
    v = (-fhat + K @ ehat - uh - us) / ghat
    f_true = -10 * x[0] - 200 * x[1] + 10 * ub[0]
    xif = zf  # 1/(s + 20): one state per component, the filtered regressor itself
    if form == "error":
        dxh = [xh[1] - K0[0] * et1, K @ ehat - K0[1] * et1]
    else:
        dxh = [xh[1] - K0[0] * et1, fhat + ghat * v - K0[1] * et1]
    expected = np.concatenate([[x[1], f_true + 200 * v], dxh, [v], -g1 * et1 * xif, -g2 * et1 * xif * v,
                               -20.0 * zf + xi])
    np.testing.assert_allclose(ds, expected, rtol=1e-11, atol=1e-9)
    sig = dict(zip(["v", "fhat", "ghat", "uh", "us", "ym"],
                   [float(cl.signals(0.3, s, [nu, 1, 0])[i]) for i in (8, 9, 10, 15, 16, 1)]))
    assert sig["v"] == pytest.approx(v, rel=1e-12)
    assert sig["uh"] == pytest.approx(uh, rel=1e-12) and sig["us"] == pytest.approx(us, rel=1e-12)
    assert sig["ym"] == pytest.approx(ym, rel=1e-15)


def test_compensation_off(trolley):
    cl = ClosedLoop(trolley.with_changes({"controller": {"compensation": False}}))
    s = cl.initial_state()
    out = cl.signals(0, s, [0, 1, 0])
    assert float(out[16]) == 0.0  # us


def test_projection_theta_f_stops_outward_motion(trolley):
    cl = ClosedLoop(trolley)
    sl = cl.slices
    s = cl.initial_state()
    thf = np.full(cl.theta_f_size, 3000.0)  # |θ_f| = 15588 > M_f = 1e4
    s[sl["theta_f"]] = thf
    s[sl["zf"]] = 0.05  # ξ_f' > 0 componentwise
    # ẽ1 θ_fᵀξ_f' < 0 needs ẽ1 < 0: x̂1 below the measurement -> outward; raw law would grow |θ_f|
    s[sl["xhat"]] = [0.5, 0.0]
    s[sl["x"]] = [1.0, 0.0]
    d = np.array(cl.rhs(0, s, [0, 1, 0])).ravel()[sl["theta_f"]]
    assert abs(thf @ d) <= 1e-9 * np.linalg.norm(thf) * np.linalg.norm(d)
    # inward (ẽ1 > 0): the plain law applies
    s[sl["xhat"]] = [1.5, 0.0]
    d = np.array(cl.rhs(0, s, [0, 1, 0])).ravel()[sl["theta_f"]]
    np.testing.assert_allclose(d, -1.0 * 0.5 * 0.05 * np.ones(cl.theta_f_size), rtol=1e-12)


def test_projection_theta_g_epsilon_rule(trolley):
    cl = ClosedLoop(trolley)
    sl = cl.slices
    s = cl.initial_state()
    thg = np.full(cl.theta_g_size, 5.0)
    thg[3] = 1.0  # at ε
    thg[4] = 0.5  # below ε
    s[sl["theta_g"]] = thg
    s[sl["zf"]] = 0.05
    s[sl["xhat"]] = [1.5, 0.0]
    s[sl["x"]] = [1.0, 0.0]  # ẽ1 = 0.5
    v = float(cl.signals(0, s, [0, 1, 0])[8])  # v does not depend on the filter states
    z = 0.05 if v > 0 else -0.05  # choose ξ_g' so that the law decreases θ_g
    s[sl["zf"]] = z
    ds = np.array(cl.rhs(0, s, [0, 1, 0])).ravel()
    raw = -2.0 * 0.5 * z * v
    d = ds[sl["theta_g"]]
    assert raw < 0  # the law decreases θ_g here
    assert d[3] == 0.0 and d[4] == 0.0
    np.testing.assert_allclose(np.delete(d, [3, 4]), raw, rtol=1e-12)


def test_v_is_nan_and_guard_negative_when_ghat_nonpositive(trolley):
    cl = ClosedLoop(trolley)
    s = cl.initial_state()
    s[cl.slices["theta_g"]] = -1.0
    ds, guard = cl.stage(0, s, [0, 1, 0])
    assert float(guard) < 0
    assert np.isnan(float(cl.signals(0, s, [0, 1, 0])[8]))


def test_measurement_hold_and_zero(trolley):
    s = ClosedLoop(trolley).initial_state()
    hold = ClosedLoop(trolley, build_scenario(trolley, "E"))
    zero = ClosedLoop(trolley, build_scenario(trolley, "E", on_loss="zero"))
    assert float(hold.signals(0, s, [0.1, 0, 0.7])[1]) == 0.7
    assert float(zero.signals(0, s, [0.1, 0, 0.7])[1]) == 0.0
    assert float(hold.signals(0, s, [0.1, 1, 0.7])[1]) == pytest.approx(2.1)
    assert float(hold.held_update(s, [0.1, 1, 0.7])) == pytest.approx(2.1)
    assert float(hold.held_update(s, [0.1, 0, 0.7])) == 0.7


def test_sine_reference_derivatives(trolley):
    d = trolley.with_changes({"simulation": {"reference": {"kind": "sine", "amplitude": 2, "omega": math.pi,
                                                           "offset": 0.3}}})
    cl = ClosedLoop(d)
    w = 2 * math.pi * 0.5
    t = 0.37
    Yd = np.array(cl.reference_parametric(t, cl.parameter_values())).ravel()
    np.testing.assert_allclose(Yd, [2 * math.sin(w * t) + 0.3, 2 * w * math.cos(w * t),
                                    -2 * w ** 2 * math.sin(w * t)], rtol=1e-13)


def _competitor(trolley):
    doc = trolley.to_document()
    doc["controller"]["kind"] = "oiaftsfc"
    doc["fuzzy"]["inputs"] = doc["fuzzy"]["inputs"][:2]
    return parse_design(doc)


def test_competitor_structure(trolley):
    d = _competitor(trolley)
    cl = ClosedLoop(d)
    assert cl.theta_f_size == cl.theta_g_size == 36
    s = cl.initial_state()
    thg0 = s[cl.slices["theta_g"]]
    assert (thg0[::4] == 150).all() and (np.delete(thg0, np.arange(0, 36, 4)) == 0).all()
    rng = np.random.default_rng(2)
    s = random_state(cl, rng)
    sl = cl.slices
    xh, ub = s[sl["xhat"]], s[sl["ubar"]]
    thf, thg = s[sl["theta_f"]], s[sl["theta_g"]]
    xi = naive_xi(d.fuzzy_inputs, xh)
    phi = np.concatenate([xi_l * np.array([1.0, xh[0], xh[1], ub[0]]) for xi_l in xi])
    ehat = np.array([1.0, 0.0]) - xh
    v = (-(thf @ phi) + np.array([1000, 60]) @ ehat) / max(thg @ phi, 1.0)
    out = cl.signals(0, s, [0, 1, 0])
    assert float(out[8]) == pytest.approx(v, rel=1e-12)
    assert float(out[15]) == 0.0 and float(out[16]) == 0.0
    # ε rule only on the constant-term entries: an affine entry below ε may still decrease
    s[sl["theta_g"]] = 0.5
    s[sl["zf"]] = 0.05
    s[sl["xhat"]] = [1.5, 0.0]
    s[sl["x"]] = [1.0, 0.0]
    vv = float(cl.signals(0, s, [0, 1, 0])[8])
    s[sl["zf"]] = 0.05 if vv > 0 else -0.05  # the law decreases every entry
    ds = np.array(cl.rhs(0, s, [0, 1, 0])).ravel()[sl["theta_g"]]
    assert (ds[::4] == 0).all()
    assert (np.delete(ds, np.arange(0, 36, 4)) < 0).all()


def test_first_order_plant_has_no_filter(trolley):
    register_plant("lag_test", lambda p: Plant("lag_test", 1, 1, lambda x, ub: -x[0] + ub[0],
                                                lambda x, ub: 1 + 0 * x[0], p), {}, replace=True)
    doc = trolley.to_document()
    doc.update({"n": 1, "plant": {"model": "lag_test", "params": {}}})
    doc["controller"].update({"K": [10], "K0": [20], "observer_convention": "realizable"})
    doc["fuzzy"]["inputs"] = [doc["fuzzy"]["inputs"][0], doc["fuzzy"]["inputs"][2]]
    doc["simulation"].update({"x0": [0.0], "xhat0": [0.0]})
    d = parse_design(doc)
    cl = ClosedLoop(d)
    assert cl.slices["zf"].stop == cl.slices["zf"].start
    assert cl.state_size == 1 + 1 + 1 + 9 + 9


def test_projection_theta_g_norm_rule(trolley):
    cl = ClosedLoop(trolley)
    sl = cl.slices
    s = cl.initial_state()
    thg = np.full(cl.theta_g_size, 200.0)  # |θ_g| = 1039 > M_g = 1000, every entry above ε
    s[sl["theta_g"]] = thg
    s[sl["xhat"]] = [1.5, 0.0]
    s[sl["x"]] = [1.0, 0.0]  # ẽ1 = 0.5
    v = float(cl.signals(0, s, [0, 1, 0])[8])
    for z, outward in [(-0.05 * np.sign(v), True), (0.05 * np.sign(v), False)]:
        s[sl["zf"]] = z
        d = np.array(cl.rhs(0, s, [0, 1, 0])).ravel()[sl["theta_g"]]
        raw = -2.0 * 0.5 * z * v * np.ones(cl.theta_g_size)
        if outward:
            assert thg @ raw > 0
            assert abs(thg @ d) <= 1e-9 * np.linalg.norm(thg) * np.linalg.norm(raw)
        else:
            np.testing.assert_allclose(d, raw, rtol=1e-12)


def test_parametric_stage_with_another_designs_values_is_that_designs_loop(trolley):
    # one build serves designs that differ only in values (closedloop.VALUE_FIELDS)
    from fuzzyhinf.closedloop import structure_key
    inputs = trolley.document["fuzzy"]["inputs"]
    moved = [dict(inputs[0], range=[-0.5, 2.5], width=0.35)] + inputs[1:2] + [dict(inputs[2], width=0.8)]
    # spec §13: gains, α, the adaptation values and the universes and widths are run-time values
    other = trolley.with_changes({"controller": {"K": [800, 50], "K0": [3, 1], "lambda": 0.05, "alpha": 7.5,
                                                 "gamma": [4, 5], "Q0": [[3, 1], [1, 2]]},
                                  "adaptation": {"M_f": 0.2, "M_g": 900, "epsilon": 100},
                                  "fuzzy": {"inputs": moved}})
    assert structure_key(other) == structure_key(trolley)
    fewer = [dict(inputs[0], sets=2)] + inputs[1:]
    assert structure_key(trolley.with_changes({"fuzzy": {"inputs": fewer}})) != structure_key(trolley)
    cl, cl_other = ClosedLoop(trolley), ClosedLoop(other)
    q_other = cl.parameter_values(other)
    np.testing.assert_array_equal(q_other, cl_other.parameter_values())
    names = cl.parameter_names
    assert q_other[names.index("lambda")] == 0.05 and q_other[names.index("K0[0]")] == other.observer_gain_array[0]
    assert q_other[names.index("alpha")] == 7.5 and q_other[names.index("fuzzy.inputs[0].width")] == 0.35
    assert [q_other[names.index(f"fuzzy.inputs[0].centre[{k}]")] for k in range(3)] == [-0.5, 1.0, 2.5]
    rng = np.random.default_rng(3)
    for _ in range(5):
        s = cl.initial_state() + rng.normal(size=cl.state_size)
        s[cl.slices["theta_f"]] *= 0.05  # some points inside, some outside |θ_f| ≤ M_f = 0.2
        s[cl.slices["theta_g"]] = 150 + 30 * rng.normal(size=cl.theta_g_size)
        p = [0.01, 1, 0.3]
        ds_q, g_q = cl.stage_parametric(0.2, s, p, q_other)
        ds_o, g_o = cl_other.stage(0.2, s, p)
        np.testing.assert_array_equal(np.array(ds_q).ravel(), np.array(ds_o).ravel())
        assert float(g_q) == float(g_o)
        ds_own = np.array(cl.stage_parametric(0.2, s, p, cl.parameter_values())[0]).ravel()
        np.testing.assert_array_equal(ds_own, np.array(cl.rhs(0.2, s, p)).ravel())


def test_values_of_a_design_of_another_structure_are_refused(trolley):
    cl = ClosedLoop(trolley)
    with pytest.raises(ValueError, match="another structure"):
        cl.parameter_values(trolley.with_changes({"controller": {"observer_form": "model"}}))
    with pytest.raises(ValueError, match="another structure"):
        cl.initial_state(trolley.with_changes({"fuzzy": {"inputs": [
            {"name": "xhat1", "range": [0, 2], "sets": 2, "width": 0.4}] + trolley.document["fuzzy"]["inputs"][1:]}}))


def test_why_the_theta_g_regressor_should_be_the_filtered_product():
    """Spec §6: ẽ1 = H(s)[θ̃_gᵀ ξ v] = H(s)L(s)[θ̃_gᵀ φ] holds for φ = L⁻¹(ξ v), the regressor the package's
    v2 filter bank z_g produces, and not for (L⁻¹ξ)·v (the v1 regressor z_f·v) when v varies.

    The regressors come from a run of the package's closed loop (large γ: v varies); the filters and the
    error system are python-control's (forced_response), not the package's."""
    import control

    from fuzzyhinf.engine import RK4Integrator
    from fuzzyhinf.fuzzy import evaluate_basis
    d = load_design("design/trolley.json").with_changes({"controller": {"gamma": [1e4, 1e5]},
                                                        "simulation": {"T": 0.2, "dt": 1e-4}})
    cl = ClosedLoop(d)
    N = d.steps
    traj = RK4Integrator(cl, d.dt, compile=False).run(cl.initial_state(), 0.0, N, np.zeros(N + 1), np.ones(N + 1),
                                                        float(d.x0[0]), signals=True)
    t, v = d.dt * np.arange(N + 1), traj.signals["v"]
    xi = evaluate_basis(d.fuzzy_inputs, np.column_stack([cl.block(traj.states, "xhat"),
                                                          cl.block(traj.states, "ubar")]))
    zf, zg = cl.block(traj.states, "zf"), cl.block(traj.states, "zg")
    assert np.ptp(v) > 1.0  # v varies over the run

    def lsim(sys, u):
        return control.forced_response(sys, t, u).outputs

    L_inv = control.tf([1], [1, 20])
    for j in (0, 13, 26):  # the package's z_g is L⁻¹(ξ_j v) (RK4 against the exact response)
        exact = lsim(L_inv, xi[:, j] * v)
        assert np.abs(zg[:, j] - exact).max() < 1e-3 * np.abs(exact).max()
    c = np.random.default_rng(1).normal(size=xi.shape[1])  # a frozen θ̃_g
    H, HL = control.tf([1], [1, 61, 1062]), control.tf([1, 20], [1, 61, 1062])  # K0' = (61, 1062), L = s + 20
    e = lsim(H, (xi * v[:, None]) @ c)
    scale = np.abs(e).max()
    assert np.abs(lsim(HL, zg @ c) - e).max() < 1e-3 * scale
    assert np.abs(lsim(HL, (zf * v[:, None]) @ c) - e).max() > 0.05 * scale


def test_filtered_product_regressor_in_the_loop(trolley):
    d = trolley.with_changes({"adaptation": {"g_regressor": "filtered_product"}})
    cl = ClosedLoop(d)
    sl = cl.slices
    assert sl["zg"].stop - sl["zg"].start == 27  # its own bank of L⁻¹(s) = 1/(s + 20) over ξ·v
    assert ClosedLoop(trolley).slices["zg"].stop == ClosedLoop(trolley).slices["zg"].start
    rng = np.random.default_rng(7)
    s = cl.initial_state()
    s[sl["zf"]] = rng.normal(size=27)
    s[sl["zg"]] = rng.normal(size=27)
    s[sl["theta_g"]] = 150 + rng.normal(size=27)
    ds = np.array(cl.rhs(0.1, s, [0, 1, 0])).ravel()
    sig = cl.signals(0.1, s, [0, 1, 0])
    v, et1 = float(sig[8]), float(sig[5])
    xhat, ubar = s[sl["xhat"]], s[sl["ubar"]]
    xi = naive_xi(d.fuzzy_inputs, np.concatenate([xhat, ubar]))
    # 1/(s + 20): z' = −20 z + input, output z
    np.testing.assert_allclose(ds[sl["zg"]], -20.0 * s[sl["zg"]] + xi * v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ds[sl["zf"]], -20.0 * s[sl["zf"]] + xi, rtol=1e-12, atol=1e-12)
    # inside the bounds: θ_g' = −γ2 ẽ1 φ_g with φ_g = z_g (no further factor v)
    np.testing.assert_allclose(ds[sl["theta_g"]], -2.0 * et1 * s[sl["zg"]], rtol=1e-12, atol=1e-12)


def test_step_projection_retraction_against_hand_values():
    # spec v2 §6 on small vectors, the expected values solved by hand (sympy for the root):
    # θ_f = (6, 8), M_f = 5 -> (3, 4); θ_g = (3, 4, 0.1), ε = 0.5 on all, M_g = 5:
    # floor -> (3, 4, 0.5), |.|² = 25.25 > 25; b = (.5, .5, .5), w = (2.5, 3.5, 0),
    # |b + r w|² = 25  <=>  18.5 r² + 6 r − 24.25 = 0, larger root r = (−6 + √1830.5)/37
    import sympy

    from fuzzyhinf.closedloop import step_projection
    thf, thg = ca.SX.sym("thf", 2), ca.SX.sym("thg", 3)
    par = {"M_f": ca.SX.sym("Mf"), "M_g": ca.SX.sym("Mg"), "epsilon": ca.SX.sym("eps")}
    out = step_projection(thf, thg, [0, 1, 2], par)
    fun = ca.Function("proj", [thf, thg, par["M_f"], par["M_g"], par["epsilon"]], list(out))
    f, g = (np.array(o).ravel() for o in fun([6, 8], [3, 4, 0.1], 5, 5, 0.5))
    np.testing.assert_allclose(f, [3, 4], rtol=1e-15)
    r = float((-6 + sympy.sqrt(sympy.Rational("1830.5"))) / 37)
    np.testing.assert_allclose(g, [0.5 + 2.5 * r, 0.5 + 3.5 * r, 0.5], rtol=1e-14)
    assert abs(np.linalg.norm(g) - 5) < 1e-14
    # inside every set nothing moves; the ε floor alone when the norm is fine
    f, g = (np.array(o).ravel() for o in fun([0.3, 0.4], [1, 1, 0.2], 5, 5, 0.5))
    np.testing.assert_array_equal(f, [0.3, 0.4])
    np.testing.assert_array_equal(g, [1, 1, 0.5])
    # only the listed components are floored (the competitor's constant terms, spec §11)
    out = step_projection(thf, thg, [1], par)
    fun = ca.Function("proj1", [thf, thg, par["M_f"], par["M_g"], par["epsilon"]], list(out))
    np.testing.assert_array_equal(np.array(fun([0, 0], [-1, 0.1, 0.2], 5, 5, 0.5)[1]).ravel(), [-1, 0.5, 0.2])


def test_plant_reference_and_disturbance_values_are_entries_of_q(trolley):
    # plant parameters, the reference value and the case-B/C amplitudes are run-time values: the
    # stage of one closed loop with another design's q is that design's loop (hand formulas for f, g)
    from fuzzyhinf.closedloop import structure_key
    other = trolley.with_changes({"plant": {"params": {"m": 1.7, "k": 6.0, "f": 120.0}},
                                  "simulation": {"reference": {"kind": "step", "value": 0.4}},
                                  "cases": {"sine_disturbance": {"amplitude": 1.5, "omega": 7.0},
                                            "pulse_disturbance": {"amplitude": -2.0, "start": 0.35}}})
    assert structure_key(other) == structure_key(trolley)
    cl = ClosedLoop(trolley, build_scenario(trolley, "B+C"))
    names = cl.parameter_names
    assert names[-9:] == ("plant.m", "plant.k", "plant.f", "reference.value",
                          "sine_disturbance.amplitude", "sine_disturbance.omega", "pulse_disturbance.amplitude",
                          "pulse_disturbance.start", "pulse_disturbance.end")
    q = cl.parameter_values(other)  # the case values from other's cases, for the closed loop's letters
    assert list(q[-9:]) == [1.7, 6.0, 120.0, 0.4, 1.5, 7.0, -2.0, 0.35, 0.6]
    np.testing.assert_array_equal(q, cl.parameter_values(other, build_scenario(other, "B+C")))
    s = cl.initial_state(other)
    t = 0.4  # inside the pulse [0.3, 0.6]
    sig = dict(zip(SIGNALS, (float(v) for v in cl.signals_parametric(t, s, [0, 1, 0], q))))
    x1, x2, u = s[0], s[1], s[4]
    assert sig["f"] == pytest.approx(-(6 / 1.7) * x1 - (120 / 1.7) * x2 + (6 / 1.7) * u, rel=1e-14)
    assert sig["g"] == pytest.approx(120 / 1.7, rel=1e-15)
    assert sig["yd"] == 0.4
    assert sig["d"] == pytest.approx(1.5 * math.sin(7 * t) - 2.0, rel=1e-14)
    early = dict(zip(SIGNALS, (float(v) for v in cl.signals_parametric(0.32, s, [0, 1, 0], q))))
    assert early["d"] == pytest.approx(1.5 * math.sin(7 * 0.32), rel=1e-14)  # before other's pulse start 0.35
    ds = np.array(cl.stage_parametric(t, s, [0, 1, 0], q)[0]).ravel()
    assert ds[1] == pytest.approx(sig["f"] + sig["g"] * sig["v"] + sig["d"], rel=1e-13)


def test_sine_reference_amplitude_omega_and_offset_are_values(trolley):
    from fuzzyhinf.closedloop import structure_key
    sine = {"kind": "sine", "amplitude": 2, "omega": 3.0, "offset": 0.3}
    d = trolley.with_changes({"simulation": {"reference": sine}})
    other = d.with_changes({"simulation": {"reference": {"amplitude": 0.5, "offset": -1, "omega": 4.0}}})
    assert structure_key(other) == structure_key(d)
    assert structure_key(d.with_changes({"simulation": {"reference": {"kind": "step", "value": 1}}})) != structure_key(d)
    cl = ClosedLoop(d)
    t = np.array([0.1, 0.37])
    Yd = cl.reference_grid(t, cl.parameter_values(other))
    np.testing.assert_allclose(Yd[0], 0.5 * np.sin(4 * t) - 1, rtol=1e-14)
    np.testing.assert_allclose(Yd[2], -0.5 * 16 * np.sin(4 * t), rtol=1e-13)


def test_another_structure_is_refused_naming_the_first_differing_key(trolley):
    cl = ClosedLoop(trolley)
    with pytest.raises(ValueError, match=r"another structure.*'controller\.compensation' differs"):
        cl.parameter_values(trolley.with_changes({"controller": {"compensation": False}}))
    inputs = trolley.document["fuzzy"]["inputs"]
    fewer = [dict(inputs[0], sets=2)] + inputs[1:]
    with pytest.raises(ValueError, match=r"'fuzzy\.inputs\[0\]\.sets' differs"):
        cl.initial_state(trolley.with_changes({"fuzzy": {"inputs": fewer}}))
    with pytest.raises(ValueError, match=r"'controller\.observer_form' differs"):
        cl.parameter_values(trolley.with_changes({"controller": {"observer_form": "model"}}))
    # dt is a run-time value (the step is an input of the engine): the same closed loop serves it
    cl.parameter_values(trolley.with_changes({"simulation": {"dt": 2e-4}}))


def test_plant_values_are_checked_as_numbers_in_a_shared_build(trolley):
    from fuzzyhinf.design import DesignError
    cl = ClosedLoop(trolley)
    with pytest.raises(DesignError) as exc:
        cl.parameter_values(trolley.with_changes({"plant": {"params": {"m": -1.0}}}))
    assert exc.value.field == "plant.params.m"


def test_a_plant_factory_that_needs_numbers_keeps_its_parameters_in_the_structure(trolley):
    # a factory branching on a parameter in Python cannot take symbols: numbers baked in, and
    # plant.params stays part of the structure key for that plant
    from fuzzyhinf.closedloop import structure_key
    from fuzzyhinf.plants import accepts_symbols

    def branching(params):
        sign = 1.0 if params["c"] > 0 else -1.0
        return Plant(name="branching_test", n=2, m=1, params=params,
                     f=lambda x, ub: -sign * params["c"] * x[0] - x[1] + ub[0],
                     g=lambda x, ub: 2.0 + 0 * x[0])

    register_plant("branching_test", branching, {"c": 3.0}, replace=True)
    assert not accepts_symbols("branching_test")
    doc = trolley.to_document()
    doc["plant"] = {"model": "branching_test", "params": {"c": 3.0}}
    d = parse_design(doc)
    other = d.with_changes({"plant": {"params": {"c": 5.0}}})
    assert structure_key(other) != structure_key(d)
    cl = ClosedLoop(d)
    assert cl.plant_parameters == () and not any(n.startswith("plant.") for n in cl.parameter_names)
    s = cl.initial_state()
    f = float(cl.signals(0, s, [0, 1, 0])[SIGNALS.index("f")])
    assert f == pytest.approx(-3.0 * s[0] - s[1] + s[4], rel=1e-15)
    with pytest.raises(ValueError, match=r"'plant\.params\.c' differs"):
        cl.parameter_values(other)
