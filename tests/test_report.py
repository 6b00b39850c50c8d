"""The design report: readable design table, notes under the figures, progress, divergence."""
import io
import json
import re
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import DESIGNS

from fuzzyhinf.design import load_design, parse_design
from fuzzyhinf.progress import ProgressBar, format_duration
from fuzzyhinf.report import HARDLY_MOVES, estimate_motion, estimate_note, write_report

T = 0.12  # s: short runs; the pulse of case C is moved inside them


@pytest.fixture(scope="module")
def design():
    return load_design(DESIGNS / "trolley.json").with_changes({
        "plant": {"params": {"m": 2, "k": 10, "f": 200}},
        "simulation": {"x0": [0.25, 1e-4], "reference": {"kind": "step", "value": 1}},
        "cases": {"pulse_disturbance": {"amplitude": 1, "start": 0.02, "end": 0.05}}})


@pytest.fixture(scope="module")
def report(design, tmp_path_factory):
    return write_report(design, tmp_path_factory.mktemp("rep"), cases=["A", "C"], T=T, progress=False)


def table_row(markdown: str, field: str) -> str:
    match = re.search(r"^\| " + re.escape(field) + r" \| (.*) \|$", markdown, re.M)
    assert match, field
    return match.group(1)


def test_design_table_values_are_formatted_for_reading(report):
    md = report.markdown.read_text()
    assert table_row(md, "x(0), x̂(0), ū(0)").startswith("(0.25, 0.0001), ")
    assert table_row(md, "reference") == "kind = step, value = 1"
    assert table_row(md, "plant") == "trolley (m = 2, k = 10, f = 200)"
    assert table_row(md, "compensation u_s") == "yes"
    assert table_row(md, "case C (pulse_disturbance)") == "amplitude = 1, start = 0.02, end = 0.05"
    page = report.html.read_text()
    for junk in ("np.float", "array(", "{'", '{"', "True", "False", "Rational"):
        assert junk not in md and junk not in page, junk


def test_cases_are_named_and_every_figure_is_written(report):
    md = report.markdown.read_text()
    assert "### Case A: ideal" in md and "### Case C: pulse disturbance" in md
    names = sorted(p.name for p in report.figures)
    assert names == sorted(["fuzzy_sets.png", "poles.png", "re_g.png", "sample_time.png"]
                           + [f"case{c}_{k}.png" for c in "AC" for k in ("tracking", "observer", "inputs", "estimates")])
    assert report.ok and report.check_passed and report.diverged == []


def theta_run(theta_f, theta_g, fhat, ghat, f, g):
    return SimpleNamespace(theta_f=np.array(theta_f, float), theta_g=np.array(theta_g, float),
                           fhat=np.array(fhat, float), ghat=np.array(ghat, float), f=np.array(f, float),
                           g=np.array(g, float))


def test_estimate_motion_and_note_by_hand():
    r = theta_run(theta_f=[[0, 0], [0.001, 0], [0.0005, -0.002]], theta_g=[[2, 1], [2.01, 1], [2, 1.004]],
                  fhat=[0, 1e-4, 2e-4], ghat=[2, 2.001, 2], f=[-10, 40, 5], g=[1.5, 2.5, 2])
    m = estimate_motion(r)
    assert m["f"]["theta_change"] == pytest.approx(0.002) and m["f"]["theta_final_change"] == pytest.approx(0.002)
    assert m["g"]["theta_change"] == pytest.approx(0.01) and m["g"]["theta_final_change"] == pytest.approx(0.004)
    assert m["g"]["theta_scale"] == 2 and m["f"]["true_size"] == 40 and m["g"]["true_size"] == 2.5
    assert m["f"]["hardly_moves"] and m["g"]["hardly_moves"]  # 2e-4 <= 0.05·40, 1e-3 <= 0.05·2.5
    note = estimate_note(r)
    assert note.startswith("f̂ and ĝ hardly move")
    assert "0.002 for θ_f" in note and "0.01 for θ_g (0.5 % of max_i |θ_g,i(0)| = 2)" in note


def test_no_note_when_the_estimates_move():
    size = 10.0
    moving = theta_run(theta_f=[[0], [1]], theta_g=[[1], [2]], fhat=[0, 2 * HARDLY_MOVES * size],
                       ghat=[1, 3], f=[0, size], g=[1, 3])
    assert estimate_note(moving) is None


def test_progress_bar_shows_elapsed_and_remaining_time():
    ticks = iter([100.0, 110.0, 130.0, 145.0])
    stream = io.StringIO()
    bar = ProgressBar(stream=stream, clock=lambda: next(ticks))
    for i in range(4):
        bar(i, 3, f"run {i}")
    lines = stream.getvalue().splitlines()
    assert "0/3 run 0  elapsed 0 s" in lines[0] and "left" not in lines[0]
    assert "1/3 run 1  elapsed 10 s, about 20 s left" in lines[1]   # 10 s per run, 2 to go
    assert "2/3 run 2  elapsed 30 s, about 15 s left" in lines[2]   # 15 s per run, 1 to go
    assert "3/3 run 3  elapsed 45 s" in lines[3] and "left" not in lines[3]
    assert [format_duration(s) for s in (59.4, 125, 3725)] == ["59 s", "2 min 05 s", "1 h 02 min"]


def test_write_report_progress_switch(design, tmp_path, capsys):
    calls = []
    write_report(design, tmp_path / "a", cases=["A"], T=0.01, progress=lambda *a: calls.append(a))
    assert [(i, n) for i, n, _ in calls] == [(0, 2), (1, 2), (2, 2)]  # case A, the sample-time sweep, done
    calls.clear()
    write_report(design, tmp_path / "d", cases=["A"], T=0.01, progress=lambda *a: calls.append(a), sample_sweep=False)
    assert [(i, n) for i, n, _ in calls] == [(0, 1), (1, 1)]
    capsys.readouterr()
    write_report(design, tmp_path / "b", cases=["A"], T=0.01, progress=False, sample_sweep=False)
    assert capsys.readouterr().err == ""
    write_report(design, tmp_path / "c", cases=["A"], T=0.01, sample_sweep=False)
    assert "elapsed" in capsys.readouterr().err


def test_a_diverged_run_is_reported_and_makes_the_report_not_ok(design, tmp_path, monkeypatch):
    import fuzzyhinf.simulation as simulation

    def diverge(*args, **kwargs):
        raise simulation.SimulationDiverged(0.05, "x[0]", 1e7, 500, 1e6)

    monkeypatch.setattr(simulation, "simulate", diverge)
    files = write_report(design, tmp_path, cases=["A"], T=0.01, progress=False, sample_sweep=False)
    assert files.diverged == ["A"] and not files.ok
    assert "The run diverged: " + str(simulation.SimulationDiverged(0.05, "x[0]", 1e7, 500, 1e6)) \
        in files.markdown.read_text()


# --- the verdict, plants written in the file, numbers for reading --------------------------------

#: A ratio of long integers (an exact fraction) or a NumPy repr: never in a report.
JUNK = re.compile(r"\d{6,}/\d{6,}|np\.float|array\(")


def test_the_verdict_is_at_the_top_in_colour(report):
    md, page = report.markdown.read_text(), report.html.read_text()
    assert md.index("**Verdict: PASS**") < md.index("## Design")
    assert page.index("class='verdict pass'") < page.index("<h2>Design</h2>")
    assert "<td class='pass'>PASS</td>" in page and ".verdict.pass{" in page


def test_a_failing_design_says_fail_in_red_at_the_top(tmp_path):
    # the paper's K0 = (1, 2) read as a realisable gain is not SPR (docs/checks.md)
    bad = load_design(DESIGNS / "trolley.json").with_changes({"controller": {"observer_convention": "realizable"}})
    files = write_report(bad, tmp_path, cases=[], progress=False, sample_sweep=False)
    page, md = files.html.read_text(), files.markdown.read_text()
    assert not files.ok and page.index("class='verdict fail'") < page.index("<h2>Design</h2>")
    assert "**Verdict: FAIL** — design check failed: H(s)L(s) is not SPR" in md
    assert "<td class='fail'>FAIL</td>" in page


def test_the_sweep_table_names_sample_time_and_settling_time(report):
    md = report.markdown.read_text()
    assert "| sample time (s) | MSE | J2 | settling time (s) | degraded |" in md
    assert "T_s (s)" not in md and "| Ts (s) | degraded" not in md


def test_an_expression_plant_shows_f_g_and_its_parameters_and_no_fraction(tmp_path):
    doc = json.loads((DESIGNS / "trolley_tuned.json").read_text())  # gains with long exact ratios
    doc["plant"] = {"model": "expression", "f": "-(k/m)*x1 - (f/m)*x2 + (k/m)*u", "g": "(f/m) + 0.0*x1",
                    "params": {"m": 1, "k": 10, "f": 200}}
    doc["simulation"]["T"] = 0.02
    files = write_report(parse_design(doc), tmp_path, cases=["A"], progress=False, sample_sweep=False)
    md, page = files.markdown.read_text(), files.html.read_text()
    assert table_row(md, "f(x, ū)") == "-(k/m)*x1 - (f/m)*x2 + (k/m)*u"
    assert table_row(md, "g(x, ū)") == "(f/m) + 0.0*x1"
    assert table_row(md, "plant parameters") == "m = 1, k = 10, f = 200"
    assert table_row(md, "λ") == "0.002400388617942166"
    assert not JUNK.search(md) and not JUNK.search(page), JUNK.search(md + page).group(0)
