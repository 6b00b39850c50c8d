"""simulate's run-time keywords (T, dt, divergence_bound, alpha, lam, gamma, seed): the run of the design with
the value written in its file, to the last bit, without a new design or any of the design's kept work redone.

Every keyword is compared with the same design whose file holds the value (``with_changes``: a design loaded
and validated from its document), on several cases and on both backends; the cost is counted as work (a spy on
``Design.with_changes``, the JSON Schema check, the scenario's build, the structure key, the Lyapunov solve of
the parameter column), not timed.
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import fuzzyhinf.builds as builds
import fuzzyhinf.controller as controller
import fuzzyhinf.design as design_module
import fuzzyhinf.loop_structure as loop_structure
import fuzzyhinf.parameter_column as parameter_column
import fuzzyhinf.scenarios as scenarios
from fuzzyhinf.design import Design, load_design
from fuzzyhinf.engine import find_compiler
from fuzzyhinf.errors import OptionError
from fuzzyhinf.simulation import simulate

BACKENDS = [False] + ([True] if find_compiler() is not None else [])

#: keyword -> (a value, the same value as the design file's change)
KEYWORDS = {
    "T": (0.013, {"simulation": {"T": 0.013}}),
    "dt": (2e-4, {"simulation": {"dt": 2e-4}}),
    "divergence_bound": (400, {"simulation": {"divergence_bound": 400}}),
    "alpha": (13.5, {"controller": {"alpha": 13.5}}),
    "lam": ("1/70", {"controller": {"lambda": "1/70"}}),
    "gamma": ((30, 0.7), {"controller": {"gamma": [30, 0.7]}}),
}


@pytest.fixture(scope="module")
def trolley() -> Design:
    return load_design("design/trolley.json").with_changes({"simulation": {"T": 0.02}})


def assert_same_run(a, b) -> None:
    """Every array, signal, metric and the summary of two Results, bit for bit."""
    for name in a.ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)
    assert a.summary() == b.summary()
    assert (a.dt, a.sample_time, a.case, a.backend) == (b.dt, b.sample_time, b.case, b.backend)


@pytest.mark.parametrize("compile", BACKENDS)
@pytest.mark.parametrize("case", ["A", "D+E", "G", "C"])
@pytest.mark.parametrize("keyword", list(KEYWORDS))
def test_a_keyword_is_the_run_with_the_value_in_the_file(trolley, keyword, case, compile):
    value, change = KEYWORDS[keyword]
    given = simulate(trolley, case, seed=5, compile=compile, **{keyword: value})
    written = simulate(trolley.with_changes(change), case, seed=5, compile=compile)
    assert_same_run(given, written)


@pytest.mark.parametrize("compile", BACKENDS)
def test_all_keywords_at_once_and_exact_text(trolley, compile):
    """Every keyword together; a ratio string is read exactly as the file reads it, and case G lowers the
    keyword's α, λ and γ by its factor exactly, as it lowers the file's."""
    keywords = dict(T=0.015, dt=1.5e-4, divergence_bound=1e4, alpha="27/2", lam="1/70", gamma=("61/2", 0.7))
    change = {"simulation": {"T": 0.015, "dt": 1.5e-4, "divergence_bound": 1e4},
              "controller": {"alpha": "27/2", "lambda": "1/70", "gamma": ["61/2", 0.7]}}
    for case in ("A", "G"):
        assert_same_run(simulate(trolley, case, seed=2, compile=compile, **keywords),
                        simulate(trolley.with_changes(change), case, seed=2, compile=compile))


@pytest.mark.parametrize("compile", BACKENDS)
def test_values_that_are_structure_go_into_a_design_and_still_match(trolley, compile):
    """dt of a sampled-data controller and of case J's delay, T of case C's default pulse (a plant without
    the paper's values): written into a design (the slow path), the same numbers as the file's."""
    sampled = trolley.with_changes({"simulation": {"sampling": {"period": 1e-3}}})
    delayed = trolley.with_changes({"cases": {"delay": {"tau": 1e-3}}})
    doc = load_design("design/rate_actuator.json").with_changes({"simulation": {"T": 0.05}}).to_document()
    del doc["cases"]["pulse_disturbance"]  # the default pulse on [0.3 T, 0.6 T]
    generic = design_module.parse_design(doc)
    for d, case, keyword in ((sampled, "A", {"dt": 2e-4}), (sampled, "A", {"T": 0.015}),
                             (delayed, "J", {"dt": 2e-4}), (generic, "C", {"T": 0.04})):
        key, value = next(iter(keyword.items()))
        assert_same_run(simulate(d, case, compile=compile, **keyword),
                        simulate(d.with_changes({"simulation": {key: value}}), case, compile=compile))


class Spy:
    """Counts the calls of functions (module attributes), calling through."""

    def __init__(self, monkeypatch, *targets):
        self.calls = {}
        for owner, name in targets:
            original = getattr(owner, name)
            self.calls[name] = 0

            def counted(*args, _original=original, _name=name, **kwargs):
                self.calls[_name] += 1
                return _original(*args, **kwargs)
            monkeypatch.setattr(owner, name, counted)


def _work(monkeypatch) -> Spy:
    """A spy on the work a keyword must not redo: a new design (``with_changes``, the JSON Schema check,
    the document's parse), the scenario's build, the structure key, the Lyapunov solve of P0 K0 (the
    parameter column) and the closed loop's build."""
    return Spy(monkeypatch, (Design, "with_changes"), (design_module, "validated_document"),
               (design_module, "parse_design"), (builds, "build_scenario"),
               (loop_structure, "structure_view"), (parameter_column, "compensation_matrix"),
               (builds, "ClosedLoop"))


@pytest.mark.parametrize("case", ["A", "D", "G"])
def test_a_new_value_each_call_makes_no_design_and_redoes_nothing(trolley, case, monkeypatch):
    fresh = trolley.with_changes({})  # a design of its own: nothing kept yet
    simulate(fresh, case)  # what the design keeps is made once
    spy = _work(monkeypatch)
    count = itertools.count(1)
    for _ in range(3):  # a tuner, the studio, a Monte Carlo study: a new value every call
        k = next(count)
        simulate(fresh, case, T=0.02 - k * 1e-4)
        simulate(fresh, case, dt=1e-4 * (1 + k * 1e-3))
        simulate(fresh, case, divergence_bound=1e5 + k)
        simulate(fresh, case, alpha=20 + k * 1e-3)
        simulate(fresh, case, lam=0.01 + k * 1e-6)
        simulate(fresh, case, gamma=(50 + k, 1 + k * 1e-3))
        simulate(fresh, case, seed=k)
        simulate(fresh, case, seed=k, T=0.02 - k * 1e-4, dt=1e-4 * (1 + k * 1e-3), alpha=20 + k, lam=0.02,
                 gamma=(40, 2), divergence_bound=1e5)
    assert spy.calls == dict.fromkeys(spy.calls, 0)


def test_a_structural_option_makes_its_design_once(trolley, monkeypatch):
    """observer_form, compensation and sample_time change the structure: a design each, kept for recent values
    (a repeated option validates nothing again); T beside them stays a run value."""
    fresh = trolley.with_changes({})
    simulate(fresh, "A", observer_form="model")
    spy = _work(monkeypatch)
    for k in range(3):
        simulate(fresh, "A", observer_form="model", T=0.02 - k * 1e-4, lam=0.01 + k * 1e-6)
    assert spy.calls["with_changes"] == 0 and spy.calls["validated_document"] == 0


def test_a_controller_not_carrying_a_value_one_to_one_gets_a_design(trolley, monkeypatch):
    """Where a controller kind's q entry is not the design's number (here a kind whose q holds 2 λ), the
    keyword is written into a design: the run of the file's value still."""
    kind = controller.CONTROLLER_KINDS["ohinf"]

    def doubled(design):
        q = parameter_column.controller_parameter_values(design)
        q[3 * design.n] *= 2  # "lambda", after K, K0, P0 K0
        return q
    monkeypatch.setitem(controller.CONTROLLER_KINDS, "ohinf", dataclasses.replace(kind, parameter_values=doubled))
    builds.clear_build_cache()  # the closed loops built hold the kind they were built with
    try:
        fresh = trolley.with_changes({})
        file_value = simulate(trolley.with_changes({"controller": {"lambda": 0.02}}), "A", compile=False)
        spy = Spy(monkeypatch, (Design, "with_changes"))
        given = simulate(fresh, "A", lam=0.02, compile=False)
        assert spy.calls["with_changes"] == 1
        assert_same_run(given, file_value)
        assert given.MSE != simulate(fresh, "A", compile=False).MSE
    finally:
        builds.clear_build_cache()


def test_the_reference_grid_is_kept_per_horizon_step_and_reference(trolley, monkeypatch):
    """Case D's noise power reads y_d on the grid: kept with the design per (N, dt, reference entries of q),
    so a new α each call does not compute it again, and a new dt does."""
    fresh = trolley.with_changes({})
    simulate(fresh, "D", seed=1)
    integrator = builds.prepare_run(fresh, "D").integrator
    spy = Spy(monkeypatch, (integrator, "reference_grid"))
    simulate(fresh, "D", seed=1, alpha=17)
    simulate(fresh, "D", seed=2, lam=0.03)
    assert spy.calls["reference_grid"] == 0
    simulate(fresh, "D", seed=1, dt=2e-4)
    assert spy.calls["reference_grid"] == 1


BAD = [
    ("T", -1.0), ("T", 0), ("T", "1s"), ("T", True), ("T", float("nan")), ("T", float("inf")), ("T", 1e-5),
    ("dt", 0), ("dt", -1e-4), ("dt", 0.5), ("dt", [1e-4]), ("divergence_bound", -1), ("divergence_bound", "big"),
    ("alpha", 0), ("alpha", -2), ("alpha", "fast"), ("alpha", float("inf")), ("lam", 0), ("lam", -1), ("lam", "1/0"),
    ("gamma", 1), ("gamma", (1,)), ("gamma", (1, 0)), ("gamma", (1, "x")), ("gamma", "ab"), ("gamma", (1, 2, 3)),
]


@pytest.mark.parametrize("option,value", BAD)
def test_bad_values_are_refused_naming_the_option(trolley, option, value):
    with pytest.raises(OptionError) as exc:
        simulate(trolley, "A", **{option: value})
    assert exc.value.option == option


def test_values_the_design_cannot_hold_are_refused_naming_the_option(trolley):
    sampled = trolley.with_changes({"simulation": {"sampling": {"period": 1e-3}}})
    delayed = trolley.with_changes({"cases": {"delay": {"tau": 1e-3}}})
    for d, keyword, words in ((sampled, {"dt": 3e-4}, "simulation.sampling.period"),
                              (sampled, {"T": 5e-4}, "sample period"),
                              (delayed, {"dt": 3e-4}, "cases.delay.tau"),
                              (trolley, {"dt": 0.03}, "horizon"),
                              (trolley, {"T": 2e-4, "dt": 3e-4}, "at least one step")):
        with pytest.raises(OptionError, match=words) as exc:
            simulate(d, "A", **keyword)
        assert exc.value.option == ("T" if "T" in keyword else "dt")
    with pytest.raises(OptionError) as exc:
        simulate(trolley, "A", alpha=12, parameters={"alpha": 11})  # the same entry set twice
    assert exc.value.option == "parameters"


def test_the_memory_limit_names_the_run_s_horizon(trolley, monkeypatch):
    monkeypatch.setenv("FUZZYHINF_MAX_RUN_MEMORY", str(10**6))
    with pytest.raises(design_module.DesignError) as exc:
        simulate(trolley, "A", T=5)
    assert exc.value.field == "simulation.T" and exc.value.value == 5


def test_the_default_pulse_is_the_one_horizon_dependent_scenario(trolley):
    doc = load_design("design/rate_actuator.json").to_document()
    del doc["cases"]["pulse_disturbance"]
    generic = design_module.parse_design(doc)
    pulse = scenarios.build_scenario(generic, "C")
    assert scenarios.horizon_dependent(generic, pulse)
    assert not scenarios.horizon_dependent(trolley, scenarios.build_scenario(trolley, "C"))  # the paper's values
    assert not scenarios.horizon_dependent(generic, scenarios.build_scenario(generic, "B"))
