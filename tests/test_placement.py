"""Pole placement of K and K0 (python-control) and `fuzzyhinf design place`."""
import json

import numpy as np
import pytest
from conftest import DESIGNS

from fuzzyhinf.checks import check_design
from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design
from fuzzyhinf.placement import feedback_gain, observer_gain, parse_poles, spr_observer_poles


def test_feedback_gain_by_hand():
    # (s + 20)(s + 50) = s^2 + 70 s + 1000 -> K = (k_2, k_1) = (1000, 70)
    np.testing.assert_array_equal(feedback_gain([-20, -50]), [1000.0, 70.0])
    # (s + 1)(s^2 + 2 s + 5) = s^3 + 3 s^2 + 7 s + 5 -> K = (5, 7, 3)
    np.testing.assert_allclose(feedback_gain(["-1", "-1+2j", "-1-2j"]), [5, 7, 3])


def test_observer_gain_by_hand():
    # det(sI - A0 + K0 C^T) = s^2 + K0[0] s + K0[1]
    np.testing.assert_array_equal(observer_gain([-30, -31]), [61.0, 930.0])
    # repeated poles go through acker: (s + 7)^2 (s + 10) = s^3 + 24 s^2 + 189 s + 490
    np.testing.assert_allclose(observer_gain([-7, -7, -10]), [24, 189, 490])


def test_spr_observer_poles_make_spr(trolley_doc):
    from fuzzyhinf.design import parse_design
    for n, alpha, fast in [(2, 20, 5), (3, 7, 0.5), (4, 3, 40)]:
        poles = spr_observer_poles(alpha, n, fast)
        assert sorted(poles) == sorted([-alpha] * (n - 1) + [-fast])
    doc = trolley_doc
    doc["controller"]["K0"] = list(observer_gain(spr_observer_poles(20, 2, 5)))
    doc["controller"]["observer_convention"] = "realizable"
    c = check_design(parse_design(doc))
    assert c.K0_realizable == (25, 100)  # (s + 20)(s + 5)
    assert c.spr
    assert [str(x) for x in c.proof.denominator] == ["1", "25", "100"]


@pytest.mark.parametrize("bad", [["-1", "x"], [1, -2], ["-1+2j", "-1+3j"], [], [float("nan"), -1]])
def test_parse_poles_rejects(bad):
    with pytest.raises(ValueError):
        parse_poles(bad)


def test_cli_design_place_writes_valid_design(tmp_path, capsys):
    out = tmp_path / "placed.json"
    rc = main(["design", "place", str(DESIGNS / "trolley.json"), "--poles", "-20", "-50",
               "--spr-observer", "60", "-o", str(out)])
    assert rc == 0
    d = load_design(out)
    assert d.K == (1000, 70) and d.observer_convention == "realizable"
    assert d.observer_gain == (80, 1200)  # (s + 20)(s + 60)
    assert d.fuzzy_inputs == load_design(DESIGNS / "trolley.json").fuzzy_inputs
    capsys.readouterr()
    assert main(["check-spr", str(out)]) == 0


def test_cli_design_place_bad_input(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["design", "place", str(DESIGNS / "trolley.json"), "--poles", "-20",
                 "--spr-observer", "60", "-o", str(out)]) == 2
    assert "--poles" in capsys.readouterr().err
    assert main(["design", "place", str(DESIGNS / "trolley.json"), "--poles", "-20", "3",
                 "--observer-poles", "-1", "-2", "-o", str(out)]) == 2
    assert "negative real part" in capsys.readouterr().err
    assert not out.exists()


def test_cli_design_validate(capsys):
    assert main(["design", "validate", str(DESIGNS / "third_order.json"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["K0_written"] == [50, 300, 1500] and info["K0_realizable"] == [150, 5700, 52100]
    assert info["rules"] == 81


def test_cli_design_place_complex_poles(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["design", "place", str(DESIGNS / "third_order.json"), "--poles", "-2+1j", "-2-1j", "-96",
                 "--observer-poles", "-7", "-7", "-40", "-o", str(a)]) == 0
    assert main(["design", "place", str(DESIGNS / "third_order.json"), "--poles=-2+1j,-2-1j,-96",
                 "--observer-poles", "-7,-7,-40", "-o", str(b)]) == 0
    da, db = load_design(a), load_design(b)
    # (s^2 + 4 s + 5)(s + 96) = s^3 + 100 s^2 + 389 s + 480;  (s + 7)^2 (s + 40) = s^3 + 54 s^2 + 609 s + 1960
    assert da.K == db.K == (480, 389, 100)
    assert da.observer_gain == db.observer_gain == (54, 609, 1960)
    assert "poles of A1 -2+1j -2-1j -96" in da.document["description"]
