"""Requirements of spec §13.1: the grammar (errors with positions) and what violates a bound."""
import math

import numpy as np
import pandas as pd
import pytest

from fuzzyhinf.design import DesignError
from fuzzyhinf.errors import OptionError
from fuzzyhinf.requirements import Bound, RequirementError, parse_requirements


def test_bounds_cases_and_canonical_text():
    r = parse_requirements(["MSE<=0.2, Ts <= 1.5", "max_abs_u<=5", "d+f: MSE<=0.3,max_abs_v<=1e3"])
    assert r.bounds == (Bound("MSE", 0.2), Bound("Ts", 1.5), Bound("max_abs_u", 5.0),
                        Bound("MSE", 0.3, "D+F"), Bound("max_abs_v", 1000.0, "D+F"))
    assert r.text == "MSE<=0.2, Ts<=1.5, max_abs_u<=5; D+F: MSE<=0.3, max_abs_v<=1000"
    assert parse_requirements(r.text.split("; ")).bounds == r.bounds  # the text parses back
    # a case's own bound replaces the common one on the same metric
    assert r.for_case("A") == (Bound("MSE", 0.2), Bound("Ts", 1.5), Bound("max_abs_u", 5.0))
    assert r.for_case("D+F") == (Bound("Ts", 1.5), Bound("max_abs_u", 5.0), Bound("MSE", 0.3, "D+F"),
                                 Bound("max_abs_v", 1000.0, "D+F"))


@pytest.mark.parametrize("text, needle", [
    ("MSE<0.2", "'<' at position 3"),
    ("MSE>=0.2", "'>' at position 3"),
    ("MSE=0.2", "'=' at position 3"),
    ("mse<=0.2", "unknown metric 'mse' at position 0"),
    ("MSE<=0", "limit '0' at position 5"),
    ("MSE<=-1", "'-' at position 5"),
    ("MSE<=0.2,", "the end of the text, where a metric name was expected"),
    ("MSE<=0.2 Ts<=1", "'Ts' at position 9, where ',' or the end was expected"),
    ("MSE<=", "the end of the text, where a number was expected"),
    ("0.2<=MSE", "'0.2' at position 0, where a metric name was expected"),
    ("K: MSE<=1", "'K' at position 0, where a case letter A-J was expected"),
    ("D+: MSE<=1", "':' at position 2, where a case letter A-J was expected"),
    ("MSE<=1, MSE<=2", "a second bound on MSE at position 8"),
    ("__import__('os')<=1", "'(' at position 10"),
    ("", "the end of the text, where a metric name was expected"),
])
def test_bad_requirements_name_the_token_and_its_position(text, needle):
    with pytest.raises(RequirementError) as exc:
        parse_requirements(text, "--require")
    assert isinstance(exc.value, OptionError) and not isinstance(exc.value, DesignError)
    assert exc.value.option == "--require"
    assert needle in str(exc.value), str(exc.value)


def test_bounds_for_cases_that_are_not_run_are_refused():
    with pytest.raises(RequirementError, match="case E is not among them"):
        parse_requirements("E: MSE<=1").check_cases(("A", "D"))
    with pytest.raises(RequirementError, match="at least one bound that holds in case A"):
        parse_requirements("D: MSE<=1").check_cases(("A", "D"))
    parse_requirements(["MSE<=1", "D: MSE<=2"]).check_cases(("A", "D"))


def test_diverged_and_unsettled_runs_violate_the_bounds_that_involve_them():
    nan = math.nan
    table = pd.DataFrame({"MSE": [0.1, 0.3, nan, 0.05, 0.2], "Ts": [1.0, 0.5, nan, nan, 1.5],
                          "max_abs_u": [1.0, 1.0, nan, 1.0, 1.0],
                          "diverged": [False, False, True, False, False]})
    only_mse = parse_requirements("MSE<=0.2").assess(table, "A")
    assert only_mse["violated"].tolist() == [False, True, True, False, False]  # unsettled run 3 meets MSE
    assert only_mse["value"][0] == 0.1 / 0.2 and only_mse["value"][4] == 1.0  # on the bound: met
    with_ts = parse_requirements("MSE<=0.2, Ts<=1.5").assess(table, "A")
    assert with_ts["violated"].tolist() == [False, True, True, True, False]  # unsettled run violates Ts
    assert with_ts["metric"] == ["Ts", "MSE", "diverged", "Ts", "MSE"]  # a tie: the first bound
    assert math.isinf(with_ts["value"][2]) and math.isinf(with_ts["value"][3])
    assert np.array_equal(with_ts["violations"][1], [True, False])
