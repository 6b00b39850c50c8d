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


# ξ at two points of GRID, worked out by hand (per input the two weights are 1/(1 + e^Δ), Δ the
# difference of the exponents; a rule's ξ is the product over its inputs), digits from mpmath:
# z = (0, 0.5): a: exponents 0, −1 -> 1/(1+e^−1), 1/(1+e);  b: −9, −1 -> 1/(1+e^8), 1/(1+e^−8)
XI_0_05 = [2.4516058972221018e-4,   # rule (a=0, b=−1): 1/(1+e^−1) · 1/(1+e^8)
           0.73081341804028267,     # rule (a=0, b=+1): 1/(1+e^−1) · 1/(1+e^−8)
           9.0189540744267926e-5,   # rule (a=1, b=−1): 1/(1+e)    · 1/(1+e^8)
           0.26885123182925085]     # rule (a=1, b=+1): 1/(1+e)    · 1/(1+e^−8)
# z = (0.3, −0.2): a: −0.09, −0.49 -> 1/(1+e^−0.4), 1/(1+e^0.4);  b: −2.56, −5.76 -> 1/(1+e^−3.2), 1/(1+e^3.2)
XI_03_m02 = [0.57523962517464424, 0.02344803493780777, 0.38559465202859141, 0.015717687858956582]


def test_two_by_two_grid_against_literal_values():
    # rule order (0,−1), (0,1), (1,−1), (1,1): the first input varies slowest; the transposed order
    # would swap the middle entries (0.7308 and 9.0e-5), a sum-instead-of-product or a missing
    # normalisation would change every entry
    np.testing.assert_allclose(fuzzy.evaluate_basis(GRID, np.array([0.0, 0.5])), XI_0_05, rtol=1e-14, atol=0)
    np.testing.assert_allclose(fuzzy.evaluate_basis(GRID, np.array([0.3, -0.2])), XI_03_m02, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(fuzzy.rule_centres(GRID), [[0, -1], [0, 1], [1, -1], [1, 1]])


def test_far_outside_the_universes_limits():
    # z = (−1e6, 1e6): a's nearest centre is 0, b's is +1 -> all weight on rule (0, 1); in the naive
    # formula every μ underflows to 0 (0/0)
    np.testing.assert_allclose(fuzzy.evaluate_basis(GRID, np.array([-1e6, 1e6])), [0, 1, 0, 0],
                               rtol=0, atol=1e-300)
    # z = (100, 0.5): a's weights 1/(1+e^199) = 3.7618207810960609e-87 and ≈ 1; b as at z = (0, 0.5)
    xb = [1 / (1 + math.exp(8)), 1 / (1 + math.exp(-8))]
    np.testing.assert_allclose(fuzzy.evaluate_basis(GRID, np.array([100.0, 0.5])),
                               [3.7618207810960609e-87 * xb[0], 3.7618207810960609e-87 * xb[1], xb[0], xb[1]],
                               rtol=1e-12, atol=0)


def test_trolley_rule_order_literal_rows():
    c = fuzzy.rule_centres(load_design("design/trolley.json").fuzzy_inputs)
    # x̂1 ∈ {0, 1, 2} slowest, then x̂2 ∈ {−2, 0, 2}, then u ∈ {−2, 0, 2} fastest
    for row, centre in {0: (0, -2, -2), 1: (0, -2, 0), 2: (0, -2, 2), 3: (0, 0, -2), 8: (0, 2, 2),
                        9: (1, -2, -2), 13: (1, 0, 0), 25: (2, 2, 0), 26: (2, 2, 2)}.items():
        assert tuple(c[row]) == centre, row


def test_first_order_regressor():
    phi = fuzzy.first_order_regressor_function(GRID, 1)  # two x̂ antecedents (n = 2), m = 1
    out = np.array(phi(np.array([0.3, -0.2]), np.array([0.7]))).reshape(-1)
    # rule l's block is ξ_l(x̂) · (1, x̂1, x̂2, u) = ξ_l · (1, 0.3, −0.2, 0.7), ξ from XI_03_m02
    expected = [x * a for x in XI_03_m02 for a in (1.0, 0.3, -0.2, 0.7)]
    assert out.size == 16
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(fuzzy.first_order_constant_indices(4, 2, 1), [0, 4, 8, 12])


@pytest.mark.parametrize("name, n, size", [("trolley", 2, 36), ("third_order", 3, 135)])
def test_first_order_regressor_size_of_the_paper_examples(name, n, size):
    # spec §11: 3^n (n + m + 1) = 9·4 = 36 (trolley), 27·5 = 135 (third-order), as the paper counts
    d = load_design(f"design/{name}.json")
    phi = fuzzy.first_order_regressor_function(d.fuzzy_inputs[:n], 1)
    out = np.array(phi(np.full(n, 0.1), np.array([0.2]))).reshape(-1)
    assert out.size == size
    np.testing.assert_allclose(out.sum(), 1 + 0.1 * n + 0.2, rtol=1e-14)  # Σ_l ξ_l = 1
    assert fuzzy.first_order_constant_indices(size // (n + 2), n, 1)[-1] == size - (n + 2)
