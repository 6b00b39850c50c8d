"""Metrics of spec §9 against hand values."""
import numpy as np
import pytest

from fuzzyhinf import metrics
from fuzzyhinf.metrics import control_energy, mean_squared_error, settling_time


def test_mean_squared_error_hand():
    # y_d − y = −1, −0.5, 0, 0.5, 0; squares 1, 0.25, 0, 0.25, 0; sum 1.5 over N + 1 = 5 points -> 0.3
    # (over N = 4 points it would be 0.375; a mean of the errors, not their squares, 0.2 · (−1) = −0.2)
    assert mean_squared_error([1, 1, 1, 1, 1], [2, 1.5, 1, 0.5, 1]) == pytest.approx(0.3, rel=1e-15)
    # time-varying reference: errors 0, 3, −4 -> (0 + 9 + 16)/3
    assert mean_squared_error([0, 3, -2], [0, 0, 2]) == pytest.approx(25 / 3, rel=1e-15)
    with pytest.raises(ValueError):
        mean_squared_error([1, 2], [1, 2, 3])


def test_control_energy_rectangle_rule_over_n_plus_one_points():
    # dt = 0.25, w = 2, −1, 0.5, 0, 3: squares 4, 1, 0.25, 0, 9, sum 14.25 -> J = 3.5625
    # (trapezoid rule 1.9375; without the last point 1.3125; without the first 2.5625; Σ|w| · dt 1.625)
    assert control_energy([2.0, -1.0, 0.5, 0.0, 3.0], 0.25) == 3.5625
    assert control_energy([0.0, 0.0], 1e-4) == 0.0


def test_settling_time_synthetic():
    t = np.arange(11) * 0.1
    y = np.array([0, 0.5, 0.9, 1.05, 0.99, 1.01, 0.985, 1.0, 1.0, 1.019, 1.0])
    # last sample outside ±2 % is t = 0.3 (1.05); it stays inside from t = 0.4 on
    assert settling_time(t, y, 1.0) == pytest.approx(0.4)
    assert settling_time(t, y, 1.0, band=0.11) == pytest.approx(0.2)  # 0.9 is inside ±11 %


def test_never_settled_is_none():
    t = np.arange(5) * 1.0
    assert settling_time(t, [0, 0.5, 0.9, 1.0, 1.1], 1.0) is None
    assert settling_time(t, [0, 0, 0, 0, 0], np.ones(5)) is None


def test_settling_band_is_closed_and_relative_to_the_reference():
    t = [0.0, 0.5, 1.0, 1.5, 2.0]
    # y_d = 50: band ±2 % = ±1 (0.02·50 = 1.0 exactly in binary); |e| = 1 is inside (closed band)
    assert settling_time(t, [0, 52, 51, 49, 50.5], 50.0) == 1.0
    assert settling_time(t, [0, 52, 51.5, 49, 50.5], 50.0) == 1.5     # 51.5 is outside -> t = 1.5
    # negative reference: the band is 0.02·|y_d|, not a negative width (which nothing satisfies)
    assert settling_time(t, [0, -52, -51, -49, -50.5], -50.0) == 1.0
    # time-varying reference: band ±0.02·|y_d(t_i)| point by point; at t = 0.5 |e| = 0.5 > 0.02·10
    assert settling_time(t, [0, 9.5, 20.3, 19.7, 20], [10, 10, 20, 20, 20]) == 1.0


def test_settling_is_the_last_entry_not_the_first():
    t = np.arange(8) * 0.25
    # inside at t = 0.25, outside again at t = 0.75 and 1.0, inside from t = 1.25 on: Ts = 1.25
    y = [0.0, 1.0, 1.01, 0.9, 1.1, 0.99, 1.0, 1.0]
    assert settling_time(t, y, 1.0) == 1.25
    assert settling_time(t, [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.999], 1.0) == 0.25
    # entering the band only at the last grid point still counts as settled, at t_N = 1.75
    assert settling_time(t, [0.0] * 7 + [1.0], 1.0) == 1.75


def test_settled_from_the_start():
    assert settling_time([0, 1, 2], [1, 1, 1], [1, 1, 1]) == 0.0


def _settling_by_scan(t, y, yd, band=0.02):
    """Independent reference: walk back from the end while inside the band."""
    inside = [abs(a - b) <= band * abs(a) for a, b in zip(yd, y)]
    if not inside[-1]:
        return None
    k = len(inside) - 1
    while k > 0 and inside[k - 1]:
        k -= 1
    return float(t[k])


def test_many_runs_at_once_equal_each_run_and_a_scan():
    rng = np.random.default_rng(1)
    t = 1e-3 * np.arange(801)
    y = 1 + 0.05 * rng.standard_normal((40, 801)) * np.exp(-t * rng.uniform(0, 12, (40, 1)))
    y[3] = 1.0  # always inside
    y[4, -1] = 2.0  # not settled
    yd = np.ones(801)
    signals = {"y": y, "yd": np.broadcast_to(yd, y.shape), "ehat1": y - 0.5, "etilde1_true": 0.1 * y,
               "u": 2 * y, "v": -y}
    many = metrics.grid_metrics(t, signals, 1e-3)
    for r in range(40):
        expected = _settling_by_scan(t, y[r], yd)
        assert metrics.settling_time(t, y[r], yd) == expected
        assert (np.isnan(many["Ts"][r]) if expected is None else many["Ts"][r] == expected)
        # bit for bit the single-run reductions
        assert many["MSE"][r] == metrics.mean_squared_error(yd, y[r])
        assert many["MSEhat"][r] == metrics.mean_square(y[r] - 0.5)
        assert many["J2"][r] == metrics.control_energy(-y[r], 1e-3)
    assert many["Ts"][3] == 0.0 and np.isnan(many["Ts"][4])
