"""Batches in SIMD lanes (fuzzyhinf.lanes): every run's numbers equal its one-at-a-time run, bit for bit."""
import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.comparison import competitor_of
from fuzzyhinf.design import load_design
from fuzzyhinf.integrator import RK4Integrator, find_compiler
from fuzzyhinf.lanes import LANES, lane_source
from fuzzyhinf.metrics import GRID_SIGNALS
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
                                                    ("third_order", "I", False)])
@pytest.mark.parametrize("R", [3, 5, 9])
def test_lane_blocks_equal_one_run_at_a_time(name, case, competitor, R, tmp_path_factory):
    cl, design = loop(name, case, competitor=competitor)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True, cache=tmp_path_factory.getbasetemp() / "lanes")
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
def test_no_lane_functions_for_a_sampled_controller_or_without_the_option(tmp_path):
    cl, design = loop("trolley", "A")
    assert RK4Integrator(cl, design.dt, compile=True, cache=tmp_path).lanes == 0  # the default: off
    sampled = design.with_changes({"simulation": {"sampling": {"period": 10 * design.dt}}})
    cl_s = ClosedLoop(sampled, build_scenario(sampled, "A"))
    assert RK4Integrator(cl_s, design.dt, compile=True, cache=tmp_path, lanes=True).lanes == 0


def test_lane_source_writes_each_operation_and_refuses_what_it_lacks():
    x, y = ca.SX.sym("x", 2), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [ca.vertcat(x[0] * y + 3.0, ca.exp(x[1])), ca.if_else(x[0] < y, x[1], 0)])
    src = lane_source(f, "lane_f")
    assert src.startswith("static __attribute__((noinline)) void lane_f(")
    assert "a2 = a0 * a1;" in src and "fzh_splat(0x1.8000000000000p+1)" in src  # 3.0 exactly
    assert "= exp(a2[l]);" in src and "fzh_bool(a0 < a1)" in src and "fzh_mask(a0 != fzh_splat(0.), a2)" in src
    assert "if (res[1]) res[1][0] = a0;" in src
    assert lane_source(ca.Function("g", [y], [ca.sign(y)]), "lane_g") is None  # no lane version of sign
    mx = ca.MX.sym("m")
    assert lane_source(ca.Function("h", [mx], [2 * mx]), "lane_h") is None  # not an SX Function


@needs_cc
def test_lane_arithmetic_keeps_casadi_s_semantics_on_special_values(tmp_path):
    """NaN counts as true in if_else_zero, AND and OR; comparisons give 1.0/0.0; 0 is +0.0."""
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    outs = [ca.if_else(a, b, 0), ca.logic_and(a, b), ca.logic_or(a, b), ca.logic_not(a), a <= b, ca.fmax(a, b),
            ca.fmin(a, b), ca.sqrt(b), 1 / a, a ** b]
    f = ca.Function("special", [a, b], [ca.vertcat(*outs)])
    values = [np.nan, 0.0, -0.0, 1.0, -2.5, np.inf]
    pairs = [(u, v) for u in values for v in values]
    src = lane_source(f, "lane_special")
    assert src is not None
    import ctypes
    import subprocess
    from fuzzyhinf.lanes import LANE_PRELUDE
    n_out = len(outs)
    harness = LANE_PRELUDE + src + f"""
void run(long n, const double* a, const double* b, double* out) {{  /* n a multiple of FZH_L */
  long i; int l;
  for (i = 0; i < n; i += FZH_L) {{
    fzh_vm A, B, O[{n_out}];
    const fzh_vm* arg[2] = {{&A, &B}};
    fzh_vm* res[1] = {{O}};
    for (l = 0; l < FZH_L; ++l) {{ A[l] = a[i + l]; B[l] = b[i + l]; }}
    lane_special(arg, res);
    for (l = 0; l < FZH_L; ++l) {{ int j; for (j = 0; j < {n_out}; ++j) out[(i + l) * {n_out} + j] = O[j][l]; }}
  }}
}}
"""
    c, so = tmp_path / "special.c", tmp_path / "special.so"
    c.write_text("#include <math.h>\n" + harness)
    subprocess.run([find_compiler(), "-O3", "-ffp-contract=off", "-march=native", "-fPIC", "-shared", "-o",
                    str(so), str(c), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    while len(pairs) % LANES:
        pairs.append(pairs[0])
    A = np.array([p[0] for p in pairs])
    B = np.array([p[1] for p in pairs])
    out = np.zeros((len(pairs), n_out))
    P = ctypes.c_void_p
    lib.run(ctypes.c_long(len(pairs)), P(A.ctypes.data), P(B.ctypes.data), P(out.ctypes.data))
    for k, (u, v) in enumerate(pairs):
        ref = np.array(f(u, v)).ravel()  # CasADi's own evaluation
        assert np.array_equal(out[k].view(np.int64), ref.view(np.int64)) or \
            np.array_equal(out[k], ref, equal_nan=True), (u, v, out[k], ref)


def test_grid_signals_are_what_the_batch_metrics_read():
    assert GRID_SIGNALS == ("y", "yd", "ehat1", "etilde1_true", "u", "v")


@needs_cc
@pytest.mark.parametrize("case", ["D", "E", "D+E", "D+F"])
def test_draws_in_the_batch_threads_are_scenario_sample_s(case, tmp_path_factory):
    """run_batch(draws=...): each run draws its ν and arrivals with NumPy's C functions, as Scenario.sample."""
    cl, design = loop("trolley", case, T=0.02)
    integ = RK4Integrator(cl, design.dt, compile=True, lanes=True, cache=tmp_path_factory.getbasetemp() / "lanes")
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
def test_draws_are_refused_where_they_cannot_be_made(tmp_path):
    cl, design = loop("trolley", "D", T=0.01)
    vm = RK4Integrator(cl, design.dt, compile=False)
    s0 = np.tile(cl.initial_state(design), (2, 1))
    generators = [np.random.default_rng(s).bit_generator for s in (1, 2)]
    with pytest.raises(ValueError, match="cannot draw"):
        vm.run_batch(s0, 0.0, design.steps, None, None, s0[:, 0], bound=1e6, draws=(generators, [0.1] * 2, [0.9] * 2))
    integ = RK4Integrator(cl, design.dt, compile=True, cache=tmp_path)
    if integ.batch_draws:
        with pytest.raises(ValueError, match="expected 2 bit generators"):
            integ.run_batch(s0, 0.0, design.steps, None, None, s0[:, 0], bound=1e6,
                            draws=(generators[:1], [0.1] * 2, [0.9] * 2))


@needs_cc
def test_a_random_library_that_does_not_link_leaves_the_draws_to_python(tmp_path, monkeypatch):
    from fuzzyhinf import integrator

    bogus = tmp_path / "libnpyrandom.a"
    bogus.write_bytes(b"not an archive")
    monkeypatch.setattr(integrator, "numpy_random_library", lambda: bogus)
    cl, design = loop("trolley", "D", T=0.01)
    integ = RK4Integrator(cl, design.dt, compile=True, cache=tmp_path / "cache")
    assert integ.backend == "compiled" and not integ.batch_draws
