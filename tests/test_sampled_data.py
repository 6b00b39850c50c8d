"""The sampled-data mode (spec §14): held values, the controller part, refusals."""
import math

import numpy as np
import pytest
from conftest import DESIGNS, refused

import fuzzyhinf
from fuzzyhinf.closedloop import structure_difference
from fuzzyhinf.controller_part import ControllerPart
from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.scenarios import build_scenario
from fuzzyhinf.simulation import build, simulate, with_sample_time

DT = 1e-4  # the trolley's RK4 step


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})


def periods(k: np.ndarray, q: int) -> np.ndarray:
    """The sample each grid point belongs to: ``q · floor(k / q)``."""
    return q * (k // q)


# -- refusals ----------------------------------------------------------------------------------------

def test_a_period_that_is_not_a_multiple_of_dt_is_refused(capsys, trolley_doc, write_doc):
    bad = dict(trolley_doc)
    bad["simulation"] = dict(trolley_doc["simulation"], sampling={"period": 0.00015})
    with pytest.raises(DesignError) as err:
        fuzzyhinf.load_design(write_doc(bad))
    assert err.value.field == "simulation.sampling.period"
    for needle in ("0.00015", "dt = 0.0001 s", "0.0001 s and 0.0002 s"):
        assert needle in str(err.value)
    refused(capsys, ["simulate", str(write_doc(bad)), "--T", "0.001"], "simulation.sampling.period", "0.0002 s")
    refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--sample-time", "0.00025", "--T", "0.001"],
            "'--sample-time'", "0.00025", "0.0002 s and 0.0003 s")
    refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--sample-time", "0"], "--sample-time")
    refused(capsys, ["compare", str(DESIGNS / "trolley.json"), "--sample-time", "1.5e-4"], "'--sample-time'")
    refused(capsys, ["tune", str(DESIGNS / "trolley.json"), "--sample-time", "1.5e-4", "-o", "never.json"],
            "'--sample-time'")
    with pytest.raises(OptionError, match="sample_time"):
        simulate(DESIGNS / "trolley.json", "A", T=0.001, sample_time=0.5e-4)


def test_a_period_longer_than_the_horizon_is_refused(capsys, trolley_doc, write_doc):
    # a period beyond T never samples: the run would report J1 = J2 = 0 for no control at all
    err = refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--T", "0.2", "--sample-time", "1e300"],
                  "'--sample-time'", "no longer than the horizon T = 0.2 s")
    assert "J1" not in err
    refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--T", "0.2", "--sample-time", "0.2001"],
            "no longer than the horizon")
    refused(capsys, ["compare", str(DESIGNS / "trolley.json"), "--sample-time", "2"], "'--sample-time'", "T = 1 s")
    bad = dict(trolley_doc, simulation=dict(trolley_doc["simulation"], T=0.01, sampling={"period": 0.02}))
    with pytest.raises(DesignError, match="no longer than the horizon") as exc:
        fuzzyhinf.load_design(write_doc(bad))
    assert exc.value.field == "simulation.sampling.period"
    with pytest.raises(OptionError, match="no longer than the horizon"):  # --T shortens the horizon below it
        simulate(DESIGNS / "trolley.json", "A", T=0.001, sample_time=0.002)
    assert simulate(DESIGNS / "trolley.json", "A", T=0.001, sample_time=0.001, compile=False).sample_time == 0.001


def test_a_period_shorter_than_dt_says_so(capsys):
    err = refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--T", "0.2", "--sample-time", "1e-5"],
                  "'--sample-time'", "shorter than one step", "dt = 0.0001 s")
    assert "0.0001 s and 0.0001 s" not in err  # the old message named the same multiple twice
    trolley = load_design(DESIGNS / "trolley.json")
    from fuzzyhinf.controller_part import substep_count
    with pytest.raises(OptionError, match="shorter than one step") as exc:
        substep_count(trolley, 1e-5)
    assert "0.0001 s or 0.0001 s" not in str(exc.value)


def test_the_period_is_structure(trolley):
    sampled = with_sample_time(trolley, 5 * DT)
    assert sampled.sample_steps == 5 and trolley.sample_steps == 0
    assert math.isclose(sampled.sample_period, 5 * DT) and trolley.sample_period is None
    assert structure_difference(trolley, sampled) == "simulation.sampling"


# -- what the controller holds -------------------------------------------------------------------------

def test_v_and_the_measurement_are_held_over_each_period(trolley):
    q = 7
    r = simulate(trolley, "D", seed=3, sample_time=q * DT)
    k = np.arange(r.t.size)
    held = periods(k, q)
    np.testing.assert_array_equal(r.v, r.v[held])
    assert np.count_nonzero(np.diff(r.v[::q])) == r.v[::q].size - 1  # a new v at every sample
    # y_m(t) = y(t_k) + ν_k over [t_k, t_k + T_s): what the controller read at the sample
    np.testing.assert_array_equal(r.y_m, r.y[held] + r.signals["noise"][held])
    assert np.count_nonzero(r.y_m != r.y + r.signals["noise"]) > 0.5 * r.t.size
    # ū' = v_k is constant over a step: RK4 advances u by dt·v_k exactly up to rounding
    np.testing.assert_allclose(np.diff(r.u[:, 0]), DT * r.v[:-1], rtol=1e-9, atol=1e-15)
    # the reference the controller sees is held too: ê1 = y_d(t_k) − x̂1(t)
    np.testing.assert_array_equal(r.signals["ehat1"], r.yd[held] - r.xhat[:, 0])


@pytest.mark.parametrize("on_loss", ["hold", "zero"])
def test_data_loss_is_read_at_the_samples(trolley, on_loss):
    q = 4
    r = simulate(trolley, "E", seed=1, sample_time=q * DT, on_loss=on_loss)
    arrival = r.signals["arrival"]
    samples = np.arange(0, r.t.size, q)
    assert 0 < np.count_nonzero(arrival[samples] == 0) < samples.size
    last = float(trolley.x0[0])  # the held measurement starts at y(0)
    for k in samples:
        if arrival[k]:
            expected = last = r.y[k]
        else:
            expected = last if on_loss == "hold" else 0.0
        assert r.y_m[k] == expected, k
        np.testing.assert_array_equal(r.y_m[k:k + q], expected)


def test_the_period_dt_holds_v_over_one_step(trolley):
    cont = simulate(trolley, "A")
    one = simulate(trolley, "A", sample_time=DT)
    assert not np.array_equal(cont.y, one.y)  # v is held over the step, not re-evaluated at its stages
    assert abs(one.MSE - cont.MSE) < 1e-3 * cont.MSE
    assert np.max(np.abs(one.y - cont.y)) < 1e-3


def test_a_sampling_section_in_the_design_is_the_option(trolley):
    in_file = trolley.with_changes({"simulation": {"sampling": {"period": 3 * DT}}})
    a = simulate(in_file, "A")
    b = simulate(trolley, "A", sample_time=3 * DT)
    np.testing.assert_array_equal(a.y, b.y)
    np.testing.assert_array_equal(a.v, b.v)


# -- the controller part (spec §14: the exported controller is the controller of this mode) -------------

@pytest.mark.parametrize("name, T, q, case", [("trolley", 0.03, 10, "D"), ("third_order", 0.5, 3, "D+E")])
def test_controller_states_equal_the_controller_part(name, T, q, case):
    design = load_design(DESIGNS / f"{name}.json").with_changes(
        {"simulation": {"T": T, "sampling": {"period": q * load_design(DESIGNS / f"{name}.json").dt}}})
    scenario = build_scenario(design, case)
    cl, integ = build(design, scenario)
    r = simulate(design, case, seed=2)
    noise, arrival = r.signals["noise"], r.signals["arrival"]
    traj = integ.run(cl.initial_state(design), 0.0, design.steps, noise, arrival, float(design.x0[0]),
                     bound=design.divergence_bound, parameters=cl.parameter_values(design, scenario))
    part = ControllerPart(design, sample_time=q * design.dt)
    block = slice(cl.slices["xhat"].start, cl.slices["zg"].stop)
    assert part.state_size == block.stop - block.start
    xc = part.initial_state()
    value = float(design.reference.get("value", 1.0))
    reference = np.r_[value, np.zeros(design.n)]  # a step: y_d and its n derivatives at t_k
    for k in range(0, design.steps + 1, q):
        sim = traj.states[k, block]
        np.testing.assert_allclose(xc, sim, rtol=1e-12, atol=1e-12, err_msg=f"sample {k}")
        xc, u, v = part.step(xc, r.y_m[k], reference)
        assert u == r.u[k, 0] and math.isclose(v, r.v[k], rel_tol=1e-12, abs_tol=1e-12), k


# -- backends and batches ------------------------------------------------------------------------------

def test_compiled_and_virtual_machine_runs_are_equal(trolley):
    kw = dict(seed=5, sample_time=6 * DT, T=0.02)
    a = simulate(trolley, "D+E", compile=True, **kw)
    b = simulate(trolley, "D+E", compile=False, **kw)
    assert (a.backend, b.backend) == ("compiled", "casadi-vm")
    for name in ("y", "v", "y_m", "theta_g", "u"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_ensemble_rows_equal_single_runs(trolley):
    sampled = with_sample_time(trolley, 5 * DT)
    runs = [{"plant.params.m": m, "controller.lambda": lam} for m, lam in ((0.9, 0.01), (1.1, 0.02))]
    ens = fuzzyhinf.ensemble(sampled, runs, "D", 4, signals=("y", "v"), progress=False)
    for i, row in enumerate(runs):
        one = simulate(sampled.with_changes({"plant": {"params": {"m": row["plant.params.m"]}},
                                             "controller": {"lambda": row["controller.lambda"]}}), "D", seed=4 + i)
        np.testing.assert_array_equal(ens.signal("y")[i], one.y)
        np.testing.assert_array_equal(ens.signal("v")[i], one.v)
        assert ens.table["MSE"][i] == one.MSE
    with pytest.raises(DesignError, match="changes the structure"):  # the period is structure
        fuzzyhinf.ensemble(sampled, [{"simulation.sampling.period": p} for p in (5 * DT, 10 * DT)], progress=False)


# -- the report's sample-time sweep --------------------------------------------------------------------

def test_the_sweep_marks_where_tracking_degrades():
    from fuzzyhinf.report import sample_time_sweep
    third = load_design(DESIGNS / "third_order.json").with_changes({"simulation": {"T": 0.3}})
    rows = sample_time_sweep(third, "A", multiples=(1, 5), compile=False)
    assert [r["sample_time"] for r in rows] == [None, pytest.approx(1e-3), pytest.approx(5e-3)]
    cont, one, five = rows
    assert not cont["diverged"] and not one["diverged"] and five["diverged"]  # 5 ms is too slow for it
    assert abs(one["MSE"] - cont["MSE"]) < 0.1 * cont["MSE"] and not one["degraded"]
    assert five["degraded"] and five["MSE"] is None


def test_report_sample_sweep_section(tmp_path):
    from fuzzyhinf.cli import main
    out = tmp_path / "rep"
    assert main(["report", str(DESIGNS / "trolley.json"), "--T", "0.005", "--sample-sweep", "--no-progress",
                 "-o", str(out)]) == 0
    text = (out / "report.md").read_text()
    section = text.split("## Sample time (docs/deployment.md, sampled-data mode)", 1)[1]
    assert "| continuous |" in section and "(50·dt)" in section
    assert "Tracking stays within 10 % of continuous control" in section
    assert (out / "figures" / "sample_time.png").stat().st_size > 1000
    plain = tmp_path / "plain"
    assert main(["report", str(DESIGNS / "trolley.json"), "--T", "0.005", "--no-progress", "--no-sample-sweep",
                 "-o", str(plain)]) == 0
    assert "## Sample time" not in (plain / "report.md").read_text()  # left out when asked
    default = tmp_path / "default"
    assert main(["report", str(DESIGNS / "trolley.json"), "--T", "0.005", "--no-progress", "-o", str(default)]) == 0
    assert "## Sample time (docs/deployment.md" in (default / "report.md").read_text()  # in the report by default


def test_the_sweep_leaves_out_periods_longer_than_the_horizon():
    from fuzzyhinf.report import sample_time_sweep
    rows = sample_time_sweep(load_design(DESIGNS / "trolley.json"), "A", T=0.002, compile=False)
    assert [r["multiple"] for r in rows] == [None, 1, 2, 5, 10, 20]  # 50·dt = 0.005 s > T = 0.002 s


def test_the_sweep_of_a_sampled_design_compares_with_continuous_control():
    from fuzzyhinf.report import sample_time_sweep
    trolley = load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})
    sampled = with_sample_time(trolley, 10 * trolley.dt)
    rows = sample_time_sweep(sampled, "A", multiples=(10,), compile=False)
    assert rows[0]["MSE"] == simulate(trolley, "A", compile=False).MSE  # the reference row is continuous
    assert rows[1]["MSE"] == simulate(sampled, "A", compile=False).MSE


def test_cli_simulate_sample_sweep_prints_the_table(capsys):
    from fuzzyhinf.cli import main
    assert main(["simulate", str(DESIGNS / "third_order.json"), "--T", "0.3", "--sample-sweep"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line for line in lines[2:-1]}
    assert set(rows) == {"continuous", "0.001", "0.002", "0.005", "0.01", "0.02", "0.05"}
    assert rows["0.005"].split()[-1] == "yes" and "diverged" in rows["0.005"]  # as the library sweep says
    assert rows["0.001"].split()[-1] == "no"
    assert "up to a sample time of 0.002 s and degrades from 0.005 s on" in lines[-1]
    for extra in (["--sample-time", "0.002"], ["--json"]):
        assert main(["simulate", str(DESIGNS / "trolley.json"), "--sample-sweep", *extra]) == 2
        assert "--sample-sweep" in capsys.readouterr().err
