"""fuzzyhinf.to_iosystem: the controller, the plant and the closed loop as python-control systems.

References: fuzzyhinf.simulate (continuous at tight ODE tolerances; the
sampled-data mode bit for bit), the controller part's period step, the
matrix exponential of the trolley's (x, u) system with v held, and a step
reference source written here.
"""
import subprocess
import sys

import control
import numpy as np
import pytest
from conftest import DESIGNS, ROOT

import fuzzyhinf
from fuzzyhinf.errors import OptionError
from fuzzyhinf.iosystem import initial_state

TIGHT = {"solve_ivp_method": "RK45", "solve_ivp_kwargs": {"rtol": 1e-10, "atol": 1e-12}}


def load(name):
    return fuzzyhinf.load_design(DESIGNS / f"{name}.json")


def inside_bounds(design, res):
    """The run never reaches a bound of the projection (the continuous ODE has no step retraction)."""
    eps_idx = design.epsilon_indices()
    return (np.linalg.norm(res.theta_f, axis=1).max() < design.M_f
            and np.linalg.norm(res.theta_g, axis=1).max() < design.M_g
            and (eps_idx.size == 0 or res.theta_g[:, eps_idx].min() > design.epsilon))


def test_import_stays_light():
    code = ("import sys, fuzzyhinf, fuzzyhinf.iosystem; f = fuzzyhinf.to_iosystem\n"
            "print(sorted(m for m in ('casadi', 'control', 'sympy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_named_signals_continuous_and_discrete():
    d = load("trolley")
    ctrl = fuzzyhinf.to_iosystem(d, "controller")
    assert ctrl.input_labels == ["y", "r[0]", "r[1]", "r[2]"] and ctrl.output_labels == ["u", "v"]
    assert ctrl.state_labels[:3] == ["xhat[0]", "xhat[1]", "ubar[0]"] and ctrl.isctime()
    # x̂ (2), ū (1), θ_f, θ_g (27 = 3³ rules each), z_f and z_g (n − 1 = 1 filter state per rule; the v2
    # θ_g regressor L⁻¹(ξ_g v) has its own bank)
    assert ctrl.nstates == 2 + 1 + 27 + 27 + 27 + 27 and ctrl.state_labels[-1] == "zg[26]"
    plant = fuzzyhinf.to_iosystem(d, "plant")
    assert (plant.input_labels, plant.output_labels, plant.state_labels) == (["u", "v"], ["y"], ["x[0]", "x[1]"])
    cl = fuzzyhinf.to_iosystem(d, "closed_loop", sample_time=10 * d.dt)
    assert cl.dt == pytest.approx(10 * d.dt) and cl.ninputs == 0
    assert cl.output_labels == ["y", "u", "v", "yd"]
    assert cl.state_labels[:3] == ["plant_x[0]", "plant_x[1]", "controller_xhat[0]"]
    assert cl.nstates == 2 + ctrl.nstates


def test_interconnect_of_parts_matches_simulate_continuous():
    # the plant and controller parts closed by the user with control.interconnect and a step source of
    # this test's own; the trolley at its own dt (RK4 error far below 1e-6 over 0.1 s)
    d = load("trolley").with_changes({"simulation": {"T": 0.1}})
    res = fuzzyhinf.simulate(d, compile=False)
    assert inside_bounds(d, res)
    plant = fuzzyhinf.to_iosystem(d, "plant")
    ctrl = fuzzyhinf.to_iosystem(d, "controller")
    step = control.nlsys(None, lambda t, x, u, p: np.array([1.0, 0.0, 0.0]), inputs=0,
                         outputs=["r[0]", "r[1]", "r[2]"], name="step")
    loop = control.interconnect([plant, ctrl, step], inplist=[], outlist=["y", "v"], outputs=["y", "v"])
    x0 = np.concatenate([d.x0, initial_state(d, "controller")])
    k = 20
    resp = control.input_output_response(loop, res.t[::k], 0, x0, **TIGHT)
    assert resp.success
    assert np.max(np.abs(resp.outputs[0] - res.y[::k])) <= 1e-6
    assert np.max(np.abs(resp.outputs[1] - res.v[::k])) <= 1e-6 * np.max(np.abs(res.v))


@pytest.mark.parametrize("name, case", [("third_order", "A"), ("trolley", "B+F"), ("rate_actuator", "A")])
def test_closed_loop_part_matches_simulate_continuous(name, case):
    # third order: stiff, so the simulator runs at dt = 1e-5 (at its own 1e-3 RK4 itself is off by ~1e-3)
    d = load(name).with_changes({"simulation": {"T": 0.02}})
    res = fuzzyhinf.simulate(d, case, dt=1e-5, compile=False)
    assert inside_bounds(d, res)
    cl = fuzzyhinf.to_iosystem(d, "closed_loop", case=case)
    chain = {1: ["u", "v"], 2: ["u", "du", "v"]}[d.m]  # ū = (u, u'), v = u'' for m = 2
    assert cl.output_labels == ["y", *chain, "yd"]
    k = 100
    resp = control.input_output_response(cl, res.t[::k], 0, initial_state(d, case=case), **TIGHT)
    assert np.max(np.abs(resp.outputs[0] - res.y[::k])) <= 1e-6
    assert np.array_equal(resp.outputs[-1], res.yd[::k])


def test_discrete_controller_update_is_the_period_step():
    from fuzzyhinf.controller_part import ControllerPart
    d = load("third_order")
    ts = 4 * d.dt
    ctrl = fuzzyhinf.to_iosystem(d, "controller", sample_time=ts)
    part = ControllerPart(d, sample_time=ts)
    assert ctrl.isdtime() and ctrl.dt == pytest.approx(ts)
    rng = np.random.default_rng(7)
    for _ in range(3):
        xc = part.initial_state() + 0.1 * rng.standard_normal(part.state_size)
        y, r = rng.uniform(-1, 1), rng.uniform(-1, 1, d.n + 1)
        nxt, u, v = part.step(xc, y, r)
        w = np.concatenate([[y], r])
        assert np.array_equal(ctrl.dynamics(0.0, xc, w), nxt)
        assert np.array_equal(ctrl.output(0.0, xc, w), [u, v])


@pytest.mark.parametrize("name, case, q", [("trolley", "B", 10), ("third_order", "A", 2), ("rate_actuator", "A", 2)])
def test_discrete_closed_loop_equals_sampled_simulate(name, case, q):
    d = load(name)
    ds = d.with_changes({"simulation": {"sampling": {"period": q * d.dt}, "T": 30 * q * d.dt}})
    res = fuzzyhinf.simulate(ds, case, compile=False)
    cl = fuzzyhinf.to_iosystem(ds, "closed_loop", case=case)  # the design's sampling period
    assert cl.dt == pytest.approx(q * d.dt)
    resp = control.input_output_response(cl, res.t[::q], 0, initial_state(ds, case=case),
                                         return_states=True)
    states = resp.states.T
    assert np.max(np.abs(states[:, :d.n] - res.x[::q])) <= 1e-12
    assert np.max(np.abs(states[:, d.n:2 * d.n] - res.xhat[::q])) <= 1e-12
    assert np.max(np.abs(resp.outputs[0] - res.y[::q])) <= 1e-12


def test_discrete_plant_is_the_exact_discretisation_to_rk4_error():
    # trolley with u' = v held: z = (x1, x2, u), z' = A z + b v, one period = expm (independent reference)
    from scipy.linalg import expm
    d = load("trolley")
    mass, k, f = (float(d.plant_params[key]) for key in ("m", "k", "f"))
    A = np.array([[0, 1, 0], [-k / mass, -f / mass, k / mass], [0, 0, 0]])
    b = np.array([0, f / mass, 1.0])
    ts = 20 * d.dt
    M = expm(np.block([[A, b[:, None]], [np.zeros((1, 4))]]) * ts)
    plant = fuzzyhinf.to_iosystem(d, "plant", sample_time=ts)
    x, u, v = np.array([0.3, -1.2]), 0.4, -2.5
    exact = M @ np.array([*x, u, v])
    assert np.max(np.abs(plant.dynamics(0.0, x, [u, v]) - exact[:2])) <= 1e-9
    assert plant.output(0.0, x, [u, v]) == pytest.approx(0.3)


@pytest.mark.parametrize("kwargs, field", [
    ({"part": "observer"}, "part"),
    ({"case": "D"}, "case"),
    ({"case": "B+E"}, "case"),
    ({"case": "I"}, "case"),  # backlash: an extra state
    ({"sample_time": 1.5e-4}, "sample_time"),
    ({"sample_time": -1.0}, "sample_time"),
    ({"sample_time": "fast"}, "sample_time"),
])
def test_refused_inputs_name_their_field(kwargs, field):
    with pytest.raises(OptionError) as err:
        fuzzyhinf.to_iosystem(DESIGNS / "trolley.json", **kwargs)
    assert err.value.field == field
