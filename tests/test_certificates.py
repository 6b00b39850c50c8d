"""Robustness certificates (spec §13.1), each number against an independent computation.

- p_upper: the closed form 1 − (1 − c)^(1/N) for k = 0, and for k > 0 the defining property of
  the Clopper–Pearson bound, P(X ≤ k | N, p_upper) = 1 − c, by the binomial sum in integers;
- runs_needed: the spec's 6 905 and minimality;
- Sobol indices: the Ishigami function's known indices through the same code path;
- the worst case: re-run as a single ``simulate`` (bit for bit) and never below the Monte Carlo worst;
- the violation count: recounted from the runs' metrics by hand.
"""
import math
from fractions import Fraction

import numpy as np
import pytest
from conftest import DESIGNS

import fuzzyhinf as fh
from fuzzyhinf.certificates import (
    Uncertain,
    clopper_pearson_upper,
    popsize,
    runs_needed,
    sobol_indices,
    uncertain_inputs,
)
from fuzzyhinf.design import load_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.sampling import Distribution, apply_run

VARY = {"plant.params.m": "uniform(0.8,1.2)", "plant.params.k": "uniform(8,12)", "plant.params.f": "uniform(160,240)"}


@pytest.fixture(scope="module")
def short():
    """The trolley over 0.05 s (500 RK4 steps)."""
    return load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})


# --- statistics ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("n, c", [(1, 0.9), (10, 0.99), (4603, 0.99), (6905, 0.999), (100000, 0.95)])
def test_p_upper_for_no_violation_is_the_closed_form(n, c):
    assert clopper_pearson_upper(0, n, c) == pytest.approx(1 - (1 - c) ** (1 / n), rel=1e-12)


def _binomial_cdf(k: int, n: int, p: Fraction) -> Fraction:
    return sum(math.comb(n, j) * p ** j * (1 - p) ** (n - j) for j in range(k + 1))


@pytest.mark.parametrize("k, n, c", [(1, 10, 0.95), (3, 50, 0.99), (7, 200, 0.999), (19, 20, 0.9)])
def test_p_upper_for_violations_is_the_clopper_pearson_bound(k, n, c):
    p = clopper_pearson_upper(k, n, c)
    # the bound is the p at which seeing at most k violations has probability 1 - c (exact rationals)
    assert float(_binomial_cdf(k, n, Fraction(p))) == pytest.approx(1 - c, rel=1e-9)
    assert clopper_pearson_upper(n, n, c) == 1.0
    assert clopper_pearson_upper(k - 1, n, c) < p < clopper_pearson_upper(k + 1, n, c)  # (k + 1 = n: the bound 1)


def test_runs_needed_for_a_target_bound():
    assert runs_needed(1e-3, 0.999) == 6905  # spec §13.1
    for p, c in ((1e-3, 0.99), (0.01, 0.95), (0.05, 0.9), (1e-4, 0.999)):
        n = runs_needed(p, c)
        assert clopper_pearson_upper(0, n, c) <= p < clopper_pearson_upper(0, n - 1, c)


# --- Sobol indices ------------------------------------------------------------------------------------------

def ishigami(table, a=7.0, b=0.1):
    x1, x2, x3 = (table[k].to_numpy() for k in ("x1", "x2", "x3"))
    return np.sin(x1) + a * np.sin(x2) ** 2 + b * x3 ** 4 * np.sin(x1)


def test_sobol_indices_of_the_ishigami_function():
    a, b, pi = 7.0, 0.1, math.pi
    V1 = 0.5 * (1 + b * pi ** 4 / 5) ** 2
    V2 = a ** 2 / 8
    V13 = b ** 2 * pi ** 8 * (1 / 18 - 1 / 50)
    V = V1 + V2 + V13
    S1 = np.array([V1, V2, 0.0]) / V
    ST = np.array([V1 + V13, V2, V13]) / V
    box = {k: f"uniform({-pi!r}, {pi!r})" for k in ("x1", "x2", "x3")}
    indices = sobol_indices(box, ishigami, samples=4096, seed=1)
    assert list(indices.index) == ["x1", "x2", "x3"]
    assert np.allclose(indices["S1"], S1, atol=0.03), indices
    assert np.allclose(indices["ST"], ST, atol=0.03), indices
    assert (indices["S1_conf"] > 0).all() and (indices["S1_conf"] < 0.05).all()
    assert (np.abs(indices["ST"] - ST) < 3 * indices["ST_conf"] + 0.01).all()
    again = sobol_indices(box, ishigami, samples=64, seed=0)
    assert again.equals(sobol_indices(box, ishigami, samples=64, seed=0))  # the bootstrap too is seeded
    for bad in (100, 4, True):
        with pytest.raises(OptionError, match="power of two"):
            sobol_indices(box, ishigami, samples=bad)


# --- the uncertainty box ------------------------------------------------------------------------------------

def test_the_box_is_bounded_and_scales_about_the_design_value(short):
    unc = dict((x.path, x) for x in uncertain_inputs(short, {**VARY, "controller.lambda": "loguniform(0.005,0.02)",
                                                             "simulation.x0[0]": "normal(2,0.1,1.8,2.2)"}))
    m, lam, x0 = unc["plant.params.m"], unc["controller.lambda"], unc["simulation.x0[0]"]
    assert m.nominal == 1 and m.scaled(2).kind == "uniform" and m.scaled(2).args == pytest.approx((0.6, 1.4))
    assert m.scaled(1) == Distribution("uniform", (0.8, 1.2))
    assert lam.scaled(2).args == pytest.approx((0.01 * 0.25, 0.01 * 4))  # log scale about 0.01
    assert x0.scaled(0.5).args == pytest.approx((2, 0.05, 1.9, 2.1))
    assert m.unit(1.0) == pytest.approx(0.5) and lam.unit(0.01) == pytest.approx(0.5)
    assert x0.unit(2.0) == pytest.approx(0.5)
    for vary, needle in (({"seed": "uniform(0, 9)"}, "design paths only"),
                         ({"simulation.x0": "uniform(0, 1)"}, "one component"),
                         ({"plant.params.m": "list(0.9, 1.1)"}, "bounded interval"),
                         ({"plant.params.m": "normal(1, 0.1)"}, "bounded interval")):
        with pytest.raises(OptionError, match=needle):
            uncertain_inputs(short, vary)
    with pytest.raises(OptionError, match="holds the design's value"):
        uncertain_inputs(short, {"plant.params.m": "uniform(1.1, 1.3)"}, degradation=True)
    assert all(isinstance(x, Uncertain) for x in unc.values())
    assert m.box == (0.8, 1.2) and lam.box == (0.005, 0.02) and x0.box == (1.8, 2.2)  # normal: its bounds
    assert (m.nominal, lam.nominal, x0.nominal) == (1.0, 0.01, 2.0)  # the design's own values
    # 4 + floor(3 ln d) rounded up to a multiple of 4: d = 1: 4; d = 3: 4 + 3 = 7 -> 8; d = 20: 4 + 8 = 12
    assert popsize(1) == 4 and popsize(3) == 8 and popsize(20) == 12 and popsize(60) == 16


# --- a whole study ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def study(short):
    return fh.robustness(short, VARY, 24, "MSE<=0.79", worst_case_trials=16, chunk_size=10, seed=3)


def test_violations_and_bound_are_counted_from_the_runs(study):
    runs = study.runs["A"]
    assert list(runs["run"]) == list(range(24)) and list(runs["seed"]) == [3 + i for i in range(24)]
    assert runs["plant.params.m"].between(0.8, 1.2).all() and runs["plant.params.f"].between(160, 240).all()
    k = int(sum(not (mse <= 0.79) for mse in runs["MSE"]))  # by hand
    res = study.results["A"]
    assert 0 < k < 24 and res["violations"] == k and res["p_hat"] == k / 24
    assert res["p_upper"] == clopper_pearson_upper(k, 24, 0.99) and res["confidence"] == 0.99
    assert res["runs_needed"] == {"p_upper": 0.001, "runs": runs_needed(0.001, 0.99)}
    assert study.violated
    worst = res["worst_monte_carlo"]
    assert worst["value"] == runs["MSE"].max() / 0.79 and worst["metric"] == "MSE"


def test_the_worst_case_is_never_below_monte_carlo_and_a_single_simulate_reproduces_it(study, short):
    res = study.results["A"]
    mc, found = res["worst_monte_carlo"], res["worst_search"]
    assert found["evaluations"] == 16 and len(study.search["A"]) == 16
    assert found["value"] >= mc["value"] and found["ratio"] == found["value"] / mc["value"]
    for entry in (mc, found):
        inputs = dict(entry["inputs"])
        seed = inputs.pop("seed")
        design, _ = apply_run(short, inputs)
        single = fh.simulate(design, "A", seed=seed)
        assert single.MSE / 0.79 == entry["value"]  # bit for bit
    # every search point lies in the box and was run with the Monte Carlo worst's noise seed
    search = study.search["A"]
    assert search["plant.params.k"].between(8, 12).all() and (search["seed"] == mc["inputs"]["seed"]).all()


def test_a_chosen_metric_and_the_same_seed_give_the_same_study(short, study):
    again = fh.robustness(short, VARY, 24, "MSE<=0.79", worst_case_trials=16, chunk_size=7, seed=3)
    assert again.results == study.results  # chunking does not matter
    j1 = fh.robustness(short, VARY, 8, "MSE<=0.79", worst_case_trials=8, worst_case_metric="J1", chunk_size=8)
    w = j1.results["A"]["worst_search"]
    assert w["metric"] == "J1" and w["value"] >= j1.runs["A"]["J1"].max()


def test_degradation_brackets_s_star_within_the_resolution(short):
    r = fh.robustness(short, VARY, 16, "MSE<=0.805", worst_case_trials=8, degradation=True, resolution=0.1,
                      max_scale=2.0, chunk_size=16)
    deg = r.results["A"]["degradation"]
    s_star, steps = r.results["A"]["s_star"], deg["steps"]
    assert deg["resolution"] == 0.1 and s_star == deg["s_star"]
    passing = [st["s"] for st in steps if st["violated"] is False]
    failing = [st["s"] for st in steps if st["violated"] or st["domain"]]
    assert s_star == max(passing)
    # this box violates at s = 1 (its worst case is above the bound): the bisection runs between the
    # design's own values (s = 0, which pass) and s = 1, and ends by the resolution, not by a limit
    assert deg["limited_by"] is None and 0 in passing and 1 in failing and max(passing) < min(failing)
    at_1 = next(st for st in steps if st["s"] == 1)
    assert at_1["value"] == max(r.results["A"]["worst_monte_carlo"]["value"], r.results["A"]["worst_search"]["value"])
    assert 0 < min(failing) - s_star <= 0.1
    for st in steps:  # each step's verdict is its value against the bound
        if st["value"] is not None:
            assert st["violated"] == (st["value"] > 1)
