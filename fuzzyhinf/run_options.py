"""The run-time values one call of :func:`fuzzyhinf.simulate` may override: :class:`RunOptions`.

``simulate(design, case, T=..., dt=..., divergence_bound=..., alpha=...,
lam=..., gamma=...)`` runs the design as the same file with these values
written in it would run, to the last bit, without making a new design (no
document copy, no JSON Schema, no exact reading of every field, and every
value the design keeps — its scenario, its parameter column and the Lyapunov
solve inside it, its structure key — is reused):

* ``T``, ``dt`` and ``divergence_bound`` are numbers of the run: its steps
  ``N = round(T/dt)``, the step the integrator is given, the bound it checks;
* ``alpha``, ``lam`` and ``gamma`` are entries of the parameter column ``q``
  (docs/equations.md §13; :func:`fuzzyhinf.parameter_column.parameter_entries` of
  ``controller.alpha``, ``controller.lambda``, ``controller.gamma``) put over
  the design's ``q``: α enters the filters L(s), λ and γ the laws, and
  nothing else of the run depends on them (K0 and P0 K0 depend on K and Q0
  only).  Case G lowers them by its factor, exactly, as it lowers the file's.

Each value is read as its design field is (:mod:`fuzzyhinf.design_fields`),
then checked against the design (a horizon of at least one step, the sample
period and ``cases.delay.tau`` integer multiples of the step): an
:class:`~fuzzyhinf.errors.OptionError` naming the option.  Where a value is
not a number of the run for this design and case — the step of a
sampled-data controller or of case J's delay (their steps are structure), the
horizon of case C's default pulse on ``[0.3 T, 0.6 T]`` (a plant without the
paper's values), an α, λ or γ a controller kind does not carry one to one
into ``q`` — it is written into a design instead (:func:`design_variant`,
kept with the design for its most recent values), as every option was before.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .design import Design, DesignError
from .design_fields import (
    check_horizon,
    exact_value,
    period_within_horizon,
    positive_float,
    positive_value,
    to_json_number,
    whole_steps,
)
from .errors import OptionError, short_repr
from .memo import LRU

__all__ = ["RunOptions", "run_options", "design_variant", "CONTROLLER_OPTIONS", "RUN_NUMBERS", "VARIANTS_KEPT"]

#: The options that are numbers of the run: option -> the design field it stands for.
RUN_NUMBERS = {"T": "simulation.T", "dt": "simulation.dt", "divergence_bound": "simulation.divergence_bound"}
#: The options that are controller entries of ``q``: option -> (the design field, the :class:`Design` attribute).
CONTROLLER_OPTIONS = {"alpha": ("controller.alpha", "alpha"), "lam": ("controller.lambda", "lam"),
                      "gamma": ("controller.gamma", "gamma")}
#: How many designs made from one design by options :func:`design_variant` keeps with it.
VARIANTS_KEPT = 8


@dataclass(frozen=True)
class RunOptions:
    """Validated overrides of a run's run-time values (:func:`run_options`); None where not given.

    Attributes
    ----------
    T, dt : float or None
        Horizon and RK4 step, s.
    divergence_bound : float or None
        Bound on ``|state|``.
    alpha, lam : float or None
        α of L(s) = (s + α)^(n−1) and λ of u_h = −ẽ1/λ, as float64 (their
        exact values: :meth:`exact`).
    gamma : tuple of two float, or None
        (γ1, γ2).
    given : dict
        Each option as it was given (for messages and :meth:`exact`).
    """

    T: float | None = None
    dt: float | None = None
    divergence_bound: float | None = None
    alpha: Any = None
    lam: Any = None
    gamma: tuple | None = None
    given: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def sets_controller(self) -> bool:
        """Whether α, λ or γ is given."""
        return any(getattr(self, k) is not None for k in CONTROLLER_OPTIONS)

    def check(self, design: Design, sampled: bool = True) -> None:
        """Refuse ``T`` and ``dt`` that the design's file could not hold (OptionError naming the option).

        The horizon at least one step and at most ``MAX_STEPS`` steps; with
        ``sampled`` the design's sample period no longer than ``T`` and an
        integer multiple of ``dt``; ``cases.delay.tau`` an integer multiple of ``dt``
        (the rules of :func:`fuzzyhinf.design_fields.simulation_fields`).
        """
        if self.T is None and self.dt is None:
            return
        T = design.T if self.T is None else self.T
        dt = design.dt if self.dt is None else self.dt
        if self.T is None and T < dt:
            raise OptionError("dt", self.given["dt"], f"a step no longer than the design's horizon T = {T:g} s")
        name = "T" if self.T is not None else "dt"
        try:
            check_horizon(T, dt, "simulation.T", T)
        except DesignError as err:
            raise OptionError(name, self.given[name], err.expected) from None
        period = (design.document["simulation"].get("sampling") or {}).get("period") if sampled else None
        if period is not None and self.T is not None:
            try:
                period_within_horizon(period, T, "simulation.sampling.period")
            except DesignError:
                raise OptionError("T", self.given["T"], "a horizon no shorter than the sample period "
                                  f"simulation.sampling.period = {short_repr(period)} s") from None
        if self.dt is not None:
            tau = (design.cases or {}).get("delay", {}).get("tau")
            try:
                if period is not None:
                    whole_steps(period, dt, "simulation.sampling.period", "a sample period")
                if tau is not None:
                    whole_steps(tau, dt, "cases.delay.tau", "an input delay")
            except DesignError as err:
                raise OptionError("dt", self.given["dt"], f"a step of which {err.field} = {short_repr(err.value)} s "
                                  f"is an integer multiple ({err.expected})") from None

    def written(self, design: Design, scenario) -> tuple:
        """``(changes, rest)``: the values that must be written into a design for this case (a
        :meth:`Design.with_changes` mapping, empty when none) and the options left as run values.

        ``dt`` of a sampled-data controller or of case J (steps of structure); ``T`` of a scenario
        whose values depend on the horizon (:func:`fuzzyhinf.scenarios.horizon_dependent`).
        """
        from .scenarios import horizon_dependent

        sim = {}
        if self.dt is not None and (design.sample_steps or scenario.delay is not None):
            sim["dt"] = self.dt
        if self.T is not None and horizon_dependent(design, scenario):
            sim["T"] = self.T
        if not sim:
            return {}, self
        return {"simulation": sim}, replace(self, **{k: None for k in sim})

    def run_numbers(self, run_design: Design) -> tuple:
        """``(N, dt, bound)`` of a run of ``run_design`` with these options: ``N = round(T/dt)``."""
        T = run_design.T if self.T is None else self.T
        dt = run_design.dt if self.dt is None else self.dt
        bound = run_design.divergence_bound if self.divergence_bound is None else self.divergence_bound
        return int(round(T / dt)), dt, bound

    def parameter_column(self, q: np.ndarray, names: tuple, run_design: Design, scenario) -> np.ndarray | None:
        """``q`` with the entries α, λ and γ fix (a copy); None when the controller does not carry one
        of them one to one (its entry is not the design's number: the value must go into a design).

        Under case G the values are lowered by the case's factor exactly, as
        :func:`fuzzyhinf.design.sensitivity_variant` lowers the file's.
        """
        from .parameter_column import parameter_entries

        if not self.sets_controller:
            return q
        s = scenario.sensitivity
        factor = exact_value(s.factor, "cases.sensitivity.factor") if s is not None else None
        q = q.copy()
        for option, (path, attribute) in CONTROLLER_OPTIONS.items():
            value = getattr(self, option)
            if value is None:
                continue
            entries = parameter_entries(path, names)
            if not entries or any(e not in names for e in entries):
                raise OptionError(option, self.given[option], f"an option of a controller whose parameter column "
                                  f"holds {path} (controller.kind {run_design.kind!r} has no such entry)")
            values = (value if isinstance(value, tuple) else (value,)) if s is None else \
                tuple(float(v * factor) for v in self.exact(option))
            own = getattr(run_design, attribute)
            for entry, new, old in zip(entries, values, own if isinstance(own, tuple) else (own,)):
                i = names.index(entry)
                if q[i] != float(old):
                    return None
                q[i] = new
        return q

    def exact(self, option: str) -> tuple:
        """The exact values (Fractions) of ``alpha``, ``lam`` or ``gamma``, as the file's reader reads
        them (a decimal string, a ``DecimalText`` by its text, a float by its shortest repr), as a tuple."""
        value = self.given[option]
        try:  # read once already by run_options: no error here
            return tuple(exact_value(v, "controller.alpha") for v in (tuple(value) if option == "gamma" else (value,)))
        except DesignError as err:
            raise OptionError(option, value, err.expected) from None

    def controller_changes(self) -> tuple:
        """``(changes, rest)``: α, λ and γ as :meth:`Design.with_changes` would write them into the
        file, and the options without them."""
        ctl = {}
        for option, (path, _) in CONTROLLER_OPTIONS.items():
            if getattr(self, option) is not None:
                values = [to_json_number(v) for v in self.exact(option)]
                ctl[path.split(".")[1]] = values if option == "gamma" else values[0]
        return {"controller": ctl}, replace(self, alpha=None, lam=None, gamma=None)


def _positive(value, option: str) -> float:
    """``value`` as float64 > 0, read as the design field of ``option`` is read (OptionError naming ``option``).

    A finite Python float (or a subclass) > 0 is its own value, and an int in
    (0, 2**1023) its float: what the file's exact reading gives them, without
    parsing a decimal; any other value is read exactly, as
    ``controller.alpha``, ``lambda`` and ``gamma`` are
    (:func:`fuzzyhinf.design_fields.positive_value`: exact > 0) or as
    ``simulation.T``, ``dt`` and ``divergence_bound`` are
    (:func:`~fuzzyhinf.design_fields.positive_float`: float64 > 0).
    """
    if isinstance(value, float) and math.isfinite(value) and value > 0 or type(value) is int and 0 < value < 2**1023:
        return float(value)
    try:
        if option in RUN_NUMBERS:
            return positive_float(value, RUN_NUMBERS[option])
        return float(positive_value(value, "controller.alpha"))  # the rule of alpha, lambda and gamma alike
    except DesignError as err:
        raise OptionError(option, value, err.expected) from None


def _gamma(value) -> tuple:
    """(γ1, γ2), each > 0 (OptionError ``gamma`` otherwise)."""
    expected = "two numbers > 0, (γ1, γ2) as controller.gamma"
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise OptionError("gamma", value, expected)
    out = []
    for i, g in enumerate(value):
        try:
            out.append(_positive(g, "gamma"))
        except OptionError:
            raise OptionError("gamma", value, f"{expected} (gamma[{i}]: a number > 0)") from None
    return tuple(out)


def run_options(*, T=None, dt=None, divergence_bound=None, alpha=None, lam=None, gamma=None) -> RunOptions | None:
    """The options given, each read as its design field is read; None when none is given.

    ``T``, ``dt``, ``divergence_bound``: numbers > 0 (float64 > 0); ``alpha``,
    ``lam``: numbers > 0, read exactly (a decimal or ratio string too, as in a
    file); ``gamma``: two such numbers.

    Raises
    ------
    OptionError
        Naming the option: a value that is not such a number.
    """
    given = {k: v for k, v in dict(T=T, dt=dt, divergence_bound=divergence_bound, alpha=alpha, lam=lam,
                                    gamma=gamma).items() if v is not None}
    if not given:
        return None
    values = {k: _positive(v, k) for k, v in given.items() if k != "gamma"}
    if gamma is not None:
        values["gamma"] = _gamma(gamma)
    return RunOptions(**values, given=given)


def design_variant(design: Design, changes: dict) -> Design:
    """``design.with_changes(changes)``, kept with the design for its :data:`VARIANTS_KEPT` most recent
    changes (a repeated option makes and validates its design once)."""
    kept = design.cached("simulation.with_options", lambda: LRU(VARIANTS_KEPT))
    key = json.dumps(changes, sort_keys=True, default=str)
    return kept.get(key, lambda: design.with_changes(changes))
