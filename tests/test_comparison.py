"""The competitor (spec §11), `fuzzyhinf compare` and `fuzzyhinf report`."""
import json
import re

import matplotlib.image
import numpy as np
import pytest

from fuzzyhinf.cli import main
from fuzzyhinf.comparison import PAPER_CLAIMS, competitor_of, compare, format_table, improvement
from fuzzyhinf.design import load_design
from fuzzyhinf.report import write_report
from conftest import DESIGNS


@pytest.fixture(scope="module")
def trolley():
    return load_design(DESIGNS / "trolley.json")


def test_competitor_dimensions(trolley):
    third = load_design(DESIGNS / "third_order.json")
    for d, size in ((trolley, 36), (third, 135)):  # spec §11: 3^n (n + m + 1), as the paper counts
        c = competitor_of(d)
        assert c.kind == "oiaftsfc" and c.regressor_size == size and c.rules == size // (d.n + d.m + 1)
        assert [fi.name for fi in c.fuzzy_inputs] == [fi.name for fi in d.fuzzy_inputs[: d.n]]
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
    assert improvement(1.0, 4.0) == 75.0           # proposed lower -> positive
    assert improvement(2.0, 1.0) == -100.0
    assert improvement(None, 1.0) is None and improvement(1.0, 0.0) is None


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
    assert rows[0]["paper_claim"]["MSE"] == PAPER_CLAIMS["trolley"]["A"][0] == 60.3
    text = format_table(cmp)
    assert "OH∞IAZTSFC" in text and "OIAFTSFC" in text and "paper claims %" in text
    md = format_table(cmp, markdown=True)
    assert md.count("\n") == 2 + 4 * 2 - 1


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
    assert main(["compare", str(DESIGNS / "trolley.json"), "--cases", "H", "--no-progress"]) == 2
    assert "--cases" in capsys.readouterr().err


def test_report_page_and_images(tmp_path, trolley):
    files = write_report(trolley, tmp_path / "rep", cases=["A", "D"], T=0.2)
    page = files.html.read_text()
    assert page.startswith("<!DOCTYPE html>") and "</html>" in page
    imgs = re.findall(r"src='data:image/png;base64,([A-Za-z0-9+/=]+)'", page)
    assert len(imgs) == 2 + 2 * 4 == len(files.figures)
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
