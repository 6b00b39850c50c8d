"""Case J, the input delay (spec §8 J, issue #10 item 3): exact ring buffer, composition, backends."""
import numpy as np
import pytest
from conftest import DESIGNS, refused

import fuzzyhinf
from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.scenarios import DELAY_STEPS_DEFAULT, build_scenario
from fuzzyhinf.simulation import simulate

DT = 1e-4  # the trolley's RK4 step


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.03}})


def test_tau_is_an_integer_number_of_steps(capsys, trolley, trolley_doc, write_doc):
    assert build_scenario(trolley, "J").delay_steps == DELAY_STEPS_DEFAULT == 10
    three = trolley.with_changes({"cases": {"delay": {"tau": 3 * DT}}})
    assert build_scenario(three, "D+J").delay_steps == 3
    assert build_scenario(three, "D").delay_steps == 0
    with pytest.raises(DesignError) as err:
        trolley.with_changes({"cases": {"delay": {"tau": 2.5 * DT}}})
    assert err.value.field == "cases.delay.tau"
    assert "0.0002 s and 0.0003 s" in str(err.value)
    bad = dict(trolley_doc, cases=dict(trolley_doc["cases"], delay={"tau": 0.00005}))
    refused(capsys, ["simulate", str(write_doc(bad)), "--case", "J"], "cases.delay.tau", "0.0001 s")


def test_the_plant_sees_the_actuator_values_of_q_steps_ago(trolley):
    q = DELAY_STEPS_DEFAULT
    design = trolley.with_changes({"simulation": {"u0": [0.3]}})
    r = simulate(design, "J")
    u, v = r.u[:, 0], r.v
    up, vp = r.signals["u_plant"], r.signals["v_plant"]
    np.testing.assert_array_equal(up[:q], 0.3)  # before t = τ: u(0) held, zero derivative
    np.testing.assert_array_equal(vp[:q], 0.0)
    np.testing.assert_array_equal(up[q:], u[:-q])
    np.testing.assert_array_equal(vp[q:], v[:-q])
    assert not np.array_equal(r.y, simulate(design, "A").y)


def _trolley_rk4(x0, inputs, steps, dt, p):
    """RK4 of the trolley (spec §10) x1' = x2, x2' = −(k/m)x1 − (f/m)x2 + (k/m)u + (f/m)u'.

    ``inputs(k, j) -> (u, u')`` at stage j of step k.
    """
    k_m, f_m = p["k"] / p["m"], p["f"] / p["m"]

    def rhs(x, u, du):
        return np.array([x[1], -k_m * x[0] - f_m * x[1] + k_m * u + f_m * du])

    xs = [np.asarray(x0, float)]
    for k in range(steps):
        x = xs[-1]
        k1 = rhs(x, *inputs(k, 0))
        k2 = rhs(x + dt / 2 * k1, *inputs(k, 1))
        k3 = rhs(x + dt / 2 * k2, *inputs(k, 2))
        k4 = rhs(x + dt * k3, *inputs(k, 3))
        xs.append(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(xs)


def test_the_delayed_run_equals_a_run_with_the_input_shifted_by_q_steps(trolley):
    """Linear plant, v held over each step (sampled-data mode with T_s = dt), so that the controller's
    u at every RK4 stage is known: ``u_k + c_j dt v_k``; the plant fed the inputs of step k − q."""
    q = 7
    design = trolley.with_changes({"simulation": {"u0": [0.2], "sampling": {"period": DT}},
                                   "cases": {"delay": {"tau": q * DT}}})
    r = simulate(design, "J")
    u, v = r.u[:, 0], r.v
    c = (0.0, 0.5, 0.5, 1.0)

    def shifted(k, j):
        if k < q:
            return 0.2, 0.0
        return u[k - q] + c[j] * DT * v[k - q], v[k - q]

    x = _trolley_rk4(design.x0, shifted, design.steps, DT, {"m": 1.0, "k": 10.0, "f": 200.0})
    np.testing.assert_allclose(r.x, x, rtol=1e-11, atol=1e-12)


def test_d_and_f_compose_with_j(trolley):
    q = DELAY_STEPS_DEFAULT
    dj = simulate(trolley, "D+J", seed=3)
    assert dj.case == "D+J"
    np.testing.assert_array_equal(dj.y_m, dj.y + dj.signals["noise"])
    np.testing.assert_array_equal(dj.signals["u_plant"][q:], dj.u[:-q, 0])
    design = trolley.with_changes({"simulation": {"u0": [0.8]}})
    fj = simulate(design, "F+J")
    dz = design.cases["dead_zone"]
    m_r, m_l, b_r, b_l = (float(dz[k]) for k in ("m_r", "m_l", "b_r", "b_l"))
    u = fj.u[:, 0]
    dead = np.where(u >= b_r, m_r * (u - b_r), np.where(u <= b_l, m_l * (u - b_l), 0.0))
    np.testing.assert_allclose(fj.signals["u_plant"][q:], dead[:-q], rtol=1e-15, atol=0)
    np.testing.assert_allclose(fj.signals["u_plant"][:q], m_r * (0.8 - b_r), rtol=1e-15)


@pytest.mark.parametrize("case, sample", [("J", None), ("D+E+J", None), ("B+J", 4 * DT)])
def test_compiled_and_virtual_machine_runs_are_equal(trolley, case, sample):
    kw = dict(seed=2, T=0.01, sample_time=sample)
    a = simulate(trolley, case, compile=True, **kw)
    b = simulate(trolley, case, compile=False, **kw)
    assert (a.backend, b.backend) == ("compiled", "casadi-vm")
    for name in ("y", "v", "theta_g", "u"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("u_plant", "v_plant", "f"):
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)


def test_ensemble_rows_equal_single_runs(trolley):
    runs = [{"plant.params.m": m, "simulation.u0[0]": u0} for m, u0 in ((0.9, 0.0), (1.1, 0.4))]
    ens = fuzzyhinf.ensemble(trolley, runs, "D+J", 7, signals=("y", "u_plant"), progress=False)
    for i, row in enumerate(runs):
        one = simulate(trolley.with_changes({"plant": {"params": {"m": row["plant.params.m"]}},
                                             "simulation": {"u0": [row["simulation.u0[0]"]]}}), "D+J",
                               seed=7 + i)
        np.testing.assert_array_equal(ens.signal("y")[i], one.y)
        np.testing.assert_array_equal(ens.signal("u_plant")[i], one.signals["u_plant"])


@pytest.mark.parametrize("compile", [True, False])
def test_batch_rows_equal_single_runs_on_both_backends(trolley, compile):
    """run_batch (one ring buffer per run, re-initialised for each run a thread takes) against run."""
    from fuzzyhinf.simulation import build
    design = trolley.with_changes({"simulation": {"T": 0.005, "sampling": {"period": 3 * DT}}})
    cl, integ = build(design, build_scenario(design, "D+J"), compile=compile)
    s0 = np.stack([cl.initial_state(design)] * 3)
    s0[1, cl.slices["ubar"]] = 0.3  # another u(0): another initial ring
    s0[2, cl.slices["x"]] = (1.0, 0.0)
    N = design.steps
    noise = 1e-3 * np.random.default_rng(0).standard_normal((3, N + 1))
    arrival = np.ones((3, N + 1))
    batch = integ.run_batch(s0, 0.0, N, noise, arrival, 2.0, bound=1e6, signals=("y", "u_plant", "v"), threads=2)
    for r in range(3):
        one = integ.run(s0[r], 0.0, N, noise[r], arrival[r], 2.0, bound=1e6, signals=True)
        for name in ("y", "u_plant", "v"):
            np.testing.assert_array_equal(batch.signals[name][r], one.signals[name], err_msg=f"{name} run {r}")
        np.testing.assert_array_equal(batch.final_states[r], one.states[-1])
    np.testing.assert_array_equal(batch.signals["u_plant"][1, :DELAY_STEPS_DEFAULT], 0.3)
