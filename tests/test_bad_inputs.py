"""Bad design inputs: a clear message naming the field, and exit code 2 (issue 2)."""
import copy
import json
import subprocess
import sys

import pytest

from fuzzyhinf.cli import main
from fuzzyhinf.design import DesignError, load_design


def _set(doc, path, value):
    d = doc
    for p in path[:-1]:
        d = d[p]
    if value is _DELETE:
        del d[path[-1]]
    else:
        d[path[-1]] = value
    return doc


_DELETE = object()

# (id, path in the trolley document, bad value, text the message must contain)
CASES = [
    ("format", ["format"], "fuzzyhinf.design/0", "format"),
    ("missing-K", ["controller", "K"], _DELETE, "controller.K"),
    ("K-length", ["controller", "K"], [1000, 60, 3], "controller.K"),
    ("K0-non-numeric", ["controller", "K0"], [1, "abc"], "controller.K0[1]"),
    ("K-bool", ["controller", "K"], [True, 60], "controller.K[0]"),
    ("lambda-negative", ["controller", "lambda"], -0.01, "controller.lambda"),
    ("alpha-zero", ["controller", "alpha"], 0, "controller.alpha"),
    ("convention", ["controller", "observer_convention"], "papers", "controller.observer_convention"),
    ("form", ["controller", "observer_form"], "hybrid", "controller.observer_form"),
    ("unknown-field", ["controler"], {}, "controler"),
    ("fuzzy-count", ["fuzzy", "inputs"], [{"name": "xhat1", "range": [0, 2], "sets": 3, "width": 0.5}],
     "fuzzy.inputs"),
    ("x0-length", ["simulation", "x0"], [2], "simulation.x0"),
    ("u0-length", ["simulation", "u0"], [0, 0], "simulation.u0"),
    ("Q0-asymmetric", ["controller", "Q0"], [[1, 2], [0, 1]], "controller.Q0"),
    ("Q0-indefinite", ["controller", "Q0"], [[1, 0], [0, -1]], "controller.Q0"),
    ("Q0-shape", ["controller", "Q0"], [[1, 0, 0], [0, 1, 0]], "controller.Q0"),
    ("epsilon-above-Mg", ["adaptation", "epsilon"], 2000, "adaptation.epsilon"),
    ("gamma-length", ["controller", "gamma"], [1, 2, 3], "controller.gamma"),
    ("dt-negative", ["simulation", "dt"], -1e-4, "simulation.dt"),
    ("T-below-dt", ["simulation", "T"], 1e-5, "simulation.T"),
    ("theta-g0-length", ["adaptation", "theta_g0"], [150] * 26, "adaptation.theta_g0"),
    ("arrival-probability", ["cases", "data_loss", "arrival_probability"], 1.5,
     "cases.data_loss.arrival_probability"),
    ("n-string", ["n"], "2", "n"),
    ("range-reversed", ["fuzzy", "inputs", 0, "range"], [2, 0], "fuzzy.inputs[0].range"),
    ("width-zero", ["fuzzy", "inputs", 1, "width"], 0, "fuzzy.inputs[1].width"),
    ("gain-bad-decimal", ["controller", "K", 1], "6e0e", "controller.K[1]"),
    ("sets-zero", ["fuzzy", "inputs", 2, "sets"], 0, "fuzzy.inputs[2].sets"),
    ("compensation-string", ["controller", "compensation"], "yes", "controller.compensation"),
    # the projection sets of spec §6 must contain θ(0): 27 components of 150 have norm 779.4
    ("theta-g0-outside-Mg", ["adaptation", "M_g"], 700, "|θ_g(0)| = 779.423"),
    ("theta-g0-below-epsilon", ["adaptation", "epsilon"], 151, "ε = 151"),
    ("theta-f0-outside-Mf", ["adaptation", "theta_f0"], 2000, "|θ_f(0)| = 10392.3"),
    ("g-regressor", ["adaptation", "g_regressor"], "filtered", "adaptation.g_regressor"),
    ("theta-g0-list-entry-below-epsilon", ["adaptation", "theta_g0"], [150] * 26 + [0.5], "smallest is 0.5"),
]


@pytest.mark.parametrize("name,path,value,needle", CASES, ids=[c[0] for c in CASES])
def test_bad_field_exit_2(name, path, value, needle, trolley_doc, write_doc, capsys):
    doc = _set(copy.deepcopy(trolley_doc), path, value)
    p = write_doc(doc)
    with pytest.raises(DesignError) as err:
        load_design(p)
    assert err.value.field.startswith(needle) or needle in str(err.value)
    assert main(["check-spr", str(p)]) == 2
    msg = capsys.readouterr().err
    assert needle in msg and "expected" in msg


RAW = [
    ("nan", lambda t: t.replace('"lambda": 0.01', '"lambda": NaN'), "NaN"),
    ("infinity", lambda t: t.replace('"alpha": 20', '"alpha": Infinity'), "Infinity"),
    ("overflow", lambda t: t.replace('"alpha": 20', '"alpha": 1e999'), "controller.alpha"),
    ("truncated", lambda t: t[: len(t) // 2], "valid JSON"),
    ("empty", lambda t: "", "valid JSON"),
    ("array", lambda t: "[1, 2]", "JSON object"),
]


@pytest.mark.parametrize("name,edit,needle", RAW, ids=[r[0] for r in RAW])
def test_bad_text_exit_2(name, edit, needle, write_doc, capsys):
    from conftest import DESIGNS
    text = edit((DESIGNS / "trolley.json").read_text())
    p = write_doc(text)
    assert main(["check-spr", str(p)]) == 2
    assert needle in capsys.readouterr().err


def test_missing_file_exit_2(tmp_path, capsys):
    assert main(["check-spr", str(tmp_path / "nope.json")]) == 2
    assert "existing design file" in capsys.readouterr().err


def test_binary_file_exit_2(tmp_path, capsys):
    p = tmp_path / "bin.json"
    p.write_bytes(b"\xff\xfe\x00\x81garbage")
    assert main(["check-spr", str(p)]) == 2
    assert "readable UTF-8 JSON" in capsys.readouterr().err


def test_bad_option_exit_2(capsys):
    from conftest import DESIGNS
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--convention", "both"]) == 2
    assert "--convention" in capsys.readouterr().err
    assert main(["--version"]) == 0  # argparse's own exits become return values too


def test_subprocess_exit_code_and_message(tmp_path, trolley_doc):
    doc = _set(copy.deepcopy(trolley_doc), ["controller", "K0"], [1, "two"])
    p = tmp_path / "d.json"
    p.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "check-spr", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "controller.K0[1]" in r.stderr and "'two'" in r.stderr


# --- option values (issue 12): each refused by argparse, exit 2, naming the option -------------------------

def _trolley():
    from conftest import DESIGNS
    return str(DESIGNS / "trolley.json")


@pytest.mark.parametrize("seed", ["-1", "1.5", "1e3", "seven", str(2**63), str(10**40), ""])
@pytest.mark.parametrize("verb", [["simulate"], ["compare", "--cases", "A"], ["report", "-o", "unused"]])
def test_bad_seed_exit_2(verb, seed, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [verb[0], _trolley(), *verb[1:], "--T", "0.01", "--seed", seed]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "expected an integer 0 <= seed" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_largest_seed_runs(capsys):
    assert main(["simulate", _trolley(), "--T", "0.001", "--seed", str(2**63 - 1), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["seed"] == 2**63 - 1


@pytest.mark.parametrize("option,value", [("--T", "nan"), ("--T", "-1"), ("--T", "inf"), ("--dt", "0"),
                                          ("--dt", "1e-400"), ("--T", "1s")])
def test_bad_horizon_and_step_exit_2(option, value, capsys):
    assert main(["simulate", _trolley(), option, value]) == 2
    err = capsys.readouterr().err
    assert option in err and repr(value) in err and "a finite number > 0" in err


def test_huge_horizon_is_refused_with_the_grid_size(capsys):
    assert main(["simulate", _trolley(), "--T", "1e9"]) == 2
    err = capsys.readouterr().err
    assert "simulation.T" in err and "grid points" in err and "Traceback" not in err


def test_negative_spr_observer_is_blamed_on_spr_observer(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["design", "place", _trolley(), "--poles", "-20", "-50", "--spr-observer", "-60",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--spr-observer" in err and "'-60'" in err and "--poles" not in err.split("error:")[-1]
    assert not out.exists()


def test_bad_observer_poles_are_blamed_on_observer_poles(tmp_path, capsys):
    assert main(["design", "place", _trolley(), "--poles", "-20", "-50", "--observer-poles", "-1", "2",
                 "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err.split("error:")[-1]
    assert "--observer-poles" in err and "negative real part" in err


def test_nearly_repeated_poles_are_placed(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["design", "place", _trolley(), "--poles", "-1", "-1.0000000001", "--observer-poles", "-30",
                 "-30.000001", "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    # (s + 1)(s + 1.0000000001) = s^2 + 2.0000000001 s + 1.0000000001, K = (k_2, k_1)
    assert doc["controller"]["K"] == [1.0000000001, 2.0000000001]
    # (s + 30)(s + 30.000001) = s^2 + 60.000001 s + 900.00003
    assert doc["controller"]["K0"] == pytest.approx([60.000001, 900.00003], rel=1e-12)


def test_poles_beyond_double_precision_exit_2(tmp_path, capsys):
    assert main(["design", "place", _trolley(), "--poles", "-1e300", "-1e300", "--spr-observer", "60",
                 "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "--poles" in err and "double precision" in err


# --- main() turns every exception into an exit code and one line ------------------------------------------

@pytest.mark.parametrize("exc,code,needle", [
    (RuntimeError("boom"), 2, "internal error: RuntimeError: boom"),
    (MemoryError(), 2, "out of memory"),
    (OSError(28, "No space left on device", "/tmp/x.npz"), 2, "/tmp/x.npz: No space left on device"),
    (ValueError("bad\nvalue"), 2, "bad value"),
    (KeyboardInterrupt(), 130, "interrupted"),
])
def test_main_maps_every_exception(exc, code, needle, monkeypatch, capsys):
    from fuzzyhinf.commands import check_spr

    def raising(args):
        raise exc
    monkeypatch.delenv("FUZZYHINF_DEBUG", raising=False)
    monkeypatch.setattr(check_spr, "handler", raising)
    assert main(["check-spr", _trolley()]) == code
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_debug_shows_the_traceback(monkeypatch):
    from fuzzyhinf.commands import check_spr

    def raising(args):
        raise RuntimeError("boom")
    monkeypatch.setenv("FUZZYHINF_DEBUG", "1")
    monkeypatch.setattr(check_spr, "handler", raising)
    with pytest.raises(RuntimeError, match="boom"):
        main(["check-spr", _trolley()])


def test_internal_error_mentions_debug(monkeypatch, capsys):
    from fuzzyhinf.commands import check_spr
    monkeypatch.delenv("FUZZYHINF_DEBUG", raising=False)
    monkeypatch.setattr(check_spr, "handler", lambda args: 1 / 0)
    assert main(["check-spr", _trolley()]) == 2
    assert "FUZZYHINF_DEBUG=1" in capsys.readouterr().err


# --- negative verdicts of compare and report: exit 1 after writing everything ------------------------------

def _diverging(tmp_path):
    """The trolley with a divergence bound below |x(0)| = 2: every run diverges at its first step."""
    from conftest import DESIGNS
    doc = json.loads((DESIGNS / "trolley.json").read_text())
    doc["simulation"]["divergence_bound"] = 1.5
    p = tmp_path / "diverging.json"
    p.write_text(json.dumps(doc))
    return p


def test_compare_exit_1_when_a_run_diverges(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(_diverging(tmp_path)), "--cases", "A", "--T", "0.01", "--no-progress",
                 "--out", str(out), "--json"]) == 1
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert data["rows"][0]["proposed"]["diverged"] and "diverged" in captured.err
    assert json.loads((out / "comparison.json").read_text()) == data


def test_report_exit_1_when_a_run_diverges_or_a_check_fails(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(_diverging(tmp_path)), "--T", "0.01", "--no-progress", "--no-sample-sweep",
                 "-o", str(out)]) == 1
    assert (out / "report.html").is_file() and (out / "report.md").is_file()
    assert "diverged" in capsys.readouterr().err
    from conftest import DESIGNS
    doc = json.loads((DESIGNS / "trolley.json").read_text())
    doc["controller"]["observer_convention"] = "realizable"  # K0 = (1, 2) read as K0': H(s)L(s) not SPR
    bad = tmp_path / "failing.json"
    bad.write_text(json.dumps(doc))
    assert main(["check-spr", str(bad), "--no-kyp"]) == 1
    rc = main(["report", str(bad), "--T", "0.001", "--no-progress", "--no-sample-sweep", "-o", str(tmp_path / "rep2")])
    assert rc == 1 and (tmp_path / "rep2" / "report.md").is_file()
    assert "check failed" in capsys.readouterr().err


def test_report_no_progress_is_quiet(tmp_path, capsys):
    from conftest import DESIGNS
    assert main(["report", str(DESIGNS / "trolley.json"), "--T", "0.01", "--no-progress",
                 "-o", str(tmp_path / "r")]) == 0
    assert capsys.readouterr().err == ""
    assert main(["report", str(DESIGNS / "trolley.json"), "--T", "0.01", "-o", str(tmp_path / "r")]) == 0
    assert "case A" in capsys.readouterr().err


def test_an_unsafe_cache_folder_is_one_warning_line_and_the_run_works(tmp_path, monkeypatch, capsys):
    from fuzzyhinf.cli import main
    from fuzzyhinf.simulation import clear_build_cache
    clear_build_cache()  # a build kept in memory from another test would not touch the cache at all
    unsafe = tmp_path / "shared-cache"
    unsafe.mkdir()
    unsafe.chmod(0o777)
    monkeypatch.setenv("FUZZYHINF_CACHE", str(unsafe))
    assert main(["simulate", "design/trolley.json", "--T", "0.001", "--json"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fuzzyhinf: not using the library cache")
    assert "FUZZYHINF_CACHE" in err[0] and "Traceback" not in err[0]
