"""What ``fuzzyhinf tune`` writes: nothing when it finds nothing better; never into a file that is not a study."""
import hashlib
import json
import sqlite3

import pytest
from conftest import DESIGNS, refused

import fuzzyhinf as fh
from fuzzyhinf import tuning
from fuzzyhinf.cli import main

#: A design space of one point: the starting design's own poles and values (s² + 30 s + 900, observer poles
#: -20 and -50), so no trial can beat the start.
ONE_POINT = {"K.omega[0]": 30, "K.zeta[0]": 0.5, "K0.fast": 50, "alpha": 20, "lambda": 0.02, "gamma[0]": 1,
             "gamma[1]": 2}


@pytest.fixture
def start(tmp_path):
    """The trolley over 0.02 s with K = (900, 30), K0 = (70, 1000) realisable, as a design file."""
    path = tmp_path / "start.json"
    fh.save_design(fh.load_design(DESIGNS / "trolley.json").with_changes({
        "simulation": {"T": 0.02}, "controller": {"K": [900, 30], "K0": [70, 1000], "observer_convention":
                                                  "realizable", "alpha": 20, "lambda": 0.02, "gamma": [1, 2]}}),
        path)
    return path


def test_a_tuning_that_does_not_beat_the_start_exits_1_and_writes_nothing(start, tmp_path, capsys):
    space = tmp_path / "space.json"
    space.write_text(json.dumps(ONE_POINT))
    out, report = tmp_path / "tuned.json", tmp_path / "rep"
    assert main(["tune", str(start), "--cases", "A", "--trials", "2", "--space", str(space), "-o", str(out),
                 "--report", str(report), "--no-progress"]) == 1
    captured = capsys.readouterr()
    assert not out.exists()
    assert "does NOT beat the start" in captured.out and "written:" not in captured.out
    assert f"{out} not written" in captured.err
    page = (report / "tuning.html").read_text()  # the report says so, at the top, in red
    assert page.index("class='verdict fail'") < page.index("<pre>")


def test_the_api_writes_out_only_when_the_start_is_beaten(start, tmp_path):
    out = tmp_path / "tuned.json"
    result = fh.tune(start, cases=["A"], trials=1, space=ONE_POINT, out=out)
    assert result.design is not None and not result.improved and not out.exists()
    assert result.value == result.start_value


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_study_that_is_another_sqlite_database_is_refused_untouched(start, tmp_path, capsys, monkeypatch):
    db = tmp_path / "mine.db"
    with sqlite3.connect(db) as con:
        con.execute("CREATE TABLE measurements (t REAL, y REAL)")
        con.execute("INSERT INTO measurements VALUES (0.0, 1.5)")
    con.close()
    before = sha(db)
    monkeypatch.setattr(tuning, "_start_metrics", lambda *a, **k: pytest.fail("work done before the check"))
    refused(capsys, ["tune", str(start), "--study", str(db), "--trials", "1", "-o", str(tmp_path / "t.json")],
            "--study", "without Optuna's tables", "measurements")
    assert sha(db) == before  # was: Optuna added its 13 tables to it
    with sqlite3.connect(db) as con:
        assert [r[0] for r in con.execute("SELECT name FROM sqlite_master")] == ["measurements"]
    con.close()


def test_study_that_is_a_text_file_is_refused_before_any_work(start, tmp_path, capsys, monkeypatch):
    text = tmp_path / "notes.db"
    text.write_text("not a database\n")
    before = sha(text)
    monkeypatch.setattr(tuning, "_start_metrics", lambda *a, **k: pytest.fail("work done before the check"))
    refused(capsys, ["tune", str(start), "--study", str(text), "-o", str(tmp_path / "t.json")],
            "--study", "not a SQLite database")
    assert sha(text) == before
    with pytest.raises(fh.OptionError, match="--study"):  # the API checks first as well
        fh.tune(start, study=text, trials=1)


def test_a_new_path_an_empty_file_and_an_optuna_study_are_accepted(tmp_path):
    import optuna
    tuning.check_study_file(tmp_path / "new.db")
    (tmp_path / "empty.db").write_bytes(b"")
    tuning.check_study_file(tmp_path / "empty.db")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    optuna.create_study(storage=f"sqlite:///{tmp_path / 'o.db'}", study_name="other")
    tuning.check_study_file(tmp_path / "o.db")
    with pytest.raises(fh.OptionError, match="not a regular file"):
        tuning.check_study_file(tmp_path)


def test_the_tuning_report_counts_improvement_as_compare_does_and_marks_regressions():
    from types import SimpleNamespace

    from fuzzyhinf.comparison import improvement
    from fuzzyhinf.tuning_report import before_after_rows

    def metrics(mse, j2):
        return {"MSE": mse, "MSEhat": 1.0, "MSEtilde": 1.0, "J1": 1.0, "J2": j2, "Ts": 0.5}

    result = SimpleNamespace(cases=("A",), start={"A": metrics(2.0, 1.0)}, best={"A": metrics(1.0, 1.5)})
    change = {row[1]: row[4] for row in before_after_rows(result)}
    # lower is better: MSE halved is +50 % (was "-50.0"), J2 up by half is a regression
    assert change["MSE"] == "+50.0" and change["J2"] == "-50.0 (worse)" and change["J1"] == "+0.0"
    assert improvement(1.0, 2.0) == 50.0  # compare's convention: proposed 1 against competitor 2


def test_the_summary_says_the_value_is_normalised_and_gives_the_metrics_themselves():
    # issue 26, item 7: "starting design: 2.2" was read as a value of MSE + 0.1*J2; it is spec §12's normalised sum
    from types import SimpleNamespace

    from fuzzyhinf.objective import parse_objective
    from fuzzyhinf.tuning_report import summary_lines

    start = {"A": {"MSE": 0.1291, "J2": 2.116}, "D": {"MSE": 0.1292, "J2": 2.115}}
    best = {"A": {"MSE": 0.05395, "J2": 6.01}, "D": {"MSE": 0.05397, "J2": 6.013}}
    result = SimpleNamespace(objectives=(parse_objective("MSE + 0.1*J2", "--objective"),), sampler="tpe", seed=0,
                             cases=("A", "D"), counts={"complete": 4, "pruned": 0, "infeasible": 0, "interrupted": 0},
                             trials=4, reasons={}, start_value=2.2, value=1.40443, best_trial=3, improved=True,
                             start=start, best=best, timings={"total": 1.0})
    lines = summary_lines(result)
    assert "  objective values normalised: each metric divided by the starting design's, summed over the 2 case(s)" \
        in lines
    assert "  starting design: 2.2" in lines and "  best (trial 3): 1.40443  (beats the start)" in lines
    assert "    case A: MSE 0.1291 -> 0.05395, J2 2.116 -> 6.01" in lines
    assert "    case D: MSE 0.1292 -> 0.05397, J2 2.115 -> 6.013" in lines
