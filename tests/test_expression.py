"""Plants written in the design file: the parser, its errors, the g > 0 check, the CLI."""
import json
import math

import numpy as np
import pytest
from conftest import refused

from fuzzyhinf.design import DesignError, parse_design
from fuzzyhinf.expression import MAX_DEPTH, parse_expression, to_casadi, variable_names

NAMES = ("x1", "x2", "u", "du", "a", "b", "c")


def value(text, **env):
    """The float value of an expression whose names are all numbers."""
    tree = parse_expression(text, "plant.f", NAMES)
    return to_casadi(tree, {k: float(v) for k, v in env.items()}, "plant.f", text)


@pytest.mark.parametrize("text,want", [
    ("1 - 2 - 3", -4.0),              # left-associative
    ("8 / 4 / 2", 1.0),
    ("a / b * c", 6.0),               # (6/2)*2, not 6/(2*2)
    ("2 ** 3 ** 2", 512.0),           # right-associative
    ("-x1 ** 2", -9.0),               # -(x1**2), as in Python
    ("(-x1) ** 2", 9.0),
    ("2 ** -1", 0.5),
    ("- - 3", 3.0),
    ("+x1 - +2", 1.0),
    ("1 + 2 * 3 ** 2", 19.0),
    (".5e1 + 1e-1", 5.1),
    ("min(x1, u) + max(x1, u)", 3.0 + -1.0),
    ("abs(u) + sqrt(4) + exp(0) + log(1)", 1.0 + 2.0 + 1.0 + 0.0),
    ("sin(0) + cos(0) + tan(0) + tanh(0) + sinh(0) + cosh(0) + atan(0)", 2.0),
])
def test_precedence_and_functions_hand_computed(text, want):
    assert value(text, x1=3, x2=0, u=-1, du=0, a=6, b=2, c=2) == pytest.approx(want, rel=1e-15, abs=1e-15)


def test_functions_match_math_at_a_point():
    z = 0.3
    env = dict(x1=z, x2=0, u=0, du=0, a=0, b=0, c=0)
    for name in ("sin", "cos", "tan", "exp", "log", "sqrt", "tanh", "sinh", "cosh", "atan"):
        assert value(f"{name}(x1)", **env) == pytest.approx(getattr(math, name)(z), rel=1e-15)


def test_signal_names_per_order():
    assert variable_names(2, 1) == ("x1", "x2", "u")
    assert variable_names(1, 3) == ("x1", "u", "du", "d2u")


@pytest.mark.parametrize("text,column,needle", [
    ("__import__('os')", 1, "a known function, not '__import__'"),
    ("x3 + 1", 1, "a known name, not 'x3'"),
    ("sin(x1, x2)", 1, "sin() with 1 argument, got 2"),
    ("max(x1)", 1, "max() with 2 arguments, got 1"),
    ("1/", 3, "got the end of the expression"),
    ("x1 +* 2", 5, "got '*'"),
    ("(x1 + 2", 8, "')' closing the '(' at column 1"),
    ("x1 x2", 4, "an operator"),
    ("x1 @ 2", 4, "'@'"),
    ("sin + 1", 1, "'(' after the function 'sin'"),
    ("().__class__", 2, "got ')'"),
    ("x1 if 1 else 2", 4, "'if'"),
    ("2 *** 3", 5, "got '*'"),
    ("1/0 + x1", 2, "a constant part with a finite real value"),
    ("sqrt(-1) * x1", 1, "a constant part with a finite real value"),
])
def test_bad_expressions_name_field_and_column(text, column, needle):
    with pytest.raises(DesignError) as info:
        value(text, x1=1, x2=1, u=1, du=1, a=1, b=1, c=1)
    err = info.value
    assert err.field == "plant.f" and err.value == text
    assert f"at column {column}:" in str(err) and needle in str(err), str(err)


def test_a_sum_of_600_terms_converts_without_recursion(trolley_doc, capsys, write_doc):
    # 600 terms (4 kB) is a left-deep tree 600 operators deep: converted iteratively, in the written order
    f = " + ".join(f"{k % 7}*x1" for k in range(600))
    assert 4000 < len(f) < 6000
    want = sum(k % 7 for k in range(600)) * 1.5  # at x1 = 1.5, by hand: each term is (k mod 7)·x1
    assert value(f, x1=1.5) == pytest.approx(want, rel=1e-13)
    longest = "-".join(["x1"] * 3300) + " + u"  # 9.9 kB, just inside MAX_LENGTH
    assert value(longest, x1=2, u=0.5) == 2 - 3299 * 2 + 0.5
    doc = dict(trolley_doc, plant={"model": "expression", "f": f, "g": "200 + 0*x1"})
    doc["simulation"] = dict(doc["simulation"], T=0.001)
    from fuzzyhinf.cli import main
    assert main(["simulate", str(write_doc(doc)), "--no-compile"]) == 0  # was: RecursionError
    assert "MSE" in capsys.readouterr().out


def test_deep_nesting_is_refused_not_a_recursion_error():
    text = "(" * (MAX_DEPTH + 5) + "x1" + ")" * (MAX_DEPTH + 5)
    with pytest.raises(DesignError, match="nested"):
        parse_expression(text, "plant.g", NAMES)
    assert parse_expression("(" * 50 + "x1" + ")" * 50, "plant.g", NAMES).kind == "name"


# --- in a design --------------------------------------------------------------------------

TROLLEY_F = "-(k/m)*x1 - (f/m)*x2 + (k/m)*u"   # plants.trolley's operations, in its order
TROLLEY_G = "(f/m) + 0.0*x1"


def expression_doc(doc, f=TROLLEY_F, g=TROLLEY_G, params=None):
    doc = json.loads(json.dumps(doc))
    doc["plant"] = {"model": "expression", "f": f, "g": g,
                    "params": params if params is not None else {"m": 1, "k": 10, "f": 200}}
    return doc


@pytest.mark.parametrize("f,g", [
    (TROLLEY_F, TROLLEY_G),
    # SX folds 0.0*x1 and + 0; (-k)/m equals -(k/m) exactly: the same bits
    ("-k/m*x1 - f/m*x2 + k/m*u", "f/m"),
])
def test_expression_trolley_equals_the_builtin_trolley_bitwise(trolley_doc, f, g):
    from fuzzyhinf.simulation import simulate
    builtin = simulate(parse_design(trolley_doc), "A", T=0.05)
    written = simulate(parse_design(expression_doc(trolley_doc, f=f, g=g)), "A", T=0.05)
    for key in ("x", "xhat", "u", "v", "theta_f", "theta_g", "f", "g"):
        assert np.array_equal(getattr(builtin, key), getattr(written, key)), key


def test_parameters_are_run_time_values(trolley_doc):
    from fuzzyhinf.closedloop import ClosedLoop, structure_key
    a = parse_design(expression_doc(trolley_doc))
    b = parse_design(expression_doc(trolley_doc, params={"m": 2, "k": 10, "f": 200}))
    assert a.plant_model == b.plant_model and a.plant_model.startswith("expression:")
    assert structure_key(a) == structure_key(b)       # one compiled loop for both
    cl = ClosedLoop(a)
    names = list(cl.parameter_names)
    assert [n for n in names if n.startswith("plant.")] == ["plant.m", "plant.k", "plant.f"]  # the design's order
    q = dict(zip(names, cl.parameter_values(b)))
    assert (q["plant.m"], q["plant.k"], q["plant.f"]) == (2.0, 10.0, 200.0)
    c = parse_design(expression_doc(trolley_doc, g="f/m + 0*x1"))
    assert structure_key(c) != structure_key(a)        # another expression is another structure


def test_unknown_state_in_an_n2_plant(trolley_doc):
    with pytest.raises(DesignError) as info:
        parse_design(expression_doc(trolley_doc, f="x1 + x3"))
    assert info.value.field == "plant.f" and "at column 6" in str(info.value)
    assert "names: x1, x2, u, m, k, f" in str(info.value)


def test_input_derivative_names_follow_m(trolley_doc):
    with pytest.raises(DesignError, match="not 'du'"):   # m = 1: u only
        parse_design(expression_doc(trolley_doc, f="du"))


def test_g_negative_on_the_universes_names_the_point(trolley_doc):
    # trolley universes: x1 in [0, 2], x2 in [-2, 2], u in [-2, 2]; g = 1 + u is -1 at u = -2
    with pytest.raises(DesignError) as info:
        parse_design(expression_doc(trolley_doc, g="1 + u"))
    err = str(info.value)
    assert info.value.field == "plant.g"
    assert "g = -1 at x1 = 0, x2 = -2, u = -2" in err and "fuzzy.inputs" in err
    # 21 points on u's universe [-2, 2] (step 0.2): u = -2 .. -1 (6 values) fail, times 21 x 21
    assert f"{6 * 21 * 21} of {21 ** 3} points fail" in err


def test_g_positive_inside_the_universes_is_accepted(trolley_doc):
    parse_design(expression_doc(trolley_doc, g="2.5 + u"))         # >= 0.5 on u in [-2, 2]
    with pytest.raises(DesignError, match="g = 0 at"):
        parse_design(expression_doc(trolley_doc, g="2 + u"))       # 0 at u = -2: not > 0


def test_f_not_finite_on_the_universes(trolley_doc):
    with pytest.raises(DesignError) as info:
        parse_design(expression_doc(trolley_doc, f="1/x1"))        # x1 = 0 is in [0, 2]
    assert info.value.field == "plant.f" and "x1 = 0" in str(info.value)


def test_competitor_holds_the_inputs_at_u0(trolley_doc):
    from fuzzyhinf.comparison import competitor_of
    # g = 1 + u > 0 at u0 = 0 and on the x universes; the competitor has no u universe
    doc = expression_doc(trolley_doc, g="2.5 + u")
    rival = competitor_of(parse_design(doc))
    assert rival.kind == "oiaftsfc"
    doc["controller"]["kind"] = "oiaftsfc"
    doc["fuzzy"]["inputs"] = doc["fuzzy"]["inputs"][:2]
    doc["plant"]["g"] = "0.5 + u"
    doc["simulation"]["u0"] = [-1]
    with pytest.raises(DesignError, match="held at simulation.u0"):
        parse_design(doc)


@pytest.mark.parametrize("name", ["x1", "u", "du", "d3u", "sin", "2k"])
def test_parameter_names_that_read_as_signals_or_functions(trolley_doc, name):
    with pytest.raises(DesignError) as info:
        parse_design(expression_doc(trolley_doc, f="x1", g="1", params={name: 1}))
    assert info.value.field == f"plant.params.{name}"


def test_schema_requires_f_and_g_and_refuses_them_elsewhere(trolley_doc):
    doc = expression_doc(trolley_doc)
    del doc["plant"]["g"]
    with pytest.raises(DesignError) as info:
        parse_design(doc)
    assert info.value.field == "plant.g"
    doc = json.loads(json.dumps(trolley_doc))
    doc["plant"]["f"] = "x1"
    with pytest.raises(DesignError) as info:
        parse_design(doc)
    assert info.value.field == "plant.f" and "'expression'" in str(info.value)


@pytest.mark.parametrize("f,g,needles", [
    ("__import__('os')", TROLLEY_G, ["plant.f", "at column 1", "__import__"]),
    ("x3", TROLLEY_G, ["plant.f", "at column 1", "'x3'"]),
    ("sin(x1, x2)", TROLLEY_G, ["plant.f", "at column 1", "1 argument, got 2"]),
    ("1/", TROLLEY_G, ["plant.f", "at column 3"]),
    (TROLLEY_F, "1 + u", ["plant.g", "g = -1 at x1 = 0, x2 = -2, u = -2"]),
])
def test_cli_exit_2_on_bad_expressions(capsys, write_doc, trolley_doc, f, g, needles):
    path = write_doc(expression_doc(trolley_doc, f=f, g=g))
    refused(capsys, ["check-spr", str(path)], *needles)
    refused(capsys, ["simulate", str(path), "--T", "0.01"], *needles)


def test_cli_simulate_and_check_spr_on_an_expression_design(capsys, write_doc, trolley_doc):
    from fuzzyhinf.cli import main
    path = write_doc(expression_doc(trolley_doc))
    assert main(["check-spr", str(path)]) == 0
    assert "Verdict: PASS" in capsys.readouterr().out
    assert main(["simulate", str(path), "--T", "0.05", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["diverged"] is False and out["steps"] == 500


def test_the_registry_name_is_not_a_model_to_write(trolley_doc):
    name = parse_design(expression_doc(trolley_doc)).plant_model
    doc = json.loads(json.dumps(trolley_doc))
    doc["plant"] = {"model": name, "params": {"m": 1, "k": 10, "f": 200}}
    with pytest.raises(DesignError) as info:
        parse_design(doc)
    assert info.value.field == "plant.model"
