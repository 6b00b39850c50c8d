"""Plants without an input derivative, m = 0 (spec v3 §1, issue #19 item 1), on the pendulum of §10.4.

References: a plain-NumPy closed loop written from the spec (tests/reference_numpy_m0.py), the
spec's two reference checks, hand-computed plant values, the rule count 3^n (n + 1) of §11, the
python-control systems (bit for bit against the sampled-data simulator), and the messages a user
gets for each m = 0 misuse (CLI exit 2 naming the field).
"""
import copy
import json
import math

import numpy as np
import pytest
from conftest import DESIGNS, refused
from reference_numpy_m0 import PendulumReference

import fuzzyhinf as fh
from fuzzyhinf.design import DesignError, parse_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.plants import get_plant, plant_defaults

REFERENCE = DESIGNS / "pendulum_reference.json"
SHORT = 0.3  # s: 300 RK4 steps, for the comparisons with the NumPy reference


@pytest.fixture
def doc():
    return json.loads(REFERENCE.read_text())


def short_doc(doc, T=SHORT):
    doc = copy.deepcopy(doc)
    doc["simulation"]["T"] = T
    return doc


# --- the plant ---------------------------------------------------------------------------------
def test_pendulum_plant_defaults_and_values_by_hand():
    assert plant_defaults("pendulum") == {"a": 9.81, "b": 0.5, "c0": 2.0, "c1": 0.5}
    plant = get_plant("pendulum")
    assert (plant.n, plant.m) == (2, 0)
    f, g = plant.functions()
    x1, x2 = 0.7, -0.3
    # spec §10.4: x2' = −a sin x1 − b x2 + (c0 + c1 cos x1) u, with no ū
    assert float(f([x1, x2], np.zeros(0))) == pytest.approx(-9.81 * math.sin(x1) + 0.5 * 0.3, rel=1e-15)
    assert float(g([x1, x2], np.zeros(0))) == pytest.approx(2 + 0.5 * math.cos(x1), rel=1e-15)


@pytest.mark.parametrize("params", [{"c0": 0.5}, {"c0": 1, "c1": -1}])
def test_pendulum_parameters_that_allow_g_le_0_are_refused(params):
    with pytest.raises(DesignError) as info:
        get_plant("pendulum", params)
    assert info.value.field == "plant.params.c0" and "c0 > |c1|" in str(info.value)


def test_units_of_the_pendulum_signals():
    from fuzzyhinf.plotting import signal_units
    units = signal_units(fh.load_design(REFERENCE))
    assert (units["y"], units["x"], units["ubar"], units["v"]) == ("rad", ["rad", "rad/s"], [], "N·m")
    assert (units["f"], units["d"], units["g"]) == ("rad/s²", "rad/s²", "rad/(N·m·s²)")


# --- the closed loop against the NumPy reference ---------------------------------------------------
def test_m0_closed_loop_has_no_input_chain_and_fuzzy_inputs_xhat(doc):
    from fuzzyhinf.closedloop import ClosedLoop
    d = parse_design(doc)
    cl = ClosedLoop(d)
    assert (d.m, d.rules, cl.slices["ubar"].stop - cl.slices["ubar"].start) == (0, 9, 0)
    # x (2), x̂ (2), θ_f (9), θ_g (9), z_f and z_g (n − 1 = 1 filter state per rule)
    assert cl.state_size == d.state_count == 2 + 2 + 9 + 9 + 9 + 9
    assert cl.actuator_size == 1 and d.u0.shape == (0,)


@pytest.mark.parametrize("case", ["A", "F", "H", "J"])
def test_simulate_matches_the_numpy_reference(doc, case):
    doc = short_doc(doc)
    if case == "H":  # a bound the first 0.3 s reach (u starts near 170 N·m)
        doc["cases"]["saturation"] = {"u_min": -60, "u_max": 60}
    r = fh.simulate(parse_design(doc), case=case)
    out = PendulumReference(doc, case).run(round(SHORT / doc["simulation"]["dt"]))
    for what, pkg in (("y", r.y), ("u", r.signals["u"]), ("v", r.v), ("fhat", r.fhat), ("ghat", r.ghat),
                      ("theta_f", r.theta_f), ("theta_g", r.theta_g)):
        ref = out["u"] if what == "v" else out[what]
        scale = np.abs(ref - ref[0]).max()
        assert scale > 0, what
        assert np.abs(pkg - ref).max() <= 1e-9 * scale, what
    if case in ("F", "H"):  # the actuator acts on u itself: the plant saw something else than u
        assert np.abs(r.signals["u_plant"] - r.signals["u"]).max() > 1.0
    if case == "J":  # before τ = 10 dt the plant sees the actuator at rest
        assert np.all(r.signals["u_plant"][:10] == 0.0) and r.signals["u_plant"][10] == r.signals["u"][0]


def test_j2_equals_j1_and_both_are_reported(doc):
    r = fh.simulate(parse_design(short_doc(doc)))
    assert r.u.shape == (r.t.size, 0) and np.array_equal(r.signals["u"], r.v)
    assert r.J1 == r.J2 and r.J1 == pytest.approx(1e-3 * np.sum(r.v ** 2), rel=1e-12)
    summary = r.summary()
    assert summary["J1"] == summary["J2"] == r.J1
    assert list(r.to_pandas()["u"]) == list(r.v)


# --- the spec's reference checks (§10.4) -----------------------------------------------------------
def test_spec_reference_check_one_package_and_numpy(doc):
    """K = (400, 40), K0 = (80, 1600), α = 10, λ = 0.02, γ = (1, 1): y(T) = 0.490, MSE 0.0016, 16 % overshoot."""
    r = fh.simulate(parse_design(doc))
    assert round(r.y[-1], 3) == 0.490 and round(r.MSE, 4) == 0.0016
    assert round(100 * (r.y.max() / 0.5 - 1)) == 16
    out = PendulumReference(doc).run(5000)  # independently, over the whole horizon
    assert np.abs(out["y"] - r.y).max() < 1e-12
    assert round(out["y"][-1], 3) == 0.490 and round(np.mean((0.5 - out["y"]) ** 2), 4) == 0.0016


def test_spec_reference_check_two_leaves_a_seven_percent_offset(doc):
    doc["controller"].update(K=[100, 20], K0=[40, 400], **{"lambda": 0.05})
    r = fh.simulate(parse_design(doc))
    assert round(100 * (0.5 - r.y[-1]) / 0.5) == 7 and r.Ts is None


# --- the shipped design (issue #19 "Done means") -------------------------------------------------------
SHIPPED = DESIGNS / "pendulum.json"


def test_shipped_pendulum_passes_check_spr_and_ends_within_two_percent(capsys):
    from fuzzyhinf.ablation import simulate_variant
    from fuzzyhinf.cli import main
    assert main(["check-spr", str(SHIPPED)]) == 0
    capsys.readouterr()
    d = fh.load_design(SHIPPED)
    r = fh.simulate(d, case="A")
    offset = 0.5 - r.y[-1]
    assert abs(offset) <= 0.02 * 0.5
    # the description states the run's numbers as simulate gives them, and what adaptation contributes
    text = d.document["description"]
    assert f"y(T) = {r.y[-1]:.5f}, an offset of {offset:.5f} rad ({100 * offset / 0.5:.2f} % of y_d" in text
    frozen = simulate_variant(d, "no_adaptation")
    assert f"{100 * (0.5 - frozen.y[-1]) / 0.5:.2f} % with adaptation off" in text
    assert abs(0.5 - frozen.y[-1]) > 5 * abs(offset)  # on this plant the adaptation visibly pays
    assert f"overshoot {100 * (r.y.max() / 0.5 - 1):.1f} %, Ts = {r.Ts:.3f} s, MSE {r.MSE:.5f}" in text
    assert f"max |u| = {np.abs(r.v).max():.1f} N·m" in text


def test_shipped_pendulum_place_step_is_what_its_notes_say(tmp_path, capsys):
    from fuzzyhinf.cli import main
    d = fh.load_design(SHIPPED)
    notes = d.document["notes"]
    command = notes.split("(1) fuzzyhinf ", 1)[1].split(" (K = ", 1)[0].split()
    out = tmp_path / "placed.json"
    assert command[2] == "design/pendulum_reference.json" and command[-2] == "-o"
    assert main([*command[:2], str(REFERENCE), *command[3:-1], str(out)]) == 0
    placed = fh.load_design(out)
    assert [float(k) for k in placed.K] == [400, 40] and [float(k) for k in placed.observer_gain] == [100, 1600]
    tuning = d.document["tuning"]
    assert (tuning["start_design"], tuning["trials"], tuning["seed"]) == (placed.name, 150, 0)
    assert tuning["space"]["gamma[0]"] == ["fixed", 300000.0] and tuning["bounds"]["max_u"] == 200.0
    assert "--trials 150 --seed 0" in notes and '"gamma[0]": 300000' in notes
    assert float(d.gamma[0]) == 300000 and float(d.alpha) == 40


# --- cases -------------------------------------------------------------------------------------------
def test_case_i_is_refused_for_m0_naming_the_input_rate(doc):
    d = parse_design(short_doc(doc))
    for case in ("I", "F+I"):
        with pytest.raises(OptionError) as info:
            fh.simulate(d, case=case)
        assert info.value.field == "case" and "input rate u'" in str(info.value)


def test_cli_case_i_exits_2(capsys):
    refused(capsys, ["simulate", str(REFERENCE), "--case", "I"], "field 'case'", "'I'", "input rate")
    refused(capsys, ["compare", str(REFERENCE), "--cases", "A", "I", "--T", "0.01", "--no-progress"],
            "input rate")


@pytest.mark.parametrize("case", ["B", "C", "D", "E", "G", "D+F+H+J"])
def test_other_cases_run(doc, case):
    r = fh.simulate(parse_design(short_doc(doc, 0.05)), case=case, seed=3)
    assert np.isfinite(r.MSE) and r.J1 == r.J2


# --- the competitor (§11) ----------------------------------------------------------------------------
def test_competitor_regressor_is_3n_times_n_plus_1(doc):
    import casadi as ca

    from fuzzyhinf.comparison import competitor_of
    from fuzzyhinf.fuzzy import first_order_regressor_function
    d = parse_design(short_doc(doc))
    rival = competitor_of(d)
    assert rival.regressor_size == rival.theta_g_size == 3 ** 2 * (2 + 1) == 27
    assert list(rival.epsilon_indices()) == [0, 3, 6, 9, 12, 15, 18, 21, 24]
    phi = np.array(first_order_regressor_function(rival.fuzzy_inputs, 0)([0.3, -0.2], ca.DM(0, 1))).ravel()
    xi = fh.fuzzy.evaluate_basis(rival.fuzzy_inputs, [0.3, -0.2])
    np.testing.assert_allclose(phi, np.concatenate([x * np.array([1, 0.3, -0.2]) for x in xi]), rtol=1e-15)
    th = rival.initial_theta_g()
    assert th.size == 27 and th[0] == 2 and th[1] == th[2] == 0
    r = fh.simulate(rival, case="A")
    assert r.theta_f.shape == (r.t.size, 27) and np.all(np.isfinite(r.y))


# --- python-control systems, sampled-data mode, export -----------------------------------------------
def test_to_iosystem_of_the_pendulum(doc):
    import control  # a hard dependency (pyproject): never skipped

    from fuzzyhinf.iosystem import initial_state
    d = parse_design(short_doc(doc, 0.1))
    ctrl = fh.to_iosystem(d, "controller")
    plant = fh.to_iosystem(d, "plant")
    assert ctrl.output_labels == ["u"] and plant.input_labels == ["u"] and "ubar[0]" not in ctrl.state_labels
    for case in ("A", "F"):
        cl = fh.to_iosystem(d, "closed_loop", sample_time=d.dt, case=case)
        assert cl.output_labels == ["y", "u", "yd"]
        T = np.arange(101) * d.dt
        res = control.input_output_response(cl, T, 0, initial_state(d, case=case))
        sim = fh.simulate(d, case=case, sample_time=d.dt)
        assert np.array_equal(res.outputs[0], sim.y) and np.array_equal(res.outputs[1], sim.v)


def test_sampled_data_run_is_the_controller_part_stepped(doc):
    from fuzzyhinf.controller_part import ControllerPart
    d = parse_design(short_doc(doc, 0.05))
    sim = fh.simulate(d, sample_time=5 * d.dt)
    part = ControllerPart(d, sample_time=5 * d.dt)
    xc = part.initial_state()
    for k in range(0, sim.t.size - 1, 5):
        xc, u, v = part.step(xc, sim.y_m[k], [0.5, 0.0, 0.0])
        assert u == v == sim.v[k]


def test_export_c_declares_m0():
    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export.ctext import header_values
    values = header_values(ControllerPart(fh.load_design(REFERENCE)), "p", False)
    assert values["M"] == 0 and values["OFF_UBAR"] == values["OFF_THETA_F"] == 2


@pytest.mark.skipif(__import__("shutil").which("cc") is None, reason="needs a C compiler (cc)")
def test_fmu_of_the_pendulum_closes_the_loop_like_the_controller_part(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.validation import validate_fmu

    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export import export_fmu
    from fuzzyhinf.export.plantcode import ExportedPlant
    d = fh.load_design(REFERENCE)
    path = export_fmu(d, tmp_path / "pendulum_ctrl.fmu")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "fmu")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="controller")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    part = ControllerPart(d)
    plant = ExportedPlant(d, "A", sample_time=part.sample_time, substeps=part.substeps)  # xp = (x, w) for m = 0
    xc, r = part.initial_state(), [0.5, 0.0, 0.0]
    for k in range(100):
        fmu.setReal([vr["y"], vr["r[0]"], vr["r[1]"], vr["r[2]"]], [plant.output, *r])
        u, v = fmu.getReal([vr["u"], vr["v"]])
        fmu.doStep(currentCommunicationPoint=k * d.dt, communicationStepSize=d.dt)
        xc, u_ref, v_ref = part.step(xc, plant.output, r)
        assert u == v and abs(v - v_ref) <= 1e-12 * max(1.0, abs(v_ref))
        assert plant.step([], v)
    xp = plant.xp[:d.n]
    fmu.terminate()
    fmu.freeInstance()
    assert xp.shape == (2,) and abs(xp[0]) > 0.1  # the pendulum moved towards y_d


# --- ensembles, tuning, repair, ablation -------------------------------------------------------------
@pytest.mark.parametrize("case", ["A", "F+J"])
def test_ensemble_rows_equal_single_runs(doc, case):
    from fuzzyhinf.ensembles import ensemble
    from fuzzyhinf.sampling import apply_run
    d = parse_design(short_doc(doc, 0.05))
    rows = [{"plant.params.a": a, "controller.lambda": lam} for a, lam in ((8.0, 0.02), (10.5, 0.05), (9.81, 0.01))]
    ens = ensemble(d, rows, case, signals=("y", "u", "v"), progress=False)
    for i, row in enumerate(rows):
        r = fh.simulate(apply_run(d, row)[0], case=case, seed=i)
        assert np.array_equal(ens.signal("y")[i], r.y) and np.array_equal(ens.signal("u")[i], r.v)
        assert ens.table["MSE"][i] == r.MSE and ens.table["J1"][i] == ens.table["J2"][i] == r.J1


def test_tune_repair_and_ablation_work_for_m0(doc, tmp_path, capsys):
    from fuzzyhinf.ablation import simulate_variant
    from fuzzyhinf.cli import main
    from fuzzyhinf.repair import repair_design
    d = parse_design(short_doc(doc, 0.05))
    tuned = fh.tune(d, cases=("A",), trials=4, seed=0, space={"alpha": 10})
    assert tuned.design.m == 0 and fh.check_design(tuned.design).passed
    bad = d.with_changes({"controller": {"K0": [5, 400]}})  # Re G(jω) numerator 4000 − 5 ω²: not SPR
    fixed = repair_design(bad, kyp=False)
    assert fixed.status == "repaired" and fixed.fixed.m == 0
    frozen = simulate_variant(d, "no_adaptation")
    assert np.all(frozen.theta_f == 0) and np.all(frozen.theta_g == 2)
    path = tmp_path / "p.json"
    fh.save_design(d, path)
    assert main(["compare", str(path), "--cases", "A", "F", "--ablation", "--no-progress"]) == 0
    assert "OIAFTSFC" in capsys.readouterr().out


# --- expression plants and the messages of the m = 0 misuses ------------------------------------------
PENDULUM_EXPRESSION = {"model": "expression", "f": "-a*sin(x1) - b*x2", "g": "c0 + c1*cos(x1)",
                       "params": {"a": 9.81, "b": 0.5, "c0": 2, "c1": 0.5}}


def test_expression_plant_with_m0_is_the_builtin_pendulum(doc):
    doc = short_doc(doc, 0.05)
    builtin = fh.simulate(parse_design(doc), case="F")
    doc["plant"] = PENDULUM_EXPRESSION
    written = fh.simulate(parse_design(doc), case="F")
    np.testing.assert_allclose(written.y, builtin.y, rtol=0, atol=1e-15)
    assert written.J1 == pytest.approx(builtin.J1, rel=1e-14)


def _refused(doc, field, *needles):
    with pytest.raises(DesignError) as info:
        parse_design(doc)
    assert info.value.field == field, str(info.value)
    for needle in needles:
        assert needle in str(info.value), str(info.value)


def test_the_users_path_from_m1_to_m0(doc):
    """x'' = f + g·u written with m = 1 fails on g = 0 with a hint at m = 0; then m = 0 works."""
    first = copy.deepcopy(doc)
    first["m"] = 1
    first["plant"] = {**PENDULUM_EXPRESSION, "f": "-a*sin(x1) - b*x2 + (c0 + c1*cos(x1))*u", "g": "0"}
    first["fuzzy"]["inputs"].append({"name": "u", "range": [-2, 2], "sets": 3, "width": 0.5})
    _refused(first, "plant.g", "9261 of 9261 points fail", "the plant has m = 0", 'set "m": 0')
    doc["plant"] = PENDULUM_EXPRESSION
    assert parse_design(doc).m == 0


U_INPUT = {"name": "u", "range": [-2, 2], "sets": 3, "width": 0.5}


def _with(**changes):
    """A change of the document: top-level values, or a ``section__key`` entry set inside a section."""
    def apply(doc):
        for key, value in changes.items():
            section, _, field = key.partition("__")
            if field:
                doc[section][field] = value
            else:
                doc[key] = value
    return apply


@pytest.mark.parametrize("change,field,needles", [
    (_with(m=-1), "m", ["an integer from 0 to 6", "u itself enters"]),
    (_with(m=7), "m", ["an integer from 0 to 6"]),
    (_with(m=1), "m", ["m = 0, as plant 'pendulum' has"]),
    (_with(simulation__u0=[0]), "simulation.u0", ["no entries", "m = 0"]),
    (lambda doc: doc["fuzzy"]["inputs"].append(U_INPUT), "fuzzy.inputs", ["2 inputs", "observer states only"]),
    (_with(plant={**PENDULUM_EXPRESSION, "f": "-a*sin(x1) + u"}), "plant.f", ["'u'", "with m = 0 the control u"]),
    (_with(plant={**PENDULUM_EXPRESSION, "g": "-c0"}), "plant.g", ["g < 0 everywhere", "u -> −u"]),
])
def test_m0_misuses_are_refused_naming_the_field(doc, change, field, needles):
    change(doc)
    _refused(doc, field, *needles)


def test_cli_m0_misuses_exit_2(doc, write_doc, tmp_path, capsys):
    doc["m"] = -1
    refused(capsys, ["design", "validate", str(write_doc(doc))], "field 'm'", "from 0 to 6")
    doc["m"] = 1
    doc["fuzzy"]["inputs"].append(U_INPUT)
    path = write_doc(doc, "m1.json")
    for argv in (["design", "validate", str(path)], ["simulate", str(path), "--T", "0.01"]):
        refused(capsys, argv, "field 'm'", "as plant 'pendulum' has")
    refused(capsys, ["montecarlo", str(REFERENCE), "--vary", "simulation.u0[0]=uniform(0,1)", "--runs", "2",
                     "-o", str(tmp_path / "mc"), "--no-progress"], "'--vary'", "no input chain")
