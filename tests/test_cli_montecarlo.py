"""``fuzzyhinf montecarlo`` (issue 8, item 4): parsing, the output folder, chunks and ``--resume``.

Every row of runs.parquet is compared with an independent single ``simulate`` run of the
same inputs; the resumed table with the table of an uninterrupted run.
"""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from conftest import DESIGNS, refused

import fuzzyhinf.ensembles as ensemble_module
from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design
from fuzzyhinf.sampling import apply_run
from fuzzyhinf.simulation import SimulationDiverged, simulate

FAST = ["--T", "0.02"]  # 200 RK4 steps of the trolley
VARY = ["--vary", "plant.params.m=uniform(0.8,1.2)", "--vary", "controller.lambda=loguniform(0.005,0.02)"]


@pytest.fixture
def design(tmp_path):
    p = tmp_path / "in" / "trolley.json"
    p.parent.mkdir()
    p.write_bytes((DESIGNS / "trolley.json").read_bytes())
    return p


def montecarlo(design, out, *extra, runs=12, cases=("A", "D")):
    return main(["montecarlo", str(design), *VARY, "--runs", str(runs), "--cases", *cases, *FAST,
                 "--chunk-size", "5", "--no-progress", "-o", str(out), *extra])




# --- parsing ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("vary, why", [
    ("plant.params.m", "PATH=DISTRIBUTION"),
    ("plant.params.m=uniform(0.8)", "2 arguments"),
    ("plant.params.m=__import__('os')", "a distribution such as"),
    ("plant.params.mass=uniform(0.8,1.2)", "'mass' is not a field"),
    ("plant.params.m=uniform(-1,1)", "-1"),  # a negative mass: outside the plant's domain
    ("controller.lambda=normal(0.01,0.1)", "values the design can take"),  # unbounded: λ <= 0 possible
    ("controller.lambda=normal(0.01,0.001)", "normal(mu, sigma, lo, hi)"),  # every draw > 0, the support not
])
def test_bad_vary_is_exit_2_naming_the_option_and_value(design, tmp_path, capsys, vary, why):
    out = tmp_path / "out"
    err = refused(capsys, ["montecarlo", str(design), "--vary", vary, "--runs", "4", *FAST, "-o", str(out)],
                  "'--vary'", why)
    assert vary.split("=")[0] in err
    assert not out.exists()


def test_too_many_runs_are_refused_before_anything_is_allocated(design, tmp_path, capsys, monkeypatch):
    """Issue 18: --runs 1000000000 grew to 24 GB; now exit 2 at once, naming --runs, the need and the limit."""
    import tracemalloc

    out = tmp_path / "out"
    tracemalloc.start()
    err = refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "1000000000", "-o", str(out)],
                  "'--runs'", "1000000000", "would need", "GiB", "limit of 4 GiB", "FUZZYHINF_MAX_ENSEMBLE_MEMORY")
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 200 * 2**20 and not out.exists(), peak
    need = float(err.split("would need ")[1].split(" GiB")[0])
    assert need > 1000  # 1e9 runs of a 3-column table and 1001-point envelopes: far above 4 GiB
    monkeypatch.setenv("FUZZYHINF_MAX_ENSEMBLE_MEMORY", str(2**20))  # the limit is the documented variable's
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "200", "-o", str(out)], "'--runs'", "at most")
    monkeypatch.setenv("FUZZYHINF_MAX_ENSEMBLE_MEMORY", "lots")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "-o", str(out)],
            "FUZZYHINF_MAX_ENSEMBLE_MEMORY", "a positive number of bytes")


def test_bad_counts_and_exclusive_dask_options(design, tmp_path, capsys):
    out = str(tmp_path / "out")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "0", "-o", out], "--runs")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "--dask-workers", "2",
                     "--scheduler", "tcp://127.0.0.1:1", "-o", out], "not allowed with")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "--cases", "Z", "-o", out], "--cases")


# --- a whole ensemble ------------------------------------------------------------------------------------

def single_run(design_path, row, case):
    """The same run by ``simulate``: the reference every row of the table must equal."""
    d, seed = apply_run(load_design(design_path), {"plant.params.m": row["plant.params.m"],
                                                   "controller.lambda": row["controller.lambda"],
                                                   "seed": int(row["seed"])})
    return simulate(d, case, seed=seed, T=0.02)


def test_outputs_and_rows_equal_single_runs(design, tmp_path, capsys):
    out = tmp_path / "mc"
    assert montecarlo(design, out) == 0
    table = pd.read_parquet(out / "runs.parquet")
    assert len(table) == 24 and list(table["case"]) == ["A"] * 12 + ["D"] * 12
    assert list(table["run"]) == list(range(12)) * 2
    assert list(table["seed"][:12]) == list(range(12))  # run i: noise seed --seed + i
    for col in ("plant.params.m", "controller.lambda", "MSE", "J1", "Ts", "diverged", "t_diverged"):
        assert col in table.columns
    assert table["plant.params.m"].between(0.8, 1.2).all()
    for i in (0, 7, 12 + 11):  # chunk 0, chunk 1 (rows 5-9), the last chunk of case D (noise: the seed matters)
        row = table.iloc[i]
        ref = single_run(design, row, row["case"])
        assert row["MSE"] == pytest.approx(ref.MSE, rel=1e-12)
        assert row["J1"] == pytest.approx(ref.J1, rel=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 12 and summary["seed"] == 0 and summary["method"] == "lhs"
    assert summary["vary"] == {"plant.params.m": "uniform(0.8,1.2)", "controller.lambda": "loguniform(0.005,0.02)"}
    for case in ("A", "D"):
        s = summary["summary"][case]
        settled = table[table["case"] == case]["settled"]
        assert s["runs"] == 12 and s["success_rate"] == pytest.approx(settled.mean())
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 4  # histograms and envelope, per case
    assert "success rate" in page and "Worst runs of case D" in page
    assert "success rate" in capsys.readouterr().out
    assert sorted(p.name for p in (out / "parts").iterdir())[:3] == ["A-00000-y.npy", "A-00000-yd.npy",
                                                                     "A-00000.parquet"]
    assert np.load(out / "parts" / "A-00000-y.npy").shape == (5, 201)
    # the folder is fuzzyhinf's: a second run replaces its files without --force
    assert montecarlo(design, out) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), table)


def test_a_diverged_run_is_exit_1_after_writing_everything(design, tmp_path, capsys):
    doc = json.loads(design.read_text())
    doc["simulation"]["divergence_bound"] = 1000.0  # a start x1(0) = 2000 is out of bounds at once
    bounded = tmp_path / "in" / "bounded.json"
    bounded.write_text(json.dumps(doc))
    out = tmp_path / "mc"
    code = main(["montecarlo", str(bounded), "--vary", "simulation.x0[0]=list(2, 2000)", "--runs", "6", *FAST,
                 "--no-progress", "-o", str(out)])
    assert code == 1
    table = pd.read_parquet(out / "runs.parquet")
    assert (table["diverged"] == (table["simulation.x0[0]"] == 2000)).all()
    assert 0 < table["diverged"].sum() < 6
    with pytest.raises(SimulationDiverged):
        simulate(apply_run(load_design(bounded), {"simulation.x0[0]": 2000})[0], "A", T=0.02)
    assert (out / "report.html").is_file() and (out / "summary.json").is_file()
    assert "diverged" in capsys.readouterr().err


# --- interrupted and resumed -------------------------------------------------------------------------------

def test_resume_after_an_interruption_gives_the_uninterrupted_table(design, tmp_path, monkeypatch, capsys):
    assert montecarlo(design, tmp_path / "whole") == 0
    whole = pd.read_parquet(tmp_path / "whole" / "runs.parquet")

    real, calls = ensemble_module.ensemble, []

    def interrupted(*args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(kwargs["case"])
        return real(*args, **kwargs)

    out = tmp_path / "mc"
    monkeypatch.setattr(ensemble_module, "ensemble", interrupted)
    assert montecarlo(design, out) == 130
    assert "interrupted" in capsys.readouterr().err
    assert sorted(p.name for p in (out / "parts").glob("*.parquet")) == ["A-00000.parquet", "A-00001.parquet"]
    assert not (out / "runs.parquet").exists() and (out / "plan.json").is_file()

    calls.clear()
    monkeypatch.setattr(ensemble_module, "ensemble", lambda *a, **k: calls.append(k["case"]) or real(*a, **k))
    assert montecarlo(design, out, "--resume") == 0
    assert calls == ["A", "D", "D", "D"]  # only the missing chunks ran: A 10-11, D 0-4, 5-9, 10-11
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), whole)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_resume_after_a_kill_gives_the_uninterrupted_table(design, tmp_path, sig):
    """Killed between two parts (no clean-up runs): the folder is still fuzzyhinf's and resumes (issue 18)."""
    assert montecarlo(design, tmp_path / "whole", runs=30, cases=("A",)) == 0
    whole = pd.read_parquet(tmp_path / "whole" / "runs.parquet")
    out = tmp_path / "mc"
    argv = ["montecarlo", str(design), *VARY, "--runs", "30", "--cases", "A", *FAST, "--chunk-size", "5",
            "--no-progress", "-o", str(out)]
    env = {**os.environ, "FUZZYHINF_THREADS": "1"}
    child = subprocess.Popen([sys.executable, "-m", "fuzzyhinf.cli", *argv], env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while len(list((out / "parts").glob("*.parquet"))) < 2 and child.poll() is None:
        assert time.monotonic() < deadline, "no part written in 120 s"
        time.sleep(0.005)
    child.send_signal(sig)
    child.wait(timeout=60)
    parts = len(list((out / "parts").glob("*.parquet")))
    assert child.returncode == -sig and 2 <= parts < 6, (child.returncode, parts, child.stderr.read())
    assert not (out / "runs.parquet").exists()
    assert montecarlo(design, out, "--resume", runs=30, cases=("A",)) == 0  # no --force needed
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), whole)
    assert not (out / ".fuzzyhinf-outputs.journal").exists()  # folded into the manifest at the end
    assert montecarlo(design, out, runs=30, cases=("A",)) == 0  # and the folder is fuzzyhinf's afterwards


def test_resume_refuses_another_plan(design, tmp_path, capsys):
    out = tmp_path / "mc"
    assert montecarlo(design, out, runs=4, cases=("A",)) == 0
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "5", "--cases", "A", *FAST, "--chunk-size", "5",
                     "-o", str(out), "--resume"], "'--resume'", "--runs differs", "4 in plan.json, 5 now")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "4", "--cases", "A", "--T", "0.03",
                     "--chunk-size", "5", "-o", str(out), "--resume"], "--T")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "4", "--cases", "A", *FAST, "--chunk-size", "5",
                     "--seed", "1", "-o", str(out), "--resume"], "--seed differs")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "4", *FAST, "-o", str(tmp_path / "new"),
                     "--resume"], "no readable plan.json")


# --- outputs refused as for the other verbs -------------------------------------------------------------------

def test_outputs_refused_before_any_work(design, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(ensemble_module, "ensemble", lambda *a, **k: pytest.fail("ran before the output check"))
    before = design.read_bytes()
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "-o", str(design)], "'--output'",
            "a folder, not the existing file")
    assert design.read_bytes() == before
    a_file = tmp_path / "notes.txt"
    a_file.write_text("mine")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "-o", str(a_file)], "a folder, not")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "runs.parquet").write_text("not fuzzyhinf's")
    refused(capsys, ["montecarlo", str(design), *VARY, "--runs", "2", "-o", str(foreign)], "--force",
            "runs.parquet")
    assert (foreign / "runs.parquet").read_text() == "not fuzzyhinf's"


def test_a_refusal_at_the_first_chunk_leaves_nothing_behind(design, tmp_path, capsys):
    out = tmp_path / "mc"
    refused(capsys, ["montecarlo", str(design), "--vary", "controller.observer_form=list('error', 'model')", "--runs",
                     "2", *FAST, "--no-progress", "-o", str(out)], "controller.observer_form")
    assert not out.exists()


def test_progress_bar_shows_the_rate():
    from fuzzyhinf.progress import ProgressBar

    times = iter([0.0, 2.0])
    bar = ProgressBar(clock=lambda: next(times), unit="runs")
    bar.line(0, 10, "runs")
    line = bar.line(4, 10, "runs")
    assert "2 runs/s" in line and "about 3 s left" in line  # 4 runs in 2 s; 6 left at 2 runs/s
