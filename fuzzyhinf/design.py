"""Design files: load, validate, convert and save (format ``fuzzyhinf.design/1``).

A design is a plain JSON document validated against the JSON Schema shipped
in ``fuzzyhinf/schema/design-1.json``.  :func:`load_design` reads it, checks
the schema and the dimensions, converts a paper-convention observer gain to
the realisable one (docs/equations.md §5) and returns a :class:`Design`.  Every number is
read from its decimal text (``0.01`` stays ``1/100``), so the exact checks of
:mod:`fuzzyhinf.checks` see the gains as written, not their binary floats.

The document itself is kept (``Design.document``): saving a loaded design
writes back everything it held, and :meth:`Design.with_changes` derives new
designs by editing the document, so there is one source of truth.

This module is the public face of the design; the parts live beside it:
:mod:`fuzzyhinf.design_json` (the file's JSON and its schema),
:mod:`fuzzyhinf.design_fields` (each section's fields read and checked),
:mod:`fuzzyhinf.design_sizes` (the sizes of θ and of the closed loop, from
the fields alone) and :mod:`fuzzyhinf.projection_sets` (the rules of the
projection sets of docs/equations.md §6).
"""
from __future__ import annotations

import copy
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import design_fields as fields
from .baseline_fields import PIDGains, SlidingMode, baseline_controller_fields, is_baseline, keep_nominal
from .design_fields import (
    G_REGRESSOR_DEFAULT,
    MAX_STEPS,
    Footprint,
    FuzzyInput,
    exact_value,
    float_value,
    period_within_horizon,
    sample_steps,
    to_json_number,
    whole_steps,
)
from .design_json import design_schema, read_json, validated_document
from .design_sizes import MAX_RULES, MAX_STATES, check_rule_count, constant_entries, own_g_bank, theta_sizes
from .errors import DesignError, OptionError, short_repr
from .files import atomic_write_text
from .fuzzy import rule_count
from .layout import baseline_state_count, state_count
from .projection_sets import check_projection_sets, projection_set_violation

# jsonschema and fuzzyhinf.linear load on first use,
# so that ``import fuzzyhinf`` stays light (issue 12, item 4).

__all__ = [
    "FORMAT",
    "DesignError",
    "FuzzyInput",
    "Footprint",
    "Design",
    "design_schema",
    "design_text",
    "load_design",
    "loads_design",
    "parse_design",
    "save_design",
    "sensitivity_variant",
    "to_json_number",
    "whole_steps",
    "period_within_horizon",
    "sample_steps",
    "projection_set_violation",
    "G_REGRESSOR_DEFAULT",
    "MAX_RULES",
    "MAX_STATES",
    "MAX_STEPS",
]

FORMAT = "fuzzyhinf.design/1"


_show = short_repr  # the value as an error message shows it (placement, repair use it too)


@dataclass(frozen=True, eq=False)
class Design:
    """A validated design (:ref:`§4 <eq-s4>`–:ref:`§10 <eq-s10>`).  Build it with :func:`load_design`.

    Exact gains are Fractions read from the decimal text of the file;
    the ``*_array`` properties give float64 arrays for simulation.

    Attributes
    ----------
    name : str
    plant_model : str
        Name of a registered plant (``"trolley"``, ``"third_order"``,
        ``"rate_actuator"``); for a plant written in the file
        (``plant.model = "expression"``, ``plant.f``, ``plant.g``) the name it
        is registered under, ``"expression:<hash>"``
        (:func:`fuzzyhinf.plants.expression_plant`).
    plant_params : dict of str to float
    n, m : int
        Plant order and order of the highest input derivative.
    kind : {"ohinf", "oiaftsfc", "pid", "smc", "fl"}
        The proposed controller, the first-order TS competitor (:ref:`§11 <eq-s11>`) or
        a baseline of :ref:`§15 <eq-s15>` (:mod:`fuzzyhinf.kinds`).  A baseline design
        has no fuzzy systems and no adaptation: its fuzzy and adaptation
        fields are neutral (no inputs, empty θ, α, λ and the projection
        bounds None, γ empty), ``K`` is fl's gain (empty for pid and smc),
        ``observer_gain`` smc's K0 (empty for pid and fl), and ``observer_form``
        is ``"model"`` for smc and ``"none"`` for pid and fl.
    K : tuple of Fraction
        State-feedback gain ``K = (k_n, ..., k_1)``.
    K0_written : tuple of Fraction
        Observer gain as written in the file.
    observer_convention : {"paper", "realizable"}
        How ``K0_written`` is to be read (:ref:`§5 <eq-s5>`).
    observer_gain : tuple of Fraction
        Realisable observer gain (``A2 = A0 - K0 Cᵀ``); equals ``K0_written``
        in the realisable convention, its conversion in the paper convention.
    observer_form : {"error", "model"}
    alpha : Fraction
        ``L(s) = (s + α)^(n-1)``.
    lam : Fraction
        H∞ parameter λ (``u_h = -ẽ1/λ``).
    gamma : tuple of Fraction
        Adaptation gains ``(γ1, γ2)``.
    Q0 : ndarray, shape (n, n)
        Weight of the Lyapunov equation for ``P0`` (identity by default).
    compensation : bool
        Whether the compensation term ``u_s`` is applied.
    fuzzy_inputs : tuple of FuzzyInput
        Partition of ``z = (x̂1..x̂n, u, ..., u^(m-1))`` for f̂ (and ĝ).
    g_inputs : tuple of FuzzyInput or None
        A separate partition for ĝ, when the design gives one.
    fuzzy_type : {"type1", "interval_type2"}
        ``fuzzy.type`` (:ref:`§3.1 <eq-s3-1>`): with ``"interval_type2"`` every input has
        a footprint of uncertainty (:attr:`FuzzyInput.fou`).
    type_reduction : {"nie_tan", "bmm"}
        ``fuzzy.type_reduction`` of an interval type-2 system (:ref:`§3.1 <eq-s3-1>`).
    bmm_weight : float
        ``fuzzy.bmm_weight`` η ∈ [0, 1] of the BMM type reducer (default 0.5).
    theta_f0, theta_g0 : float or ndarray
        Initial consequents (a scalar means every component).
    M_f, M_g, epsilon : float
        Projection bounds ``|θ_f| ≤ M_f``, ``|θ_g| ≤ M_g``, ``θ_g,i ≥ ε``.
    g_regressor : {"filtered_product", "spec"}
        Regressor of the θ_g law (:ref:`§6 <eq-s6>`): ``φ_g = L⁻¹(s)(ξ_g v)``, the v2
        default, or ``(L⁻¹(s) ξ_g)·v``, the v1 law (``"spec"``).
    step_projection : bool
        Retract θ_f and θ_g onto the projection sets after every RK4 step
        (:ref:`§6 <eq-s6>`, v2 default True; False is the v1 behaviour).
    dt, T : float
        RK4 step and horizon, s.
    x0, xhat0 : ndarray, shape (n,)
    u0 : ndarray, shape (m,)
        Initial ``(u, ..., u^(m-1))``.
    reference : dict
        ``{"kind": "step", "value": 1}`` or ``{"kind": "sine", ...}``.
    divergence_bound : float
        A state component beyond this magnitude stops a simulation.
    cases : dict
        Scenario parameters (:ref:`§8 <eq-s8>`) as written.
    document : dict
        The validated JSON document this design was built from.
    source : str or None
        File it was loaded from.
    pid : PIDGains or None
        ``controller.pid`` of a ``"pid"`` design (:ref:`§15.1 <eq-s15-1>`).
    smc : SlidingMode or None
        ``controller.smc`` of an ``"smc"`` design (:ref:`§15.2 <eq-s15-2>`; its nominal
        model's parameters in ``smc.nominal``).
    """

    name: str
    plant_model: str
    plant_params: dict
    n: int
    m: int
    kind: str
    K: tuple
    K0_written: tuple
    observer_convention: str
    observer_gain: tuple
    observer_form: str
    alpha: Any
    lam: Any
    gamma: tuple
    Q0: np.ndarray
    compensation: bool
    fuzzy_inputs: tuple
    g_inputs: tuple | None
    fuzzy_type: str
    type_reduction: str
    bmm_weight: float
    theta_f0: Any
    theta_g0: Any
    M_f: float
    M_g: float
    epsilon: float
    g_regressor: str
    step_projection: bool
    dt: float
    T: float
    x0: np.ndarray
    xhat0: np.ndarray
    u0: np.ndarray
    reference: dict
    divergence_bound: float
    cases: dict
    document: dict = field(repr=False, compare=False)
    source: str | None = field(default=None, compare=False)
    pid: PIDGains | None = field(default=None, compare=False)
    smc: SlidingMode | None = field(default=None, compare=False)

    def __repr__(self) -> str:
        """The design's identity and gains, every number a decimal (:mod:`fuzzyhinf.formatting`)."""
        from .formatting import number_text, value_text
        fields = [("name", repr(self.name)), ("plant", repr(self.plant_model)), ("n", self.n), ("m", self.m),
                  ("kind", repr(self.kind))]
        if self.is_baseline:
            gains = {"pid": lambda: [("pid", f"({value_text(self.document['controller']['pid'])})")],
                     "smc": lambda: [("smc", "(" + value_text({k: v for k, v in self.document["controller"]["smc"].items()
                                                               if k != "nominal"}) + ")"),
                                     ("K0", value_text(self.observer_gain))],
                     "fl": lambda: [("K", value_text(self.K))]}[self.kind]()
            fields += gains
        else:
            fields += [("K", value_text(self.K)), ("K0", value_text(self.observer_gain)),
                       ("observer_form", repr(self.observer_form)), ("alpha", number_text(self.alpha)),
                       ("lambda", number_text(self.lam)), ("gamma", value_text(self.gamma)), ("rules", self.rules)]
        fields += [("dt", number_text(self.dt)), ("T", number_text(self.T))]
        if self.source:
            fields.append(("source", repr(str(self.source))))
        return "Design(" + ", ".join(f"{k}={v}" for k, v in fields) + ")"

    def __eq__(self, other) -> bool:
        """Two designs are equal when their documents are (the file is the truth)."""
        return isinstance(other, Design) and self.document == other.document

    __hash__ = None

    # float views -----------------------------------------------------------
    @property
    def K_array(self) -> np.ndarray:
        """``K`` as float64, shape (n,)."""
        return np.array([float(k) for k in self.K])

    @property
    def observer_gain_array(self) -> np.ndarray:
        """Realisable ``K0`` as float64, shape (n,)."""
        return np.array([float(k) for k in self.observer_gain])

    @property
    def is_baseline(self) -> bool:
        """Whether the controller is a baseline of :ref:`§15 <eq-s15>` (``"pid"``, ``"smc"``, ``"fl"``)."""
        return is_baseline(self.kind)

    @property
    def rules(self) -> int:
        """Number of rules ``M = Π q_j`` of the f̂ partition (:func:`fuzzyhinf.fuzzy.rule_count`); 0 for a
        baseline, which has no fuzzy system."""
        return 0 if self.is_baseline else rule_count(self.fuzzy_inputs)

    @property
    def rules_g(self) -> int:
        """Number of rules of the ĝ partition (``fuzzy.g_inputs`` when given, else :attr:`rules`)."""
        return rule_count(self.g_inputs) if self.g_inputs is not None else self.rules

    @property
    def interval_type2(self) -> bool:
        """Whether the antecedents are interval type-2 (``fuzzy.type = "interval_type2"``, :ref:`§3.1 <eq-s3-1>`)."""
        return self.fuzzy_type == "interval_type2"

    @property
    def regressor_size(self) -> int:
        """Length of θ_f (and of ξ_f): ``M`` for the proposed controller, ``M (n+m+1)``
        for the first-order competitor (:ref:`§11 <eq-s11>`; :func:`fuzzyhinf.design_sizes.theta_sizes`)."""
        return theta_sizes(self.kind, self.n, self.m, self.fuzzy_inputs, self.g_inputs)[0]

    @property
    def theta_g_size(self) -> int:
        """Length of θ_g: like :attr:`regressor_size`, over ``fuzzy.g_inputs`` when given."""
        return theta_sizes(self.kind, self.n, self.m, self.fuzzy_inputs, self.g_inputs)[1]

    @property
    def own_g_bank(self) -> bool:
        """Whether θ_g's regressor has a filter bank of its own (:func:`fuzzyhinf.design_sizes.own_g_bank`)."""
        return own_g_bank(self.g_inputs, self.g_regressor)

    @property
    def state_count(self) -> int:
        """Length of the closed loop's state column (:func:`fuzzyhinf.layout.state_blocks`), without
        case I's play operator state (one more)."""
        if self.is_baseline:
            return baseline_state_count(self.kind, self.n, self.m, bool(self.sample_steps), backlash=False)
        return state_count(self.n, self.m, self.regressor_size, self.theta_g_size, self.own_g_bank,
                           bool(self.sample_steps), backlash=False)

    def _constant_entries(self, size: int) -> np.ndarray:
        """:func:`fuzzyhinf.design_sizes.constant_entries` of a θ of length ``size``."""
        return constant_entries(self.kind, self.n, self.m, size)

    def _initial(self, value, size: int) -> np.ndarray:
        if isinstance(value, np.ndarray):
            return value.astype(float).copy()
        theta = np.zeros(size)  # a scalar fills the constant-term entries (all of them for "ohinf")
        theta[self._constant_entries(size)] = float(value)
        return theta

    def initial_theta_f(self) -> np.ndarray:
        """θ_f(0), shape (:attr:`regressor_size`,): ``adaptation.theta_f0`` as a vector.

        A list is taken as it is; a scalar fills every component (for the
        first-order competitor, every constant-term entry; the affine entries
        start at 0, :ref:`§11 <eq-s11>`).
        """
        return self._initial(self.theta_f0, self.regressor_size)

    def initial_theta_g(self) -> np.ndarray:
        """θ_g(0), shape (:attr:`theta_g_size`,), filled as :meth:`initial_theta_f`."""
        return self._initial(self.theta_g0, self.theta_g_size)

    def epsilon_indices(self) -> np.ndarray:
        """Entries of θ_g held at or above ε by the projection (:ref:`§6 <eq-s6>`; constant terms only for
        the competitor, :ref:`§11 <eq-s11>`)."""
        return self._constant_entries(self.theta_g_size)

    @property
    def steps(self) -> int:
        """Number of RK4 steps ``N = round(T/dt)``."""
        return int(round(self.T / self.dt))

    @property
    def sample_steps(self) -> int:
        """RK4 steps per sample period of the sampled-data controller (:ref:`§14 <eq-s14>`); 0: continuous.

        ``simulation.sampling.period / dt`` (an integer, checked when the design was parsed).
        """
        return sample_steps(self.document.get("simulation", {}).get("sampling"), self.dt)

    @property
    def sample_period(self) -> float | None:
        """``simulation.sampling.period`` in s, or None for a continuous controller."""
        q = self.sample_steps
        return q * self.dt if q else None

    def cached(self, name: str, compute):
        """``compute()``, computed once per design and kept with it (a design never changes).

        For values derived from the whole design that other modules need
        often (the closed loop's structure key, its parameter column), so a
        sweep or an ensemble does not recompute them per run.

        Parameters
        ----------
        name : str
            Key of the value among the design's derived values.
        compute : callable
            ``compute() -> object``, called the first time ``name`` is asked for.

        Returns
        -------
        object
            What ``compute()`` returned the first time.
        """
        memo = self.__dict__.setdefault("_derived", {})  # frozen dataclass: write the dict directly
        if name not in memo:
            memo[name] = compute()
        return memo[name]

    def with_changes(self, changes: Mapping) -> Design:
        """A new design from this one's document with ``changes`` merged in.

        ``changes`` is a nested mapping merged key by key into a copy of the
        document (a value replaces, a mapping merges); the result is validated
        again like a loaded file.

        Parameters
        ----------
        changes : mapping
            The fields to change, nested like the document:
            ``{"controller": {"lambda": 0.02}}``.

        Returns
        -------
        Design
            The new design (this one is unchanged).

        Raises
        ------
        DesignError
            When the changed document is not a valid design.
        """
        doc = copy.deepcopy(self.document)
        _merge(doc, changes)
        # the sections the changes leave alone were validated with this design: only the others are
        valid = frozenset(k for k in self.document if k not in changes and doc.get(k) == self.document[k])
        return parse_design(doc, source=self.source, _valid_sections=valid)

    def to_document(self) -> dict:
        """A deep copy of the JSON document of this design."""
        return copy.deepcopy(self.document)


def _merge(doc: dict, changes: Mapping) -> None:
    for k, v in changes.items():
        if isinstance(v, Mapping) and isinstance(doc.get(k), dict):
            _merge(doc[k], v)
        else:
            doc[k] = copy.deepcopy(v)



def parse_design(document: Mapping, source: str | None = None, *, _valid_sections: frozenset = frozenset()) -> Design:
    """Validate a design document (a dict as read from JSON) and build a :class:`Design`.

    Parameters
    ----------
    document : mapping
        The JSON document (format ``fuzzyhinf.design/1``).
    source : str, optional
        Where it came from, for messages.
    _valid_sections : frozenset of str, optional
        Internal (:meth:`Design.with_changes`): top-level sections copied
        unchanged from a parsed design, whose part of the JSON Schema is
        not checked again (every other check is).

    Raises
    ------
    DesignError
        On the first violation found, naming the field, the value and what
        was expected.
    """
    doc = validated_document(document, _valid_sections)
    if is_baseline(doc["controller"].get("kind", "ohinf")):
        return _baseline_design(doc, source)
    n, m = int(doc["n"]), int(doc["m"])
    ctl = fields.controller_fields(doc)
    fuzzy_fields = fields.fuzzy_fields(doc, ctl["kind"])
    fuzzy_inputs, g_inputs = fields.partitions(doc, ctl["kind"])
    adaptation = doc["adaptation"]
    check_rule_count(doc, ctl["kind"], fuzzy_inputs, g_inputs, adaptation.get("g_regressor", G_REGRESSOR_DEFAULT))
    size_f, size_g = theta_sizes(ctl["kind"], n, m, fuzzy_inputs, g_inputs)
    sim = fields.simulation_fields(doc)
    design = Design(
        name=doc["name"], plant_model=fields.plant_model(doc, ctl["kind"], fuzzy_inputs, g_inputs, sim["u0"]),
        plant_params={k: float_value(v, f"plant.params.{k}") for k, v in doc["plant"].get("params", {}).items()},
        n=n, m=m, **ctl, fuzzy_inputs=fuzzy_inputs, g_inputs=g_inputs, **fuzzy_fields,
        **fields.adaptation_fields(adaptation, size_f, size_g), **sim,
        cases=fields.checked_cases(doc), document=doc, source=source,
    )
    check_projection_sets(design, adaptation)
    return design




def _baseline_design(doc: dict, source: str | None) -> Design:
    """The :class:`Design` of a baseline (docs/equations.md §15; :mod:`fuzzyhinf.baseline_fields`): its controller's
    fields, neutral fuzzy and adaptation fields, the simulation and the cases as for any design.  smc's
    nominal model is kept in the document (:func:`~fuzzyhinf.baseline_fields.keep_nominal`)."""
    keep_nominal(doc)
    n, m = int(doc["n"]), int(doc["m"])
    ctl = baseline_controller_fields(doc)
    sim = fields.simulation_fields(doc)
    return Design(
        name=doc["name"], plant_model=fields.plant_model(doc, ctl["kind"], None, None, sim["u0"]),
        plant_params={k: float_value(v, f"plant.params.{k}") for k, v in doc["plant"].get("params", {}).items()},
        n=n, m=m, **ctl, fuzzy_inputs=(), g_inputs=None, fuzzy_type="type1", type_reduction="nie_tan",
        bmm_weight=0.5, theta_f0=0.0, theta_g0=0.0, M_f=None, M_g=None, epsilon=None,
        g_regressor=G_REGRESSOR_DEFAULT, step_projection=False, **sim, cases=fields.checked_cases(doc),
        document=doc, source=source)


def load_design(path: str | os.PathLike) -> Design:
    """Read, validate and convert a design file.

    Parameters
    ----------
    path : str or path-like
        A JSON file of format ``fuzzyhinf.design/1``, or a shipped example's name (``"trolley"``; a path wins).

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        When the file cannot be read, is not JSON, or violates the schema or
        the dimensions; the message names the field and what was expected.
    """
    from .examples import resolve_design  # a shipped example's name where no file of that name exists
    p = resolve_design(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DesignError("", str(p), "an existing design file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DesignError("", str(p), f"a readable UTF-8 JSON file ({exc})") from None
    return loads_design(text, source=str(p))


def loads_design(text: str, source: str | None = None) -> Design:
    """A design from the JSON text of a design file (what :func:`load_design` does after reading it).

    Parameters
    ----------
    text : str
        The file's text.
    source : str, optional
        Where it came from (a file name), kept as ``Design.source`` and named in errors about the text.

    Raises
    ------
    DesignError
        As :func:`load_design`: text that is not JSON, a schema violation, wrong dimensions.
    """
    try:
        doc = read_json(text)
    except json.JSONDecodeError as exc:
        raise DesignError("", source, f"valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return parse_design(doc, source=source)


def save_design(design: Design | Mapping, path: str | os.PathLike) -> Path:
    """Validate and write a design atomically.

    The document is written to a temporary file in the target folder, flushed
    to disk and renamed over ``path``, so a reader never sees a half-written
    file and an existing file is kept if anything fails.

    Parameters
    ----------
    design : Design or mapping
        A design or a design document (validated before writing).
    path : str or path-like

    Returns
    -------
    Path
        The written path.
    """
    return atomic_write_text(path, design_text(design))


def design_text(design: Design | Mapping) -> str:
    """The text :func:`save_design` writes: the validated document as indented JSON, one final newline."""
    doc = design.to_document() if isinstance(design, Design) else parse_design(design).to_document()
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def sensitivity_variant(design: Design, factor: Any = "0.9") -> Design:
    """Case G of docs/equations.md §8: every component of K, K0, γ, and α, λ times ``factor``.

    For a baseline (docs/equations.md §15) the gains it names
    (:data:`fuzzyhinf.baseline_fields.SENSITIVITY_ENTRIES`: pid K_P, K_I, K_D;
    smc K0, the surface's coefficients, k_l, k_s; fl K), time constants and φ
    unchanged.

    The scaling is applied to the design *as written* and exactly: for a
    paper-convention design the printed K0 is lowered and then converted
    (with the lowered K).  ``P0`` follows from the lowered K wherever it is
    computed.

    Parameters
    ----------
    design : Design
    factor : number or decimal string, default "0.9"
        Multiplier (the paper lowers the parameters by 10 %).
    """
    try:
        f = exact_value(factor, "factor")
    except DesignError as exc:
        raise OptionError("factor", factor, exc.expected) from None
    if f <= 0:
        raise OptionError("factor", factor, "a number > 0")
    if design.is_baseline:  # the gains docs/equations.md §15 names (baseline_fields.SENSITIVITY_ENTRIES)
        from .baseline_fields import sensitivity_document
        return parse_design(sensitivity_document(design, f), source=design.source)
    ctl = design.document["controller"]

    def scale(v, name):
        return to_json_number(exact_value(v, name) * f)

    changes = {"controller": {
        "K": [scale(v, f"controller.K[{i}]") for i, v in enumerate(ctl["K"])],
        "K0": [scale(v, f"controller.K0[{i}]") for i, v in enumerate(ctl["K0"])],
        "gamma": [scale(v, f"controller.gamma[{i}]") for i, v in enumerate(ctl["gamma"])],
        "alpha": scale(ctl["alpha"], "controller.alpha"),
        "lambda": scale(ctl["lambda"], "controller.lambda"),
    }}
    return design.with_changes(changes)
