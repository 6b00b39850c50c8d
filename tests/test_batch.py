"""RK4Integrator.run_batch: R runs in one call equal R single runs, bit for bit."""
import os

import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.engine import THREADS_ENV, RK4Integrator, SimulationDiverged, batch_threads, find_compiler

HAS_CC = find_compiler() is not None
needs_cc = pytest.mark.skipif(not HAS_CC, reason="no C compiler")
SIGNALS = ("y", "u", "ghat", "v")
BOUND = 1e6
#: One value change per run (fields the parameter column carries), the trolley design's own first.
CHANGES = [{}, {"controller": {"lambda": 0.005}}, {"controller": {"gamma": [3, 0.5]}},
           {"controller": {"K": [900, 55]}}, {"controller": {"K0": [2, 1]}},
           {"controller": {"lambda": 0.02, "gamma": [0.5, 4]}}, {"adaptation": {"M_g": 2000, "epsilon": 0.5}}]


@pytest.fixture(scope="module")
def trolley(short_trolley):
    return short_trolley


@pytest.fixture(scope="module")
def compiled(trolley):
    if not HAS_CC:
        pytest.skip("no C compiler")
    return RK4Integrator(trolley[0], trolley[1].dt, compile=True, lanes=True)  # blocks of runs in SIMD lanes


def batch_inputs(cl, design, changes, seed=3):
    """(s0, noise, arrival, held0, parameters) of one run per entry of ``changes``, all different."""
    rng = np.random.default_rng(seed)
    R, N = len(changes), design.steps
    s0 = np.tile(cl.initial_state(design), (R, 1))
    s0[:, :4] += rng.uniform(-0.2, 0.2, (R, 4))  # x(0) and x̂(0)
    noise = rng.normal(0.0, 1e-3, (R, N + 1))
    arrival = (rng.random((R, N + 1)) < 0.8).astype(float)
    q = np.stack([cl.parameter_values(design.with_changes(c)) for c in changes])
    return s0, noise, arrival, s0[:, 0].copy(), q


def single(integ, design, inputs, r):
    s0, noise, arrival, held0, q = inputs
    return integ.run(s0[r], 0.0, design.steps, noise[r], arrival[r], held0[r], bound=BOUND, parameters=q[r],
                     signals=True)


@needs_cc
@pytest.mark.parametrize("threads", [1, 2])
def test_every_row_of_a_batch_is_its_single_run_to_the_last_bit(trolley, compiled, threads):
    cl, design = trolley
    inputs = batch_inputs(cl, design, CHANGES)
    assert len({row.tobytes() for row in inputs[4]}) == len(CHANGES)  # the parameter columns differ
    batch = compiled.run_batch(inputs[0], 0.0, design.steps, *inputs[1:4], bound=BOUND, parameters=inputs[4],
                               signals=SIGNALS, threads=threads)
    assert not batch.diverged.any()
    assert (batch.step == -1).all() and np.isnan(batch.time).all()
    for r in range(len(CHANGES)):
        traj = single(compiled, design, inputs, r)
        np.testing.assert_array_equal(batch.final_states[r], traj.states[-1])
        for name in SIGNALS:
            assert batch.signals[name].shape == (len(CHANGES), design.steps + 1)
            np.testing.assert_array_equal(batch.signals[name][r], traj.signals[name])


def diverging_inputs(cl, design):
    """Runs 1 (ĝ ≤ 0 at step 3), 2 (x2 beyond the bound at step 3) and 4 (x(0) beyond it) diverge."""
    changes = [{}, {"controller": {"gamma": [1e9, 1e9]}}, {"controller": {"lambda": 1e-9}}, {},
               {}, {"controller": {"K": [900, 55]}}]
    s0, noise, arrival, held0, q = batch_inputs(cl, design, changes, seed=8)
    s0[4, 1] = 2 * BOUND
    return s0, noise, arrival, held0, q


@needs_cc
def test_a_diverging_run_is_recorded_and_the_others_finish(trolley, compiled):
    cl, design = trolley
    inputs = diverging_inputs(cl, design)
    batch = compiled.run_batch(inputs[0], 0.0, design.steps, *inputs[1:4], bound=BOUND, parameters=inputs[4],
                               signals=SIGNALS, threads=2)
    np.testing.assert_array_equal(batch.diverged, [False, True, True, False, True, False])
    assert list(batch.step) == [-1, 3, 3, -1, 0, -1]
    assert batch.state_name[1:3] == ["ghat", "x[1]"] and batch.state_name[4] == "x[1]"
    for r in range(6):
        if not batch.diverged[r]:
            traj = single(compiled, design, inputs, r)
            np.testing.assert_array_equal(batch.final_states[r], traj.states[-1])
            for name in SIGNALS:
                np.testing.assert_array_equal(batch.signals[name][r], traj.signals[name])
            continue
        with pytest.raises(SimulationDiverged) as raised:
            single(compiled, design, inputs, r)
        err, k = raised.value, batch.step[r]
        assert (err.step, err.time, err.state_name, err.value, err.reason) == \
            (k, batch.time[r], batch.state_name[r], batch.value[r], batch.reason[r])
        assert str(batch.error(r)) == str(err)
        for name in SIGNALS:  # points 0..k as the single run computes them, NaN afterwards
            row = batch.signals[name][r]
            assert np.isnan(row[k + 1:]).all()
            if r != 4:
                s0, noise, arrival, held0, q = inputs
                before = compiled.run(s0[r], 0.0, k, noise[r], arrival[r], held0[r], bound=BOUND, parameters=q[r],
                                      signals=True)
                np.testing.assert_array_equal(row[:k + 1], before.signals[name])
            else:
                assert np.isnan(row).all()
    assert batch.final_states[2, 1] == batch.value[2]  # the state at the end of the offending step
    np.testing.assert_array_equal(batch.final_states[4], inputs[0][4])


def test_the_virtual_machine_gives_the_same_rows(trolley, request):
    cl, design = trolley
    vm = RK4Integrator(cl, design.dt, chunk=128, compile=False)
    inputs = diverging_inputs(cl, design)
    batch = vm.run_batch(inputs[0], 0.0, design.steps, *inputs[1:4], bound=BOUND, parameters=inputs[4],
                         signals=SIGNALS)
    assert list(batch.step) == [-1, 3, 3, -1, 0, -1]
    for r in (0, 3, 5):
        traj = single(vm, design, inputs, r)
        np.testing.assert_array_equal(batch.final_states[r], traj.states[-1])
        for name in SIGNALS:
            np.testing.assert_array_equal(batch.signals[name][r], traj.signals[name])
    if HAS_CC:
        c = request.getfixturevalue("compiled").run_batch(
            inputs[0], 0.0, design.steps, *inputs[1:4], bound=BOUND, parameters=inputs[4], signals=SIGNALS)
        np.testing.assert_array_equal(batch.final_states, c.final_states)
        for name in SIGNALS:
            np.testing.assert_array_equal(batch.signals[name], c.signals[name])
        for field in ("diverged", "step", "time", "value"):
            np.testing.assert_array_equal(getattr(batch, field), getattr(c, field))
        assert batch.state_name == c.state_name


class LinearLoop:
    """s' = A s, no parameter column, no signals: the driver's FZH_NQ = FZH_NSIG = 0 build."""

    A = np.array([[0.0, 1.0], [-4.0, -0.5]])

    def __init__(self):
        t, s, p = ca.SX.sym("t"), ca.SX.sym("s", 2), ca.SX.sym("p", 3)
        self.stage = ca.Function("stage", [t, s, p], [ca.mtimes(ca.DM(self.A), s), ca.SX(1.0)])
        self.held_update = ca.Function("held", [s, p], [p[2]])
        self.state_size = 2
        self.state_names = ["x[0]", "x[1]"]


@pytest.mark.parametrize("compile", [pytest.param(True, marks=needs_cc), False])
def test_a_loop_without_parameters_or_signals(compile):
    integ = RK4Integrator(LinearLoop(), 0.01, chunk=16, compile=compile)
    s0 = np.array([[1.0, 0.0], [0.0, 1.0], [-2.0, 0.5]])
    batch = integ.run_batch(s0, 0.0, 50, np.zeros(50), np.ones(50), 0.0, bound=BOUND, signals=(), threads=3)
    assert batch.signals == {}
    for r in range(3):
        traj = integ.run(s0[r], 0.0, 50, np.zeros(50), np.ones(50), 0.0, bound=BOUND)
        np.testing.assert_array_equal(batch.final_states[r], traj.states[-1])


def test_thread_count_from_the_argument_the_environment_or_the_cores(monkeypatch):
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert batch_threads() == (os.cpu_count() or 1)
    assert batch_threads(0) == batch_threads(-1) == (os.cpu_count() or 1)
    monkeypatch.setenv(THREADS_ENV, " 3 ")
    assert batch_threads() == batch_threads(None) == batch_threads(0) == 3
    assert batch_threads(5) == 5  # an explicit count wins
    for raw in ("zero", "0", "-2", "1.5"):
        monkeypatch.setenv(THREADS_ENV, raw)
        with pytest.raises(ValueError, match=f"FUZZYHINF_THREADS = '{raw}'"):
            batch_threads()
    for bad in ("2", 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            batch_threads(bad)


def test_bad_batch_inputs_are_refused_with_the_argument_named(monkeypatch):
    integ = RK4Integrator(LinearLoop(), 0.01, compile=False)
    ok = dict(bound=BOUND, signals=())
    s0 = np.zeros((2, 2))
    with pytest.raises(ValueError, match=r"s0 has shape \(2,\)"):
        integ.run_batch(np.zeros(2), 0.0, 5, np.zeros(5), np.ones(5), 0.0, **ok)
    with pytest.raises(ValueError, match="noise has shape"):
        integ.run_batch(s0, 0.0, 5, np.zeros((3, 5)), np.ones(5), 0.0, **ok)
    with pytest.raises(ValueError, match="arrival has shape"):
        integ.run_batch(s0, 0.0, 5, np.zeros(5), np.ones(4), 0.0, **ok)
    with pytest.raises(ValueError, match="held0 has shape"):
        integ.run_batch(s0, 0.0, 5, np.zeros(5), np.ones(5), [0.0, 1.0, 2.0], **ok)
    with pytest.raises(ValueError, match="signals: unknown 'y'"):
        integ.run_batch(s0, 0.0, 5, np.zeros(6), np.ones(6), 0.0, bound=BOUND, signals=("y",))
    monkeypatch.setenv(THREADS_ENV, "many")
    with pytest.raises(ValueError, match="FUZZYHINF_THREADS"):
        integ.run_batch(s0, 0.0, 5, np.zeros(5), np.ones(5), 0.0, **ok)
