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
    assert_exit = pytest.raises(SystemExit)
    with assert_exit as e:
        main(["check-spr", str(DESIGNS / "trolley.json"), "--convention", "both"])
    assert e.value.code == 2


def test_subprocess_exit_code_and_message(tmp_path, trolley_doc):
    doc = _set(copy.deepcopy(trolley_doc), ["controller", "K0"], [1, "two"])
    p = tmp_path / "d.json"
    p.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "check-spr", str(p)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "controller.K0[1]" in r.stderr and "'two'" in r.stderr
