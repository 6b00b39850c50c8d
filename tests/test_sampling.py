"""Runs tables for ensembles (spec §13): distributions, paths, Latin hypercube, domain checks."""
import math

import numpy as np
import pytest

from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.sampling import apply_run, parse_distribution, resolve_path, sample

TROLLEY = "design/trolley.json"


@pytest.fixture(scope="module")
def design():
    return load_design(TROLLEY)


def test_distributions_map_uniform_draws_as_written():
    u = np.array([0.0, 0.25, 0.5])
    assert parse_distribution("uniform(0.8, 1.2)").ppf(u) == pytest.approx([0.8, 0.9, 1.0])
    # log-uniform on [1e-3, 1e-1]: the midpoint draw is the geometric mean 1e-2
    assert parse_distribution("loguniform(1e-3, 1e-1)").ppf(u) == pytest.approx([1e-3, 10 ** -2.5, 1e-2])
    # truncated normal: the median of a symmetric truncation is mu; Φ⁻¹(0.8413447) ≈ 1 without bounds
    assert parse_distribution(("normal", 1.0, 0.1, 0.5, 1.5)).ppf([0.5])[0] == pytest.approx(1.0)
    assert parse_distribution("normal(0, 2)").ppf([0.8413447460685429])[0] == pytest.approx(2.0, rel=1e-9)
    assert parse_distribution("list(1, 2, 3)").ppf([0.0, 0.34, 0.99]) == [1.0, 2.0, 3.0]
    assert parse_distribution([[900, 60], [1000, 70]]).ppf([0.2, 0.7]) == [(900.0, 60.0), (1000.0, 70.0)]


@pytest.mark.parametrize("spec", ["uniform(1)", "uniform(2, 1)", "loguniform(0, 1)", "normal(0, -1)",
                                  "normal(0, 1, 2)", "normal(0, 1, 2, 1)", "gamma(1, 2)", "uniform(a, b)",
                                  "uniform(1, inf)", "__import__('os')", "list()", "uniform 0.8 1.2", 3.0])
def test_bad_distributions_are_refused_naming_the_option(spec):
    with pytest.raises(OptionError) as exc:
        parse_distribution(spec, "--vary m")
    assert exc.value.field == "--vary m"


def test_paths_resolve_and_bad_ones_are_named(design):
    assert resolve_path(design.document, "controller.lambda") == design.document["controller"]["lambda"]
    assert resolve_path(design.document, "controller.K[1]") == design.document["controller"]["K"][1]
    for bad in ("controller.lamda", "controller.K[5]", "plant..m", "controller.lambda[0]", "x; y"):
        with pytest.raises(OptionError) as exc:
            resolve_path(design.document, bad)
        assert exc.value.field == bad


def test_apply_run_changes_only_the_paths(design):
    d, seed = apply_run(design, {"controller.K[0]": 900.0, "controller.lambda": 0.02, "seed": 7})
    assert seed == 7 and float(d.lam) == 0.02
    assert list(d.K_array) == [900.0, float(design.K_array[1])]
    assert d.document["adaptation"] == design.document["adaptation"]


def test_latin_hypercube_puts_one_draw_in_every_stratum(design):
    n = 20
    table = sample(design, {"controller.lambda": "uniform(0.005, 0.025)", "seed": "uniform(0, 1000)"}, n, seed=3)
    assert list(table.columns) == ["controller.lambda", "seed"] and len(table) == n
    strata = np.floor((table["controller.lambda"].to_numpy() - 0.005) / 0.02 * n).astype(int)
    assert sorted(strata) == list(range(n))  # what LHS promises and plain Monte Carlo does not
    assert all(isinstance(s, int) and 0 <= s < 1000 for s in table["seed"])
    again = sample(design, {"controller.lambda": "uniform(0.005, 0.025)", "seed": "uniform(0, 1000)"}, n, seed=3)
    assert again.equals(table)
    other = sample(design, {"controller.lambda": "uniform(0.005, 0.025)"}, n, method="random", seed=3)
    assert not np.allclose(other["controller.lambda"], table["controller.lambda"])


def test_a_distribution_outside_the_domain_is_refused(design):
    # a negative mass makes no plant; a negative λ no design
    with pytest.raises(DesignError) as exc:
        sample(design, {"plant.params.m": "uniform(-0.2, 1.2)"}, 10)
    assert exc.value.field == "plant.params.m" and "-0.2" in str(exc.value)
    with pytest.raises(DesignError) as exc:
        sample(design, {"controller.lambda": "normal(0.01, 0.01)"}, 50)
    assert exc.value.field == "controller.lambda"
    for n in (0, -3, 2.5, True):
        with pytest.raises(OptionError):
            sample(design, {"controller.lambda": "uniform(0.005, 0.02)"}, n)
    with pytest.raises(OptionError):
        sample(design, {"controller.lambda": "uniform(0.005, 0.02)"}, 5, method="sobol")
    assert math.isfinite(sample(design, {"plant.params.m": "uniform(0.8, 1.2)"}, 5)["plant.params.m"].max())


@pytest.mark.parametrize("path, spec", [
    ("controller.lambda", "normal(0.01, 0.001)"),   # every draw of 20 is positive, the support is not
    ("controller.gamma[0]", "normal(1, 0.01)"),
    ("adaptation.epsilon", "normal(1, 0.01)"),
    ("adaptation.M_f", "normal(1e4, 10)"),
    ("plant.params.m", "normal(1, 0.01)"),
])
def test_an_unbounded_normal_for_a_bounded_field_is_refused_whatever_was_drawn(design, path, spec):
    """Issue 18: refused by its support, not by luck; bounds that stay inside are accepted."""
    mu, sigma = (float(x) for x in spec[len("normal("):-1].split(","))
    with pytest.raises(DesignError) as exc:
        sample(design, {path: spec}, 20, method="random", seed=0)
    assert exc.value.field == path and "normal(mu, sigma, lo, hi)" in str(exc.value)
    bounded = f"normal({mu}, {sigma}, {mu - 3 * sigma}, {mu + 3 * sigma})"
    assert len(sample(design, {path: bounded}, 20, method="random", seed=0)) == 20


def test_an_unbounded_normal_for_an_unbounded_field_is_accepted(design):
    table = sample(design, {"simulation.x0[0]": "normal(2, 0.1)", "plant.params.k": "normal(10, 1)"}, 8)
    assert len(table) == 8

