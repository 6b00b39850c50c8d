"""Fixed-step RK4, chunking, compilation and divergence detection."""
import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

from fuzzyhinf.engine import RK4Integrator, SimulationDiverged, find_compiler
from fuzzyhinf.simulation import simulate

HAS_CC = find_compiler() is not None


class FakeLoop:
    """A closed-loop stand-in: s' = rhs(t, s), guard(t)."""

    def __init__(self, n, rhs, guard=None):
        t = ca.SX.sym("t")
        s = ca.SX.sym("s", n)
        p = ca.SX.sym("p", 3)
        g = ca.SX(1.0) if guard is None else guard(t)
        self.stage = ca.Function("stage", [t, s, p], [rhs(t, s), g])
        self.held_update = ca.Function("held", [s, p], [p[2]])
        self.state_size = n
        self.state_names = [f"x[{i}]" for i in range(n)]


A = np.array([[0.0, 1.0], [-4.0, -0.5]])


def linear_loop():
    return FakeLoop(2, lambda t, s: ca.mtimes(ca.DM(A), s))


def run(integ, s0, N, bound=1e6):
    return integ.run(s0, 0.0, N, np.zeros(N), np.ones(N), 0.0, bound=bound)


def test_rk4_one_step_is_the_fourth_order_taylor_polynomial():
    h = 0.05
    integ = RK4Integrator(linear_loop(), h, chunk=4, compile=False)
    s0 = np.array([1.0, -0.3])
    s1 = run(integ, s0, 1).states[1]
    M = h * A
    taylor = sum(np.linalg.matrix_power(M, k) / math.factorial(k) for k in range(5))
    np.testing.assert_allclose(s1, taylor @ s0, rtol=1e-14, atol=1e-15)


def test_rk4_local_error_is_fifth_order_against_expm():
    s0 = np.array([1.0, -0.3])
    errs = []
    for h in (0.04, 0.02, 0.01):
        integ = RK4Integrator(linear_loop(), h, chunk=2, compile=False)
        s1 = run(integ, s0, 1).states[1]
        errs.append(np.linalg.norm(s1 - scipy.linalg.expm(A * h) @ s0))
    for e1, e2 in zip(errs, errs[1:]):
        assert 25 < e1 / e2 < 40  # 2^5 = 32


def test_rk4_global_accuracy_over_many_steps():
    h, N = 0.01, 300
    integ = RK4Integrator(linear_loop(), h, chunk=64, compile=False)
    s0 = np.array([1.0, -0.3])
    states = run(integ, s0, N).states
    for k in (0, 1, 77, 150, 300):
        np.testing.assert_allclose(states[k], scipy.linalg.expm(A * h * k) @ s0, rtol=0, atol=1e-8)


BACKENDS = [False] + ([True] if HAS_CC else [])


@pytest.mark.parametrize("compile", BACKENDS)
def test_divergence_is_located_at_the_first_offending_step(compile):
    h = 0.01
    integ = RK4Integrator(FakeLoop(1, lambda t, s: s), h, chunk=100, compile=compile)
    r = 1 + h + h ** 2 / 2 + h ** 3 / 6 + h ** 4 / 24
    k = math.ceil(math.log(1000.0) / math.log(r))
    with pytest.raises(SimulationDiverged) as exc:
        run(integ, np.array([1.0]), 2000, bound=1000.0)
    e = exc.value
    assert e.state_name == "x[0]" and e.step == k - 1
    assert e.time == pytest.approx(k * h, abs=1e-12)
    assert e.value > 1000 and "x[0]" in str(e) and f"{e.time:.6g}" in str(e)


@pytest.mark.parametrize("compile", BACKENDS)
def test_non_finite_state_and_guard(compile):
    h = 0.01
    nan_loop = FakeLoop(2, lambda t, s: ca.if_else(t >= 0.5, ca.vertcat(np.nan, 0), ca.vertcat(0, 0)))
    with pytest.raises(SimulationDiverged) as exc:
        run(RK4Integrator(nan_loop, h, chunk=30, compile=compile), np.zeros(2), 100)
    # step 49 starts at t = 0.49; its last stage (t_k + h = 0.5) is the first to give NaN
    assert exc.value.state_name == "x[0]" and exc.value.step == 49
    assert math.isnan(exc.value.value)
    # an infinite bound still stops at a non-finite state
    with pytest.raises(SimulationDiverged) as exc:
        run(RK4Integrator(nan_loop, h, chunk=30, compile=compile), np.zeros(2), 100,
            bound=math.inf)
    assert exc.value.step == 49 and exc.value.reason == "non-finite"
    g_loop = FakeLoop(1, lambda t, s: 0 * s, guard=lambda t: 0.3 - t)
    with pytest.raises(SimulationDiverged) as exc:
        run(RK4Integrator(g_loop, h, chunk=7, compile=compile), np.zeros(1), 100)
    assert exc.value.state_name == "ghat"
    assert exc.value.time == pytest.approx(0.29, abs=1e-12)  # stage t_k + h = 0.30 gives ĝ = 0


def test_chunk_size_does_not_change_the_numbers():
    a = simulate("design/trolley.json", "D+E", seed=1, T=0.01, chunk=7, compile=False)
    b = simulate("design/trolley.json", "D+E", seed=1, T=0.01, chunk=1000, compile=False)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.theta_g, b.theta_g)


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
@pytest.mark.parametrize("path,case,T", [("design/trolley.json", "B+D+E+F", 0.05),
                                         ("design/third_order.json", "C+D+E", 0.3)])
def test_compiled_equals_virtual_machine(path, case, T):
    """The compiled engine and CasADi's virtual machine give the same run to the last bit (docs/engine.md)."""
    c = simulate(path, case, seed=5, T=T, compile=True)
    v = simulate(path, case, seed=5, T=T, compile=False)
    assert c.backend == "compiled" and v.backend == "casadi-vm"
    for name in ("x", "xhat", "u", "theta_f", "theta_g", "v", "fhat", "ghat", "y_m", "y", "yd", "f", "g"):
        np.testing.assert_array_equal(getattr(c, name), getattr(v, name))  # to the last bit (docs/engine.md)
    assert c.metrics() == v.metrics()


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_compiled_run_is_the_virtual_machine_step_to_the_last_bit():
    # the compiled model repeats engine.step.rk4_step operation for operation: a stiff-ish nonlinear loop
    # with a time-varying input must give bitwise the same states and guards
    def rhs(t, s):
        return ca.vertcat(s[1], -40 * ca.sin(s[0]) - 0.3 * s[1] + ca.cos(7 * t), s[0] * s[1] - s[2])

    loop = FakeLoop(3, rhs, guard=lambda t: 2 + ca.sin(t))
    s0 = np.array([0.4, -1.0, 0.2])
    c = run(RK4Integrator(loop, 1e-3, compile=True), s0, 2500)
    v = run(RK4Integrator(loop, 1e-3, chunk=333, compile=False), s0, 2500)
    np.testing.assert_array_equal(c.states, v.states)
    np.testing.assert_array_equal(c.guard, v.guard)
    np.testing.assert_array_equal(c.held, v.held)


@pytest.mark.parametrize("compile", BACKENDS)
def test_signals_of_a_run_are_the_signals_function_on_its_grid(compile):
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.design import load_design

    design = load_design("design/trolley.json")
    cl = ClosedLoop(design)
    integ = RK4Integrator(cl, design.dt, chunk=64, compile=compile)
    N = 300
    rng = np.random.default_rng(3)
    noise = 0.01 * rng.standard_normal(N + 1)
    arrival = (rng.random(N + 1) < 0.7).astype(float)
    traj = integ.run(cl.initial_state(), 0.0, N, noise, arrival, design.x0[0], signals=True)
    t = design.dt * np.arange(N + 1)
    p = np.column_stack([noise, arrival, traj.held])
    # reference: the closed loop's own CasADi Function, point by point
    for k in (0, 1, 150, N):
        ref = cl.signals(t[k], traj.states[k], p[k])
        for name, value in zip(cl.signals.name_out(), ref):
            assert traj.signals[name][k] == pytest.approx(float(value), rel=1e-13, abs=1e-14), (name, k)
    again = integ.evaluate_signals(t, traj.states, p)
    for name in cl.signals.name_out():
        np.testing.assert_array_equal(traj.signals[name], again[name])


def test_run_refuses_short_inputs():
    integ = RK4Integrator(linear_loop(), 0.01, compile=False)
    with pytest.raises(ValueError, match="noise has 5 entries"):
        integ.run(np.zeros(2), 0.0, 10, np.zeros(5), np.ones(10), 0.0)
    with pytest.raises(ValueError, match="s0 has 3 entries"):
        integ.run(np.zeros(3), 0.0, 10, np.zeros(10), np.ones(10), 0.0)
    with pytest.raises(ValueError, match="no signals function"):
        integ.run(np.zeros(2), 0.0, 10, np.zeros(11), np.ones(11), 0.0, signals=True)


@pytest.mark.skipif(not HAS_CC, reason="no C compiler")
def test_refused_flags_fall_back_to_the_portable_ones():
    from fuzzyhinf.engine.compiler import PORTABLE_OPTIMIZATION_FLAGS

    integ = RK4Integrator(linear_loop(), 0.01, compile=True,
                          optimization_flags=("-O2", "--no-such-flag-for-fuzzyhinf"))
    assert integ.compile_flags == PORTABLE_OPTIMIZATION_FLAGS
    s = run(integ, np.array([1.0, 0.0]), 20).states
    s_vm = run(RK4Integrator(linear_loop(), 0.01, compile=False), np.array([1.0, 0.0]), 20).states
    np.testing.assert_array_equal(s, s_vm)


# the library cache (names, LRU, modes, load checks, pruning, the compiler): tests/test_libcache.py


@pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
def test_compiled_reference_grid_is_the_analytic_reference():
    """The C loop over the reference (case D's noise power) gives a ω^k sin(ωt + kπ/2) + offset exactly as the VM."""
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.design import load_design
    d = load_design("design/trolley.json").with_changes(
        {"simulation": {"T": 0.05, "reference": {"kind": "sine", "amplitude": 0.7, "omega": 3.1, "offset": 0.2}}})
    cl = ClosedLoop(d)
    q = cl.parameter_values()
    compiled = RK4Integrator(cl, d.dt, compile=True).reference_grid(d.steps, q)
    vm = RK4Integrator(cl, d.dt, compile=False).reference_grid(d.steps, q)
    t = d.dt * np.arange(d.steps + 1)
    analytic = [0.7 * np.sin(3.1 * t) + 0.2] + [0.7 * 3.1 ** k * np.sin(3.1 * t + k * math.pi / 2) for k in (1, 2)]
    assert compiled.shape == (3, d.steps + 1)
    assert np.array_equal(compiled, vm)
    assert np.allclose(compiled, np.array(analytic), rtol=0, atol=1e-13)
