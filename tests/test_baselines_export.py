"""The baselines' controller export (spec §14, §15; issue 28, item 2): pid and smc as C, FMU and firmware.

pid and smc are realisable: their exported C is the controller part of the simulator's sampled-data
mode, so fed the simulator's y_m(t_k) it gives the simulator's u and v at every sample, and with the
exported plant (``--with-plant``) its host closed loop equals ``simulate(..., sample_time=TS)`` bit
for bit, as the fuzzy controllers' does; the double firmware under QEMU to 1e-9.  fl feeds back the
true state: every export refuses it (exit 2, saying why).
"""
import shutil

import numpy as np
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.design import load_design

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler (cc) and make")

REALISABLE = ("trolley_pid", "trolley_smc")
#: The sample time of the closed loops: 10 RK4 steps of the trolley's dt.
TS = 1e-3
_BUILT = {}


def built(tmp_path_factory, name, with_plant=False):
    """Export ``design/NAME.json`` at TS (with the plant: and build ./example), once per session."""
    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export import export_c
    from fuzzyhinf.export.firmware import make
    from fuzzyhinf.export.native import build_shared
    key = (name, with_plant)
    if key not in _BUILT:
        design = load_design(DESIGNS / f"{name}.json")
        folder = tmp_path_factory.mktemp(f"baseline_{name}_{int(with_plant)}")
        written = export_c(design, folder, sample_time=TS, with_plant=with_plant)
        out = {"design": design, "folder": folder, "written": written, "part": ControllerPart(design, TS)}
        if with_plant:
            make(folder, "example")
        else:
            out["lib"] = build_shared(folder)
        _BUILT[key] = out
    return _BUILT[key]


def sampled_run(design, case, periods):
    from fuzzyhinf.simulation import simulate
    return simulate(design, case, T=periods * TS, sample_time=TS, seed=5, compile=False)


@pytest.mark.parametrize("name", REALISABLE)
@pytest.mark.parametrize("case", ["A", "D", "E", "F"])
def test_c_controller_gives_the_simulators_sampled_u_and_v(tmp_path_factory, name, case):
    from fuzzyhinf.export.native import CController
    exp = built(tmp_path_factory, name)
    d, part = exp["design"], exp["part"]
    run = sampled_run(d, case, 200)
    c = CController(exp["lib"], "fuzzyhinf_ctrl", part.state_size)
    r = np.array([1.0] + [0.0] * d.n)
    q = int(round(TS / d.dt))
    x = part.initial_state()
    assert np.array_equal(c.xc, x)
    for k in range(0, len(run.t) - 1, q):
        if "xhat" in part.slices:
            assert np.array_equal(c.xc[part.slices["xhat"]], run.xhat[k])
        assert np.array_equal(c.xc[part.slices["ubar"]], run.u[k])
        code, u, v = c.step(run.y_m[k], r)
        assert code == 0 and u == run.signals["u"][k] and v == run.v[k]
        x, _, _ = part.step(x, run.y_m[k], r)
        assert np.array_equal(c.xc, x)


def test_header_names_the_baselines_blocks(tmp_path_factory):
    import re
    header = built(tmp_path_factory, "trolley_pid")["written"]["header"].read_text()
    assert "x_c = (x_I, x_D, ubar)" in header and "pid, no observer" in header
    assert re.search(r"#define fuzzyhinf_ctrl_X_D_OFFSET 1\b", header)
    assert re.search(r"#define fuzzyhinf_ctrl_NXHAT 0\b", header)
    smc = built(tmp_path_factory, "trolley_smc")["written"]["header"].read_text()
    assert "x_c = (xhat, ubar)" in smc and re.search(r"#define fuzzyhinf_ctrl_NXHAT 2\b", smc)


@pytest.mark.parametrize("name", REALISABLE)
def test_host_closed_loop_equals_simulate_sample_time_bit_for_bit(tmp_path_factory, name):
    from fuzzyhinf.export.firmware import run_host
    exp = built(tmp_path_factory, name, with_plant=True)
    for case in ("A", "C", "F", "H", "J"):
        samples = 330 if case == "C" else 120
        status, table = run_host(exp["folder"], case, samples, timeout=600)
        assert status == 0, table.get("notes")
        run = sampled_run(exp["design"], case, samples)
        q = int(round(TS / exp["design"].dt))
        assert np.array_equal(table["y"], run.y[::q][:samples]), case
        assert np.array_equal(table["u"], np.asarray(run.signals["u"])[::q][:samples]), case


@pytest.mark.parametrize("name", REALISABLE)
def test_double_firmware_equals_the_simulator_under_qemu(tmp_path_factory, name):
    from fuzzyhinf.export.firmware import make, missing_tools, run_firmware
    if missing_tools():
        pytest.skip("needs " + ", ".join(missing_tools()))
    exp = built(tmp_path_factory, name, with_plant=True)
    make(exp["folder"], "cortex-m4")
    status, table = run_firmware(exp["folder"], "A", 100, timeout=600)
    assert status == 0, table.get("notes")
    run = sampled_run(exp["design"], "A", 100)
    q = int(round(TS / exp["design"].dt))
    y = run.y[::q][:100]
    assert np.max(np.abs(table["y"] - y)) <= 1e-9 * max(1.0, np.max(np.abs(y)))


def test_fmu_of_a_pid_validates_and_equals_the_c_export(tmp_path_factory, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.validation import validate_fmu

    from fuzzyhinf.export import export_fmu
    from fuzzyhinf.export.native import CController
    exp = built(tmp_path_factory, "trolley_pid")
    fmu_path = export_fmu(exp["design"], tmp_path / "pid_ctrl.fmu", sample_time=TS)
    assert validate_fmu(str(fmu_path)) == []
    md = read_model_description(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path), unzipdir=str(tmp_path / "unzipped")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="pid")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    c = CController(exp["lib"], "fuzzyhinf_ctrl", exp["part"].state_size)
    run = sampled_run(exp["design"], "D", 100)
    r = [1.0, 0.0, 0.0]
    for k in range(0, 1000, 10):
        fmu.setReal([vr["y"], vr["r[0]"], vr["r[1]"], vr["r[2]"]], [run.y_m[k], *r])
        u, v = fmu.getReal([vr["u"], vr["v"]])
        fmu.doStep(currentCommunicationPoint=k * exp["design"].dt, communicationStepSize=TS)
        code, uc, vc = c.step(run.y_m[k], r)
        assert code == 0 and (u, v) == (uc, vc)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("argv", [["export", "c"], ["export", "c", "--with-plant"], ["export", "fmu"]])
def test_fl_is_not_realisable_and_every_export_refuses_it(tmp_path, capsys, argv):
    out = tmp_path / ("fl.fmu" if argv[1] == "fmu" else "out")
    refused(capsys, [*argv[:2], str(DESIGNS / "trolley_fl.json"), "-o", str(out), *argv[2:]],
            "controller.kind", "realisable", "true state")
    assert not out.exists()
