"""Numbers for people: decimals everywhere, never an exact fraction or a NumPy repr (fuzzyhinf.formatting)."""
import re
from fractions import Fraction

import numpy as np
import pytest
import sympy
from conftest import DESIGNS

import fuzzyhinf as fh
from fuzzyhinf.cli import main

#: What must not appear in anything written for reading: a ratio of long integers, a NumPy repr.
JUNK = re.compile(r"\d{6,}/\d{6,}|np\.float|np\.int|array\(|Rational\(")


@pytest.mark.parametrize("value, text", [
    (sympy.Rational(12392340024892451, 500000000000000000), "0.024784680049784902"),  # 12392340024892451 / 5e17
    (Fraction(3, 4), "0.75"), (sympy.Integer(1062), "1062"), (1000.0, "1000"), (1e-4, "0.0001"),
    (np.float64(0.5), "0.5"), (np.float32(0.1), "0.1"), (np.int64(7), "7"), (np.array(2.5), "2.5"),
    (float("nan"), "nan"), (-float("inf"), "-inf"), (complex(-25.5, 19.5), "-25.5+19.5j"),
])
def test_number_text_writes_decimals(value, text):
    from fuzzyhinf.formatting import number_text
    assert number_text(value) == text


def test_digits_and_structures():
    from fuzzyhinf.formatting import expression_text, number_text, shown, value_text
    assert number_text(2 / 3, digits=4) == "0.6667"
    assert value_text([np.float64(1.5), sympy.Rational(1, 4)]) == "(1.5, 0.25)"
    assert value_text({"m": np.float64(2.0), "on": np.bool_(True)}) == "m = 2, on = yes"
    assert value_text(np.eye(2)) == "((1, 0), (0, 1))" and value_text(None) == "—"
    assert shown(np.float64(np.nan)) == "nan" and shown("x") == "'x'" and shown(1 + 2j) == "(1+2j)"
    w = sympy.Symbol("w")
    # the SPR proof's polynomial of a tuned design: sympy's order of terms, decimal coefficients
    assert expression_text(sympy.Rational(162835475107, 10 ** 9) * w + sympy.Rational(162835475107, 10 ** 7)) \
        == "162.835475107*w + 16283.5475107"
    assert expression_text(40 - 19 * w) == "40 - 19*w"


def test_table_and_spectrum_texts():
    """The rounded texts of tables, summary lines and verdicts (each value worked out by hand)."""
    from fuzzyhinf.formatting import (
        eigenvalue_pairs_text,
        eigenvalues_text,
        flag_text,
        metric_text,
        percent_text,
        short_text,
    )
    assert [short_text(v) for v in (0.123456, np.float32(2.5), 12345.6, 7, None, float("nan"), True, "x")] == \
        ["0.1235", "2.5", "1.235e+04", "7", "—", "—", "yes", "x"]
    assert short_text((1.0, np.nan, 2 / 3), 6) == "(1, —, 0.666667)" and short_text(np.array([0.5, 1.5])) == "(0.5, 1.5)"
    assert [metric_text(v) for v in (0.12905579, 1, 2.5e4, None)] == ["0.1291", "1.000", "2.500e+04", "not settled"]
    assert [percent_text(v) for v in (12.34, -0.05, None)] == ["+12.3", "-0.1", "—"]
    assert (flag_text(True), flag_text(0), flag_text(False, "NO")) == ("yes", "no", "NO")
    # s^2 + 20 s + 109 has the roots -10 ± 3j; with -50: sorted by real part, then imaginary part
    spectrum = np.roots([1, 70, 1109, 5450])
    assert eigenvalues_text(spectrum) == "-50, -10-3j, -10+3j"
    assert eigenvalues_text([complex(-2, 1e-15)], digits=3) == "-2"  # an imaginary part at rounding level is real
    assert eigenvalue_pairs_text(spectrum) == "−50.00, −10.00±3.000j"
    assert eigenvalue_pairs_text([[-1.5, -2.25]]) == "−2.250, −1.500"


def test_design_and_tuning_reprs_are_decimal():
    tuned = fh.load_design(DESIGNS / "trolley_tuned.json")  # gains read as long exact ratios
    text = repr(tuned)
    assert not JUNK.search(text), text
    assert "lambda=0.002400388617942166" in text and "K=(1009.54029786, 50.1681642318)" in text
    from fuzzyhinf.objective import parse_objective
    from fuzzyhinf.tuning import Tuning
    result = Tuning(design=tuned, value=np.float64(0.9), start_value=sympy.Rational(11, 10),
                    start={}, best={}, objectives=(parse_objective("MSE + 0.1*J2"),), cases=("A",), trials=3,
                    sampler="tpe", seed=0, best_trial=1, front=[], counts={"complete": 3}, reasons={},
                    timings={"total": np.float64(1.5)}, study=None)
    text = repr(result)
    assert not JUNK.search(text) and "value=0.9" in text and "start_value=1.1" in text, text
    assert "improved=True" in text and "MSE + 0.1*J2" in text


def test_check_spr_text_of_a_tuned_design_has_no_fraction(capsys):
    assert main(["check-spr", str(DESIGNS / "trolley_tuned.json"), "--no-kyp"]) == 0
    out = capsys.readouterr().out
    assert not JUNK.search(out), out
    assert "lambda = 0.002400388617942166" in out and "p(w) = 162.835475107*w + 16283.5475107" in out


def test_messages_show_numbers_as_decimals():
    with pytest.raises(ValueError) as err:
        fh.feedback_gain([np.float64(np.nan), -1.0])
    assert "np." not in str(err.value) and "nan" in str(err.value)
    from fuzzyhinf.design import DesignError
    message = str(DesignError("controller.lambda", sympy.Rational(12392340024892451, 500000000000000000), "x"))
    assert "0.024784680049784902" in message and not JUNK.search(message)
    message = str(DesignError("x0", [np.float64(1.5), np.float32(2.5)], "x"))
    assert "[1.5, 2.5]" in message


def test_result_repr_is_one_line_of_decimals():
    r = fh.simulate(DESIGNS / "trolley_tuned.json", "A", T=0.002, compile=False)
    text = repr(r)
    assert "\n" not in text and not JUNK.search(text) and len(text) < 300, text
    assert text.startswith("Result(design='trolley_tuned', case='A', seed=0, steps=20, dt=0.0001, MSE=")
    assert r.plant_model == "trolley"
