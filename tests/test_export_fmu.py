"""``fuzzyhinf export fmu`` (issue 11, item 3; spec §14): the FMI 2.0 Co-Simulation FMU of the controller.

Checked with FMPy: ``fmpy.validate_fmu`` reports nothing; a closed loop with
the FMU stepped by FMPy's ``FMU2Slave`` gives the controller outputs of the
C export (compiled separately and called through ctypes) in the same loop;
``fmpy.simulate_fmu`` fed a recorded measurement gives the C export's u and v.
"""
import shutil

import numpy as np
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.design import load_design

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")

PERIODS = 300


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export import export_c, export_fmu
    from fuzzyhinf.export.native import build_shared
    design = load_design(DESIGNS / "trolley.json")
    folder = tmp_path_factory.mktemp("fmu")
    fmu = export_fmu(design, folder / "trolley_ctrl.fmu")
    export_c(design, folder / "c")
    return {"design": design, "fmu": fmu, "lib": build_shared(folder / "c"), "part": ControllerPart(design)}


def c_controller(setup):
    from fuzzyhinf.export.native import CController
    return CController(setup["lib"], "fuzzyhinf_ctrl", setup["part"].state_size)


def slave(path, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    unzipped = extract(str(path), unzipdir=str(tmp_path / "unzipped"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="controller")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    refs = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, refs


def reference(design):
    assert design.reference["kind"] == "step"
    return [design.reference["value"]] + [0.0] * design.n


def test_validate_fmu_reports_nothing(setup):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(setup["fmu"])) == []


def test_model_description_variables(setup):
    from fmpy import read_model_description
    md = read_model_description(str(setup["fmu"]))
    by_name = {v.name: v for v in md.modelVariables}
    n = setup["design"].n
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["y"] + [f"r[{i}]" for i in range(n + 1)]
    assert [v.name for v in md.modelVariables if v.causality == "output"] == ["u", "v"]
    assert by_name["sample_time"].variability == "fixed"
    assert float(by_name["sample_time"].start) == setup["design"].dt == setup["part"].sample_time
    assert by_name["adaptation"].type == "Boolean" and by_name["adaptation"].variability == "tunable"
    assert md.coSimulation.modelIdentifier == "trolley_ctrl"


def loop(setup, step):
    """A closed loop with the design's exported plant (case A); ``step(y, r, k) -> v``; returns the y sequence."""
    from fuzzyhinf.export.plantcode import ExportedPlant
    d, part = setup["design"], setup["part"]
    plant, ys = ExportedPlant(d, "A", sample_time=part.sample_time, substeps=part.substeps), []
    for k in range(PERIODS):
        ys.append(plant.output)
        v = step(plant.output, reference(d), k)
        assert plant.step(plant.xp[d.n:d.n + d.m], v)  # the plant's own copy of ū
    return np.array(ys)


@pytest.mark.parametrize("freeze", [None, 100])
def test_closed_loop_with_the_fmu_equals_the_c_export(setup, tmp_path, freeze):
    fmu, vr = slave(setup["fmu"], tmp_path)
    c = c_controller(setup)
    n, ts = setup["design"].n, setup["part"].sample_time
    inputs = [vr["y"]] + [vr[f"r[{i}]"] for i in range(n + 1)]
    out_fmu, out_c = [], []

    def by_fmu(y, r, k):
        if k == freeze:
            fmu.setBoolean([vr["adaptation"]], [False])
        fmu.setReal(inputs, [y, *r])
        u, v = fmu.getReal([vr["u"], vr["v"]])
        fmu.doStep(currentCommunicationPoint=k * ts, communicationStepSize=ts)
        out_fmu.append((u, v))
        return v

    def by_c(y, r, k):
        if k == freeze:
            c.call("set_adaptation", 0)
        code, u, v = c.step(y, r)
        assert code == 0
        out_c.append((u, v))
        return v
    y_fmu, y_c = loop(setup, by_fmu), loop(setup, by_c)
    fmu.terminate()
    fmu.freeInstance()
    assert np.array_equal(np.array(out_fmu), np.array(out_c))
    assert np.array_equal(y_fmu, y_c)
    assert np.ptp(y_c) > 0.01  # the loop moved


def test_closed_loop_matches_the_simulators_sampled_run(setup):
    """The C controller with the exported plant against simulate(..., sample_time=dt), case A."""
    from fuzzyhinf.simulation import simulate
    c = c_controller(setup)
    d = setup["design"]
    run = simulate(d, "A", T=PERIODS * d.dt, sample_time=d.dt, compile=False)
    y = loop(setup, lambda y, r, k: c.step(y, r)[2])
    np.testing.assert_allclose(y, run.y[:PERIODS], rtol=1e-12, atol=1e-12)


def test_simulate_fmu_with_a_recorded_measurement(setup):
    """fmpy.simulate_fmu fed y_m of a simulation: its u, v are the C export's (u at t_k, v = law at the inputs)."""
    from fmpy import simulate_fmu

    from fuzzyhinf.simulation import simulate
    d, c = setup["design"], c_controller(setup)
    ts, n = setup["part"].sample_time, d.n
    ym = simulate(d, "D", T=PERIODS * d.dt, compile=False).y_m
    t = np.arange(PERIODS + 1) * ts
    names = ["time", "y"] + [f"r[{i}]" for i in range(n + 1)]
    signal = np.zeros(PERIODS + 1, dtype=[(name, float) for name in names])
    signal["time"], signal["y"] = t, ym[:PERIODS + 1]
    signal["r[0]"] = reference(d)[0]
    res = simulate_fmu(str(setup["fmu"]), stop_time=PERIODS * ts, output_interval=ts, input=signal,
                       output=["u", "v"], fmi_type="CoSimulation")
    assert len(res) == PERIODS + 1
    r = reference(d)
    u_c, v_c = [c.xc[setup["part"].slices["ubar"]][0]], [c.output(ym[0], r)[2]]
    for k in range(PERIODS):  # after doStep k the FMU shows ū_1(t_{k+1}) and the law at the inputs of t_k
        c.step(ym[k], r)
        u_c.append(c.xc[setup["part"].slices["ubar"]][0])
        v_c.append(c.output(ym[k], r)[2])
    np.testing.assert_allclose(res["u"], u_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res["v"][1:], v_c[1:], rtol=1e-12, atol=1e-12)


def test_fmu_refuses_what_it_cannot_do(setup, tmp_path):
    fmu, vr = slave(setup["fmu"], tmp_path)
    from fmpy.fmi1 import FMICallException
    with pytest.raises(FMICallException):
        fmu.setReal([vr["sample_time"]], [2e-4])   # fixed by the export
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.5e-4)  # not a multiple of T_s
    fmu.setReal([vr["y"]], [float("nan")])
    with pytest.raises(FMICallException):
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-4)
    fmu.freeInstance()


@pytest.mark.parametrize("name,needle", [("9.fmu", "C identifier"), ("ctrl.zip", ".fmu")])
def test_bad_fmu_names_exit_2(tmp_path, capsys, name, needle):
    refused(capsys, ["export", "fmu", str(DESIGNS / "trolley.json"), "-o", str(tmp_path / name)], needle)
    assert not (tmp_path / name).exists()


def test_foreign_file_is_not_replaced(tmp_path, capsys):
    target = tmp_path / "ctrl.fmu"
    target.write_bytes(b"not an fmu")
    refused(capsys, ["export", "fmu", str(DESIGNS / "trolley.json"), "-o", str(target)], "--force")
    assert target.read_bytes() == b"not an fmu"
