"""fuzzyhinf.ensembles: every row of an ensemble equals its single simulate run, bit for bit."""
import io
import math

import numpy as np
import pandas as pd
import pytest

import fuzzyhinf
from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.engine import SimulationDiverged, find_compiler
from fuzzyhinf.ensembles import METRICS, ensemble, run_chunk
from fuzzyhinf.sampling import apply_run
from fuzzyhinf.simulation import simulate

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
SIGNALS = ("y", "v", "u", "ghat")


@pytest.fixture(scope="module")
def trolley():
    return load_design("design/trolley.json").with_changes({"simulation": {"T": 0.05}})


@pytest.fixture(scope="module")
def third():
    return load_design("design/third_order.json").with_changes({"simulation": {"T": 0.2}})


def single(design, row, case, seed):
    """The single run of a row: simulate(apply_run(design, row)[0], case, seed) (None when it diverges)."""
    try:
        return fuzzyhinf.simulate(apply_run(design, row)[0], case, seed=seed)
    except SimulationDiverged as exc:
        return exc


def assert_rows_are_single_runs(design, runs, case="A", seed=0, **options):
    ens = ensemble(design, runs, case, seed, signals=SIGNALS, progress=False, **options)
    rows = runs.to_dict("records") if isinstance(runs, pd.DataFrame) else runs
    assert list(ens.table["run"]) == list(range(len(rows)))
    for i, row in enumerate(rows):
        row_seed = int(row["seed"]) if "seed" in row else seed + i
        assert ens.table["seed"][i] == row_seed
        ref = single(design, {k: v for k, v in row.items() if k != "seed"}, case, row_seed)
        assert not isinstance(ref, SimulationDiverged), f"row {i} diverged: {ref}"
        assert not ens.table["diverged"][i]
        for name in SIGNALS:
            expected = {"v": ref.v, "y": ref.y, "ghat": ref.ghat, "u": ref.u[:, 0]}[name]
            assert np.array_equal(ens.signal(name)[i], expected), (i, name)
        for name, value in ref.metrics().items():
            got = ens.table[name][i]
            assert (math.isnan(got) if value is None else got == value), (i, name, got, value)
        assert ens.table["settled"][i] == (ref.Ts is not None)
    return ens


@pytest.mark.parametrize("runs", [
    [{"controller.lambda": v} for v in (0.005, 0.0125, 0.02)],
    [{"controller.K": k} for k in ([1000, 60], [900, 55], [1100, 70])],
    [{"controller.K0": k, "controller.K[1]": k1} for k, k1 in (([1, 2], 60), ([2, 1], 50), ([3, 3], 65))],
    [{"plant.params.m": m, "plant.params.k": k, "plant.params.f": f}
     for m, k, f in ((0.8, 8, 160), (1.0, 10, 200), (1.2, 12, 240))],
    [{"simulation.x0": x, "simulation.xhat0[1]": xh}
     for x, xh in (((2, 1.3), 1.2), ((1.5, 0), 0.5), ((2.5, -1), -0.3))],
    [{"simulation.reference.value": v, "controller.gamma[1]": g} for v, g in ((1.0, 2), (0.5, 1), (1.5, 4))],
], ids=["lambda", "K", "K0", "plant", "initial-states", "reference"])
def test_rows_varying_run_time_values_equal_their_single_runs(trolley, runs):
    assert_rows_are_single_runs(trolley, runs, seed=4)


def test_a_dataframe_from_sample_with_seeds_under_noise_and_loss(trolley):
    runs = fuzzyhinf.sample(trolley, {"plant.params.m": "uniform(0.8, 1.2)", "seed": "list(3, 7, 11)",
                                               "cases.noise.snr_db": "uniform(30, 50)",
                                               "cases.data_loss.arrival_probability": "uniform(0.5, 0.9)"}, 4)
    assert_rows_are_single_runs(trolley, runs, "D+E")


@pytest.mark.parametrize("case", ["A", "B", "C", "D", "E", "F", "G"])
def test_every_case_rows_equal_single_runs(trolley, case):
    runs = [{"controller.lambda": 0.008, "plant.params.m": 0.9, "cases.sine_disturbance.amplitude": 2.0},
            {"controller.lambda": 0.015, "plant.params.m": 1.1, "cases.sine_disturbance.amplitude": 4.0}]
    assert_rows_are_single_runs(trolley, runs, case, seed=2)


def test_third_order_gains_and_pulse_amplitude(third):
    runs = [{"controller.K": k, "cases.pulse_disturbance.amplitude": a, "simulation.x0[0]": x}
            for k, a, x in (([600, 400, 100], 1.0, 0.2), ([540, 360, 90], 0.5, 0.1))]
    assert_rows_are_single_runs(third, runs, "C", seed=1)
    assert_rows_are_single_runs(third, [{"adaptation.M_g": 50.0, "adaptation.epsilon": 0.1}], "D", seed=5)


def test_chunks_and_run_chunk_give_the_rows_of_one_call(trolley):
    runs = [{"controller.lambda": v} for v in np.linspace(0.005, 0.02, 5)]
    one = ensemble(trolley, runs, "D", 9, progress=False)
    chunked = ensemble(trolley, runs, "D", 9, progress=False, chunk_size=2)
    assert np.array_equal(one.signal("y"), chunked.signal("y"))
    pd.testing.assert_frame_equal(one.table.drop(columns="wall_time"), chunked.table.drop(columns="wall_time"))
    part = run_chunk(trolley.to_document(), "D", runs[3:], [3, 4], 9, ("y",), 1)
    assert np.array_equal(part["signals"]["y"], one.signal("y")[3:])
    assert [r["MSE"] for r in part["records"]] == list(one.table["MSE"][3:])


def test_a_diverging_row_is_recorded_and_the_others_are_their_single_runs(trolley):
    runs = [{"controller.lambda": 0.01, "plant.params.f": 200}, {"controller.lambda": 1e-9, "plant.params.f": 200},
            {"controller.lambda": 0.02, "plant.params.f": 150}]
    ens = ensemble(trolley, runs, "A", signals=("y",), progress=False)
    exc = single(trolley, runs[1], "A", 1)
    assert isinstance(exc, SimulationDiverged)
    tab = ens.table
    assert list(tab["diverged"]) == [False, True, False]
    assert tab["t_diverged"][1] == exc.time and tab["diverged_state"][1] == exc.state_name
    assert all(math.isnan(tab[m][1]) for m in METRICS) and not tab["settled"][1]
    step = round(exc.time / trolley.dt)
    assert np.isnan(ens.signal("y")[1, step + 1:]).all() and np.isfinite(ens.signal("y")[1, :step]).all()
    for i in (0, 2):
        assert np.array_equal(ens.signal("y")[i], single(trolley, runs[i], "A", i).y)
    summary = ens.summary()
    assert summary["diverged"] == 1 and summary["diverged_runs"] == [1] and summary["runs"] == 3


@pytest.mark.parametrize("path, nominal, changed", [
    ("controller.observer_form", "error", "model"),
    ("controller.compensation", True, False),
])
def test_structure_changes_are_refused_naming_the_key(trolley, path, nominal, changed):
    with pytest.raises(DesignError) as err:
        ensemble(trolley, [{path: nominal}, {path: changed}], "B", progress=False)
    assert err.value.field == path
    assert "changes the structure of the closed loop" in str(err.value) and "run 1" in str(err.value)


def test_alpha_and_the_sine_frequency_vary_in_one_build(trolley):
    """Spec §13: α and the disturbance's ω are run-time values; each row equals its single run."""
    from fuzzyhinf.simulation import cached_builds, clear_build_cache
    short = trolley.with_changes({"simulation": {"T": 0.02}})
    clear_build_cache()
    rows = [{"controller.alpha": 20, "cases.sine_disturbance.omega": 20},
            {"controller.alpha": 12.5, "cases.sine_disturbance.omega": 31}]
    ens = ensemble(short, rows, "B", progress=False)
    assert cached_builds() == 1
    for i, row in enumerate(rows):
        d = short.with_changes({"controller": {"alpha": row["controller.alpha"]},
                                "cases": {"sine_disturbance": {"omega": row["cases.sine_disturbance.omega"]}}})
        np.testing.assert_array_equal(ens.signal("y")[i], simulate(d, "B").y)


def test_an_unknown_path_is_refused(trolley):
    with pytest.raises(fuzzyhinf.OptionError, match="simulation.reference.omega"):
        ensemble(trolley, [{"simulation.reference.omega": 3.0}], progress=False)  # a step reference has no ω


def test_a_fuzzy_partition_change_is_refused_naming_the_sets(trolley):
    inputs = trolley.to_document()["fuzzy"]["inputs"]
    changed = [dict(inputs[0], sets=2)] + inputs[1:]
    with pytest.raises(DesignError, match=r"fuzzy.inputs\[0\].sets.*changes the structure"):
        ensemble(trolley, [{"fuzzy.inputs": inputs}, {"fuzzy.inputs": changed}], progress=False)


@pytest.mark.parametrize("path, values, run, words", [
    ("controller.lambda", [0.01, 0.02, -0.01], 2, "> 0"),
    ("plant.params.m", [1.0, -1.0], 1, "plant.params.m"),
    ("adaptation.M_g", [1e3, 10.0], 1, "θ_g(0)"),
    ("simulation.x0", [(2, 1), (2, float("nan"))], 1, "finite"),
    ("cases.data_loss.arrival_probability", [0.5, 1.5], 1, "[0, 1]"),
    ("seed", [1, -1], 1, "non-negative integer"),
    ("simulation.T", [0.05, 0.1], 1, "horizon"),
])
def test_bad_values_are_refused_naming_the_path_and_the_run(trolley, path, values, run, words):
    kind = fuzzyhinf.OptionError if path == "seed" else DesignError  # a run's seed is an option, not the design
    with pytest.raises(kind) as err:
        ensemble(trolley, [{path: v} for v in values], "E", progress=False)
    text = str(err.value)
    assert path in text or err.value.field == path
    assert f"run {run}" in text and words in text


def test_summary_and_progress(trolley, monkeypatch):
    runs = pd.DataFrame({"controller.lambda": [0.005, 0.01, 0.02], "simulation.x0[0]": [1.0, 1.01, 3.0]})
    stream = io.StringIO()
    monkeypatch.setattr("sys.stderr", stream)
    ens = ensemble(trolley, runs, "A", chunk_size=2)
    lines = [x for x in stream.getvalue().replace("\r", "\n").splitlines() if x.strip()]
    assert [x.split()[1] for x in lines] == ["0/3", "2/3", "3/3"]
    s = ens.summary()
    mse = [single(trolley, r, "A", i).MSE for i, r in enumerate(runs.to_dict("records"))]
    worst = int(np.argmax(mse))
    assert s["worst"]["MSE"] == {"run": worst, "value": mse[worst], "inputs": runs.iloc[worst].to_dict()}
    assert s["quantiles"]["MSE"]["50"] == sorted(mse)[1]
    settled = [single(trolley, r, "A", i).Ts is not None for i, r in enumerate(runs.to_dict("records"))]
    assert s["success_rate"] == sum(settled) / 3
    with pytest.raises(KeyError, match="not kept"):
        ens.signal("v")


def test_the_held_measurement_starts_at_each_rows_x0(trolley):
    # with every sample lost the controller sees the held x1(0) for the whole run
    runs = [{"simulation.x0[0]": x, "cases.data_loss.arrival_probability": 0.0} for x in (2.0, 1.5, 0.5)]
    assert_rows_are_single_runs(trolley, runs, "E")


def test_the_package_attribute_is_callable_as_the_function(trolley):
    ens = fuzzyhinf.ensemble(trolley, [{"controller.lambda": 0.01}], progress=False)
    assert isinstance(ens, fuzzyhinf.Ensemble)
    assert np.array_equal(ens.signal("y")[0], single(trolley, {"controller.lambda": 0.01}, "A", 0).y)
