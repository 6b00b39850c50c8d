"""ξ of the zero-order TS grid and the competitor's regressor, against hand values."""
import itertools
import math

import numpy as np
import pytest

from fuzzyhinf import fuzzy
from fuzzyhinf.design import FuzzyInput, load_design

# two inputs, two sets each: centres (0, 1) width 1 and (-1, 1) width 0.5
GRID = (FuzzyInput("a", 0.0, 1.0, 2, 1.0), FuzzyInput("b", -1.0, 1.0, 2, 0.5))


def hand_xi(z):
    # rules in product order: (0,-1), (0,1), (1,-1), (1,1)
    mu = []
    for ca_, cb in [(0, -1), (0, 1), (1, -1), (1, 1)]:
        mu.append(math.exp(-((z[0] - ca_) / 1.0) ** 2) * math.exp(-((z[1] - cb) / 0.5) ** 2))
    s = sum(mu)
    return np.array([m / s for m in mu])


def test_two_by_two_grid_by_hand():
    for z in [(0.25, 0.5), (0.0, 0.0), (1.0, -1.0), (0.7, -0.3)]:
        np.testing.assert_allclose(fuzzy.evaluate_basis(GRID, np.array(z)), hand_xi(z), rtol=1e-13, atol=1e-15)


def test_far_outside_the_universe_no_nan():
    z = np.array([100.0, 0.0])
    with np.errstate(invalid="ignore"):
        naive = hand_xi_naive(z)
    assert np.all(np.isnan(naive))  # the textbook formula gives 0/0 here
    xi = fuzzy.evaluate_basis(GRID, z)
    # by hand: input a -> sets at 0 and 1: weights 1/(1+e^199) and 1/(1+e^-199); input b -> 1/2, 1/2
    pa0 = 1.0 / (1.0 + math.exp(199.0))
    np.testing.assert_allclose(xi, [pa0 / 2, pa0 / 2, 0.5, 0.5], rtol=1e-12, atol=0)
    assert np.isfinite(fuzzy.evaluate_basis(GRID, np.array([-1e6, 1e6]))).all()


def hand_xi_naive(z):
    mu = np.array([np.exp(-((z[0] - a) / 1.0) ** 2) * np.exp(-((z[1] - b) / 0.5) ** 2)
                   for a, b in [(0, -1), (0, 1), (1, -1), (1, 1)]])
    return mu / mu.sum()


def test_rule_order_is_itertools_product_first_input_slowest():
    d = load_design("design/trolley.json")
    c = fuzzy.rule_centres(d.fuzzy_inputs)
    expected = list(itertools.product([0, 1, 2], [-2, 0, 2], [-2, 0, 2]))
    np.testing.assert_array_equal(c, np.array(expected, float))
    assert fuzzy.rule_count(d.fuzzy_inputs) == 27
    # the rule whose centre is nearest a point has the largest ξ
    z = np.array([2.0, -2.0, 0.0])
    xi = fuzzy.evaluate_basis(d.fuzzy_inputs, z)
    assert int(np.argmax(xi)) == expected.index((2, -2, 0))


def test_centres_include_endpoints():
    np.testing.assert_array_equal(fuzzy.set_centres(FuzzyInput("x", -1, 1, 5, 0.5)), [-1, -0.5, 0, 0.5, 1])
    np.testing.assert_array_equal(fuzzy.set_centres(FuzzyInput("x", -1, 3, 1, 0.5)), [1.0])


def test_batch_equals_pointwise_and_partition_of_unity():
    d = load_design("design/third_order.json")
    rng = np.random.default_rng(1)
    Z = rng.normal(scale=3.0, size=(50, 4))
    batch = fuzzy.evaluate_basis(d.fuzzy_inputs, Z)
    assert batch.shape == (50, 81)
    for i in (0, 17, 49):
        np.testing.assert_allclose(batch[i], fuzzy.evaluate_basis(d.fuzzy_inputs, Z[i]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(batch.sum(axis=1), 1.0, rtol=0, atol=1e-13)
    assert (batch >= 0).all()


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        fuzzy.evaluate_basis(GRID, np.zeros(3))
    with pytest.raises(ValueError):
        fuzzy.evaluate_basis(GRID, np.zeros((4, 3)))


def test_first_order_regressor():
    xin = GRID  # two x̂ antecedents, n = 2, m = 1
    phi = fuzzy.first_order_regressor_function(xin, 1)
    xhat, ub = np.array([0.3, -0.2]), np.array([0.7])
    out = np.array(phi(xhat, ub)).reshape(-1)
    assert out.size == 4 * (2 + 1 + 1)
    xi = hand_xi(xhat)
    expected = np.concatenate([x * np.array([1.0, 0.3, -0.2, 0.7]) for x in xi])
    np.testing.assert_allclose(out, expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(fuzzy.first_order_constant_indices(4, 2, 1), [0, 4, 8, 12])
    # the paper's counts: 36 (trolley), 135 (third-order)
    assert 9 * (2 + 1 + 1) == 36 and 27 * (3 + 1 + 1) == 135
