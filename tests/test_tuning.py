"""fuzzyhinf.tune and fuzzyhinf tune (spec §12): design space, hard constraints, reproducibility, resume.

Short horizons and few trials; α is fixed (a structural value: each α is a build per case).
"""
import json
import math

import numpy as np
import pytest
from conftest import DESIGNS

import fuzzyhinf as fh
from fuzzyhinf import tuning
from fuzzyhinf.checks import check_design
from fuzzyhinf.cli import main
from fuzzyhinf.comparison import competitor_of
from fuzzyhinf.simulation import SimulationDiverged
from fuzzyhinf.trial_runs import Evaluator

CASES = ("A", "D", "G")
FIXED_ALPHA = {"alpha": 20}


@pytest.fixture(scope="module")
def short():
    """The trolley over 0.05 s (500 RK4 steps)."""
    return fh.load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})


def test_space_from_the_starting_poles(short):
    space = tuning.design_space(short)
    w = math.sqrt(1000)  # s^2 + 60 s + 1000: omega^2 = 1000, 2 zeta omega = 60
    assert space["K.omega[0]"] == ("log", pytest.approx(w / 4), pytest.approx(4 * w))
    assert space["K.zeta[0]"] == ("log", 0.3, 3.0)
    assert space["alpha"] == ("choice", (10.0, 20.0, 40.0))
    assert space["lambda"] == ("log", pytest.approx(0.001), pytest.approx(0.1))
    assert space["gamma[1]"] == ("log", pytest.approx(0.2), pytest.approx(20))
    assert "lambda" not in tuning.design_space(competitor_of(short))
    with pytest.raises(fh.OptionError, match="space.gama"):
        tuning.design_space(short, {"gama": [1, 2]})
    with pytest.raises(fh.OptionError, match="space.lambda"):
        tuning.design_space(short, {"lambda": [2, 1]})


def test_candidate_gains_by_hand(short):
    # omega = 30, zeta = 0.5: s^2 + 30 s + 900; observer (s + 20)(s + 50) = s^2 + 70 s + 1000
    space = tuning.design_space(short)
    params = {"K.omega[0]": 30.0, "K.zeta[0]": 0.5, "K0.fast": 50.0, "alpha": 20.0, "lambda": 0.02,
              "gamma[0]": 3.0, "gamma[1]": 4.0}
    d = tuning.candidate_design(short, params, space)
    assert [float(k) for k in d.K] == pytest.approx([900, 30], rel=1e-12)
    assert [float(k) for k in d.observer_gain] == pytest.approx([70, 1000], rel=1e-12)
    assert d.observer_convention == "realizable" and float(d.lam) == 0.02 and float(d.alpha) == 20
    # zeta = 1.25: real poles -omega (1.25 -/+ 0.75) = -15, -60: s^2 + 75 s + 900
    d = tuning.candidate_design(short, dict(params, **{"K.zeta[0]": 1.25}), space)
    assert [float(k) for k in d.K] == pytest.approx([900, 75], rel=1e-12)


def _with(design, **controller):
    return design.with_changes({"controller": {"observer_convention": "realizable", **controller}})


@pytest.mark.parametrize("changes, reason", [
    ({"K": [-1, 3]}, "A1 = A0 - B K^T is not Hurwitz"),
    ({"K0": [1, -1]}, "A2 = A0 - K0 C^T is not Hurwitz"),
    ({"K0": [5, 100]}, "H(s)L(s) is not SPR"),  # (s + 20)/(s^2 + 5 s + 100): Re < 0 at high frequency
])
def test_screen_rejects_with_the_reason(short, changes, reason):
    d = _with(short, **changes)
    got = tuning.screen(d)
    assert got is not None and got.startswith(reason)
    assert check_design(d, kyp=False).failures()[0].startswith(reason)


def test_screen_rejects_an_unstable_error_loop():
    d = fh.load_design(DESIGNS / "third_order.json").with_changes({"controller": {"observer_form": "error"}})
    assert tuning.screen(d) == "the linearised error-form error loop is unstable"
    assert not check_design(d, kyp=False).error_loop_stable
    assert tuning.screen(fh.load_design(DESIGNS / "third_order.json")) is None


def test_the_competitors_loop_has_no_hinf_term():
    # the proposed controller's error-form loop is unstable with lambda = 4e-5; the competitor has no u_h, u_s:
    # [[A1, K0 C^T], [0, A2]] has the eigenvalues of A1 and A2
    proposed = fh.load_design(DESIGNS / "third_order.json").with_changes({"controller": {"observer_form": "error"}})
    d = competitor_of(proposed)
    assert tuning.screen(d) is None
    assert check_design(d, kyp=False).error_loop_stable  # check_design judges the competitor's own loop
    assert not check_design(proposed, kyp=False).error_loop_stable
    assert tuning.screen(proposed) == "the linearised error-form error loop is unstable"


def test_metrics_are_those_of_simulate(short):
    got = tuning.evaluate(short, CASES, seed=3)
    for case in CASES:
        r = fh.simulate(short, case, seed=3)
        for m in ("MSE", "MSEhat", "MSEtilde", "J1", "J2"):
            assert got[case][m] == getattr(r, m)
        assert got[case]["Ts"] == (short.T if r.Ts is None else r.Ts)


def test_a_diverging_run_is_infeasible(short):
    d = short.with_changes({"plant": {"params": {"k": -1e6}}})
    assert tuning.screen(d) is None  # nothing but the run shows it
    got = Evaluator(("A",), 0, 1, {}).run_case([d], "A")[0]
    with pytest.raises(SimulationDiverged) as err:
        fh.simulate(d, "A")
    assert got["infeasible"].startswith("the case A run diverged at t = ")
    assert f"{err.value.time:.6g} s" in got["infeasible"]


def test_max_u_rejects_every_trial(short, tmp_path):
    top = max(float(np.max(np.abs(fh.simulate(short, c).u[:, 0]))) for c in CASES)
    r = tuning.tune(short, cases=CASES, trials=4, batch=4, space=FIXED_ALPHA, bounds={"max_u": top / 1000})
    assert r.design is None and r.counts["infeasible"] == 4 and r.reasons == {"max |u|": 4}
    with pytest.raises(fh.DesignError, match=r"max \|u\| = "):  # evaluate() refuses what breaks a bound
        tuning.evaluate(short, CASES, bounds={"max_u": top / 2})
    reasons = [t.user_attrs["fuzzyhinf"]["infeasible"] for t in r.study.trials]
    assert all(x.startswith("max |u| = ") for x in reasons)


def _key(r):
    return r.value, r.best_trial, r.design.document["controller"], r.counts


def test_same_seed_same_result_for_any_workers(short):
    a = tuning.tune(short, cases=CASES, trials=12, batch=6, seed=5, space=FIXED_ALPHA, workers=1)
    b = tuning.tune(short, cases=CASES, trials=12, batch=6, seed=5, space=FIXED_ALPHA, workers=2)
    assert _key(a) == _key(b)
    assert a.start_value == pytest.approx(len(CASES) * 1.1)
    assert a.study.trials[0].params == pytest.approx(tuning.start_point(short, a.space))  # the start's poles first
    assert check_design(a.design).passed
    c = tuning.tune(short, cases=CASES, trials=12, batch=6, seed=6, space=FIXED_ALPHA)
    assert c.design.document["controller"] != a.design.document["controller"]


def test_study_resumes_to_the_same_best_trial(short, tmp_path):
    import optuna

    db = tmp_path / "study.db"
    whole = tuning.tune(short, cases=CASES, trials=18, batch=6, space=FIXED_ALPHA)
    tuning.tune(short, cases=CASES, trials=12, batch=6, space=FIXED_ALPHA, study=db)
    # a killed process leaves a RUNNING trial behind
    optuna.load_study(study_name=tuning.STUDY_NAME, storage=f"sqlite:///{db}").ask()
    resumed = tuning.tune(short, cases=CASES, trials=18, batch=6, space=FIXED_ALPHA, study=db)
    assert resumed.counts["interrupted"] == 1 and resumed.trials == 18
    assert resumed.value == whole.value
    assert resumed.design.document["controller"] == whole.design.document["controller"]
    from fuzzyhinf.errors import OptionError
    with pytest.raises(OptionError, match="--study"):
        tuning.tune(short, cases=CASES, trials=18, batch=6, seed=1, space=FIXED_ALPHA, study=db)


def test_cli_writes_a_design_that_passes_check_spr_and_repeats(short, tmp_path, capsys):
    start = tmp_path / "start.json"
    fh.save_design(short, start)
    space = tmp_path / "space.json"
    space.write_text(json.dumps(FIXED_ALPHA))
    out = [tmp_path / "T1.json", tmp_path / "T2.json"]
    for o in out:
        argv = ["tune", str(start), "--cases", *CASES, "--trials", "8", "--space", str(space), "-o", str(o),
                "--no-progress"]
        code = main(argv)
    assert out[0].read_bytes() == out[1].read_bytes()
    assert main(["check-spr", str(out[0])]) == 0
    doc = json.loads(out[0].read_text())
    assert doc["tuning"]["trials"] == 8 and doc["tuning"]["objective"] == "MSE + 0.1*J2"
    assert code == (0 if doc["tuning"]["best_value"] < doc["tuning"]["start_value"] else 1)
    assert doc["controller"]["observer_convention"] == "realizable"
    # never over an input
    assert main(["tune", str(start), "--trials", "2", "-o", str(start)]) == 2


def test_tune_both_is_fair_and_compares_the_tuned_pair(short, tmp_path, capsys):
    from fuzzyhinf.comparison import compare, tune_both

    pair = tune_both(short, CASES, trials=4, seed=2)
    assert [p.design.kind for p in pair] == ["ohinf", "oiaftsfc"]
    assert [(p.trials, p.seed, p.cases, p.objectives) for p in pair].count(
        (4, 2, CASES, pair[0].objectives)) == 2
    result = compare(pair[0].design, CASES, seed=2, rival=pair[1].design)
    for case in CASES:  # simulate's numbers are those the tuning recorded
        assert result.proposed[case].metrics["MSE"] == pair[0].best[case]["MSE"]
        assert result.competitor[case].metrics["J2"] == pair[1].best[case]["J2"]
    start = tmp_path / "start.json"
    fh.save_design(short, start)
    out = tmp_path / "cmp"
    assert main(["compare", str(start), "--cases", *CASES, "--tune-both", "--trials", "4", "--no-progress",
                 "--out", str(out)]) == 0
    assert "Tuned pair (4 trials each, seed 0" in capsys.readouterr().out
    assert json.loads((out / "comparison_tuned.json").read_text())["design"] == "trolley_tuned"


def test_pareto_study_and_report(short, tmp_path, capsys):
    start = tmp_path / "start.json"
    fh.save_design(short, start)
    space = tmp_path / "space.json"
    space.write_text(json.dumps(FIXED_ALPHA))
    out, rep = tmp_path / "P.json", tmp_path / "rep"
    assert main(["tune", str(start), "--cases", "A", "--pareto", "MSE,J2", "--trials", "6", "--space", str(space),
                 "-o", str(out), "--report", str(rep), "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert doc["tuning"]["sampler"] == "nsga2" and doc["tuning"]["pareto"] == ["MSE", "J2"]
    assert doc["tuning"]["start_value"] == [1.0, 1.0]
    html = (rep / "tuning.html").read_text()
    assert "Pareto front" in html and "data:image/png;base64" in html
    assert sorted(p.name for p in (rep / "figures").iterdir()) == ["history.png", "importance.png", "pareto.png"]


def test_an_interrupted_first_batch_starts_over(short, tmp_path):
    import optuna

    whole = tuning.tune(short, cases=CASES, trials=12, batch=6, space=FIXED_ALPHA)
    db = tmp_path / "first.db"
    study = optuna.create_study(storage=f"sqlite:///{db}", study_name=tuning.STUDY_NAME)
    study.enqueue_trial(tuning.start_point(short, whole.space))
    for _ in range(3):  # killed inside the first batch: the start point and two more asked, none told
        study.ask()
    resumed = tuning.tune(short, cases=CASES, trials=12, batch=6, space=FIXED_ALPHA, study=db)
    assert resumed.counts["interrupted"] == 3
    assert resumed.value == whole.value
    assert resumed.design.document["controller"] == whole.design.document["controller"]


def test_cli_tunes_the_sampled_data_controller(short, tmp_path, capsys):
    """--sample-time: the trials run the sampled-data loop (spec §14) and the tuned design keeps the period."""
    start = tmp_path / "start.json"
    fh.save_design(short, start)
    space = tmp_path / "space.json"
    space.write_text(json.dumps(FIXED_ALPHA))
    out = tmp_path / "T.json"
    assert main(["tune", str(start), "--cases", "A", "--trials", "4", "--space", str(space), "--sample-time",
                 str(5 * short.dt), "-o", str(out), "--no-progress"]) == 0  # this start is beaten (trial 2)
    doc = json.loads(out.read_text())
    assert doc["simulation"]["sampling"]["period"] == pytest.approx(5 * short.dt)
    tuned = fh.load_design(out)
    assert fh.simulate(tuned, "A").sample_time == pytest.approx(5 * short.dt)


def test_a_reference_normalises_every_term_in_place_of_the_start(short):
    """``tune(reference=...)`` (what ``fuzzyhinf benchmark`` gives every controller): the start's own metrics
    as the reference give the study of no reference; twice the start's MSE halves the MSE terms."""
    plain = tuning.tune(short, cases=["A", "D"], trials=6, batch=6, seed=1, space=FIXED_ALPHA)
    own = {c: {"MSE": m["MSE"], "J2": m["J2"]} for c, m in plain.start.items()}
    same = tuning.tune(short, cases=["A", "D"], trials=6, batch=6, seed=1, space=FIXED_ALPHA, reference=own)
    assert same.value == plain.value and same.best_trial == plain.best_trial
    assert same.design.document["tuning"]["reference"] == own and "reference" not in plain.design.document["tuning"]
    halved = {c: {"MSE": 2 * m["MSE"], "J2": m["J2"]} for c, m in own.items()}
    other = tuning.tune(short, cases=["A", "D"], trials=6, batch=6, seed=1, space=FIXED_ALPHA, reference=halved)
    assert other.start_value == pytest.approx(2 * (0.5 + 0.1), rel=1e-12)
    for bad, needle in (({"A": own["A"]}, "case D is missing"), ({**own, "D": {"MSE": 0.0, "J2": 1.0}}, "MSE > 0")):
        with pytest.raises(fh.OptionError, match=needle) as err:
            tuning.tune(short, cases=["A", "D"], trials=2, reference=bad)
        assert err.value.field == "reference"
