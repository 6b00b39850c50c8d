"""simulate(): the shipped designs, the cases, seeds, Result I/O (spec §7–§10)."""
import json
import math

import numpy as np
import pytest

from fuzzyhinf.design import DesignError, load_design, parse_design
from fuzzyhinf.engine import SimulationDiverged
from fuzzyhinf.errors import OptionError
from fuzzyhinf.simulation import Result, simulate

TROLLEY = "design/trolley.json"
THIRD = "design/third_order.json"


def test_trolley_case_a_full_horizon_tracks_the_step():
    r = simulate(TROLLEY, "A")
    assert r.t.shape == (10001,) and r.t[-1] == pytest.approx(1.0)
    assert r.MSE < 0.2 and r.MSEtilde < 0.01
    assert r.Ts is not None and r.Ts < 1.0
    assert abs(r.y[-1] - 1.0) < 0.02
    assert np.isfinite(r.v).all() and (r.ghat > 0).all()


def test_third_order_model_form_full_horizon_tracks_the_step():
    r = simulate(THIRD, "A")
    assert r.observer_form == "model"
    assert r.t[-1] == pytest.approx(10.0)
    assert r.MSE < 0.05 and r.Ts is not None and r.Ts < 5.0
    assert abs(r.y[-1] - 1.0) < 1e-3
    assert (r.theta_g >= 0.2 - 1e-6).all()


def test_third_order_error_form_diverges_as_section_7_predicts():
    with pytest.raises(SimulationDiverged) as exc:
        simulate(THIRD, "A", observer_form="error")
    e = exc.value
    assert 0 < e.time < 1.0
    assert e.state_name
    assert f"{e.time:.6g}" in str(e)
    # the virtual machine (checked chunk by chunk) locates the same step, state and value
    with pytest.raises(SimulationDiverged) as vm:
        simulate(THIRD, "A", observer_form="error", compile=False)
    assert (vm.value.time, vm.value.step, vm.value.state_name) == (e.time, e.step, e.state_name)
    assert vm.value.value == e.value or (math.isnan(vm.value.value) and math.isnan(e.value))


def _dead_zone(u, m_r, m_l, b_r, b_l):
    """Spec §8 F written out with NumPy: D(u)."""
    return np.where(u >= b_r, m_r * (u - b_r), np.where(u <= b_l, m_l * (u - b_l), 0.0))


@pytest.mark.parametrize("path,T", [(TROLLEY, 0.2), (THIRD, 1.0)])
@pytest.mark.parametrize("case", list("ABCDEFG"))
def test_every_case_does_what_spec_8_says(path, T, case):
    """Each case's disturbance, noise, loss, dead-zone and gain change, seen in the run's own signals and
    checked against spec §8 written out here (NumPy), not against the package."""
    d = load_design(path)
    r = simulate(d, case, T=T, seed=5)
    assert r.case == case and np.isfinite(r.x).all() and np.isfinite(r.v).all()
    cs, sig, t = d.cases, r.signals, r.t
    if case in "AFG":
        np.testing.assert_array_equal(sig["d"], 0.0)
        np.testing.assert_array_equal(r.y_m, r.y)
    if case == "B":
        sec = cs["sine_disturbance"]
        np.testing.assert_allclose(sig["d"], float(sec["amplitude"]) * np.sin(float(sec["omega"]) * t), atol=1e-12)
    if case == "C":
        sec = cs["pulse_disturbance"]
        inside = (t >= float(sec["start"])) & (t <= float(sec["end"]))
        np.testing.assert_array_equal(sig["d"], np.where(inside, float(sec["amplitude"]), 0.0))
    if case == "D":  # σ² = mean(y_d²) / 10^(SNR/10)
        sigma = math.sqrt(np.mean(r.yd ** 2) / 10 ** (float(cs["noise"]["snr_db"]) / 10))
        noise = r.y_m - r.y
        assert abs(noise.std() / sigma - 1) < 0.1 and abs(noise.mean()) < 0.1 * sigma
    if case == "E":  # arrivals with probability p; a lost sample holds the last one that arrived
        p = float(cs["data_loss"]["arrival_probability"])
        arrived = sig["arrival"] > 0.5
        assert abs(arrived.mean() - p) < 4 * math.sqrt(p * (1 - p) / arrived.size) + 1e-3
        lost = np.flatnonzero(~arrived)
        lost = lost[lost > 0]
        np.testing.assert_array_equal(r.y_m[lost], sig["held"][lost])
    if case == "F":
        dz = cs["dead_zone"]
        np.testing.assert_array_equal(sig["u_plant"], _dead_zone(r.u[:, 0], *(float(dz[k]) for k in
                                                                               ("m_r", "m_l", "b_r", "b_l"))))
    if case == "G":  # every gain, α and λ × 0.9 as written: the run is case A of that design
        from fuzzyhinf.design import sensitivity_variant
        lowered = simulate(sensitivity_variant(d, "0.9"), "A", T=T, seed=5)
        np.testing.assert_array_equal(r.y, lowered.y)
        assert r.y.tobytes() != simulate(d, "A", T=T, seed=5).y.tobytes()



def test_combined_cases_and_case_g_gains():
    r = simulate(TROLLEY, ["D", "F"], T=0.05)
    assert r.case == "D+F"
    assert np.any(r.y_m != r.y)  # noise present
    assert np.any(r.signals["u_plant"] != r.u[:, 0])  # dead-zone present
    g = simulate(TROLLEY, "G", T=0.05)
    a = simulate(TROLLEY, "A", T=0.05)
    assert not np.array_equal(g.x, a.x)


def test_seeds_identical_and_different():
    a = simulate(TROLLEY, "D+E", seed=11, T=0.05)
    b = simulate(TROLLEY, "D+E", seed=11, T=0.05)
    c = simulate(TROLLEY, "D+E", seed=12, T=0.05)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.y_m, b.y_m)
    assert not np.array_equal(a.y_m, c.y_m)
    assert not np.array_equal(a.x, c.x)


def test_data_loss_hold_semantics():
    r = simulate(TROLLEY, "E", seed=3, T=0.05)
    arrival = r.signals["arrival"]
    assert 0 < arrival.mean() < 1
    last = r.y[0]  # before any arrival the controller holds y(0) (docs/simulation.md)
    for i in range(r.t.size):
        if arrival[i]:
            assert r.y_m[i] == r.y[i]
            last = r.y[i]
        else:
            assert r.y_m[i] == last
    z = simulate(TROLLEY, "E", seed=3, T=0.05, on_loss="zero")
    assert (z.y_m[arrival == 0] == 0).all()


def test_noise_level_matches_the_snr():
    r = simulate(TROLLEY, "D", seed=0, T=0.5)
    nu = r.y_m - r.y
    assert np.std(nu) == pytest.approx(0.01, rel=0.05)  # P_s = 1, 40 dB


def test_result_shapes_save_pandas_summary(tmp_path):
    r = simulate(TROLLEY, "A", T=0.01)
    N = 100
    assert r.x.shape == (N + 1, 2) and r.u.shape == (N + 1, 1) and r.theta_f.shape == (N + 1, 27)
    assert r.v.shape == (N + 1,) and np.isfinite(r.v[-1])
    path = r.save(tmp_path / "run.npz")
    with np.load(path) as data:
        for k in Result.ARRAYS:
            np.testing.assert_array_equal(data[k], getattr(r, k))
        assert float(data["MSE"]) == r.MSE and np.isnan(data["Ts"]) and not bool(data["settled"])
        assert str(data["case"]) == "A" and str(data["design"]) == "trolley"
    df = r.to_pandas()
    assert list(df.columns[:3]) == ["y", "y_m", "yd"] and len(df) == N + 1 and "xhat2" in df
    s = json.loads(json.dumps(r.summary()))
    assert s["case"] == "A" and s["diverged"] is False and s["Ts"] is None and set(
        ["MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts", "design", "seed"]) <= set(s)


def test_bad_inputs_are_design_or_option_errors():
    with pytest.raises(OptionError) as exc:
        simulate(TROLLEY, "Q")
    assert exc.value.field == "case"
    with pytest.raises(OptionError) as exc:
        simulate(TROLLEY, "A", T=-1.0)  # the keyword is refused as the design's simulation.T would be, by name
    assert exc.value.field == "T"
    with pytest.raises(OptionError) as exc:
        simulate(TROLLEY, "A", observer_form="kalman")
    doc = load_design(TROLLEY).to_document()
    del doc["cases"]
    with pytest.raises(DesignError) as exc:
        simulate(parse_design(doc), "H")  # B-G have defaults (spec §8); saturation has none
    assert exc.value.field == "cases.saturation"


def test_projection_drift_against_the_numpy_reference():
    """The v1 projection acts inside the RK4 stages only: a discrete step can leave the M_f ball, tangential
    steps drift outward (docs/simulation.md).  The drift is the spec's, not an artefact: the independent NumPy
    closed loop of tests/reference_numpy.py drifts by the same amount; the v2 step projection removes it."""
    from reference_numpy import Reference
    d = load_design(TROLLEY).with_changes({"controller": {"gamma": [1e7, 2]}, "adaptation": {
        "M_f": 0.5, "g_regressor": "spec", "step_projection": False}, "simulation": {"T": 0.05}})
    r = simulate(d, "A")
    ref = Reference(d.to_document()).run(d.steps)
    pkg_norm, ref_norm = np.linalg.norm(r.theta_f, axis=1), np.linalg.norm(ref["theta_f"], axis=1)
    assert ref_norm.max() > 0.5 * 1.001  # the reference leaves the ball too
    np.testing.assert_allclose(pkg_norm, ref_norm, rtol=1e-9, atol=1e-12)
    # the v2 step projection removes the drift: the bound holds on the grid to rounding
    on = simulate(d.with_changes({"adaptation": {"step_projection": True}}), "A")
    norms = np.linalg.norm(on.theta_f, axis=1)
    assert norms.max() <= 0.5 * (1 + 1e-12) and norms.max() >= 0.5 * (1 - 1e-12)


@pytest.mark.parametrize("law", ["spec", "filtered_product"])
def test_step_projection_keeps_every_bound_on_the_grid(law):
    # spec v2 §6: after every step |θ_f| ≤ M_f, θ_g,i ≥ ε and |θ_g| ≤ M_g, as equalities to rounding;
    # the runs are chosen so that all three retractions are active on many grid points
    d = load_design(TROLLEY).with_changes({
        "controller": {"gamma": [1e6, 1e7]},
        "adaptation": {"M_f": 5, "M_g": 780, "epsilon": 140, "g_regressor": law, "step_projection": True},
        "simulation": {"xhat0": [2.5, 1.2]},
    })
    r = simulate(d, "A", T=0.3)
    nf = np.linalg.norm(r.theta_f, axis=1)
    ng = np.linalg.norm(r.theta_g, axis=1)
    assert nf.max() <= 5 * (1 + 1e-12) and r.theta_g.min() >= 140 and ng.max() <= 780 * (1 + 1e-12)
    assert (nf >= 5 * (1 - 1e-12)).sum() > 100                   # on the θ_f sphere
    assert (r.theta_g == 140).any(axis=1).sum() > 100            # components held at ε exactly
    assert (ng >= 780 * (1 - 1e-12)).sum() > 10                  # on the θ_g sphere
    off = simulate(d.with_changes({"adaptation": {"step_projection": False}}), "A", T=0.3)
    assert np.linalg.norm(off.theta_f, axis=1).max() > 5 * (1 + 1e-6)  # without it the bound is left


def test_projection_under_adversarial_gains():
    # γ 10^5 times the design's, bounds far below where the laws go, the rules alone (v1).
    # (With γ1 = 1e7 the tangential RK4 steps at the sphere |θ_f| = M_f drift outward by
    # ≈ h²|θ_f'|²/(2 M_f) per step, which accumulates; see docs/simulation.md.)
    d = load_design(TROLLEY).with_changes({
        "controller": {"gamma": [1e5, 2e5]},
        "adaptation": {"M_f": 0.5, "M_g": 900, "epsilon": 100, "g_regressor": "spec", "step_projection": False},
    })
    r = simulate(d, "A", T=0.1)
    step_f = np.abs(np.diff(np.linalg.norm(r.theta_f, axis=1))).max()
    assert np.linalg.norm(r.theta_f, axis=1).max() > 0.5 - step_f - 1e-9  # the bound was reached
    assert (np.linalg.norm(r.theta_f, axis=1) <= 0.5 + step_f + 1e-12).all()
    step_g = np.abs(np.diff(r.theta_g, axis=0)).max()
    assert r.theta_g.min() < 150  # it moved
    assert (r.theta_g >= 100 - step_g - 1e-12).all()
    assert (np.linalg.norm(r.theta_g, axis=1) <= 900 + np.abs(np.diff(np.linalg.norm(r.theta_g, axis=1))).max()
            + 1e-9).all()


def test_build_cache_is_bounded_and_reused(monkeypatch):
    from fuzzyhinf import builds as sim
    sim.clear_build_cache()
    monkeypatch.setattr(sim._BUILDS, "size", 2)
    base = load_design(TROLLEY)
    # the observer form and the θ_g regressor shape the equations: each of these is a build of its own
    designs = [base, base.with_changes({"controller": {"observer_form": "model"}}),
               base.with_changes({"adaptation": {"g_regressor": "spec"}})]
    first = simulate(designs[0], "A", T=0.001)
    assert sim.cached_builds() == 1
    simulate(designs[0], "A", T=0.002)  # another horizon: the same build
    assert sim.cached_builds() == 1
    for d in designs[1:]:
        simulate(d, "A", T=0.001)
    assert sim.cached_builds() == 2  # the least recently used (α = 20) was evicted
    again = simulate(designs[0], "A", T=0.001)
    np.testing.assert_array_equal(again.y, first.y)
    sim.clear_build_cache()


def test_a_sweep_over_values_shares_one_build_and_gives_each_designs_numbers():
    # K, K0, λ, γ, Q0, the bounds and the initial values are inputs of the compiled loop, not constants
    from fuzzyhinf import simulation as sim
    base = load_design(TROLLEY)
    variants = [base.with_changes(ch) for ch in (
        {"controller": {"lambda": 0.02}},
        {"controller": {"gamma": [3, 1], "K": [900, 70], "K0": [2, 3]}},
        {"controller": {"Q0": [[2, 0], [0, 1]]}, "adaptation": {"M_f": 0.5, "theta_g0": 140, "epsilon": 120}},
        {"simulation": {"x0": [1.5, 0], "xhat0": [1, 0]}},
    )]
    sim.clear_build_cache()
    shared = [simulate(d, "A", T=0.05) for d in [base] + variants]
    assert sim.cached_builds() == 1
    for d, got in zip(variants, shared[1:]):
        sim.clear_build_cache()
        alone = simulate(d, "A", T=0.05)  # built from this design: nothing of the cached build's leaks in
        np.testing.assert_array_equal(got.y, alone.y)
        np.testing.assert_array_equal(got.theta_g, alone.theta_g)
        np.testing.assert_array_equal(got.signals["us"], alone.signals["us"])
        assert not np.array_equal(got.y, shared[0].y) or not np.array_equal(got.v, shared[0].v)
    sim.clear_build_cache()


@pytest.mark.parametrize("path", [TROLLEY, "design/third_order.json"])
def test_filtered_product_regressor_changes_little_with_the_papers_gamma(path):
    # docs/simulation.md: with γ2 = 2 (trolley) and 1 (third order) both θ_g regressors give the
    # same metrics to within 0.02 % in case A
    d = load_design(path)
    spec = simulate(d.with_changes({"adaptation": {"g_regressor": "spec"}}), "A")
    product = simulate(d.with_changes({"adaptation": {"g_regressor": "filtered_product"}}), "A")
    if path == TROLLEY:  # spec §6: "< 1e-6 in y (trolley, case A)"
        assert 0 < np.abs(spec.y - product.y).max() < 1e-6
    assert not np.array_equal(spec.theta_g, product.theta_g)  # the laws differ ...
    for key in ("MSE", "MSEhat", "J1", "J2", "Ts"):  # ... the metrics hardly
        assert product.metrics()[key] == pytest.approx(spec.metrics()[key], rel=2e-4), key


def test_build_memo_is_thread_safe_and_hands_every_thread_the_stored_build(monkeypatch):
    # two threads that miss the memo at the same moment both build; both must get the one build
    # that was stored (the old memo returned each thread its own and kept an arbitrary one)
    import threading
    import time

    from fuzzyhinf import builds as sim
    from fuzzyhinf.scenarios import build_scenario
    sim.clear_build_cache()
    real = sim.ClosedLoop

    def slow(*args, **kwargs):
        time.sleep(0.2)  # both threads are inside the build now
        return real(*args, **kwargs)

    monkeypatch.setattr(sim, "ClosedLoop", slow)
    d = load_design(TROLLEY)
    scenario = build_scenario(d, "A")
    got, barrier = [None, None], threading.Barrier(2)

    def worker(i):
        barrier.wait()
        got[i] = sim._build(d, scenario, d.observer_form, 1000, None, None)

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert got[0] is got[1] and sim.cached_builds() == 1
    sim.clear_build_cache()


def _trolley_f_g(r, m, k, f):
    """The trolley's f and g (spec §10) from a run's states, by hand."""
    return -(k / m) * r.x[:, 0] - (f / m) * r.x[:, 1] + (k / m) * r.u[:, 0], np.full(r.t.size, f / m)


@pytest.mark.parametrize("case", ["A", "B+C"])
def test_a_sweep_over_plant_reference_disturbance_and_initial_values_shares_one_build(case):
    # issue #8 item 1: plant parameters, the reference value, the disturbance amplitudes and the
    # initial states are run-time values of one build; each run is that design's own run
    from fuzzyhinf import simulation as sim
    base = load_design(TROLLEY)
    changes = [
        {"plant": {"params": {"m": 1.2}}},
        {"plant": {"params": {"k": 7.5, "f": 160.0}}},
        {"simulation": {"reference": {"kind": "step", "value": 0.6}}},
        {"cases": {"sine_disturbance": {"amplitude": 1.0}, "pulse_disturbance": {"amplitude": -0.5}}},
        {"simulation": {"x0": [1.5, 0.2], "xhat0": [1.0, 0.1], "u0": [0.3]}},
    ]
    designs = [base] + [base.with_changes(ch) for ch in changes]
    sim.clear_build_cache()
    shared = [simulate(d, case, T=0.05) for d in designs]
    assert sim.cached_builds() == 1
    for d, got in zip(designs, shared):
        p = {"m": 1.0, "k": 10.0, "f": 200.0, **d.plant_params}
        f, g = _trolley_f_g(got, p["m"], p["k"], p["f"])
        np.testing.assert_allclose(got.f, f, rtol=1e-13, atol=1e-9)
        np.testing.assert_array_equal(got.g, g)
        assert (got.yd == d.reference["value"]).all()
        if case == "B+C":
            cases = d.document["cases"]
            t = got.t
            want = (cases["sine_disturbance"]["amplitude"] * np.sin(20.0 * t)
                    + np.where((t >= 0.3) & (t <= 0.6), cases["pulse_disturbance"]["amplitude"], 0.0))
            np.testing.assert_allclose(got.signals["d"], want, rtol=1e-13, atol=1e-14)
        sim.clear_build_cache()
        alone = simulate(d, case, T=0.05)  # a build of this design alone
        for key in Result.ARRAYS:
            np.testing.assert_array_equal(getattr(got, key), getattr(alone, key), err_msg=key)
    sim.clear_build_cache()


def test_a_sine_reference_sweep_over_amplitude_and_offset_shares_one_build_with_noise():
    # case D: the noise power mean(y_d²) follows each design's reference
    from fuzzyhinf import simulation as sim
    sine = {"kind": "sine", "amplitude": 1.0, "omega": 5.0, "offset": 0.0}
    base = load_design(TROLLEY).with_changes({"simulation": {"reference": sine}})
    designs = [base] + [base.with_changes({"simulation": {"reference": {"amplitude": a, "offset": c}}})
                        for a, c in ((0.5, 0.2), (2.0, -1.0))]
    sim.clear_build_cache()
    shared = [simulate(d, "D", seed=4, T=0.05) for d in designs]
    assert sim.cached_builds() == 1
    for d, got in zip(designs, shared):
        ref = d.reference
        np.testing.assert_allclose(got.yd, ref["amplitude"] * np.sin(5.0 * got.t) + ref["offset"],
                                   rtol=1e-14, atol=1e-15)
        sim.clear_build_cache()
        alone = simulate(d, "D", seed=4, T=0.05)
        for key in Result.ARRAYS:
            np.testing.assert_array_equal(getattr(got, key), getattr(alone, key), err_msg=key)
    sim.clear_build_cache()


def test_designs_differing_only_in_plant_parameters_share_one_compiled_library(tmp_path):
    # the library's cache key is its C source: no value of the design may be written into it
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.engine import RK4Integrator, find_compiler
    if find_compiler() is None:
        pytest.skip("no C compiler")
    base = load_design(TROLLEY)
    other = base.with_changes({"plant": {"params": {"m": 2.5, "k": 3.0, "f": 90.0}},
                               "simulation": {"reference": {"kind": "step", "value": 0.3}}})
    libs = [RK4Integrator(ClosedLoop(d), d.dt, compile=True, cache=tmp_path).library for d in (base, other)]
    assert libs[0] == libs[1]
    assert len(list(tmp_path.glob("fzh_model-*.so"))) == 1  # (and the driver, compiled once per cache)


def test_alpha_the_universes_and_dt_are_run_time_values_of_one_library(tmp_path):
    """Spec §13: α, the universes and widths of the fuzzy sets and dt do not change the compiled library;
    each run equals the run of its own build (another process's loop would give the same)."""
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.engine import RK4Integrator
    base = load_design(TROLLEY).with_changes({"simulation": {"T": 0.02}})
    inputs = base.document["fuzzy"]["inputs"]
    other = base.with_changes({"controller": {"alpha": 13.5}, "simulation": {"dt": 2e-4},
                               "fuzzy": {"inputs": [dict(inputs[0], range=[-1, 3], width=0.7)] + inputs[1:]}})
    shared = RK4Integrator(ClosedLoop(base), base.dt, compile=True, cache=tmp_path)
    own = RK4Integrator(ClosedLoop(other), other.dt, compile=True, cache=tmp_path / "own")
    assert shared.library.name == own.library.name  # the same source: one library
    cl = ClosedLoop(base)
    q, s0 = cl.parameter_values(other), cl.initial_state(other)
    N = other.steps
    a = shared.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), 2.0, parameters=q, signals=True, dt=other.dt)
    b = own.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), 2.0, signals=True)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.signals["y"], simulate(base, "A", T=0.02).y[:N + 1])


def test_a_structure_change_is_refused_naming_the_key():
    from fuzzyhinf.closedloop import ClosedLoop
    base = load_design(TROLLEY)
    cl = ClosedLoop(base)
    with pytest.raises(ValueError, match=r"'controller\.observer_form' differs"):
        cl.parameter_values(base.with_changes({"controller": {"observer_form": "model"}}))
    with pytest.raises(ValueError, match=r"'simulation\.reference\.kind' differs"):
        cl.parameter_values(base.with_changes({"simulation": {"reference": {
            "kind": "sine", "amplitude": 1, "omega": 2}}}))


def test_outputs_keeps_what_is_asked_for_with_the_full_run_s_numbers():
    from fuzzyhinf.errors import OptionError

    full = simulate("design/trolley.json", "D+E", seed=3, T=0.05)
    some = simulate("design/trolley.json", "D+E", seed=3, T=0.05, outputs=("y", "yd", "u", "v", "theta_g"))
    for name in ("y", "yd", "u", "v", "theta_g"):
        np.testing.assert_array_equal(getattr(some, name), getattr(full, name))
    assert some.x is None and some.xhat is None and some.theta_f is None and some.fhat is None
    assert set(some.signals) == {"y", "yd", "u", "v", "noise", "arrival"}
    np.testing.assert_array_equal(some.signals["noise"], full.signals["noise"])
    assert some.metrics() == full.metrics() and some.summary() == full.summary()
    held = simulate("design/trolley.json", "D+E", seed=3, T=0.05, outputs=("held", "uh"))
    np.testing.assert_array_equal(held.signals["held"], full.signals["held"])
    np.testing.assert_array_equal(held.signals["uh"], full.signals["uh"])
    assert held.y is None and held.summary()["final_error"] is None
    bare = simulate("design/trolley.json", "D+E", seed=3, T=0.05, outputs=())  # the metrics alone
    assert bare.metrics() == full.metrics() and bare.x is None and set(bare.signals) == {"noise", "arrival"}
    with pytest.raises(OptionError, match="outputs"):
        simulate("design/trolley.json", "A", T=0.01, outputs=("bogus",))


def test_a_repeated_keyword_reuses_the_design_it_made():
    from fuzzyhinf.design import load_design

    design = load_design("design/trolley.json")
    a = simulate(design, "A", T=0.02)
    b = simulate(design, "A", T=0.02)
    c = simulate(design.with_changes({"simulation": {"T": 0.02}}), "A")
    np.testing.assert_array_equal(a.y, c.y)
    np.testing.assert_array_equal(b.y, c.y)
    assert "simulation.with_options" not in design.__dict__.get("_derived", {})  # T is a run value: no design made
    simulate(design, "A", T=0.02, observer_form="model")
    simulate(design, "A", T=0.03, observer_form="model")
    kept = design.cached("simulation.with_options", lambda: None)
    assert len(kept) == 1  # one design for observer_form = "model", made once (T stays a run value)
