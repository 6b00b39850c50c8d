"""Batches in SIMD lanes: every run's numbers equal its one-at-a-time run, bit for bit.

The scalar and the lane C come from one generator (fuzzyhinf.engine.csource) and one step description
(fuzzyhinf.engine.step); here each lane's run is compared with the same run alone and with CasADi's own
evaluation of the closed loop's Functions.  The lane libraries are built in the session's library cache
(tests/conftest.py), once per structure for all the xdist workers.
"""
import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.comparison import competitor_of
from fuzzyhinf.design import load_design
from fuzzyhinf.engine import RK4Integrator, find_compiler
from fuzzyhinf.engine.csource import LANE_PRELUDE, LANES, SCALAR_PRELUDE, UnsupportedOperation, sx_function
from fuzzyhinf.metrics import GRID_METRICS, GRID_SIGNALS, grid_metrics
from fuzzyhinf.scenarios import build_scenario

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
SIGNALS = ("y", "v", "ghat", "uh")


def loop(name, case, T=0.03, competitor=False):
    design = load_design(f"design/{name}.json").with_changes({"simulation": {"T": T}})
    if competitor:
        design = competitor_of(design)
    scenario = build_scenario(design, case)
    run_design = scenario.apply_to_design(design)
    return ClosedLoop(run_design, scenario), run_design


def inputs(cl, design, R, seed):
    """R different runs: initial states, step inputs, λ and γ per run; run 2's γ makes ĝ <= 0 within a few
    steps when R > 2 (not always for the competitor, whose adaptation differs)."""
    rng = np.random.default_rng(seed)
    N = design.steps
    s0 = np.tile(cl.initial_state(design), (R, 1))
    s0[:, :2] += rng.uniform(-0.1, 0.1, (R, 2))
    q = np.tile(cl.parameter_values(design), (R, 1))
    q[:, cl.parameter_names.index("lambda")] *= rng.uniform(0.5, 2.0, R)
    if R > 2:
        q[2, [cl.parameter_names.index(n) for n in ("gamma[0]", "gamma[1]")]] = 1e9
    noise = rng.normal(0.0, 1e-3, (R, N + 1))
    arrival = (rng.random((R, N + 1)) < 0.85).astype(float)
    return s0, noise, arrival, s0[:, 0].copy(), q


def same_batches(a, b):
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name])
    for field in ("final_states", "diverged", "step", "time", "value", "metrics"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert a.state_name == b.state_name and a.reason == b.reason


@needs_cc
@pytest.mark.parametrize("name, case, competitor", [("trolley", "D+F", False), ("third_order", "E", False),
                                                    ("rate_actuator", "H", False), ("trolley", "G", True),
                                                    ("third_order", "I", False), ("trolley", "J", False),
                                                    ("rate_actuator", "B+J", False)])
@pytest.mark.parametrize("R", [3, 5, 9])
def test_lane_blocks_equal_one_run_at_a_time(name, case, competitor, R):
    cl, design = loop(name, case, competitor=competitor)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True)
    assert integ.lanes == LANES
    s0, noise, arrival, held0, q = inputs(cl, design, R, seed=R)
    kwargs = dict(bound=1e6, parameters=q, signals=SIGNALS, metrics=True)
    lanes = integ.run_batch(s0, 0.0, design.steps, noise, arrival, held0, threads=2, **kwargs)
    alone = integ.run_batch(s0, 0.0, design.steps, noise, arrival, held0, threads=1, lanes=False, **kwargs)
    same_batches(lanes, alone)
    assert not lanes.diverged[[0, 1]].any()
    assert lanes.diverged[2] or competitor  # a lane that stops while the others go on
    run = integ.run(s0[1], 0.0, design.steps, noise[1], arrival[1], held0[1], bound=1e6, parameters=q[1],
                    signals=True, metrics=True)  # and the single run's own numbers
    np.testing.assert_array_equal(lanes.signals["y"][1], run.signals["y"])
    np.testing.assert_array_equal(lanes.metrics[1], run.metrics)


@needs_cc
def test_lanes_are_off_by_default_and_serve_a_sampled_controller():
    cl, design = loop("trolley", "A")
    assert RK4Integrator(cl, design.dt, compile=True).lanes == 0  # the default: off
    sampled = design.with_changes({"simulation": {"sampling": {"period": 4 * design.dt}}})
    scenario = build_scenario(sampled, "E")
    cl_s = ClosedLoop(sampled, scenario)
    integ = RK4Integrator(cl_s, design.dt, compile=True, lanes=True)
    assert integ.lanes == LANES
    s0, noise, arrival, held0, q = inputs(cl_s, sampled, 4, seed=1)
    kwargs = dict(bound=1e6, parameters=q, signals=SIGNALS, metrics=True)
    same_batches(integ.run_batch(s0, 0.0, sampled.steps, noise, arrival, held0, threads=1, **kwargs),
                 integ.run_batch(s0, 0.0, sampled.steps, noise, arrival, held0, threads=1, lanes=False, **kwargs))


def test_one_generator_writes_the_scalar_and_the_lane_c():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [ca.vertcat(x[0] * y + 3.0, ca.exp(x[1])), ca.if_else(x[0] < y, x[1], 0)])
    scalar, lane = sx_function(f, "f_s"), sx_function(f, "f_l", lanes=True)
    assert scalar.startswith("static void f_s(const double* restrict i0, const double* restrict i1, ")
    assert lane.startswith("static void f_l(const fzh_vu* restrict i0, const fzh_vu* restrict i1, ")
    for src in (scalar, lane):
        assert "0x1.8000000000000p+1" in src  # 3.0 exactly
    assert "= exp(v" in scalar and "[l] = exp(v" in lane
    assert "const int v" in scalar and "const fzh_iv v" in lane  # truth values stay ints / lane masks
    assert "? v" in scalar and "fzh_mask(" in lane
    with pytest.raises(UnsupportedOperation, match="not an SX Function"):
        mx = ca.MX.sym("m")
        sx_function(ca.Function("h", [mx], [2 * mx]), "h")
    with pytest.raises(UnsupportedOperation, match="OP_ERFINV"):
        sx_function(ca.Function("g", [y], [ca.erfinv(y)]), "g")


def _bits_equal(a, b) -> bool:
    """Equal to the last bit (−0.0 is not +0.0), NaN equal to NaN whatever its payload."""
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))


@needs_cc
def test_scalar_and_lane_arithmetic_keep_casadi_s_semantics_on_special_values(tmp_path):
    """NaN counts as true in if_else_zero, AND, OR and NOT; comparisons give 1.0/0.0; if_else's 0 is +0.0;
    sign keeps ±0 and NaN; each against CasADi's own evaluation, bit for bit."""
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    outs = [ca.if_else(a, b, 0), ca.logic_and(a, b), ca.logic_or(a, b), ca.logic_not(a), a <= b, ca.fmax(a, b),
            ca.fmin(a, b), ca.sqrt(b), 1 / a, a ** b, ca.sign(a), 2 * a, ca.if_else(a < b, 1.0, 0.0) * b,
            ca.atan2(a, b), ca.fmod(a, b), ca.copysign(a, b)]
    f = ca.Function("special", [a, b], [ca.vertcat(*outs)])
    n_out = len(outs)
    harness = SCALAR_PRELUDE + LANE_PRELUDE + sx_function(f, "f_s") + sx_function(f, "f_l", lanes=True) + f"""
void run(long n, const double* a, const double* b, double* out, double* out_l) {{  /* n a multiple of FZH_L */
  long i; int l, j;
  for (i = 0; i < n; ++i) f_s(a + i, b + i, out + i * {n_out});
  for (i = 0; i < n; i += FZH_L) {{
    fzh_vu A, B, O[{n_out}];
    for (l = 0; l < FZH_L; ++l) {{ A[l] = a[i + l]; B[l] = b[i + l]; }}
    f_l(&A, &B, O);
    for (l = 0; l < FZH_L; ++l) for (j = 0; j < {n_out}; ++j) out_l[(i + l) * {n_out} + j] = O[j][l];
  }}
}}
"""
    c, so = tmp_path / "special.c", tmp_path / "special.so"
    c.write_text(harness)
    subprocess.run([find_compiler(), "-O3", "-fno-tree-slp-vectorize", "-ffp-contract=off", "-march=native",
                    "-fPIC", "-shared", "-o", str(so), str(c), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    values = [np.nan, 0.0, -0.0, 1.0, -2.5, np.inf, -np.inf]
    pairs = [(u, v) for u in values for v in values]
    while len(pairs) % LANES:
        pairs.append(pairs[0])
    A, B = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    out, out_l = np.zeros((len(pairs), n_out)), np.zeros((len(pairs), n_out))
    P = ctypes.c_void_p
    lib.run(ctypes.c_long(len(pairs)), P(A.ctypes.data), P(B.ctypes.data), P(out.ctypes.data), P(out_l.ctypes.data))
    for k, (u, v) in enumerate(pairs):
        ref = np.array(f(u, v)).ravel()  # CasADi's own evaluation
        assert _bits_equal(out[k], ref), ("scalar", u, v, out[k], ref)
        assert _bits_equal(out_l[k], ref), ("lanes", u, v, out_l[k], ref)


@needs_cc
def test_grid_signals_are_what_the_batch_metrics_read():
    """The signals the lane batch's metrics read (GRID_SIGNALS) are the run's §9 errors and inputs, taken
    from its states (ê1 = y_d − x̂1, ẽ1 = x̂1 − y, y = x1, u = ū1), and the metrics are grid_metrics of them."""
    cl, design = loop("trolley", "D+E", T=0.02)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True)
    R, N = 4, design.steps
    s0, noise, arrival, held0, q = inputs(cl, design, R, seed=9)
    batch = integ.run_batch(s0, 0.0, N, noise, arrival, held0, bound=1e6, parameters=q, signals=GRID_SIGNALS,
                            metrics=True, lanes=True, threads=2)
    assert list(batch.diverged) == [False, False, True, False]  # run 2's γ = 1e9 drives ĝ <= 0
    t = design.dt * np.arange(N + 1)
    for r in (0, 1, 3):
        run = integ.run(s0[r], 0.0, N, noise[r], arrival[r], held0[r], bound=1e6, parameters=q[r], signals=True)
        sig = {k: batch.signals[k][r] for k in GRID_SIGNALS}
        xhat1, x1 = cl.block(run.states, "xhat")[:, 0], cl.block(run.states, "x")[:, 0]
        assert np.array_equal(sig["ehat1"], sig["yd"] - xhat1) and np.array_equal(sig["etilde1_true"], xhat1 - sig["y"])
        assert np.array_equal(sig["y"], x1) and np.array_equal(sig["u"], cl.block(run.states, "ubar")[:, 0])
        assert np.array_equal(sig["v"], run.signals["v"]) and np.array_equal(sig["yd"], run.signals["yd"])
        values = grid_metrics(t, {k: s[np.newaxis] for k, s in sig.items()}, design.dt)
        assert _bits_equal(batch.metrics[r], np.array([values[k][0] for k in GRID_METRICS]))


@needs_cc
@pytest.mark.parametrize("case", ["D", "E", "D+E", "D+F"])
def test_draws_in_the_batch_threads_are_scenario_sample_s(case):
    """run_batch(draws=...): each run draws its ν and arrivals with NumPy's C functions, as Scenario.sample."""
    cl, design = loop("trolley", case, T=0.02)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True)
    if not integ.batch_draws:
        pytest.skip("NumPy's random library (libnpyrandom.a) is not installed")
    N, R, seeds = design.steps, 6, [7, 8, 9, 10, 11, 12]
    s0, _, _, held0, q = inputs(cl, design, R, seed=4)
    scenario = build_scenario(design, case)
    yd = integ.reference_grid(N, q[0])[0]
    drawn = [scenario.sample(np.random.default_rng(s), N, yd) for s in seeds]
    sigma, p = scenario.draw_parameters(yd)
    assert (sigma is not None) == ("D" in case) and (p is not None) == ("E" in case)
    nan = float("nan")
    for lanes in (True, False):
        kwargs = dict(bound=1e6, parameters=q, signals=SIGNALS + ("ym",), metrics=True, threads=2, lanes=lanes)
        given = integ.run_batch(s0, 0.0, N, np.array([d[0] for d in drawn]), np.array([d[1] for d in drawn]), held0,
                                **kwargs)
        generators = [np.random.default_rng(s).bit_generator for s in seeds]
        own = integ.run_batch(s0, 0.0, N, None, None, held0, **kwargs,
                              draws=(generators, [nan if sigma is None else sigma] * R, [nan if p is None else p] * R))
        same_batches(given, own)


@needs_cc
def test_draws_are_refused_where_they_cannot_be_made():
    cl, design = loop("trolley", "D", T=0.01)
    vm = RK4Integrator(cl, design.dt, compile=False)
    s0 = np.tile(cl.initial_state(design), (2, 1))
    generators = [np.random.default_rng(s).bit_generator for s in (1, 2)]
    with pytest.raises(ValueError, match="cannot draw"):
        vm.run_batch(s0, 0.0, design.steps, None, None, s0[:, 0], bound=1e6, draws=(generators, [0.1] * 2, [0.9] * 2))
    integ = RK4Integrator(cl, design.dt, compile=True)
    if integ.batch_draws:
        with pytest.raises(ValueError, match="expected 2 bit generators"):
            integ.run_batch(s0, 0.0, design.steps, None, None, s0[:, 0], bound=1e6,
                            draws=(generators[:1], [0.1] * 2, [0.9] * 2))


@needs_cc
def test_a_random_library_that_does_not_link_leaves_the_draws_to_python(tmp_path, monkeypatch):
    from fuzzyhinf.engine import native

    bogus = tmp_path / "libnpyrandom.a"
    bogus.write_bytes(b"not an archive")
    monkeypatch.setattr(native, "numpy_random_library", lambda: bogus)
    cl, design = loop("trolley", "D", T=0.01)
    integ = RK4Integrator(cl, design.dt, compile=True, cache=tmp_path / "cache")
    assert integ.backend == "compiled" and not integ.batch_draws
