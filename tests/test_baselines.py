"""The baseline controllers of spec §15 (issue 28, item 1): pid, smc and fl in the one closed loop.

Each is checked against an independent NumPy reference written from spec §15
(tests/reference_baselines.py, not from the package): the PID on the trolley
(an affine LTI loop, RK4 with matrices), the PID on the pendulum (m = 0, with
and without anti-windup), the sliding-mode controller on the trolley (and its
nominal model kept nominal when ``plant.params.m`` varies in an ensemble), and
feedback linearisation on the third-order plant (case A: ``e_{k+1} = R(dt·A1) e_k``),
each within 1e-9 of :func:`fuzzyhinf.simulate`.  Then: compiled and virtual
machine agree bit for bit, the design loader refuses bad fields naming them
(exit 2), MSÊ and MSẼ are absent for the controllers without an observer,
case G lowers the entries docs/baselines.md names.
"""
import json
from pathlib import Path

import numpy as np
import pytest
import reference_baselines as ref
from conftest import DESIGNS, refused

import fuzzyhinf as fh
from fuzzyhinf.baseline_start import baseline_design
from fuzzyhinf.cli import main

TOL = 1e-9


def close(a, b, tol=TOL):
    """Largest gap relative to max(1, |b|)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b)))) <= tol


def design(name):
    return fh.load_design(DESIGNS / f"{name}.json")


def test_pid_on_the_trolley_is_the_affine_lti_loop():
    d = design("trolley_pid")
    p, (m, k, f) = d.document["controller"]["pid"], (1.0, 10.0, 200.0)
    A, b = ref.pid_trolley_matrices(m, k, f, p["kp"], p["ki"], p["kd"], p["tf"], p["tr"], 1.0)
    x0 = d.x0
    z0 = np.array([x0[0], x0[1], 0.0, 1.0 - x0[0], 0.0])  # x_D(0) = y_d(0) − y_m(0): no derivative kick
    z = ref.rk4_affine(A, b, z0, d.dt, d.steps)
    r = fh.simulate(d, "A", compile=False)
    assert close(r.x, z[:, :2]) and close(r.u[:, 0], z[:, 4])
    uc = (p["kp"] + p["kd"] / p["tf"]) * (1.0 - z[:, 0]) + p["ki"] * z[:, 2] - p["kd"] / p["tf"] * z[:, 3]
    assert close(r.v, (uc - z[:, 4]) / p["tr"])  # v = u' = (u_c − u)/T_r
    assert r.MSEhat is None and r.MSEtilde is None and r.xhat.shape == (d.steps + 1, 0)
    assert r.MSE == pytest.approx(np.mean((1.0 - z[:, 0]) ** 2), rel=1e-9)


@pytest.mark.parametrize("anti_windup", [None, {"u_min": -1, "u_max": 1, "tracking_time": 0.05}])
def test_pid_on_the_pendulum_m0(anti_windup):
    base = baseline_design(design("pendulum"), "pid")
    p = dict(base.document["controller"]["pid"])
    if anti_windup:
        p["anti_windup"] = anti_windup
    d = base.with_changes({"controller": {"pid": p}, "simulation": {"T": 2}})
    a, b, c0, c1 = (d.plant_params[k] for k in ("a", "b", "c0", "c1"))
    aw = None if anti_windup is None else (-1.0, 1.0, 0.05)
    rhs = ref.pid_pendulum_rhs(a, b, c0, c1, p["kp"], p["ki"], p["kd"], p["tf"], 0.5, aw)
    z = ref.rk4(rhs, [d.x0[0], d.x0[1], 0.0, 0.5 - d.x0[0]], d.dt, d.steps)
    r = fh.simulate(d, "A", compile=False)
    assert close(r.x, z[:, :2]) and r.u.shape[1] == 0
    u = np.array([ref.pid_pendulum_control(zk, p["kp"], p["ki"], p["kd"], p["tf"], 0.5) for zk in z])
    assert close(r.v, u) and close(r.signals["u"], u)  # m = 0: u = v = u_c
    if anti_windup:  # the anti-windup acts: the integral differs from the plain one
        plain = ref.rk4(ref.pid_pendulum_rhs(a, b, c0, c1, p["kp"], p["ki"], p["kd"], p["tf"], 0.5), z[0], d.dt, d.steps)
        assert np.max(np.abs(plain[:, 2] - z[:, 2])) > 1e-3


def _smc_reference(d, plant):
    s = d.document["controller"]["smc"]
    c1 = -float(s["poles"][0])
    rhs = ref.smc_trolley_rhs(plant, (1.0, 10.0, 200.0), c1, d.observer_gain_array, float(s["k_linear"]),
                              float(s["k_switch"]), float(s["boundary"]), 1.0)
    z = ref.rk4(rhs, [*d.x0, *d.xhat0, 0.0], d.dt, d.steps)
    return z, np.array([rhs.control(zk)[0] for zk in z])


def test_smc_on_the_trolley():
    d = design("trolley_smc").with_changes({"simulation": {"T": 0.3}})
    z, v = _smc_reference(d, (1.0, 10.0, 200.0))
    r = fh.simulate(d, "A", compile=False)
    assert close(r.x, z[:, :2]) and close(r.xhat, z[:, 2:4]) and close(r.u[:, 0], z[:, 4]) and close(r.v, v)
    assert r.MSEhat == pytest.approx(np.mean((1.0 - z[:, 2]) ** 2), rel=1e-9)
    assert r.MSEtilde == pytest.approx(np.mean((z[:, 2] - z[:, 0]) ** 2), rel=1e-9)


def test_smc_nominal_model_stays_nominal_when_the_plant_varies():
    """An ensemble varies plant.params.m: the plant moves, f0 and g0 stay those of m = 1 (spec §15.2)."""
    d = design("trolley_smc").with_changes({"simulation": {"T": 0.2}})
    assert d.document["controller"]["smc"]["nominal"] == {"m": 1, "k": 10, "f": 200}
    masses = [0.7, 1.0, 1.6]
    ens = fh.ensemble(d, [{"plant.params.m": m} for m in masses], "A", signals=("y", "v"), progress=False)
    for i, mass in enumerate(masses):
        z, v = _smc_reference(d, (mass, 10.0, 200.0))
        assert close(ens.signal("y")[i], z[:, 0]) and close(ens.signal("v")[i], v)
    # the same through a design of its own (the full path): with_changes keeps controller.smc.nominal
    varied = d.with_changes({"plant": {"params": {"m": 1.6}}})
    assert varied.smc.nominal == d.smc.nominal
    assert close(fh.simulate(varied, "A", compile=False).y, ens.signal("y")[2])
    # and a plant whose nominal model is the varied one differs (the test can fail)
    z_wrong, _ = _smc_reference(d, (1.6, 10.0, 200.0))
    nominal_moved = ref.smc_trolley_rhs((1.6, 10.0, 200.0), (1.6, 10.0, 200.0), 31.6228, d.observer_gain_array,
                                        31.6228, 10.0, 0.316228, 1.0)
    z_moved = ref.rk4(nominal_moved, z_wrong[0], d.dt, d.steps)
    assert np.max(np.abs(z_moved[:, 0] - ens.signal("y")[2])) > 1e-6


def test_fl_on_the_third_order_plant_case_a():
    d = baseline_design(design("third_order"), "fl").with_changes({"simulation": {"T": 3}})
    r = fh.simulate(d, "A", compile=False)
    e = np.array([1.0, 0.0, 0.0]) - r.x  # e = Y_d − x, y_d = 1 (a step)
    R = ref.rk4_polynomial(d.dt * ref.companion(d.K_array))
    predicted = [e[0]]
    for _ in range(d.steps):
        predicted.append(R @ predicted[-1])
    assert np.max(np.abs(e - np.array(predicted))) <= TOL
    assert r.MSEhat is None and r.MSEtilde is None


@pytest.mark.parametrize("name,case", [("trolley_pid", "D+F"), ("trolley_smc", "E+H"), ("trolley_fl", "J"),
                                       ("trolley_pid", "I"), ("trolley_smc", "G")])
def test_compiled_equals_the_virtual_machine_bitwise(name, case):
    d = design(name).with_changes({"simulation": {"T": 0.05}})
    a, b = fh.simulate(d, case, seed=3, compile=False), fh.simulate(d, case, seed=3, compile=True)
    assert b.backend == "compiled"
    for key in ("y", "v", "u"):
        assert np.array_equal(getattr(a, key), getattr(b, key))
    assert a.metrics() == b.metrics()


def _doc(name):
    return json.loads((DESIGNS / f"{name}.json").read_text())


def _bad(tmp_path, doc):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return str(path)


def _set(doc, path, value):
    *head, last = path.split(".")
    node = doc
    for key in head:
        node = node[key]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return doc


_DELETE = object()

BAD_FIELDS = [
    ("trolley_pid", "controller.pid.tr", _DELETE, "controller.pid.tr"),
    ("trolley_pid", "controller.pid.kp", -1, "controller.pid.kp"),
    ("trolley_pid", "controller.pid.tf", 0, "controller.pid.tf"),
    ("trolley_pid", "controller.pid.anti_windup", {"u_min": 1, "u_max": 0, "tracking_time": 1},
     "controller.pid.anti_windup.u_max"),
    ("trolley_pid", "controller.alpha", 20, "controller.alpha"),
    ("trolley_pid", "simulation.xhat0", [0, 0], "simulation.xhat0"),
    ("trolley_pid", "fuzzy", {"inputs": []}, "fuzzy"),
    ("trolley_smc", "controller.smc.poles", [-1, -2], "controller.smc.poles"),
    ("trolley_smc", "controller.smc.boundary", 0, "controller.smc.boundary"),
    ("trolley_smc", "controller.smc.k_switch", -1, "controller.smc.k_switch"),
    ("trolley_smc", "controller.observer_convention", "paper", "controller.observer_convention"),
    ("trolley_smc", "controller.K0", [1], "controller.K0"),
    ("trolley_smc", "controller.smc.nominal", {"mass": 1}, "controller.smc.nominal.mass"),
    ("trolley_smc", "simulation.xhat0", _DELETE, "simulation.xhat0"),
    ("trolley_fl", "controller.K", _DELETE, "controller.K"),
    ("trolley_fl", "controller.kind", "pd", "controller.kind"),
]


@pytest.mark.parametrize("name,path,value,field", BAD_FIELDS)
def test_bad_fields_exit_2_naming_them(tmp_path, capsys, name, path, value, field):
    bad = _bad(tmp_path, _set(_doc(name), path, value))
    refused(capsys, ["simulate", bad, "--T", "0.001"], field)


def test_tr_is_refused_for_m0(tmp_path, capsys):
    doc = baseline_design(design("pendulum"), "pid").to_document()
    doc["controller"]["pid"]["tr"] = 0.01
    refused(capsys, ["simulate", _bad(tmp_path, doc), "--T", "0.001"], "controller.pid.tr", "m = 0")


def test_case_i_refused_for_m0_pid(capsys):
    d = baseline_design(design("pendulum"), "pid")
    with pytest.raises(fh.OptionError, match="case other than I"):
        fh.simulate(d, "I", T=0.01, compile=False)


def test_absent_observer_metrics_are_none_null_and_absent(capsys):
    path = str(DESIGNS / "trolley_pid.json")
    assert main(["simulate", path, "--T", "0.01", "--json", "--no-compile"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["MSEhat"] is None and out["MSEtilde"] is None and out["MSE"] > 0
    assert out["controller"] == "pid" and out["knows"] == "nothing" and out["realisable"] is True
    assert main(["simulate", path, "--T", "0.01", "--no-compile"]) == 0
    text = capsys.readouterr().out
    assert "MSEhat   = absent (no observer)" in text and "no observer" in text
    assert main(["simulate", str(DESIGNS / "trolley_smc.json"), "--T", "0.01", "--json", "--no-compile"]) == 0
    smc = json.loads(capsys.readouterr().out)
    assert smc["MSEhat"] > 0 and smc["knows"] == "the nominal model"


def test_fl_is_labelled_the_bound(capsys):
    assert main(["simulate", str(DESIGNS / "trolley_fl.json"), "--T", "0.01", "--no-compile"]) == 0
    assert "NOT a realisable controller" in capsys.readouterr().out
    assert main(["simulate", str(DESIGNS / "trolley_fl.json"), "--T", "0.01", "--no-compile", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["realisable"] is False and out["knows"] == "the exact model and state"


def test_case_g_lowers_the_named_gains_only():
    from fractions import Fraction
    pid = fh.design.sensitivity_variant(design("trolley_pid")).document["controller"]["pid"]
    old = _doc("trolley_pid")["controller"]["pid"]
    for key in ("kp", "ki", "kd"):
        assert Fraction(str(pid[key])) == Fraction(str(old[key])) * Fraction(9, 10)
    assert pid["tf"] == old["tf"] and pid["tr"] == old["tr"]
    smc_design = fh.design.sensitivity_variant(design("trolley_smc"))
    smc, old = smc_design.document["controller"], _doc("trolley_smc")["controller"]
    assert smc["K0"] == [54.9, 955.8] and smc["smc"]["boundary"] == old["smc"]["boundary"]
    assert Fraction(str(smc["smc"]["coefficients"][0])) == Fraction("31.6228") * Fraction(9, 10)
    assert smc["smc"]["k_switch"] == 9 and "poles" not in smc["smc"]
    assert smc["smc"]["nominal"] == old["smc"]["nominal"]
    assert fh.design.sensitivity_variant(design("trolley_fl")).K == (900, 54)


def test_facts_of_every_kind():
    from fuzzyhinf.kinds import KIND_FACTS
    assert [k for k, f in KIND_FACTS.items() if not f.realisable] == ["fl"]
    assert {k: f.knows for k, f in KIND_FACTS.items()} == {
        "ohinf": "nothing", "oiaftsfc": "nothing", "pid": "nothing", "smc": "the nominal model",
        "fl": "the exact model and state"}
    assert [k for k, f in KIND_FACTS.items() if not f.observer] == ["pid", "fl"]


@pytest.mark.parametrize("name", ["trolley_pid", "trolley_smc", "trolley_fl"])
def test_to_iosystem_closed_loop_equals_simulate_sample_time(name):
    import control

    from fuzzyhinf.iosystem import initial_state, to_iosystem
    d = design(name).with_changes({"simulation": {"T": 0.05}})
    loop = to_iosystem(d, "closed_loop", sample_time=1e-3)
    resp = control.input_output_response(loop, np.arange(51) * 1e-3, 0, initial_state(d))
    run = fh.simulate(d, "A", sample_time=1e-3, compile=False)
    assert np.array_equal(resp.outputs[0], run.y[::10][:51])
    if name == "trolley_fl":  # a state feedback: its controller reads the plant's state, not y
        assert to_iosystem(d, "controller").input_labels[:2] == ["x[0]", "x[1]"]


@pytest.mark.parametrize("kind", ["pid", "smc", "fl"])
def test_studio_buttons_run_each_baseline_and_say_what_it_knows(kind):
    pytest.importorskip("panel")
    from fuzzyhinf.studio_app import analysis
    from fuzzyhinf.studio_app.panels import CONTROLLER_LABELS, RunPanel
    from fuzzyhinf.studio_app.state import CONTROLLERS, initial_state, parse_query
    assert set(CONTROLLERS) == set(CONTROLLER_LABELS) == {"proposed", "competitor", "pid", "smc", "fl"}
    base = design("trolley").with_changes({"simulation": {"T": 0.05}})
    state, errors = parse_query(f"controller={kind}", initial_state(base))
    assert not errors and state.controller == kind
    placed = analysis.place(base, state, "design/trolley.json")
    assert placed.design.kind == "ohinf" and placed.run_design.kind == kind
    html_text, data = RunPanel.view("q", analysis.run(placed.run_design, "A"), 0.1, kind)
    knows = {"pid": "knows nothing of the plant", "smc": "knows the nominal model",
             "fl": "NOT a realisable controller"}[kind]
    assert knows in html_text and len(data["y"]) > 10
    assert ("— (no observer)" in html_text) == (kind != "smc")


def test_studio_refuses_a_baseline_base_design(capsys):
    refused(capsys, ["studio", str(DESIGNS / "trolley_pid.json"), "--no-browser"], "design", "pid button")


def test_ensemble_rows_of_a_pid_equal_their_single_runs():
    """x_D(0) = y_d(0) − y(0) reads x(0) and the reference: rows varying them (and the gains, run-time
    values of one compiled loop) equal their single runs."""
    from fuzzyhinf.loop_structure import structure_key
    d = design("trolley_pid").with_changes({"simulation": {"T": 0.05}})
    rows = [{"controller.pid.kp": 1.0, "simulation.x0[0]": 1.9, "simulation.reference.value": 1.0},
            {"controller.pid.kp": 2.0, "simulation.x0[0]": 2.1, "simulation.reference.value": 0.5}]
    ens = fh.ensemble(d, rows, "D", seed=4, progress=False)
    for i, row in enumerate(rows):
        single = d.with_changes({"controller": {"pid": {"kp": row["controller.pid.kp"]}},
                                 "simulation": {"x0": [row["simulation.x0[0]"], 1.3],
                                                "reference": {"kind": "step", "value": row["simulation.reference.value"]}}})
        assert structure_key(single) == structure_key(d)
        assert np.array_equal(ens.signal("y")[i], fh.simulate(single, "D", seed=4 + i).y)
    assert ens.summary()["quantiles"]["MSEhat"] is None and ens.summary()["knows"] == "nothing"


# -- every verb with every kind (issue 28, item 2) ---------------------------------------------------

@pytest.mark.parametrize("name,needle", [("trolley_pid", "none of the checks"), ("trolley_smc", "A2 = A0"),
                                         ("trolley_fl", "A1 = A0")])
def test_check_spr_refuses_a_baseline_naming_the_checks_that_apply(capsys, name, needle):
    refused(capsys, ["check-spr", str(DESIGNS / f"{name}.json")], "controller.kind", needle)


def test_baseline_checks_are_exact_and_can_fail():
    from fuzzyhinf.baseline_verification import baseline_checks
    assert baseline_checks(design("trolley_pid")).items == [] and baseline_checks(design("trolley_pid")).passed
    smc = baseline_checks(design("trolley_smc"))
    assert smc.passed and len(smc.items) == 3
    bad = design("trolley_smc").with_changes({"controller": {"K0": [-1, 5]}})
    failures = baseline_checks(bad).failures()
    assert len(failures) == 1 and "A2" in failures[0]
    unstable = design("trolley_fl").with_changes({"controller": {"K": [1000, -1]}})
    assert not baseline_checks(unstable).passed


def test_report_of_each_baseline(tmp_path):
    for name in ("trolley_pid", "trolley_smc", "trolley_fl"):
        files = fh.write_report(design(name), tmp_path / name, cases=("A",), progress=False, sample_sweep=False,
                                T=0.05)
        text = files.markdown.read_text()
        assert files.ok and "Controller: " in text and "fuzzy_sets.png" not in text
        assert ("NOT a realisable controller" in text) == (name == "trolley_fl")
        assert ("| A | " in text) and ("— |" in text) == (name != "trolley_smc")  # absent MSÊ, MSẼ


def test_compare_with_a_rival_of_any_kind(capsys):
    assert main(["compare", str(DESIGNS / "trolley.json"), "--rival", str(DESIGNS / "trolley_fl.json"), "--cases",
                 "A", "--T", "0.05", "--json", "--no-progress"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["labels"] == {"proposed": "OH∞IAZTSFC", "competitor": "FL (bound)"}
    assert out["controllers"]["competitor"]["realisable"] is False
    assert out["rows"][0]["competitor"]["MSEhat"] is None and out["rows"][0]["improvement"]["MSEhat"] is None
    refused(capsys, ["compare", str(DESIGNS / "trolley_pid.json"), "--cases", "A", "--no-progress"], "--rival")


@pytest.mark.parametrize("name", ["trolley_pid", "trolley_smc", "trolley_fl"])
def test_tune_each_baseline_under_its_own_checks(tmp_path, name):
    from fuzzyhinf.baseline_verification import baseline_checks
    from fuzzyhinf.loop_structure import structure_key
    start = design(name).with_changes({"simulation": {"T": 0.1}})
    result = fh.tune(start, cases=("A",), trials=8, seed=1, out=tmp_path / "tuned.json", bounds={"max_u": 5})
    assert result.design is not None and result.design.kind == start.kind
    assert baseline_checks(result.design).passed and structure_key(result.design) == structure_key(start)
    assert result.value <= result.start_value and fh.load_design(tmp_path / "tuned.json").kind == start.kind


def test_pid_space_is_log_around_the_start():
    from fuzzyhinf.tuning_space import design_space, start_point
    d = design("trolley_pid")
    space = design_space(d)
    assert space["pid.kp"] == ("log", pytest.approx(0.080452), pytest.approx(8.0452))
    assert space["pid.tr"] == ("log", pytest.approx(0.00125), pytest.approx(0.02))
    gains = d.document["controller"]["pid"]
    assert start_point(d, space) == pytest.approx({f"pid.{k}": float(gains[k]) for k in ("kp", "ki", "kd", "tf", "tr")},
                                                  rel=1e-12)
    with pytest.raises(fh.OptionError, match="space.lambda"):
        design_space(d, {"lambda": [1, 2]})


def test_robustness_refuses_a_bound_on_an_absent_metric():
    with pytest.raises(fh.OptionError, match="MSEhat is absent"):
        fh.robustness(design("trolley_pid"), {"plant.params.m": "uniform(0.9,1.1)"}, 4, "MSEhat<=0.1")


def test_the_public_baseline_checks_stays_the_function_once_its_module_is_imported():
    # a submodule named as the function it exports would replace fuzzyhinf.baseline_checks on import
    import fuzzyhinf.baseline_verification  # noqa: F401

    assert callable(fh.baseline_checks) and fh.baseline_checks.__module__ == "fuzzyhinf.baseline_verification"
    package = Path(fh.__file__).parent  # and no other public function shares its name with a module
    assert not [name for name in fh.__all__ if name.islower() and (package / f"{name}.py").exists()]
