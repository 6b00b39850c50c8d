"""A design without a ``cases`` section runs every case with the defaults of spec §8 (compare, report, tune)."""
import json

import pytest
from conftest import DESIGNS

import fuzzyhinf as fh
from fuzzyhinf.cli import main
from fuzzyhinf.scenarios import build_scenario

T = 0.02  # s: 200 RK4 steps of the trolley


@pytest.fixture
def bare(tmp_path):
    """The trolley over T without its cases section, and the same with it."""
    doc = json.loads((DESIGNS / "trolley.json").read_text())
    doc["simulation"]["T"] = T
    full = tmp_path / "full.json"
    full.write_text(json.dumps(doc))
    del doc["cases"]
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(doc))
    return bare, full


def test_spec_defaults_of_the_paper_plants():
    # spec §8, written out by hand
    from fuzzyhinf.scenarios import default_case_section
    trolley, third = fh.load_design(DESIGNS / "trolley.json"), fh.load_design(DESIGNS / "third_order.json")
    assert default_case_section(trolley, "sine_disturbance") == {"amplitude": 3, "omega": 20}
    assert default_case_section(trolley, "pulse_disturbance") == {"amplitude": 1, "start": 0.3, "end": 0.6}
    assert default_case_section(third, "pulse_disturbance") == {"amplitude": 1, "start": 0.5, "end": 2.5}
    assert default_case_section(trolley, "noise") == {"snr_db": 40} and default_case_section(third, "noise") == {
        "snr_db": 45}
    assert default_case_section(third, "data_loss")["arrival_probability"] == 0.98
    assert default_case_section(third, "dead_zone") == {"m_r": 0.3, "m_l": 0.3, "b_r": 0.5, "b_l": -0.8}
    assert default_case_section(trolley, "sensitivity") == {"factor": "0.9"}
    assert default_case_section(trolley, "saturation") is None  # case H has no default


def test_defaults_equal_the_sections_the_shipped_designs_write():
    for name in ("trolley", "third_order"):
        design = fh.load_design(DESIGNS / f"{name}.json")
        doc = design.to_document()
        del doc["cases"]
        bare = fh.parse_design(doc)
        for case in "BCDEFGIJ":
            assert build_scenario(bare, case) == build_scenario(design, case), (name, case)


def test_other_plants_take_the_trolley_values_scaled_to_their_horizon_and_u_universe():
    doc = json.loads((DESIGNS / "rate_actuator.json").read_text())
    del doc["cases"]
    d = fh.parse_design(doc)  # T = 5 s, u in [0, 3]: half-width 1.5
    from fuzzyhinf.scenarios import default_case_section
    assert default_case_section(d, "pulse_disturbance") == {"amplitude": 1, "start": 1.5, "end": 3.0}
    assert default_case_section(d, "dead_zone") == {"m_r": 0.4, "m_l": 0.4, "b_r": 0.375, "b_l": -0.675}
    # the competitor has no u universe: compare pins the proposed design's dead-zone into its twin
    from fuzzyhinf.comparison import competitor_of
    assert build_scenario(competitor_of(d), "F") == build_scenario(d, "F")


def test_compare_without_cases_runs_a_to_g_as_with_the_spec_sections(bare, capsys):
    bare_path, full_path = bare
    assert main(["compare", str(bare_path), "--json", "--no-progress"]) == 0  # was exit 2 on case B
    without = json.loads(capsys.readouterr().out)
    assert main(["compare", str(full_path), "--json", "--no-progress"]) == 0
    written = json.loads(capsys.readouterr().out)
    assert [r["case"] for r in without["rows"]] == list("ABCDEFG")
    assert without["rows"] == written["rows"]


def test_report_and_tune_without_cases(bare, tmp_path, capsys):
    bare_path, _ = bare
    out = tmp_path / "rep"
    assert main(["report", str(bare_path), "--cases", "B", "F", "--no-sample-sweep", "-o", str(out),
                 "--no-progress"]) == 0
    md = (out / "report.md").read_text()
    assert "| case F (dead_zone) | m_r = 0.4, m_l = 0.4, b_r = 0.5, b_l = -0.9 (default) |" in md
    capsys.readouterr()
    # exit 0: the first trial (the start point of the space) already beats the start, so the file is written
    assert main(["tune", str(bare_path), "--cases", "B", "F", "--trials", "2", "-o", str(tmp_path / "t.json"),
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "Tuning (tpe, seed 0) over cases B F" in out
    assert "starting design: 2.2\n" in out  # the start normalises to cases · Σw = 2 · (1 + 0.1)
    tuned = json.loads((tmp_path / "t.json").read_text())
    assert tuned["tuning"]["cases"] == ["B", "F"] and "cases" not in tuned  # the defaults stay defaults
