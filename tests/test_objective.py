"""The objective grammar of fuzzyhinf tune (spec §12): strict parsing, errors naming the token."""
import pytest
from conftest import DESIGNS

from fuzzyhinf.cli import main
from fuzzyhinf.objective import ObjectiveError, normalised_value, parse_objective, parse_pareto


def test_terms_and_weights():
    obj = parse_objective("MSE + 0.1*J2")
    assert obj.terms == ((1.0, "MSE"), (0.1, "J2"))
    assert parse_objective("  2*Ts+1e-3 * MSEhat +MSEtilde+J1 ").terms == (
        (2.0, "Ts"), (0.001, "MSEhat"), (1.0, "MSEtilde"), (1.0, "J1"))
    assert parse_objective("MSE + 0.1*J2").text == "MSE + 0.1*J2"


@pytest.mark.parametrize("text, token", [
    ("MSE + 0.1*J3", "'J3' at position 10"),
    ("MSE - J2", "'-' at position 4"),
    ("MSE +", "the end of the text"),
    ("0.1 J2", "'J2' at position 4"),
    ("MSE + MSE", "'MSE' a second time at position 6"),
    ("0*MSE", "'0' at position 0"),
    ("(MSE)", "'(' at position 0"),
    ("MSE*0.1", "'*' at position 3"),
    ("__import__", "'__import__' at position 0"),
    ("", "the end of the text"),
])
def test_errors_name_the_token(text, token):
    with pytest.raises(ObjectiveError) as err:
        parse_objective(text)
    assert token in str(err.value)


def test_pareto_needs_two_and_keeps_positions():
    a, b = parse_pareto("MSE, 0.5*J1")
    assert a.terms == ((1.0, "MSE"),) and b.terms == ((0.5, "J1"),)
    with pytest.raises(ObjectiveError, match="exactly two"):
        parse_pareto("MSE")
    with pytest.raises(ObjectiveError, match="'J7' at position 4"):
        parse_pareto("MSE,J7")


def test_normalised_value_by_hand():
    obj = parse_objective("MSE + 0.1*J2")
    start = {"A": {"MSE": 2.0, "J2": 10.0}, "B": {"MSE": 4.0, "J2": 5.0}}
    values = {"A": {"MSE": 1.0, "J2": 20.0}, "B": {"MSE": 1.0, "J2": 5.0}}
    # A: 1/2 + 0.1*20/10 = 0.7; B: 1/4 + 0.1*1 = 0.35
    assert normalised_value(obj, values, start) == pytest.approx(1.05, abs=1e-15)
    assert normalised_value(obj, values, start, ["B"]) == pytest.approx(0.35, abs=1e-15)
    assert normalised_value(obj, start, start) == pytest.approx(2 * 1.1, abs=1e-15)


@pytest.mark.parametrize("option, value, token", [
    ("--objective", "MSE + 0.1*J3", "'J3' at position 10"),
    ("--objective", "MSE;import os", "';' at position 3"),
    ("--pareto", "MSE,J2,J1", "exactly two"),
])
def test_cli_exits_2_naming_the_token(tmp_path, capsys, option, value, token):
    code = main(["tune", str(DESIGNS / "trolley.json"), option, value, "-o", str(tmp_path / "T.json")])
    err = capsys.readouterr().err
    assert code == 2
    assert option in err and token in err and "Traceback" not in err
    assert not (tmp_path / "T.json").exists()
