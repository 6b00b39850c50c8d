"""``fuzzyhinf robustness`` (issue 20): outputs, bad input (exit 2 naming the option), and ``--resume``
after a kill in the middle of any stage equals an uninterrupted run."""
import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design
from fuzzyhinf.sampling import apply_run
from fuzzyhinf.simulation import simulate

VARY = ["--vary", "plant.params.m=uniform(0.8,1.2)", "--vary", "plant.params.k=uniform(8,12)",
        "--vary", "plant.params.f=uniform(160,240)"]
FAST = ["--T", "0.05", "--chunk-size", "10", "--no-progress"]  # 500 RK4 steps of the trolley
STAGES = ["--worst-case-trials", "8", "--degradation", "--resolution", "0.25", "--max-scale", "2",
          "--sobol", "MSE", "--sobol-samples", "8"]


@pytest.fixture
def design(tmp_path):
    p = tmp_path / "in" / "trolley.json"
    p.parent.mkdir()
    p.write_bytes((DESIGNS / "trolley.json").read_bytes())
    return p


def argv(design, out, *extra, runs=30, require="MSE<=0.82"):
    return ["robustness", str(design), *VARY, "--runs", str(runs), "--require", require, *FAST, *STAGES,
            "-o", str(out), *extra]


def test_outputs_of_every_stage(design, tmp_path, capsys):
    out = tmp_path / "rob"
    assert main(argv(design, out, "--json")) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((out / "robustness.json").read_text())
    case = doc["cases"]["A"]
    assert set(case) >= {"runs", "violations", "p_hat", "p_upper", "confidence", "runs_needed", "worst_monte_carlo",
                         "worst_search", "s_star", "sobol"}
    assert case["runs"] == 30 and case["violations"] == 0 and case["p_hat"] == 0
    assert case["p_upper"] == pytest.approx(1 - 0.01 ** (1 / 30), rel=1e-12)
    assert case["runs_needed"] == {"p_upper": 0.001, "runs": 4603}
    for key in ("value", "metric", "inputs"):
        assert key in case["worst_monte_carlo"] and key in case["worst_search"]
    assert case["worst_search"]["evaluations"] == 8 and case["worst_search"]["ratio"] >= 1
    assert set(case["sobol"]["MSE"]) == {"plant.params.m", "plant.params.k", "plant.params.f"}
    assert set(case["sobol"]["MSE"]["plant.params.m"]) == {"S1", "S1_conf", "ST", "ST_conf"}
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 30 and list(runs["case"].unique()) == ["A"]
    for column in ("diverged", "MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts", "max_abs_u", "max_abs_v", "value",
                   "violated", "seed", "plant.params.m"):
        assert column in runs.columns
    parts = sorted(p.name for p in (out / "parts").iterdir())
    assert parts[:3] == ["A-00000.parquet", "A-00001.parquet", "A-00002.parquet"]  # as montecarlo's
    assert "A-search-00000.parquet" in parts and "A-sobol-00000.parquet" in parts
    part = pd.read_parquet(out / "parts" / "A-00001.parquet")
    assert list(part["run"]) == list(range(10, 20)) and "diverged" in part.columns
    row = runs.iloc[13]  # a row equals the single run of its inputs
    d, _ = apply_run(load_design(design), {k: float(row[k]) for k in ("plant.params.m", "plant.params.k",
                                                                       "plant.params.f")})
    assert simulate(d, "A", seed=int(row["seed"]), T=0.05).MSE == row["MSE"]
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and "Clopper" in page and "s* =" in page
    assert "Verdict: PASS" in page
    assert main(argv(design, out, "--json")) == 0  # the folder is fuzzyhinf's: replaced without --force
    capsys.readouterr()


def test_a_violated_requirement_is_exit_1_after_writing_everything(design, tmp_path, capsys):
    out = tmp_path / "rob"
    code = main(["robustness", str(design), *VARY, "--runs", "20", "--require", "MSE<=0.79", "--require",
                 "max_abs_u<=10", *FAST, "--worst-case-trials", "0", "-o", str(out)])
    assert code == 1
    captured = capsys.readouterr()
    assert "violated" in captured.err and "of 20 runs violate MSE<=0.79, max_abs_u<=10" in captured.out
    case = json.loads((out / "robustness.json").read_text())["cases"]["A"]
    assert 0 < case["violations"] < 20 and case["worst_search"]["evaluations"] == 0
    assert "Verdict: FAIL" in (out / "report.html").read_text()
    # say what a number is (issue 26, item 7): the metric's own value beside spec §13.1's metric / bound
    worst = case["worst_monte_carlo"]
    runs = pd.read_parquet(out / "runs.parquet").set_index("run")
    limit = {"MSE": 0.79, "max_abs_u": 10}[worst["metric"]]
    assert worst["metric_value"] == runs.loc[worst["run"], worst["metric"]]
    assert worst["value"] == pytest.approx(worst["metric_value"] / limit, rel=1e-12)
    assert (f"worst {worst['metric']} {worst['metric_value']:.4g} = {worst['value']:.4g} × the bound (Monte Carlo)"
            in captured.out), captured.out
    assert "its value" in (out / "report.html").read_text()


def test_report_holds_the_joint_statement_and_the_tuning_seed_warning(tmp_path, capsys):
    """Over two cases report.html states the union bound, with the numbers of robustness.json, and warns when the
    certifying runs include the seed the design was tuned with (trolley_tuned.json: tuning.seed = 0)."""
    import html

    from scipy.stats import beta

    from fuzzyhinf.formatting import short_text

    tuned = tmp_path / "in" / "trolley_tuned.json"
    tuned.parent.mkdir()
    tuned.write_bytes((DESIGNS / "trolley_tuned.json").read_bytes())
    out = tmp_path / "rob"
    code = main(["robustness", str(tuned), *VARY, "--runs", "20", "--require", "MSE<=0.6", "--cases", "A", "B",
                 "--confidence", "0.95", *FAST, "--worst-case-trials", "0", "-o", str(out)])
    captured = capsys.readouterr()
    doc = json.loads((out / "robustness.json").read_text())
    assert code == (1 if any(doc["cases"][c]["violations"] for c in "AB") else 0)
    assert "warning: the design was tuned with seed 0" in captured.err and "joint (union bound over 2" in captured.out
    page = html.unescape((out / "report.html").read_text())
    assert "Warning: the design was tuned with seed 0 (tuning.seed) and the certifying seed is the tuning seed" in page
    assert "Cases A, B together (union bound)" in page
    assert "1 − 2·(1 − 0.95) = 90 %" in page and "1 − (1 − 0.95)/2 = 97.5 %" in page
    for case in "AB":  # the Clopper–Pearson bound at 1 − 0.05/2, written from its definition
        k, n = doc["cases"][case]["violations"], doc["cases"][case]["runs"]
        expected = 1 - 0.025 ** (1 / n) if k == 0 else beta.ppf(0.975, k + 1, n - k)
        assert doc["joint"]["p_upper_for_joint"][case] == pytest.approx(expected, rel=1e-9)
        assert doc["joint"]["p_upper_for_joint"][case] > doc["cases"][case]["p_upper"]
        row = (f"<tr><td>{case}</td><td>{k} / {n}</td><td>{short_text(doc['cases'][case]['p_upper'])}</td>"
               f"<td>{short_text(expected)}</td></tr>")
        assert row in page.replace("<td class='num'>", "<td>"), page
    single = tmp_path / "one"
    main(["robustness", str(DESIGNS / "trolley.json"), *VARY, "--runs", "10", "--require", "MSE<=0.82", *FAST,
          "--worst-case-trials", "0", "-o", str(single)])
    capsys.readouterr()
    page = (single / "report.html").read_text()
    assert "union bound" not in page and "Warning:" not in page  # one case, no tuning seed


@pytest.mark.parametrize("extra, needles", [
    (["--require", "MSE<0.2"], ["'--require'", "'<' at position 3"]),
    (["--require", "MSE<=0.2", "--require", "E: J1<=1"], ["'--require'", "case E is not among them"]),
    (["--require", "MSE<=0.2", "--vary", "controller.lambda=normal(0.01,0.001)"], ["'--vary'", "bounded interval"]),
    (["--require", "MSE<=0.2", "--vary", "simulation.x0[0]=list(1,2)"], ["'--vary'", "bounded interval"]),
    (["--require", "MSE<=0.2", "--vary", "plant.params.m=uniform(-1,1)"], ["'--vary'"]),  # already given: twice
    (["--require", "MSE<=0.2", "--sobol-samples", "16"], ["'--sobol-samples'", "--sobol METRIC"]),
    (["--require", "MSE<=0.2", "--resolution", "0.1"], ["'--resolution'", "--degradation"]),
    (["--require", "MSE<=0.2", "--sobol", "MSE", "--sobol-samples", "100"], ["--sobol-samples", "power of two"]),
    (["--require", "MSE<=0.2", "--confidence", "1"], ["--confidence", "between 0 and 1"]),
    (["--require", "MSE<=0.2", "--worst-case-trials", "-3"], ["--worst-case-trials"]),
    (["--require", "MSE<=0.2", "--degradation", "--max-scale", "0.5"], ["--max-scale", ">= 1"]),
    (["--require", "MSE<=0.2", "--cases", "Z"], ["'--cases'"]),
])
def test_bad_input_is_exit_2_naming_the_option(design, tmp_path, capsys, extra, needles):
    out = tmp_path / "rob"
    refused(capsys, ["robustness", str(design), *VARY, "--runs", "4", *FAST, "-o", str(out), *extra], *needles)
    assert not out.exists()


def test_budgets_and_outputs_are_refused_before_any_work(design, tmp_path, capsys, monkeypatch):
    import fuzzyhinf.ensembles as ensembles

    monkeypatch.setattr(ensembles, "ensemble", lambda *a, **k: pytest.fail("ran before the checks"))
    base = ["robustness", str(design), *VARY, "--require", "MSE<=0.2", *FAST]
    refused(capsys, [*base, "--runs", "1000000000", "-o", str(tmp_path / "r")], "'--runs'", "would need", "GiB")
    refused(capsys, [*base, "--runs", "0", "-o", str(tmp_path / "r")], "--runs")
    refused(capsys, [*base, "--runs", "2", "-o", str(design)], "'--output'", "a folder, not the existing file")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "robustness.json").write_text("mine")
    refused(capsys, [*base, "--runs", "2", "-o", str(foreign)], "--force", "robustness.json")
    assert (foreign / "robustness.json").read_text() == "mine"
    refused(capsys, [*base, "--runs", "2", "-o", str(tmp_path / "new"), "--resume"], "no readable plan.json")
    assert not (tmp_path / "r").exists() and not (tmp_path / "new").exists()


def _kill_when(out, part: str, sig, args) -> None:
    """Run ``fuzzyhinf`` in a child process and send it ``sig`` once ``parts/part`` exists."""
    env = {**os.environ, "FUZZYHINF_THREADS": "1"}
    child = subprocess.Popen([sys.executable, "-m", "fuzzyhinf.cli", *args], env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    deadline = time.monotonic() + 180
    while not (out / "parts" / part).exists() and child.poll() is None:
        assert time.monotonic() < deadline, f"no {part} in 180 s"
        time.sleep(0.002)
    child.send_signal(sig)
    child.wait(timeout=60)
    err = child.stderr.read()
    child.stderr.close()
    assert child.returncode == -sig, err


@pytest.mark.parametrize("sig, part", [(signal.SIGKILL, "A-scale00-start.parquet"),
                                       (signal.SIGTERM, "A-00001.parquet")], ids=["SIGKILL-degradation", "SIGTERM-mc"])
def test_resume_after_a_kill_equals_an_uninterrupted_run(design, tmp_path, capsys, sig, part):
    assert main(argv(design, tmp_path / "whole")) == 0
    whole = json.loads((tmp_path / "whole" / "robustness.json").read_text())
    out = tmp_path / "rob"
    _kill_when(out, part, sig, argv(design, out))
    assert not (out / "robustness.json").exists()
    kept = {p.name for p in (out / "parts").iterdir()}
    refused(capsys, argv(design, out, "--resume", runs=31), "'--resume'", "--runs differs")
    assert main(argv(design, out, "--resume")) == 0  # no --force: the folder is fuzzyhinf's
    assert json.loads((out / "robustness.json").read_text()) == whole
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"),
                                  pd.read_parquet(tmp_path / "whole" / "runs.parquet"))
    for name in kept:  # the batches written before the kill were read, not run again
        assert (out / "parts" / name).read_bytes() == (tmp_path / "whole" / "parts" / name).read_bytes()


def test_dask_workers_give_the_in_process_results(design, tmp_path):
    base = ["robustness", str(design), *VARY, "--runs", "12", "--require", "MSE<=0.79", *FAST,
            "--worst-case-trials", "4"]
    assert main([*base, "-o", str(tmp_path / "here")]) == main([*base, "--dask-workers", "1", "-o",
                                                               str(tmp_path / "there")])
    here, there = (json.loads((tmp_path / d / "robustness.json").read_text()) for d in ("here", "there"))
    assert here == there and 0 < here["cases"]["A"]["violations"] < 12
