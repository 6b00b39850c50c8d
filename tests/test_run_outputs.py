"""What a run keeps (RK4Integrator.run's states, signals, metrics; out=): the same numbers as a full run.

The driver streams the signals through a ring of grid points transposed in
blocks, writes the trajectory in place or copies chosen state entries, and
reads the metrics' signals from the kept rows or its own: every way must give,
bit for bit, what the full run gives, on both backends, for horizons that are
not a multiple of the ring's block, with and without a divergence.
"""
from __future__ import annotations

import numpy as np
import pytest

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine import RK4Integrator, SimulationDiverged, find_compiler
from fuzzyhinf.scenarios import build_scenario

BACKENDS = [False] + ([True] if find_compiler() is not None else [])


@pytest.fixture(scope="module")
def trolley():
    design = load_design("design/trolley.json").with_changes({"simulation": {"T": 0.0501}})
    scenario = build_scenario(design, "D+E")
    run_design = scenario.apply_to_design(design)
    cl = ClosedLoop(run_design, scenario)
    N = run_design.steps
    rng = np.random.default_rng(7)
    inputs = (cl.initial_state(run_design), 0.0, N, 1e-3 * rng.standard_normal(N + 1),
              (rng.random(N + 1) < 0.8).astype(float), float(run_design.x0[0]))
    return cl, run_design, inputs


def _integrator(cl, design, compile, tmp_path_factory):
    return RK4Integrator(cl, design.dt, chunk=97, compile=compile, cache=tmp_path_factory.getbasetemp() / "cache")


@pytest.mark.parametrize("compile", BACKENDS)
def test_fewer_outputs_are_the_full_run_s_numbers(trolley, compile, tmp_path_factory):
    cl, design, args = trolley
    integ = _integrator(cl, design, compile, tmp_path_factory)
    assert args[2] % 32 != 31  # a last block the ring has not filled
    full = integ.run(*args, bound=1e6, signals=True, metrics=True)
    index = list(range(cl.state_size))[cl.slices["ubar"]] + list(range(cl.state_size))[cl.slices["theta_g"]]
    some = integ.run(*args, bound=1e6, signals=("v", "y"), metrics=True, states=index)
    assert list(some.signals) == ["v", "y"] and some.states.shape == (args[2] + 1, len(index))
    np.testing.assert_array_equal(some.states, full.states[:, index])
    np.testing.assert_array_equal(some.held, full.held)
    np.testing.assert_array_equal(some.guard, full.guard)
    for name in ("v", "y"):
        np.testing.assert_array_equal(some.signals[name], full.signals[name])
    np.testing.assert_array_equal(some.metrics, full.metrics)
    held = integ.run(*args, bound=1e6, states=[])  # no state entry: the held measurements and guards only
    assert held.states.shape == (args[2] + 1, 0)
    np.testing.assert_array_equal(held.held, full.held)
    np.testing.assert_array_equal(held.guard, full.guard)
    bare = integ.run(*args, bound=1e6, metrics=True, states=False)
    assert bare.states is None and bare.held is None and bare.signals is None
    np.testing.assert_array_equal(bare.metrics, full.metrics)  # the metrics' signals kept by the driver alone
    np.testing.assert_array_equal(full.metrics, integ.grid_metrics(full.signals))


@pytest.mark.parametrize("compile", BACKENDS)
def test_out_is_written_again_and_equals_a_fresh_run(trolley, compile, tmp_path_factory):
    cl, design, args = trolley
    integ = _integrator(cl, design, compile, tmp_path_factory)
    first = integ.run(*args, bound=1e6, signals=("y", "u"), metrics=True)
    keep = {k: v.copy() for k, v in first.signals.items()}
    q = cl.parameter_values(design).copy()
    q[cl.parameter_names.index("lambda")] *= 3.0
    fresh = integ.run(*args, bound=1e6, signals=("y", "u"), metrics=True, parameters=q)
    again = integ.run(*args, bound=1e6, signals=("y", "u"), metrics=True, parameters=q, out=first)
    assert again is first and again.signals["y"] is first.signals["y"]
    assert not np.array_equal(keep["y"], again.signals["y"])
    for name in ("y", "u"):
        np.testing.assert_array_equal(again.signals[name], fresh.signals[name])
    np.testing.assert_array_equal(again.states, fresh.states)
    np.testing.assert_array_equal(again.metrics, fresh.metrics)
    other = integ.run(*args, bound=1e6, signals=("y",), parameters=q, out=first)  # another layout: fresh arrays
    assert other is not first
    np.testing.assert_array_equal(other.signals["y"], fresh.signals["y"])


@pytest.mark.parametrize("compile", BACKENDS)
def test_a_diverging_run_with_few_outputs_stops_where_the_full_one_does(trolley, compile, tmp_path_factory):
    cl, design, args = trolley
    integ = _integrator(cl, design, compile, tmp_path_factory)
    q = cl.parameter_values(design).copy()
    q[[cl.parameter_names.index(n) for n in ("gamma[0]", "gamma[1]")]] = 1e9
    errors = []
    for options in ({"signals": True, "metrics": True}, {"signals": ("y",), "states": False, "metrics": True}):
        with pytest.raises(SimulationDiverged) as err:
            integ.run(*args, bound=1e6, parameters=q, **options)
        errors.append(err.value)
    assert (errors[0].step, errors[0].state_name, errors[0].value) == (errors[1].step, errors[1].state_name,
                                                                        errors[1].value)


@pytest.mark.parametrize("compile", BACKENDS)
def test_a_batch_written_into_out_equals_a_fresh_batch(trolley, compile, tmp_path_factory):
    cl, design, (s0, _, N, noise, arrival, held0) = trolley
    integ = _integrator(cl, design, compile, tmp_path_factory)
    R = 6
    S0, Q = np.tile(s0, (R, 1)), np.tile(cl.parameter_values(design), (R, 1))
    Q[:, cl.parameter_names.index("lambda")] *= np.linspace(0.5, 2.0, R)
    diverging = Q.copy()
    diverging[1, [cl.parameter_names.index(n) for n in ("gamma[0]", "gamma[1]")]] = 1e9
    options = dict(bound=1e6, signals=("y", "v"), metrics=True, threads=2)
    first = integ.run_batch(S0, 0.0, N, noise, arrival, held0, parameters=diverging, **options)
    assert first.diverged[1] and not first.diverged[0]
    fresh = integ.run_batch(S0, 0.0, N, noise, arrival, held0, parameters=Q, **options)
    again = integ.run_batch(S0, 0.0, N, noise, arrival, held0, parameters=Q, out=first, **options)
    assert again is first and not again.diverged.any() and again.state_name == [None] * R
    for name in ("y", "v"):
        np.testing.assert_array_equal(again.signals[name], fresh.signals[name])
    for field in ("final_states", "metrics", "step", "time", "value"):
        np.testing.assert_array_equal(getattr(again, field), getattr(fresh, field))
