"""Plant registry and the paper's examples (spec §10)."""
import math

import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.design import DesignError
from fuzzyhinf.plants import Plant, get_plant, known_plants, register_plant


def test_trolley_against_the_equation():
    p = get_plant("trolley", {"m": 1, "k": 10, "f": 200})
    f, g = p.functions()
    x, u = np.array([0.3, -0.7]), np.array([0.4])
    assert float(f(x, u)) == pytest.approx(-10 * 0.3 - 200 * (-0.7) + 10 * 0.4, rel=1e-14)
    assert float(g(x, u)) == 200.0
    p2 = get_plant("trolley", {"m": 2})
    f2, g2 = p2.functions()
    assert float(g2(x, u)) == 100.0
    assert (p.n, p.m) == (2, 1)


def test_third_order_against_the_equation():
    p = get_plant("third_order", {})
    f, g = p.functions()
    x1, x2, x3, u = 0.4, -0.3, 0.2, 0.9
    fx = -x1 - 2 * x2 - 3 * x3 + 0.5 * math.sin(x1 * x2) + (1 + 0.2 * math.cos(x1)) * u
    gx = 1 + 0.5 / (1 + x1 ** 2 + u ** 2)
    assert float(f([x1, x2, x3], [u])) == pytest.approx(fx, rel=1e-14)
    assert float(g([x1, x2, x3], [u])) == pytest.approx(gx, rel=1e-14)
    xs = ca.SX.sym("x", 3)
    dyn = ca.Function("d", [xs], [p.dynamics(xs, ca.SX(u), 2.0, 0.5)])
    np.testing.assert_allclose(np.array(dyn([x1, x2, x3])).ravel(), [x2, x3, fx + gx * 2.0 + 0.5], rtol=1e-14)


def test_unknown_model_lists_the_known_ones():
    with pytest.raises(DesignError) as exc:
        get_plant("segway", {})
    assert exc.value.field == "plant.model"
    assert "trolley" in str(exc.value) and "third_order" in str(exc.value)


def test_unknown_parameter():
    with pytest.raises(DesignError) as exc:
        get_plant("trolley", {"mass": 2})
    assert exc.value.field == "plant.params.mass"


def test_register_a_user_plant():
    def pendulum(params):
        return Plant(name="pendulum_test", n=2, m=1, params=params,
                     f=lambda x, ub: -params["a"] * ca.sin(x[0]) + ub[0],
                     g=lambda x, ub: params["c"] + 0 * x[0])

    register_plant("pendulum_test", pendulum, {"a": 9.81, "c": 1.0}, replace=True)
    assert "pendulum_test" in known_plants()
    p = get_plant("pendulum_test", {"c": 2.0})
    f, g = p.functions()
    assert float(f([0.5, 0], [0.1])) == pytest.approx(-9.81 * math.sin(0.5) + 0.1)
    assert float(g([0.5, 0], [0.1])) == 2.0
    with pytest.raises(ValueError):
        register_plant("pendulum_test", pendulum, {})


@pytest.mark.parametrize("key,value", [("m", 0), ("m", -1.0), ("f", 0.0), ("m", float("inf")), ("k", "ten")])
def test_trolley_parameters_that_make_no_plant_are_refused(key, value):
    # m = 0 used to end in ZeroDivisionError inside the plant factory; g = f/m must be > 0 (spec §1)
    from fuzzyhinf.design import DesignError
    with pytest.raises(DesignError) as exc:
        get_plant("trolley", {key: value})
    assert exc.value.field == f"plant.params.{key}"


def test_builtin_plants_take_symbols_and_give_the_numeric_plant():
    # the closed loop builds f and g with SX symbols in place of the parameters (issue #8)
    from fuzzyhinf.plants import accepts_symbols, symbolic_plant
    assert accepts_symbols("trolley") and accepts_symbols("third_order")
    syms = {k: ca.SX.sym(k) for k in ("m", "k", "f")}
    p = symbolic_plant("trolley", syms)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    fun = ca.Function("fg", [x, u, ca.vertcat(*syms.values())], [p.f(x, u), p.g(x, u)])
    fx, gx = (float(v) for v in fun([0.3, -0.7], [0.4], [2.0, 8.0, 150.0]))
    assert fx == pytest.approx(-4 * 0.3 - 75 * (-0.7) + 4 * 0.4, rel=1e-14) and gx == 75.0


def test_a_factory_that_needs_numbers_is_detected():
    # branching on a parameter, or float() of it (NaN for a CasADi symbol), means "bake the numbers in"
    from fuzzyhinf.plants import accepts_symbols

    def branching(params):
        return Plant(name="b", n=1, m=1, params=params,
                     f=lambda x, ub: (x[0] if params["a"] > 0 else -x[0]) + ub[0], g=lambda x, ub: 1 + 0 * x[0])

    def converting(params):
        a = float(params["a"])
        return Plant(name="c", n=1, m=1, params=params, f=lambda x, ub: a * x[0], g=lambda x, ub: 1 + 0 * x[0])

    def symbolic(params):
        return Plant(name="s", n=1, m=1, params=params, f=lambda x, ub: params["a"] * x[0],
                     g=lambda x, ub: 1 + 0 * x[0])

    for name, factory, expected in (("branching_p", branching, False), ("converting_p", converting, False),
                                    ("symbolic_p", symbolic, True)):
        register_plant(name, factory, {"a": 2.0}, replace=True)
        assert accepts_symbols(name) is expected, name
    register_plant("symbolic_p", converting, {"a": 2.0}, replace=True)  # re-registering decides again
    assert not accepts_symbols("symbolic_p")
    assert not accepts_symbols("no_such_plant")


def test_plant_values_merge_and_check_the_numbers():
    from fuzzyhinf.plants import plant_values
    assert plant_values("trolley", {"m": 2}) == {"m": 2.0, "k": 10.0, "f": 200.0}
    with pytest.raises(DesignError) as exc:
        plant_values("trolley", {"f": -1})
    assert exc.value.field == "plant.params.f"
