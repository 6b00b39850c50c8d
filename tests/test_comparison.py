"""The competitor (spec §11), `fuzzyhinf compare` and `fuzzyhinf report`."""
import json
import re

import matplotlib.image
import numpy as np
import pytest
from conftest import DESIGNS

from fuzzyhinf.cli import main
from fuzzyhinf.comparison import Comparison, Run, compare, competitor_of, format_table, improvement
from fuzzyhinf.design import load_design
from fuzzyhinf.report import write_report


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json")


@pytest.mark.parametrize("name, rules, size, universes", [
    ("trolley", 9, 36, [(0, 2), (-2, 2)]),                     # 3² rules · (2 + 1 + 1) entries
    ("third_order", 27, 135, [(0, 1.5), (-1, 1), (-1, 1)]),   # 3³ rules · (3 + 1 + 1) entries
])
def test_competitor_dimensions(name, rules, size, universes):
    d = load_design(DESIGNS / f"{name}.json")
    c = competitor_of(d)  # spec §11: antecedents over x̂ only, with the design's x̂ universes
    assert c.kind == "oiaftsfc"
    assert (c.rules, c.regressor_size, c.theta_g_size) == (rules, size, size)
    assert [(fi.lo, fi.hi) for fi in c.fuzzy_inputs] == universes
    assert c.initial_theta_g().size == size and np.count_nonzero(c.initial_theta_f()) == 0
    assert c.K == d.K and c.observer_gain == d.observer_gain and c.observer_form == d.observer_form


def test_competitor_run_has_no_robust_terms(trolley):
    import fuzzyhinf as fh
    r = fh.simulate(competitor_of(trolley), case="A", T=0.05)
    assert r.theta_f.shape[1] == 36 and r.theta_g.shape[1] == 36
    # θ_g(0): θ_g0 in each rule's constant-term entry, 0 in the affine ones; ĝ(0) = θ_g0
    assert np.count_nonzero(r.theta_g[0]) == 9 and np.allclose(r.theta_g[0][r.theta_g[0] != 0], 150)
    assert r.ghat[0] == pytest.approx(150)
    np.testing.assert_allclose(r.signals["uh"], 0)
    np.testing.assert_allclose(r.signals["us"], 0)


def test_improvement_definition():
    assert improvement(1.0, 4.0) == 75.0           # 100·(4 − 1)/4: proposed lower -> positive
    assert improvement(2.0, 1.0) == -100.0         # 100·(1 − 2)/1
    assert improvement(3.0, 2.0) == -50.0          # relative to the competitor, not to the proposed (−33.3)
    assert improvement(0.0, 5.0) == 100.0
    assert improvement(None, 1.0) is None and improvement(1.0, None) is None and improvement(1.0, 0.0) is None
    assert improvement(float("nan"), 1.0) is None and improvement(1.0, float("inf")) is None


def _hand_comparison(design="trolley", diverged=False):
    proposed = {"A": Run("proposed", "A", {"MSE": 0.01, "MSEhat": 0.02, "J1": 1.5, "J2": 2000.0, "Ts": 0.25})}
    rival = (Run("competitor", "A", diverged=True, message="diverged at t = 0.1 s") if diverged else
             Run("competitor", "A", {"MSE": 0.04, "MSEhat": 0.025, "J1": 1.2, "J2": 8000.0, "Ts": None}))
    return Comparison(design, ("A",), 0, proposed, {"A": rival})


def test_table_of_a_hand_made_comparison():
    # improvements 100·(c − p)/c: MSE (0.04 − 0.01)/0.04 = 75 %, MSÊ 0.005/0.025 = 20 %, J1 −0.3/1.2 = −25 %,
    # J2 6000/8000 = 75 %, Ts undefined (competitor not settled); the paper's trolley case A claims
    # 60.3, 32.7, 2.9, 75.0, 48.6 (Section 6.1)
    assert format_table(_hand_comparison(), markdown=True).splitlines() == [
        "| case | controller | MSE | MSÊ | J1 | J2 | Ts |",
        "|---|---|---|---|---|---|---|",
        "| A | OH∞IAZTSFC | 0.01 | 0.02 | 1.5 | 2000 | 0.25 |",
        "| A | OIAFTSFC | 0.04 | 0.025 | 1.2 | 8000 | not settled |",
        "| A | improvement % | +75.0 | +20.0 | -25.0 | +75.0 | — |",
        "| A | paper claims % | +60.3 | +32.7 | +2.9 | +75.0 | +48.6 |",
    ]
    text = format_table(_hand_comparison()).splitlines()
    assert text[0].split() == ["case", "controller", "MSE", "MSÊ", "J1", "J2", "Ts"]
    assert text[3].split() == ["A", "OIAFTSFC", "0.04", "0.025", "1.2", "8000", "not", "settled"]
    assert len({len(line) for line in text}) == 1  # aligned columns


def test_table_diverged_run_and_unknown_design():
    lines = format_table(_hand_comparison("my_design", diverged=True), markdown=True).splitlines()
    assert lines[3] == "| A | OIAFTSFC | diverged |  |  |  |  |"
    assert lines[4] == "| A | improvement % | — | — | — | — | — |"
    assert lines[5] == "| A | paper claims % | — | — | — | — | — |"  # no claims for a design the paper lacks
    row = _hand_comparison("my_design", diverged=True).rows()[0]
    assert row["competitor"]["diverged"] and row["competitor"]["MSE"] is None and row["paper_claim"] is None


def test_compare_table_is_what_the_runs_give(trolley):
    import fuzzyhinf as fh
    cmp = compare(trolley, cases=["A", "E"], T=0.2)
    rows = cmp.rows()
    assert [r["case"] for r in rows] == ["A", "E"]
    r = fh.simulate(trolley, case="E", T=0.2)
    assert rows[1]["proposed"]["MSE"] == r.MSE
    q = fh.simulate(competitor_of(trolley), case="E", T=0.2)
    assert rows[1]["competitor"]["J2"] == q.J2
    assert rows[1]["improvement"]["J2"] == pytest.approx(100 * (q.J2 - r.J2) / q.J2)
    assert rows[0]["paper_claim"] == {"MSE": 60.3, "MSEhat": 32.7, "J1": 2.9, "J2": 75.0, "Ts": 48.6}
    text = format_table(cmp)
    assert "OH∞IAZTSFC" in text and "OIAFTSFC" in text and "paper claims %" in text
    md = format_table(cmp, markdown=True)
    assert len(md.splitlines()) == 10  # header, separator, 4 rows for each of the 2 cases


def test_cli_compare_json(tmp_path, capsys):
    rc = main(["compare", str(DESIGNS / "trolley.json"), "--cases", "A", "--T", "0.1", "--json",
               "--no-progress", "--out", str(tmp_path)])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert data["rows"][0]["case"] == "A"
    for key in ("MSE", "MSEhat", "J1", "J2", "Ts"):
        assert key in data["rows"][0]["proposed"] and key in data["rows"][0]["improvement"]
    assert json.loads((tmp_path / "comparison.json").read_text()) == data
    assert (tmp_path / "comparison.md").read_text().startswith("| case |")


def test_cli_compare_bad_case(capsys):
    assert main(["compare", str(DESIGNS / "trolley.json"), "--cases", "K", "--no-progress"]) == 2
    assert "--cases" in capsys.readouterr().err


def test_report_page_and_images(tmp_path, trolley):
    files = write_report(trolley, tmp_path / "rep", cases=["A", "D"], T=0.2)
    page = files.html.read_text()
    assert page.startswith("<!DOCTYPE html>") and "</html>" in page
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    # the fuzzy sets, poles, Re G, four per case, the sample-time sweep
    assert len(imgs) == 1 + 2 + 2 * 4 + 1 == len(files.figures)
    for p in files.figures:
        assert p.stat().st_size > 5000
        a = matplotlib.image.imread(p)
        assert a.ndim == 3 and a.shape[0] > 200 and a.shape[1] > 400
        assert float(a[..., :3].std()) > 0.02  # not a blank image
    md = files.markdown.read_text()
    for p in files.figures:
        assert f"figures/{p.name}" in md
    assert "SPR" in page and "Metrics" in md


def test_cli_report(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["report", str(DESIGNS / "trolley.json"), "--cases", "A", "--T", "0.1", "-o", str(out)]) == 0
    assert (out / "report.html").is_file() and (out / "report.md").is_file()
