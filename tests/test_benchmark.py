"""``fuzzyhinf benchmark`` and ``fuzzyhinf.benchmark`` (issue 28 item 3, spec §15.4): the format of
benchmark.json, winners among the realisable controllers only, each tuned design re-simulating to its
recorded numbers, the same seed giving the same results, ``--resume`` after a kill, bad input (exit 2 naming
the option), a failed tuning kept with a note, and the same robustness draws for every controller."""
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import DESIGNS, refused

import fuzzyhinf as fh
from fuzzyhinf.benchmark_study import ControllerRun, starting_designs, winners
from fuzzyhinf.cli import main

KINDS = ["ohinf", "oiaftsfc", "pid", "smc", "fl"]
#: What each kind knows and whether it is realisable: spec §15 and the issue's format, written out here.
KNOWS = {"ohinf": "nothing", "oiaftsfc": "nothing", "pid": "nothing", "smc": "the nominal model",
         "fl": "the exact model and state"}
CASE_KEYS = {"MSE", "MSEhat", "J1", "J2", "Ts", "max_abs_u", "max_abs_v", "diverged"}
DONE = ["--cases", "A", "D", "--trials", "8", "--seed", "0"]  # the Done-means command
VARY = ["--vary", "plant.params.m=uniform(0.8,1.2)", "--vary", "plant.params.f=uniform(160,240)"]


def _argv(out, *extra):
    return ["benchmark", str(DESIGNS / "trolley.json"), *DONE, "-o", str(out), "--no-progress", *extra]


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """The Done-means command, run once: its folder and the JSON it wrote."""
    out = tmp_path_factory.mktemp("bench") / "out"
    assert main(_argv(out)) == 0
    return out, json.loads((out / "benchmark.json").read_text(encoding="utf-8"))


def test_the_done_means_command_writes_benchmark_json_in_the_format(done):
    out, doc = done
    assert set(doc) == {"format", "controllers", "winners", "inputs"} and doc["format"] == "fuzzyhinf.benchmark/1"
    assert list(doc["controllers"]) == KINDS
    for kind, entry in doc["controllers"].items():
        assert {"knows", "realisable", "design", "tuning", "cases", "robustness"} <= set(entry)
        assert entry["knows"] == KNOWS[kind] and entry["realisable"] is (kind != "fl")
        assert entry["design"]["controller"]["kind"] == kind
        assert {"start", "best", "trials"} <= set(entry["tuning"]) and entry["tuning"]["trials"] == 8
        assert entry["robustness"] is None  # no --vary
        assert list(entry["cases"]) == ["A", "D"]
        for m in entry["cases"].values():
            assert set(m) == CASE_KEYS and m["diverged"] is False
            assert (m["MSEhat"] is None) is (kind in ("pid", "fl"))  # absent, not 0, without an observer
            assert all(m[k] > 0 for k in ("MSE", "J1", "J2", "max_abs_u", "max_abs_v"))
        # each tuned design is written as its own design file, the very document of benchmark.json
        assert json.loads((out / f"{kind}.json").read_text(encoding="utf-8")) == entry["design"]
    assert doc["inputs"]["cases"] == ["A", "D"] and doc["inputs"]["trials"] == 8 and doc["inputs"]["seed"] == 0
    assert doc["inputs"]["objective"] == "MSE + 0.1*J2" and doc["inputs"]["controllers"] == KINDS
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count("<h2>Case ") == 2 and page.count("data:image/png;base64,") == 2
    assert page.count("★") >= 2 * 5 and "not realisable" in page and "the exact model and state" in page


def _lowest(entries: dict, metric: str):
    """An independent reading of the rule: the realisable kind with the lowest value, the first on a tie."""
    values = [(e[metric], k) for k, e in entries.items() if k != "fl" and e[metric] is not None and not e["diverged"]]
    return min(values, key=lambda v: (v[0], KINDS.index(v[1])))[1] if values else None


def test_winners_are_the_lowest_among_the_realisable_controllers(done):
    _, doc = done
    for case, won in doc["winners"].items():
        assert set(won) == {"MSE", "J1", "J2", "Ts", "max_abs_u"}
        entries = {k: c["cases"][case] for k, c in doc["controllers"].items()}
        assert won == {m: _lowest(entries, m) for m in won}
        assert "fl" not in won.values()


def _run(kind, **metrics):
    cases = {"A": {**dict.fromkeys(CASE_KEYS - {"diverged"}), "diverged": False, **metrics}}
    return ControllerRun(kind, fh.kind_facts(kind), None, None, {}, cases)


def test_fl_is_never_the_winner_even_when_it_is_lowest():
    runs = {"pid": _run("pid", MSE=0.3, J1=2.0, Ts=None), "smc": _run("smc", MSE=0.2, J1=2.0, Ts=0.5),
            "fl": _run("fl", MSE=0.01, J1=0.1, Ts=0.1),
            "ohinf": ControllerRun("ohinf", fh.kind_facts("ohinf"), None, None, {},
                                                      {"A": {**dict.fromkeys(CASE_KEYS), "diverged": True}})}
    won = winners(runs, ["A"])["A"]
    assert won["MSE"] == "smc" and won["Ts"] == "smc"  # fl lower, ohinf diverged, pid not settled
    assert won["J1"] == "pid"  # a tie goes to the controller listed first
    assert won["J2"] is None  # no realisable controller has a value


def test_each_tuned_design_re_simulates_to_the_recorded_numbers(done):
    out, doc = done
    for kind in KINDS:
        design = fh.load_design(out / f"{kind}.json")
        for case, m in doc["controllers"][kind]["cases"].items():
            r = fh.simulate(design, case=case, seed=0)
            assert [r.MSE, r.MSEhat, r.J1, r.J2, r.Ts] == [m["MSE"], m["MSEhat"], m["J1"], m["J2"], m["Ts"]]
            assert float(np.max(np.abs(r.u[:, 0]))) == m["max_abs_u"]  # the trolley's u = ū_1 (m = 1)
            assert float(np.max(np.abs(r.v))) == m["max_abs_v"]


def _objective(design, reference, cases=("A", "D")) -> float:
    """``Σ_cases MSE/MSE_ref + 0.1·J2/J2_ref`` from single runs (the default objective on the benchmark's scale)."""
    total = 0.0
    for case in cases:
        r, ref = fh.simulate(design, case, seed=0), fh.simulate(reference, case, seed=0)
        total += r.MSE / ref.MSE + 0.1 * r.J2 / ref.J2
    return total


def test_every_controller_is_tuned_alike_for_one_objective(done):
    """Same objective, cases, trials and seed for all, each metric normalised by the design as given: the
    start's and the tuned design's values are their objectives on that one scale."""
    out, doc = done
    trolley = fh.load_design(DESIGNS / "trolley.json")
    starts = starting_designs(trolley)
    assert doc["inputs"]["normalisation"] == "the design as given"
    for kind, entry in doc["controllers"].items():
        tuning = entry["design"]["tuning"]  # fuzzyhinf tune's block: every controller tuned alike
        assert tuning["trials"] == 8 and tuning["seed"] == 0 and tuning["cases"] == ["A", "D"]
        assert tuning["objective"] == "MSE + 0.1*J2" and tuning["start_design"] == f"trolley_{kind}"
        assert set(tuning["reference"]) == {"A", "D"}
        record = entry["tuning"]
        assert record["improved"] and record["best"] < record["start"] and entry["objective"] == record["best"]
        assert record["start"] == pytest.approx(_objective(starts[kind], trolley), rel=1e-12)
        assert entry["objective"] == pytest.approx(_objective(fh.load_design(out / f"{kind}.json"), trolley),
                                                   rel=1e-12)
    assert doc["controllers"]["ohinf"]["tuning"]["start"] == pytest.approx(2.2, rel=1e-15)  # the design itself
    assert starts["pid"].document["controller"]["pid"] == fh.baseline_design(trolley, "pid").document["controller"]["pid"]
    assert starts["oiaftsfc"].kind == "oiaftsfc" and starts["ohinf"].K == trolley.K


def test_the_same_seed_gives_the_same_results_as_the_api(done):
    _, doc = done
    again = fh.benchmark(DESIGNS / "trolley.json", cases=["A", "D"], trials=8, seed=0)
    assert json.loads(json.dumps(again.to_json())) == doc


def _kill_when(out, part: str, args) -> None:
    """Run ``fuzzyhinf`` in a child process and SIGKILL it once ``parts/part`` exists."""
    child = subprocess.Popen([sys.executable, "-m", "fuzzyhinf.cli", *args], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while not (out / "parts" / part).exists() and child.poll() is None:
        assert time.monotonic() < deadline, f"no {part} in 300 s"
        time.sleep(0.002)
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=60)
    err = child.stderr.read()
    child.stderr.close()
    assert child.returncode == -signal.SIGKILL, err


def test_resume_after_a_kill_equals_an_uninterrupted_run(done, tmp_path, capsys):
    whole, doc = done
    out = tmp_path / "bench"
    _kill_when(out, "pid-tuning.json", _argv(out))
    assert not (out / "benchmark.json").exists()
    kept = {p.name: p.read_bytes() for p in (out / "parts").iterdir()}
    assert {"ohinf-tuning.json", "ohinf-cases.json", "oiaftsfc-tuning.json", "pid-tuning.json"} <= set(kept)
    refused(capsys, _argv(out, "--resume", "--trials", "9"), "'--resume'", "--trials differs")
    assert main(_argv(out, "--resume")) == 0  # no --force: the folder is fuzzyhinf's
    assert json.loads((out / "benchmark.json").read_text(encoding="utf-8")) == doc
    for name, data in kept.items():  # the stages written before the kill were read, not run again
        assert (out / "parts" / name).read_bytes() == data == (whole / "parts" / name).read_bytes()


@pytest.mark.parametrize("extra, needles", [
    (["--controllers", "ohinf,pidd"], ["'--controllers'", "'pidd'"]),
    (["--controllers", "pid", "pid"], ["'--controllers'", "each once"]),
    (["--cases", "Q"], ["'--cases'", "'Q'"]),
    (["--objective", "MSEhat + J2"], ["'--objective'", "MSEhat is absent for pid"]),
    (["--objective", "MSE - J2"], ["'--objective'"]),
    (["--trials", "0"], ["--trials"]),
    (["--max-u", "-1"], ["--max-u"]),
    (["--runs", "4"], ["'--runs'", "--vary as well"]),
    ([*VARY, "--require", "MSE<=1"], ["'--runs'", "with --vary"]),
    ([*VARY, "--runs", "4"], ["'--require'", "with --vary"]),
    (["--vary", "controller.K[0]=uniform(900,1100)", "--runs", "4", "--require", "MSE<=1"], ["'--vary'", "pid"]),
    ([*VARY, "--runs", "4", "--require", "MSEhat<=1"], ["'--require'", "MSEhat"]),
    ([*VARY, "--runs", "4", "--require", "MSE<=1", "--confidence", "2"], ["--confidence"]),
])
def test_bad_input_is_exit_2_naming_the_option(tmp_path, capsys, extra, needles):
    out = tmp_path / "bench"
    argv = ["benchmark", str(DESIGNS / "trolley.json"), "--trials", "2", "-o", str(out), "--no-progress", *extra]
    refused(capsys, argv, *needles)
    assert not out.exists()


def test_a_baseline_design_starts_only_the_baselines(tmp_path, capsys):
    out = tmp_path / "bench"
    refused(capsys, ["benchmark", str(DESIGNS / "trolley_pid.json"), "--controllers", "ohinf", "pid", "-o", str(out)],
            "'--controllers'", "'ohinf'", "pid, smc, fl")
    assert not out.exists()


def test_a_failed_tuning_keeps_the_start_with_a_note():
    """With a bound no candidate meets, no trial is feasible: each start is kept, with a note, and the
    benchmark still runs every controller over the cases."""
    b = fh.benchmark(DESIGNS / "trolley.json", controllers=["pid", "fl"], cases=["A"], trials=3, T=0.05,
                     max_u=1e-3)
    starts = starting_designs(b.design, ["pid", "fl"])
    for kind, run in b.controllers.items():
        assert run.tuning["improved"] is False and run.tuning["best"] is None and run.tuning["trials"] == 3
        assert run.tuning["note"].startswith("no feasible trial in 3 trials (infeasible: max |u| (3))")
        document = dict(run.design.document)
        assert document.pop("notes") == f"fuzzyhinf benchmark: {run.tuning['note']}."
        assert document == starts[kind].document  # the starting design, as the rule made it
        assert run.cases["A"]["diverged"] is False and run.cases["A"]["max_abs_u"] > 1e-3
    assert b.failures() == []  # a kept start is not a negative verdict


def _clopper_pearson_upper(k: int, n: int, c: float) -> float:
    """The one-sided Clopper–Pearson bound, by bisection on the binomial tail (spec §13.1), k < n."""
    lo, hi = 0.0, 1.0
    for _ in range(200):
        p = (lo + hi) / 2
        tail = sum(math.comb(n, j) * p ** j * (1 - p) ** (n - j) for j in range(k + 1))  # P(X <= k)
        lo, hi = (p, hi) if tail > 1 - c else (lo, p)
    return (lo + hi) / 2


def test_vary_gives_every_controller_the_same_draws(tmp_path, capsys):
    out = tmp_path / "bench"
    argv = ["benchmark", str(DESIGNS / "trolley.json"), "--cases", "A", "--trials", "2", "--T", "0.1", *VARY,
            "--runs", "12", "--require", "MSE<=0.2", "-o", str(out), "--no-progress", "--json"]
    code = main(argv)
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    import pandas as pd

    draws = {}
    for kind in KINDS:
        part = pd.read_parquet(out / "parts" / f"{kind}-A-00000.parquet")
        draws[kind] = part[["plant.params.m", "plant.params.f", "seed"]]
        r = doc["controllers"][kind]["robustness"]["A"]
        k = int(np.sum(part["MSE"].isna() | (part["MSE"] > 0.2)))
        assert r["runs"] == 12 and r["violations"] == k and r["p_hat"] == k / 12
        expected = 1.0 if k == 12 else _clopper_pearson_upper(k, 12, 0.99)
        assert r["p_upper"] == pytest.approx(expected, abs=1e-9)
        row = part.iloc[5]  # a row is the single run of the tuned design with its draws
        d, _ = fh.apply_run(fh.load_design(out / f"{kind}.json"),
                            {p: float(row[p]) for p in ("plant.params.m", "plant.params.f")})
        assert fh.simulate(d, "A", seed=int(row["seed"])).MSE == row["MSE"]
    for kind in KINDS[1:]:
        pd.testing.assert_frame_equal(draws[kind], draws["ohinf"])
    assert list(draws["ohinf"]["seed"]) == list(range(12))
    violated = [k for k in KINDS if doc["controllers"][k]["robustness"]["A"]["violations"]]
    assert code == (1 if violated else 0)
    assert (out / "report.html").read_text(encoding="utf-8").count("data:image/png;base64,") == 2
