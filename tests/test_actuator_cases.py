"""Cases H (saturation) and I (backlash, a play operator) of spec §8, alone and composed.

References are independent of the code under test: ``np.clip`` and hand-written
formulas for the saturation, a hand-written play operator (the textbook
``w_k = min(max(w_{k-1}, u_k − h), u_k + h)``) for the backlash.
"""
import json

import casadi as ca
import numpy as np
import pytest
from conftest import DESIGNS

import fuzzyhinf
from fuzzyhinf.closedloop import ClosedLoop, state_layout
from fuzzyhinf.comparison import competitor_of
from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.engine import find_compiler
from fuzzyhinf.errors import OptionError
from fuzzyhinf.scenarios import Backlash, Saturation, Scenario, build_scenario
from fuzzyhinf.simulation import simulate


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})


@pytest.fixture(scope="module")
def third():
    return load_design(DESIGNS / "third_order.json").with_changes({"simulation": {"T": 0.2}})


def actuator_values(scenario, ubar, v, w=None):
    """Evaluate ``scenario.actuator`` (the library's SX) at numbers: (ubar_plant, v_plant)."""
    ub = ca.SX.sym("ub", len(ubar))
    vs, ws = ca.SX.sym("v"), ca.SX.sym("w")
    up, vp = scenario.actuator(ub, vs, ws if w is not None else None)
    f = ca.Function("act", [ub, vs, ws], [up, vp])
    a, b = f(ubar, v, 0.0 if w is None else w)
    return np.array(a).ravel(), float(b)


# ---------------------------------------------------------------------------
# The design sections
# ---------------------------------------------------------------------------

def test_shipped_designs_have_the_h_and_i_sections(trolley, third):
    assert build_scenario(trolley, "H").saturation == Saturation(-0.6, 0.6)
    assert build_scenario(trolley, "I").backlash == Backlash(0.1)
    assert build_scenario(third, "H").saturation == Saturation(-1.5, 1.5)
    assert build_scenario(third, "I").backlash == Backlash(0.05)


def test_backlash_h_defaults_to_five_percent_of_the_u_half_width(trolley_doc, write_doc):
    del trolley_doc["cases"]["backlash"]
    d = load_design(write_doc(trolley_doc))
    assert build_scenario(d, "I").backlash.h == pytest.approx(0.05 * 2.0)   # u ∈ [−2, 2]
    trolley_doc["fuzzy"]["inputs"][2]["range"] = [0, 3]
    assert build_scenario(load_design(write_doc(trolley_doc)), "I").backlash.h == pytest.approx(0.075)
    # the competitor has no u universe: competitor_of pins the proposed design's default
    assert build_scenario(competitor_of(d), "I").backlash.h == pytest.approx(0.1)


@pytest.mark.parametrize("section, value, field", [
    ("saturation", {"u_min": 1, "u_max": 1}, "cases.saturation.u_max"),
    ("saturation", {"u_min": 2, "u_max": -2}, "cases.saturation.u_max"),
    ("saturation", {"u_min": -1}, "u_max"),
    ("backlash", {"h": 0}, "cases.backlash.h"),
    ("backlash", {"h": -0.1}, "cases.backlash.h"),
])
def test_bad_sections_are_refused_naming_the_field(trolley_doc, write_doc, section, value, field):
    trolley_doc["cases"][section] = value
    with pytest.raises(DesignError) as err:
        load_design(write_doc(trolley_doc))
    assert field in str(err.value)


def test_case_h_without_its_section_names_it(trolley_doc, write_doc, capsys):
    from conftest import refused
    del trolley_doc["cases"]["saturation"]
    path = write_doc(trolley_doc)
    with pytest.raises(DesignError, match="cases.saturation"):
        build_scenario(load_design(path), "H")
    refused(capsys, ["simulate", str(path), "--case", "H"], "cases.saturation")


def test_letters_h_and_i_parse_and_compose(trolley):
    s = build_scenario(trolley, "I+H+F+D")
    assert s.letters == ("D", "F", "H", "I") and s.label == "D+F+H+I"
    assert s.saturation and s.backlash and s.dead_zone and s.noise
    with pytest.raises(OptionError, match="case letters A.."):
        build_scenario(trolley, "Z")


# ---------------------------------------------------------------------------
# Saturation
# ---------------------------------------------------------------------------

def test_saturation_block_clips_and_zeroes_derivatives_outside_the_closed_interval():
    s = Scenario((Saturation(-0.5, 0.25),), ("H",))
    for u, inside in ((-0.5, True), (0.25, True), (0.0, True), (-0.5000001, False), (0.2500001, False), (7, False)):
        up, vp = actuator_values(s, [u, 3.0], -2.0)          # m = 2: (u, u'), v = u''
        assert up[0] == np.clip(u, -0.5, 0.25)
        assert (up[1], vp) == ((3.0, -2.0) if inside else (0.0, 0.0)), u


def test_case_h_run_clips_exactly_on_the_grid(trolley):
    d = trolley.with_changes({"cases": {"saturation": {"u_min": -0.15, "u_max": 0.15}}})
    r = fuzzyhinf.simulate(d, "H", compile=False)
    u, sig = r.u[:, 0], r.signals
    outside = (u < -0.15) | (u > 0.15)
    assert outside.any() and (~outside).any()               # the run does saturate, and not always
    assert np.array_equal(sig["u_plant"], np.clip(u, -0.15, 0.15))
    assert np.array_equal(sig["v_plant"], np.where(outside, 0.0, sig["v"]))
    # the plant sees sat(u) in f (trolley: f = −(k/m) x1 − (f/m) x2 + (k/m) u, m = 1, k = 10, f = 200)
    f_hand = -10 * r.x[:, 0] - 200 * r.x[:, 1] + 10 * np.clip(u, -0.15, 0.15)
    np.testing.assert_allclose(sig["f"], f_hand, rtol=1e-12, atol=1e-9)


def test_dead_zone_then_saturation(trolley):
    s = build_scenario(trolley, "F+H")                        # D: 0.4, 0.4, 0.5, −0.9; sat ±0.6
    up, vp = actuator_values(s, [-3.0], 5.0)                  # D = −0.84 → sat = −0.6, slope 0
    assert (up[0], vp) == (-0.6, 0.0)
    up, vp = actuator_values(s, [-2.0], 5.0)                  # D = −0.44 inside → slope 0.4
    assert up[0] == pytest.approx(-0.44) and vp == pytest.approx(2.0)
    up, vp = actuator_values(s, [0.0], 5.0)                   # inside the dead band
    assert (up[0], vp) == (0.0, 0.0)


# ---------------------------------------------------------------------------
# Backlash
# ---------------------------------------------------------------------------

def play_operator(u, h, w0):
    """The textbook play operator on samples of a piecewise-monotone input (exact at the samples
    when the turning points are samples)."""
    w, prev = np.empty_like(u), w0
    for i, ui in enumerate(u):
        prev = min(max(prev, ui - h), ui + h)
        w[i] = prev
    return w


def test_backlash_on_a_slow_triangle_gives_the_play_loop():
    h, dt, N = 0.2, 1e-3, 9000
    scen = Scenario((Backlash(h),), ("I",))
    k, w = ca.SX.sym("k"), ca.SX.sym("w")

    def rate(t, wv):                                          # u(t) = 1 − |((t + 1) mod 4) − 2|
        tau = ca.fmod(t + 1, 4)
        u, du = 1 - ca.fabs(tau - 2), ca.if_else(tau < 2, 1.0, -1.0)
        return scen.backlash_rate(ca.vertcat(u), du, wv)     # m = 1: u' plays the role of v

    t = k * dt                                                # the library's expression, our RK4
    k1 = rate(t, w)
    k2 = rate(t + dt / 2, w + dt / 2 * k1)
    k3 = rate(t + dt / 2, w + dt / 2 * k2)
    k4 = rate(t + dt, w + dt * k3)
    step = ca.Function("step", [ca.vertcat(k, w)], [ca.vertcat(k + 1, w + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))])
    traj = np.array(step.mapaccum(N)(ca.DM([0, 0.0])))
    w_rk4 = np.concatenate([[0.0], traj[1]])
    tg = dt * np.arange(N + 1)
    u = 1 - np.abs(np.mod(tg + 1, 4) - 2)
    w_ref = play_operator(u, h, 0.0)
    assert np.max(np.abs(w_rk4 - w_ref)) <= 2 * dt           # |u'| = 1: at most about one step's change
    # the loop itself: rising branch w = u − h, falling branch w = u + h, flat inside the play
    i = lambda s: int(round(s / dt))                          # noqa: E731
    assert w_ref[i(0.2)] == pytest.approx(0.0) and w_ref[i(1.0)] == pytest.approx(0.8)
    assert w_ref[i(1.4)] == pytest.approx(0.8) and w_ref[i(2.0)] == pytest.approx(0.2)
    assert w_ref[i(3.0)] == pytest.approx(-0.8) and w_ref[i(4.0)] == pytest.approx(-0.2)
    assert np.max(np.abs(w_rk4 - u)) == pytest.approx(h, abs=2 * dt)


def test_backlash_gate_multiplies_every_derivative():
    s = Scenario((Backlash(0.25),), ("I",))
    # m = 2: ubar = (u, u'), v = u''; gate open when u − w ≥ h and u' > 0 or w − u ≥ h and u' < 0
    # (binary fractions, so that u − w = h holds exactly on the boundary)
    for (u, du, w), open_ in (((0.75, 1.0, 0.5), True), ((1.0, 1.0, 0.5), True), ((0.75, -1.0, 0.5), False),
                              ((0.625, 1.0, 0.5), False), ((0.25, -2.0, 0.5), True), ((0.25, 2.0, 0.5), False),
                              ((0.5, 0.0, 0.25), False)):
        up, vp = actuator_values(s, [u, du], 3.0, w)
        assert up[0] == w
        assert (up[1], vp) == ((du, 3.0) if open_ else (0.0, 0.0)), (u, du, w)


def test_case_i_run_has_w_as_last_state_starting_at_u0(trolley):
    d = trolley.with_changes({"simulation": {"u0": [0.05]}})
    scen = build_scenario(d, "I")
    slices, names, size = state_layout(d, scen)
    assert size == state_layout(d)[2] + 1 and names[-1] == "w[0]" and slices["w"] == slice(size - 1, size)
    cl = ClosedLoop(d, scen)
    assert cl.initial_state()[-1] == 0.05
    r = fuzzyhinf.simulate(d, "I", compile=False)
    u, w = r.u[:, 0], r.signals["u_plant"]
    assert w[0] == 0.05 and np.ptp(w) > 0                  # the play output moves
    du = np.max(np.abs(np.diff(u)))
    assert np.all(np.abs(u - w) <= 0.1 + du + 1e-12)      # |u − w| ≤ h, up to one step's change
    assert np.max(np.abs(u - w)) > 0.09                     # the play is taken up at some point


# ---------------------------------------------------------------------------
# A–G are untouched by the new sections
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["trolley", "third_order"])
def test_a_to_g_do_not_depend_on_the_h_and_i_sections(name):
    d = load_design(DESIGNS / f"{name}.json").with_changes({"simulation": {"T": 0.02 if name == "trolley" else 0.1}})
    doc = d.to_document()
    for key in ("saturation", "backlash"):
        doc["cases"].pop(key)
    from fuzzyhinf.design import parse_design
    bare = parse_design(doc)
    for case in ("A", "F", "D+E") if name == "trolley" else ("A", "F"):
        a, b = fuzzyhinf.simulate(d, case, compile=False), fuzzyhinf.simulate(bare, case, compile=False)
        assert all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals), case
        assert np.array_equal(a.theta_g, b.theta_g) and np.array_equal(a.x, b.x)


# ---------------------------------------------------------------------------
# compare, report, ensembles
# ---------------------------------------------------------------------------

needs_compiler = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def test_compare_runs_h_and_i(capsys):
    from fuzzyhinf.cli import main
    rc = main(["compare", str(DESIGNS / "trolley.json"), "--cases", "H", "I", "--T", "0.05", "--no-progress", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0 and [r["case"] for r in data["rows"]] == ["H", "I"]
    assert all(r[role]["MSE"] is not None for r in data["rows"] for role in ("proposed", "competitor"))


def test_compare_reports_a_diverging_run(third_doc, write_doc):
    from fuzzyhinf.comparison import compare, format_table
    # third-order H+I: the proposed controller's u winds up past 200 at t ≈ 0.55 s (no anti-windup; its
    # |state| stays below 94 in case A), the competitor's stays below 26
    third_doc["simulation"]["divergence_bound"] = 200
    result = compare(load_design(write_doc(third_doc)), ["H", "I", "H+I"], T=0.6, compile=False)
    rows = {r["case"]: r for r in result.rows()}
    assert [c for c, r in rows.items() for role in ("proposed", "competitor") if r[role]["diverged"]] == ["H+I"]
    assert "ubar[0]" in rows["H+I"]["proposed"]["message"]
    assert rows["H+I"]["competitor"]["MSE"] > 0 and rows["H"]["proposed"]["MSE"] > 0
    assert "diverged" in format_table(result)


def test_report_of_case_h_names_the_saturated_actuator_output(trolley, tmp_path):
    from fuzzyhinf.report import write_report
    d = trolley.with_changes({"cases": {"saturation": {"u_min": -0.15, "u_max": 0.15}}})
    files = write_report(d, tmp_path, ["H"], progress=False, compile=False, sample_sweep=False)
    assert not files.diverged
    assert "the actuator output sat(u)" in files.markdown.read_text(encoding="utf-8")


@pytest.mark.parametrize("case, name", [("F", "D(u)"), ("H", "sat(u)"), ("I", "w"), ("J", "u(t−τ)"),
                                        ("F+H", "sat(D(u))"), ("H+F+I", "sat(D(w))"), ("D+I+J", "w(t−τ)")])
def test_actuator_names_follow_the_block_order(case, name):
    from fuzzyhinf.plotting import actuator_name
    assert actuator_name(case) == name


def test_input_plot_labels_the_actuator_output_of_the_case(trolley):
    from fuzzyhinf.plotting import input_plot
    d = trolley.with_changes({"cases": {"saturation": {"u_min": -0.15, "u_max": 0.15}}})
    r = fuzzyhinf.simulate(d, "H+I", compile=False)
    labels = [ln.get_label() for ln in input_plot(r).axes[0].get_lines()]
    assert labels == ["$u$ (controller)", r"$\mathrm{sat}(w)$ (actuator output)"]


@needs_compiler
@pytest.mark.parametrize("case, runs", [
    ("H", [{"controller.lambda": v, "plant.params.m": m} for v, m in ((0.008, 0.9), (0.012, 1.1))]),
    ("I", [{"simulation.u0[0]": u0, "controller.gamma[0]": g} for u0, g in ((0.0, 1.0), (0.1, 2.0))]),
])
def test_ensemble_rows_of_h_and_i_equal_single_runs(trolley, case, runs):
    from fuzzyhinf.ensembles import ensemble
    from fuzzyhinf.sampling import apply_run
    ens = ensemble(trolley, runs, case, 3, signals=("y", "u", "v"), progress=False)
    for i, row in enumerate(runs):
        ref = fuzzyhinf.simulate(apply_run(trolley, row)[0], case, seed=3 + i)
        assert not ens.table["diverged"][i]
        assert np.array_equal(ens.signal("y")[i], ref.y) and np.array_equal(ens.signal("u")[i], ref.u[:, 0])
        assert ens.table["MSE"][i] == ref.MSE


@needs_compiler
def test_ensemble_varies_the_saturation_at_run_time(trolley):
    """Spec §13: the saturation limits are run-time values; each row equals its single run."""
    from fuzzyhinf.ensembles import ensemble
    from fuzzyhinf.simulation import cached_builds
    short = trolley.with_changes({"simulation": {"T": 0.05}})
    ens = ensemble(short, [{"cases.saturation.u_max": 0.5}, {"cases.saturation.u_max": 0.3}], "H", progress=False)
    for i, u_max in enumerate((0.5, 0.3)):
        r = simulate(short.with_changes({"cases": {"saturation": {"u_max": u_max}}}), "H")
        np.testing.assert_array_equal(ens.signal("y")[i], r.y)
        assert np.max(r.signals["u_plant"]) <= u_max
    assert cached_builds() >= 1
