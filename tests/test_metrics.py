"""Metrics of spec §9 against hand values."""
import numpy as np
import pytest

from fuzzyhinf.metrics import control_energy, mean_squared_error, settling_time


def test_mean_squared_error_hand():
    assert mean_squared_error([1, 1, 1, 1], [0, 1, 2, 3]) == (1 + 0 + 1 + 4) / 4


def test_control_energy_rectangle_rule_over_n_plus_one_points():
    assert control_energy([1.0, 2.0, 3.0], 0.5) == 0.5 * (1 + 4 + 9)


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


def test_settled_from_the_start():
    assert settling_time([0, 1, 2], [1, 1, 1], [1, 1, 1]) == 0.0
