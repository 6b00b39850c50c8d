"""Ablation of the proposed law (issue 9 item 2): each variant removes exactly its term (short horizons)."""
import numpy as np
import pytest
from conftest import DESIGNS, refused

import fuzzyhinf as fh
from fuzzyhinf.ablation import VARIANT_LABELS, VARIANTS, simulate_variant
from fuzzyhinf.comparison import compare, competitor_of, format_table

T = 0.05


@pytest.fixture(scope="module")
def trolley():
    return fh.load_design(DESIGNS / "trolley.json")


@pytest.fixture(scope="module")
def full(trolley):
    return fh.simulate(trolley, case="A", T=T)


def test_without_uh_is_lambda_to_infinity(trolley, full):
    r = simulate_variant(trolley, "no_uh", case="A", T=T)
    assert np.all(r.signals["uh"] == 0.0) and np.any(full.signals["uh"] != 0.0)
    assert np.any(r.signals["us"] != 0.0)
    assert abs(r.MSE - full.MSE) > 1e-6  # u_h matters on this horizon
    # the limit, approached through the design: lambda = 1e12 differs from u_h = 0 only by e1~/1e12
    big = fh.simulate(trolley.with_changes({"controller": {"lambda": 1e12}}), case="A", T=T)
    np.testing.assert_allclose(r.y, big.y, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.v, big.v, rtol=1e-8, atol=1e-8)


def test_without_us_switches_the_compensation_off(trolley, full):
    r = simulate_variant(trolley, "no_us", case="A", T=T)
    assert np.all(r.signals["us"] == 0.0) and np.any(full.signals["us"] != 0.0)
    assert np.any(r.signals["uh"] != 0.0)


def test_without_adaptation_freezes_theta_at_its_initial_value(trolley, full):
    r = simulate_variant(trolley, "no_adaptation", case="A", T=T)
    assert np.all(r.theta_f == trolley.initial_theta_f()[None, :])
    assert np.all(r.theta_g == trolley.initial_theta_g()[None, :])
    assert np.ptp(full.theta_f, axis=0).max() > 0  # the full law does adapt
    # the limit through the design: gamma = 1e-12 adapts by ~1e-12 of the full rates
    tiny = fh.simulate(trolley.with_changes({"controller": {"gamma": [1e-12, 1e-12]}}), case="A", T=T)
    np.testing.assert_allclose(r.y, tiny.y, rtol=0, atol=1e-9)


def test_case_g_scaling_keeps_the_term_removed(trolley):
    r = simulate_variant(trolley, "no_uh", case="G", T=0.01)
    assert np.all(r.signals["uh"] == 0.0)


def test_variant_errors(trolley):
    with pytest.raises(ValueError, match="no_uh, no_us, no_adaptation"):
        simulate_variant(trolley, "no_theta", T=T)
    with pytest.raises(ValueError, match="proposed controller"):
        simulate_variant(competitor_of(trolley), "no_uh", T=T)


def test_compare_with_ablation_rows(trolley):
    plain = compare(trolley, cases=["A"], T=0.02)
    assert "ablation" not in plain.rows()[0]  # the plain comparison's JSON is unchanged
    cmp = compare(trolley, cases=["A"], T=0.02, ablation=True)
    row = cmp.rows()[0]
    assert list(row["ablation"]) == list(VARIANTS)
    assert row["proposed"] == plain.rows()[0]["proposed"]
    mse = simulate_variant(trolley, "no_us", case="A", T=0.02).MSE
    assert row["ablation"]["no_us"]["MSE"] == mse
    text = format_table(cmp)
    assert all(label in text for label in VARIANT_LABELS.values())


def test_cli_ablation_refuses_a_competitor_design(trolley, tmp_path, capsys):
    path = tmp_path / "rival.json"
    fh.save_design(competitor_of(trolley), path)
    refused(capsys, ["compare", str(path), "--ablation", "--T", "0.01", "--no-progress"], "--ablation", "ohinf")
