"""Design files: load, validate, convert and save (format ``fuzzyhinf.design/1``).

A design is a plain JSON document validated against the JSON Schema shipped
in ``fuzzyhinf/schema/design-1.json``.  :func:`load_design` reads it, checks
the schema and the dimensions, converts a paper-convention observer gain to
the realisable one (spec §5) and returns a :class:`Design`.  Every number is
read from its decimal text (``0.01`` stays ``1/100``), so the exact checks of
:mod:`fuzzyhinf.checks` see the gains as written, not their binary floats.

The document itself is kept (``Design.document``): saving a loaded design
writes back everything it held, and :meth:`Design.with_changes` derives new
designs by editing the document, so there is one source of truth.
"""
from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import DesignError, short_repr
from .exact import ExactNumber
from .files import atomic_write_text
from .fuzzy import first_order_constant_indices, rule_count
from .layout import state_count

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
]

FORMAT = "fuzzyhinf.design/1"
#: ``adaptation.g_regressor`` when the file does not say (spec v2 §6: the filtered product L⁻¹(s)(ξ_g v)).
G_REGRESSOR_DEFAULT = "filtered_product"


_show = short_repr  # the value as an error message shows it (placement, repair use it too)


class _DecimalText(float):
    """A JSON number that remembers the text it was written as."""

    def __new__(cls, text: str):
        obj = super().__new__(cls, text)
        obj.text = text
        return obj

    def __repr__(self) -> str:  # json.dump uses float.__repr__, not this
        return self.text

    def __deepcopy__(self, memo):
        return self


def _reject_constant(name: str):
    raise DesignError("", name, "finite JSON numbers only (NaN and Infinity are not JSON)")


class _ObjectWithDuplicate(dict):
    """A JSON object in which ``duplicate`` was written more than once (the last value is kept)."""

    duplicate: str = ""


def _object_refusing_duplicates(pairs: list) -> dict:
    """``object_pairs_hook`` of :func:`_loads`: mark an object whose keys repeat."""
    obj = dict(pairs)
    if len(obj) == len(pairs):
        return obj
    seen = set()
    for key, _ in pairs:
        if key in seen:
            marked = _ObjectWithDuplicate(pairs)
            marked.duplicate = key
            return marked
        seen.add(key)
    return obj  # pragma: no cover - unreachable (a shorter dict means a repeated key)


def _first_duplicate_key(value: Any, path: list) -> list | None:
    """Path ``[..., key]`` of the first repeated key in a parsed document, or None."""
    if isinstance(value, _ObjectWithDuplicate):
        return path + [value.duplicate]
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        found = _first_duplicate_key(child, path + [key])
        if found is not None:
            return found
    return None


def _loads(text: str) -> Any:
    """Parse design JSON: decimal text kept, NaN/Infinity and repeated keys refused."""
    doc = json.loads(text, parse_float=_DecimalText, parse_constant=_reject_constant,
                     object_pairs_hook=_object_refusing_duplicates)
    where = _first_duplicate_key(doc, [])
    if where is not None:
        raise DesignError(_path(where), where[-1],
                          "each key once per JSON object (this one is written twice; "
                          "JSON readers would silently keep only the last value)")
    return doc


def design_schema() -> dict:
    """The JSON Schema of ``fuzzyhinf.design/1`` as a dict."""
    with resources.files("fuzzyhinf.schema").joinpath("design-1.json").open("r", encoding="utf-8") as fh:
        return json.load(fh)


_VALIDATORS: dict = {}


def _jsonschema():
    """``import jsonschema`` without its optional IRI format checker (``rfc3987_syntax``).

    jsonschema registers format checkers at import; when ``rfc3987_syntax`` is
    installed (jupyter-events pulls it in with JupyterLab) it builds a Lark
    grammar for the ``iri`` formats, about 2.5 s, on every first import.  The
    design schema uses no format, so the import is made with that module
    hidden (and then unhidden: a later ``import rfc3987_syntax`` works as
    usual; only jsonschema's own ``iri`` checks stay unregistered in this
    process).
    """
    import sys

    if "jsonschema" in sys.modules:
        return sys.modules["jsonschema"]
    hide = "rfc3987_syntax" not in sys.modules
    if hide:
        sys.modules["rfc3987_syntax"] = None  # an import of it raises ImportError, which jsonschema expects
    try:
        import jsonschema
    finally:
        if hide and sys.modules.get("rfc3987_syntax", 0) is None:
            del sys.modules["rfc3987_syntax"]
    return jsonschema


def _validator(valid: frozenset = frozenset()):
    """The (cached) jsonschema validator of :func:`design_schema`.

    ``valid`` names top-level sections already known to satisfy their part of
    the schema: their subschemas are replaced by ``{}`` (the schema has no
    constraint across sections, so the verdict and the errors on a document
    are those of the full schema).
    """
    jsonschema = _jsonschema()

    if valid not in _VALIDATORS:
        schema = design_schema()
        cls = jsonschema.validators.validator_for(schema)
        if not _VALIDATORS:
            cls.check_schema(schema)
        if valid:
            schema = {**schema, "properties": {k: {} if k in valid else v for k, v in schema["properties"].items()}}
        _VALIDATORS[valid] = cls(schema)
    return _VALIDATORS[valid]


def _path(parts) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


_REAL = "a finite number or a string holding a decimal or a ratio such as '0.01' or '1/3'"


def _schema_error(err) -> DesignError:
    """A :class:`DesignError` for a ``jsonschema.ValidationError``."""
    path = _path(err.absolute_path)
    v = err.validator
    if v == "required":
        missing = [r for r in err.validator_value if r not in err.instance]
        name = missing[0] if missing else "?"
        return DesignError(_path(list(err.absolute_path) + [name]), None, f"a required field '{name}'")
    if v == "additionalProperties":
        extra = sorted(k for k in err.instance if k not in err.schema.get("properties", {}))
        return DesignError(_path(list(err.absolute_path) + [extra[0] if extra else "?"]),
                           err.instance.get(extra[0]) if extra else None,
                           "no such field (check its spelling; allowed: "
                           + ", ".join(sorted(err.schema.get("properties", {}))) + ")")
    if v == "anyOf" and any("$ref" in s and s["$ref"].endswith("/real") for s in err.validator_value) \
            or (v == "anyOf" and {"type": "number"} in err.validator_value):
        return DesignError(path, err.instance, _REAL)
    if v == "const":
        return DesignError(path, err.instance, f"{err.validator_value!r}")
    if v == "enum":
        return DesignError(path, err.instance, "one of " + ", ".join(repr(x) for x in err.validator_value))
    if v == "type":
        return DesignError(path, err.instance, f"a value of JSON type {err.validator_value}")
    if v in ("minItems", "maxItems"):
        return DesignError(path, err.instance, f"{v} {err.validator_value}")
    if v in ("minimum", "maximum"):
        what = "an integer" if err.schema.get("type") == "integer" else "a number"
        bound = f"{what} {'>=' if v == 'minimum' else '<='} {err.validator_value}"
        return DesignError(path, err.instance, _BOUNDED_FIELDS.get(path, bound))
    return DesignError(path, err.instance, err.message)


#: The range message of a bounded top-level field, with what it means.
_BOUNDED_FIELDS = {
    "n": "an integer from 1 to 12 (the plant order, the number of states x1..xn)",
    "m": "an integer from 0 to 6 (the order of the highest input derivative u^(m) in x_n' = f + g u^(m); "
         "0 for a plant x_n' = f(x) + g(x) u in which u itself enters, docs/equations.md §1)",
}


def _exact(value: Any, field: str):
    """The exact value (a Fraction) of a design number, read by :func:`fuzzyhinf.exact.as_rational`.

    A JSON number is read from the decimal text it was written as; a value
    that is not a number is a :class:`DesignError` naming ``field``.
    """
    from .exact import as_rational

    text = value.text if isinstance(value, _DecimalText) else value
    try:
        exact = as_rational(text, field)
    except (ValueError, TypeError):
        raise DesignError(field, value, _REAL) from None
    try:
        finite = math.isfinite(float(exact))
    except OverflowError:
        finite = False
    if not finite:  # e.g. "1e400": exact, but every float use would be inf
        raise DesignError(field, value, f"a number of magnitude at most {np.finfo(float).max:.4g} (float64)")
    return exact


def _float(value: Any, field: str) -> float:
    """A design number as float64 (finite: :func:`_exact` refuses magnitudes beyond float64)."""
    return float(_exact(value, field))


def to_json_number(value: Any):
    """A JSON-ready number for an exact or float value.

    Integers (and integer-valued floats) become integers; a Rational with a finite decimal expansion becomes
    a float whose shortest repr is that decimal; other ratios become a string
    ``"p/q"`` (which the schema accepts and reads back exactly).
    """
    if isinstance(value, (bool, np.bool_)):
        raise TypeError("booleans are not numbers here")
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return int(value) if float(value).is_integer() and abs(value) < 2**53 else float(value)
    from .exact import as_rational

    r = as_rational(value)
    if r.denominator == 1:
        return int(r.numerator)
    q = r.denominator
    while q % 2 == 0:
        q //= 2
    while q % 5 == 0:
        q //= 5
    if q == 1:
        f = float(r)
        if Fraction(repr(f)) == r:
            return f
    return f"{r.numerator}/{r.denominator}"


@dataclass(frozen=True)
class Footprint:
    """The footprint of uncertainty of one input's sets (spec §3.1, ``fuzzy.inputs[j].fou``).

    Attributes
    ----------
    kind : {"width", "mean"}
        ``"width"``: every set of the input has its centre c and the widths
        ``δ_lo ≤ δ_hi`` (upper membership ``exp(−((z − c)/δ_hi)²)``, lower
        ``exp(−((z − c)/δ_lo)²)``); ``"mean"``: centre uncertain in
        ``[c − Δ, c + Δ]``, width the input's δ.
    lower, upper : float or None
        ``δ_lo`` and ``δ_hi`` (same unit as the input), kind ``"width"`` only.
    spread : float or None
        ``Δ ≥ 0`` (same unit as the input), kind ``"mean"`` only.
    """

    kind: str
    lower: float | None = None
    upper: float | None = None
    spread: float | None = None

    @property
    def keys(self) -> tuple:
        """The run-time values of this kind, in the order of the closed loop's ``q``:
        ``("lower", "upper")`` or ``("spread",)``."""
        return ("lower", "upper") if self.kind == "width" else ("spread",)

    @property
    def values(self) -> tuple:
        """The numbers of :attr:`keys`, in that order."""
        return tuple(float(getattr(self, k)) for k in self.keys)


@dataclass(frozen=True)
class FuzzyInput:
    """One input of the zero-order TS grid (spec §3).

    Attributes
    ----------
    name : str
        Signal name (``xhat1``, ..., ``u``, ``u1`` ...), informative.
    lo, hi : float
        Universe of discourse ``[lo_j, hi_j]``.
    sets : int
        Number ``q_j`` of Gaussian sets, centres equally spaced on the universe
        with both endpoints included.
    width : float
        Gaussian width ``δ_j`` (same unit as the input): the type-1 sets'
        width; under ``fuzzy.type = "interval_type2"`` the width of a
        footprint of kind ``"mean"`` and, for kind ``"width"``, the nominal
        width the type-1 twin (the competitor, spec §11) uses.
    fou : Footprint or None
        The footprint of uncertainty (interval type-2 systems only, spec §3.1).
    """

    name: str
    lo: float
    hi: float
    sets: int
    width: float
    fou: Footprint | None = None

    @property
    def centres(self) -> np.ndarray:
        """Centres ``c_j``, shape (sets,) (the midpoint when ``sets == 1``)."""
        if self.sets == 1:
            return np.array([0.5 * (self.lo + self.hi)])
        return np.linspace(self.lo, self.hi, self.sets)


@dataclass(frozen=True, eq=False)
class Design:
    """A validated design (spec §4–§10).  Build it with :func:`load_design`.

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
    kind : {"ohinf", "oiaftsfc"}
        The proposed controller or the first-order TS competitor (spec §11).
    K : tuple of Fraction
        State-feedback gain ``K = (k_n, ..., k_1)``.
    K0_written : tuple of Fraction
        Observer gain as written in the file.
    observer_convention : {"paper", "realizable"}
        How ``K0_written`` is to be read (spec §5).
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
        ``fuzzy.type`` (spec §3.1): with ``"interval_type2"`` every input has
        a footprint of uncertainty (:attr:`FuzzyInput.fou`).
    type_reduction : {"nie_tan", "bmm"}
        ``fuzzy.type_reduction`` of an interval type-2 system (spec §3.1).
    bmm_weight : float
        ``fuzzy.bmm_weight`` η ∈ [0, 1] of the BMM type reducer (default 0.5).
    theta_f0, theta_g0 : float or ndarray
        Initial consequents (a scalar means every component).
    M_f, M_g, epsilon : float
        Projection bounds ``|θ_f| ≤ M_f``, ``|θ_g| ≤ M_g``, ``θ_g,i ≥ ε``.
    g_regressor : {"filtered_product", "spec"}
        Regressor of the θ_g law (spec §6): ``φ_g = L⁻¹(s)(ξ_g v)``, the v2
        default, or ``(L⁻¹(s) ξ_g)·v``, the v1 law (``"spec"``).
    step_projection : bool
        Retract θ_f and θ_g onto the projection sets after every RK4 step
        (spec §6, v2 default True; False is the v1 behaviour).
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
        Scenario parameters (spec §8) as written.
    document : dict
        The validated JSON document this design was built from.
    source : str or None
        File it was loaded from.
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

    def __repr__(self) -> str:
        """The design's identity and gains, every number a decimal (:mod:`fuzzyhinf.formatting`)."""
        from .formatting import number_text, value_text
        fields = [("name", repr(self.name)), ("plant", repr(self.plant_model)), ("n", self.n), ("m", self.m),
                  ("kind", repr(self.kind)), ("K", value_text(self.K)), ("K0", value_text(self.observer_gain)),
                  ("observer_form", repr(self.observer_form)), ("alpha", number_text(self.alpha)),
                  ("lambda", number_text(self.lam)), ("gamma", value_text(self.gamma)), ("rules", self.rules),
                  ("dt", number_text(self.dt)), ("T", number_text(self.T))]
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
    def rules(self) -> int:
        """Number of rules ``M = Π q_j`` of the f̂ partition (:func:`fuzzyhinf.fuzzy.rule_count`)."""
        return rule_count(self.fuzzy_inputs)

    @property
    def rules_g(self) -> int:
        """Number of rules of the ĝ partition (``fuzzy.g_inputs`` when given, else :attr:`rules`)."""
        return rule_count(self.g_inputs) if self.g_inputs is not None else self.rules

    @property
    def interval_type2(self) -> bool:
        """Whether the antecedents are interval type-2 (``fuzzy.type = "interval_type2"``, spec §3.1)."""
        return self.fuzzy_type == "interval_type2"

    @property
    def _entries_per_rule(self) -> int:
        """1 for the proposed controller; ``n + m + 1`` for the competitor's affine consequents."""
        return (self.n + self.m + 1) if self.kind == "oiaftsfc" else 1

    @property
    def regressor_size(self) -> int:
        """Length of θ_f (and of ξ_f): ``M`` for the proposed controller, ``M (n+m+1)``
        for the first-order competitor (spec §11)."""
        return self.rules * self._entries_per_rule

    @property
    def theta_g_size(self) -> int:
        """Length of θ_g: like :attr:`regressor_size`, over ``fuzzy.g_inputs`` when given."""
        return self.rules_g * self._entries_per_rule

    @property
    def own_g_bank(self) -> bool:
        """Whether θ_g's regressor has a filter bank of its own: a separate ``fuzzy.g_inputs``, or
        ``g_regressor = "filtered_product"`` (its regressor ``L⁻¹(s)(ξ_g v)``, spec §6)."""
        return self.g_inputs is not None or self.g_regressor == "filtered_product"

    @property
    def state_count(self) -> int:
        """Length of the closed loop's state column (:func:`fuzzyhinf.layout.state_blocks`), without
        case I's play operator state (one more)."""
        return state_count(self.n, self.m, self.regressor_size, self.theta_g_size, self.own_g_bank,
                           bool(self.sample_steps), backlash=False)

    def _constant_entries(self, size: int) -> np.ndarray:
        """Indices of the constant-term entries of a θ of length ``size`` (every entry for the
        proposed controller; one per rule for the competitor, spec §11)."""
        per_rule = self._entries_per_rule
        return first_order_constant_indices(size // per_rule, self.n, self.m) if per_rule > 1 else np.arange(size)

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
        start at 0, spec §11).
        """
        return self._initial(self.theta_f0, self.regressor_size)

    def initial_theta_g(self) -> np.ndarray:
        """θ_g(0), shape (:attr:`theta_g_size`,), filled as :meth:`initial_theta_f`."""
        return self._initial(self.theta_g0, self.theta_g_size)

    def epsilon_indices(self) -> np.ndarray:
        """Entries of θ_g held at or above ε by the projection (spec §6; constant terms only for
        the competitor, spec §11)."""
        return self._constant_entries(self.theta_g_size)

    @property
    def steps(self) -> int:
        """Number of RK4 steps ``N = round(T/dt)``."""
        return int(round(self.T / self.dt))

    @property
    def sample_steps(self) -> int:
        """RK4 steps per sample period of the sampled-data controller (spec §14); 0: continuous.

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

    def with_changes(self, changes: Mapping) -> "Design":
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


#: Largest number of rules ``M = Π q_j`` a partition (of f̂ or of ĝ) may have, and largest
#: closed-loop state count (:attr:`Design.state_count`).  The closed loop is one CasADi
#: expression compiled to C whose size grows with both: 2187 rules (13 129 states) take about
#: 2 min and 1.5 GB to compile on 2 cores (docs/design-files.md).  Larger designs are refused
#: before anything is built.
MAX_RULES = 2187
MAX_STATES = 15_000

#: Largest number of RK4 steps ``round(T/dt)`` a design may ask for: beyond 2**53 the step
#: counter and ``t = k·dt`` are no longer exact in float64.  (The grid points and memory of an
#: actual run are limited by :func:`fuzzyhinf.simulate`.)
MAX_STEPS = 2**53


def _vector(doc: dict, path: list, length: int | None, what: str) -> tuple:
    """The exact entries of the list at ``path`` (of ``length`` entries when given)."""
    value = doc
    for p in path:
        value = value[p]
    name = _path(path)
    if length is not None and len(value) != length:
        raise DesignError(name, value, f"{length} entries ({what})")
    return tuple(_exact(v, f"{name}[{i}]") for i, v in enumerate(value))


def _float_vector(doc: dict, path: list, length: int, what: str) -> np.ndarray:
    """:func:`_vector` as float64, shape (length,), each entry finite."""
    name = _path(path)
    values = _vector(doc, path, length, what)
    return np.array([_float(v, f"{name}[{i}]") for i, v in enumerate(values)])


def _positive(value: Any, name: str, *, allow_zero: bool = False):
    """The exact value of a number that must be > 0 (>= 0 with ``allow_zero``)."""
    r = _exact(value, name)
    if r < 0 or (r == 0 and not allow_zero):
        raise DesignError(name, value, "a number >= 0" if allow_zero else "a number > 0")
    return r


def _positive_float(value: Any, name: str) -> float:
    """A number > 0 as a finite float64 that is > 0 too (``"1e-400"`` would round to 0)."""
    _positive(value, name)
    x = _float(value, name)
    if x <= 0:
        raise DesignError(name, value, f"a number > 0 of magnitude at least {np.finfo(float).tiny:.4g} (float64)")
    return x


def _fuzzy_inputs(items: list, base: str, fuzzy_type: str = "type1") -> tuple:
    """The :class:`FuzzyInput` of each entry of ``fuzzy.inputs`` (or ``fuzzy.g_inputs``)."""
    out = []
    for i, item in enumerate(items):
        name = f"{base}[{i}]"
        lo = _float(item["range"][0], f"{name}.range[0]")
        hi = _float(item["range"][1], f"{name}.range[1]")
        if not hi > lo and item["sets"] > 1:
            raise DesignError(f"{name}.range", item["range"], "[lo, hi] with lo < hi")
        width = _positive_float(item["width"], f"{name}.width")
        fou = _footprint(item.get("fou"), f"{name}.fou", fuzzy_type)
        out.append(FuzzyInput(item["name"], lo, hi, int(item["sets"]), width, fou))
    return tuple(out)


def _footprint(fou: Mapping | None, name: str, fuzzy_type: str) -> Footprint | None:
    """The :class:`Footprint` of one input (spec §3.1): required under ``interval_type2``, refused under
    ``type1``; widths > 0 with ``lower <= upper``, a spread >= 0, and only the fields of its kind."""
    if fuzzy_type == "type1":
        if fou is not None:
            raise DesignError(name, fou, "no footprint of uncertainty under fuzzy.type 'type1' (a fou needs "
                              "fuzzy.type 'interval_type2')")
        return None
    if fou is None:
        raise DesignError(name, None, "a footprint of uncertainty {\"kind\": \"width\", \"lower\": δ_lo, "
                          "\"upper\": δ_hi} or {\"kind\": \"mean\", \"spread\": Δ} for every input under "
                          "fuzzy.type 'interval_type2'")
    kind = fou["kind"]
    wanted = ("lower", "upper") if kind == "width" else ("spread",)
    for key in ("lower", "upper", "spread"):
        if key in fou and key not in wanted:
            raise DesignError(f"{name}.{key}", fou[key], f"no {key} with fou.kind {kind!r} (its fields: "
                              + ", ".join(wanted) + ")")
        if key in wanted and key not in fou:
            raise DesignError(f"{name}.{key}", None, f"a required field '{key}' with fou.kind {kind!r}")
    if kind == "mean":
        _positive(fou["spread"], f"{name}.spread", allow_zero=True)
        return Footprint("mean", spread=_float(fou["spread"], f"{name}.spread"))
    lower = _positive_float(fou["lower"], f"{name}.lower")
    upper = _positive_float(fou["upper"], f"{name}.upper")
    if _exact(fou["lower"], f"{name}.lower") > _exact(fou["upper"], f"{name}.upper"):
        raise DesignError(f"{name}.lower", fou["lower"], f"a lower width δ_lo <= the upper width "
                          f"fou.upper = {short_repr(fou['upper'])} (the lower membership lies under the upper)")
    return Footprint("width", lower=lower, upper=upper)


def _fuzzy_fields(doc: dict, kind: str) -> dict:
    """``fuzzy_type``, ``type_reduction`` and ``bmm_weight`` of the :class:`Design` (spec §3.1), checked."""
    fz = doc["fuzzy"]
    fuzzy_type = fz.get("type", "type1")
    if fuzzy_type == "type1":
        for key in ("type_reduction", "bmm_weight"):
            if key in fz:
                raise DesignError(f"fuzzy.{key}", fz[key], f"no {key} under fuzzy.type 'type1' (a type reducer "
                                  "needs fuzzy.type 'interval_type2')")
    elif kind == "oiaftsfc":
        raise DesignError("fuzzy.type", fuzzy_type, "'type1' for the competitor (controller.kind 'oiaftsfc' "
                          "stays type-1: docs/equations.md §11 and docs/equations.md §3.1)")
    weight = fz.get("bmm_weight", 0.5)
    eta = _exact(weight, "fuzzy.bmm_weight")
    if not 0 <= eta <= 1:
        raise DesignError("fuzzy.bmm_weight", weight, "a BMM weight η in [0, 1]")
    return dict(fuzzy_type=fuzzy_type, type_reduction=fz.get("type_reduction", "nie_tan"),
                bmm_weight=_float(weight, "fuzzy.bmm_weight"))


def _partitions(doc: dict, kind: str) -> tuple:
    """``(fuzzy_inputs, g_inputs)`` (``g_inputs`` None when absent), each of the right length and size."""
    n, m, fz = int(doc["n"]), int(doc["m"]), doc["fuzzy"]
    fuzzy_type = fz.get("type", "type1")
    want = n if kind == "oiaftsfc" else n + m
    what = ("the competitor's antecedents x̂1..x̂n" if kind == "oiaftsfc"
            else "z = x̂1..x̂n: with m = 0 the fuzzy inputs are the observer states only, u is the control"
            if m == 0 else "z = (x̂1..x̂n, u, ..., u^(m-1)), n + m inputs")
    out = []
    for key in ("inputs", "g_inputs"):
        if key not in fz:
            out.append(None)
            continue
        inputs = _fuzzy_inputs(fz[key], f"fuzzy.{key}", fuzzy_type)
        if len(inputs) != want:
            _check_plant_order(doc["plant"]["model"], n, m)  # a wrong m (or n) is the cause to name first
            raise DesignError(f"fuzzy.{key}", [fi.name for fi in inputs], f"{want} inputs ({what})")
        out.append(inputs)
    return tuple(out)


def _check_rule_count(doc: dict, kind: str, fuzzy_inputs: tuple, g_inputs: tuple | None) -> None:
    """Refuse a partition of more than :data:`MAX_RULES` rules, before anything is allocated."""
    n, m = int(doc["n"]), int(doc["m"])
    rules_f = rule_count(fuzzy_inputs)
    rules_g = rule_count(g_inputs) if g_inputs is not None else rules_f
    per_rule = (n + m + 1) if kind == "oiaftsfc" else 1
    own_bank = g_inputs is not None or doc["adaptation"].get("g_regressor", G_REGRESSOR_DEFAULT) == "filtered_product"
    sampled = "sampling" in doc.get("simulation", {})
    states = state_count(n, m, rules_f * per_rule, rules_g * per_rule, own_bank, sampled, backlash=True)
    if max(rules_f, rules_g) <= MAX_RULES and states <= MAX_STATES:
        return
    key = "g_inputs" if g_inputs is not None and rules_g >= rules_f else "inputs"
    inputs = g_inputs if key == "g_inputs" else fuzzy_inputs
    sets = [fi.sets for fi in inputs]
    raise DesignError(f"fuzzy.{key}", {"sets": sets},
                      f"at most MAX_RULES = {MAX_RULES} rules and MAX_STATES = {MAX_STATES} closed-loop "
                      f"states (this grid has {' × '.join(map(str, sets))} = {rule_count(inputs)} rules, "
                      f"a closed loop of {states} states, too large to compile); use fewer sets or fewer inputs")


def _theta0(value: Any, size: int, name: str):
    """An initial θ: a float, or for a list an array of ``size`` entries."""
    if isinstance(value, list):
        if len(value) != size:
            raise DesignError(name, value, f"a number or a list of M = {size} numbers (one per rule)")
        return np.array([_float(v, f"{name}[{i}]") for i, v in enumerate(value)])
    return _float(value, name)


def _q0_matrix(Q0: Any, n: int) -> np.ndarray:
    """``controller.Q0`` as a symmetric positive definite (n, n) array (identity when null)."""
    if Q0 is None:
        return np.eye(n)
    if len(Q0) != n or any(len(row) != n for row in Q0):
        raise DesignError("controller.Q0", Q0, f"null or an {n}×{n} matrix (list of {n} rows)")
    Q0m = np.array([[_float(x, f"controller.Q0[{i}][{j}]") for j, x in enumerate(row)]
                    for i, row in enumerate(Q0)])
    if not np.allclose(Q0m, Q0m.T, rtol=0, atol=1e-12 * max(1.0, np.abs(Q0m).max())):
        raise DesignError("controller.Q0", Q0, "a symmetric matrix")
    if np.linalg.eigvalsh(Q0m).min() <= 0:
        raise DesignError("controller.Q0", Q0, "a positive definite matrix")
    return Q0m


def _controller_fields(doc: dict) -> dict:
    """The :class:`Design` fields read from ``controller`` (gains exact; K0 made realisable, spec §5)."""
    from .linear import paper_to_realizable_gain

    n, ctl = int(doc["n"]), doc["controller"]
    K = _vector(doc, ["controller", "K"], n, "K = (k_n, ..., k_1), one per state")
    K0w = _vector(doc, ["controller", "K0"], n, "K0, one per state")
    convention = ctl.get("observer_convention", "realizable")
    K0 = paper_to_realizable_gain(K, K0w) if convention == "paper" else K0w
    return dict(
        kind=ctl.get("kind", "ohinf"), K=_shown(K), K0_written=_shown(K0w), observer_convention=convention,
        observer_gain=_shown(K0), observer_form=ctl.get("observer_form", "error"),
        alpha=ExactNumber(_positive(ctl["alpha"], "controller.alpha")),
        lam=ExactNumber(_positive(ctl["lambda"], "controller.lambda")),
        gamma=_shown(_positive(g, f"controller.gamma[{i}]") for i, g in enumerate(ctl["gamma"])),
        Q0=_q0_matrix(ctl.get("Q0"), n), compensation=bool(ctl.get("compensation", True)),
    )


def _shown(values) -> tuple:
    """Exact numbers that print as decimals (:class:`fuzzyhinf.exact.ExactNumber`), as a tuple."""
    return tuple(ExactNumber(v) for v in values)


def _adaptation_fields(ad: dict, size_f: int, size_g: int) -> dict:
    """The :class:`Design` fields read from ``adaptation`` (spec §6; v2 defaults)."""
    return dict(
        theta_f0=_theta0(ad["theta_f0"], size_f, "adaptation.theta_f0"),
        theta_g0=_theta0(ad["theta_g0"], size_g, "adaptation.theta_g0"),
        M_f=_positive_float(ad["M_f"], "adaptation.M_f"), M_g=_positive_float(ad["M_g"], "adaptation.M_g"),
        epsilon=_positive_float(ad["epsilon"], "adaptation.epsilon"),
        g_regressor=ad.get("g_regressor", G_REGRESSOR_DEFAULT),
        step_projection=bool(ad.get("step_projection", True)),
    )


def _reference(sim: dict) -> dict:
    """``simulation.reference`` with float values (a step of 1 when absent)."""
    reference = dict(sim.get("reference", {"kind": "step", "value": 1}))
    for key in list(reference):
        if key != "kind":
            reference[key] = _float(reference[key], f"simulation.reference.{key}")
    if reference["kind"] == "step":
        reference.setdefault("value", 1.0)
    for key in {"step": ("value",), "sine": ("amplitude", "omega")}[reference["kind"]]:
        if key not in reference:
            raise DesignError(f"simulation.reference.{key}", None,
                              f"a number (required for a {reference['kind']} reference)")
    return reference


def _simulation_fields(doc: dict) -> dict:
    """The :class:`Design` fields read from ``simulation`` (horizon and step checked)."""
    n, m, sim = int(doc["n"]), int(doc["m"]), doc["simulation"]
    dt = _positive_float(sim["dt"], "simulation.dt")
    T = _positive_float(sim["T"], "simulation.T")
    if T < dt:
        raise DesignError("simulation.T", sim["T"], f"a horizon of at least one step dt = {dt}")
    if T / dt > MAX_STEPS:
        raise DesignError("simulation.T", sim["T"], f"at most MAX_STEPS = 2**53 RK4 steps of dt = {dt:g} s "
                          f"(T/dt = {T / dt:.4g})")
    if sim.get("sampling") and "period" in sim["sampling"]:
        period_within_horizon(sim["sampling"]["period"], T, "simulation.sampling.period")
    sample_steps(sim.get("sampling"), dt)
    if "tau" in doc.get("cases", {}).get("delay", {}):
        whole_steps(doc["cases"]["delay"]["tau"], dt, "cases.delay.tau", "an input delay")
    return dict(
        dt=dt, T=T,
        x0=_float_vector(doc, ["simulation", "x0"], n, "the initial plant state x(0)"),
        xhat0=_float_vector(doc, ["simulation", "xhat0"], n, "the initial observer state x̂(0)"),
        u0=_initial_inputs(doc, m),
        reference=_reference(sim),
        divergence_bound=_positive_float(sim.get("divergence_bound", 1e6), "simulation.divergence_bound"),
    )


def _initial_inputs(doc: dict, m: int) -> np.ndarray:
    """``simulation.u0``, shape (m,): the initial input chain ū(0) (zeros when absent)."""
    u0 = doc["simulation"].get("u0")
    if u0 is None:
        return np.zeros(m)
    if m == 0 and len(u0):
        raise DesignError("simulation.u0", u0, "no entries, [] or no u0 field: with m = 0 there is no "
                          "input chain ū (u = v is the control law's output, not a state)")
    return _float_vector(doc, ["simulation", "u0"], m, "the initial (u, ..., u^(m-1)), one per input-chain state")


def whole_steps(value: Any, dt: float, field: str, what: str) -> int:
    """``value / dt`` as a positive integer (to 1e-9 relative), else a DesignError naming ``field``.

    The message gives the value, dt and the nearest multiples of dt; for a
    value shorter than one step, that the shortest multiple is dt itself.
    """
    seconds = _positive_float(value, field)
    ratio = seconds / dt
    if not math.isfinite(ratio):
        raise DesignError(field, value, f"{what} that is an integer multiple of dt = {dt:g} s "
                          f"(this one is {ratio:g} steps)")
    q = int(round(ratio))
    if q < 1 or abs(ratio - q) > 1e-9 * max(1.0, ratio):
        if ratio < 1:
            raise DesignError(field, value, f"{what} that is an integer multiple of dt = {dt:g} s; "
                              f"{seconds:g} s is shorter than one step (the shortest multiple is dt itself)")
        lower, upper = math.floor(ratio) * dt, math.ceil(ratio) * dt
        raise DesignError(field, value, f"{what} that is an integer multiple of dt = {dt:g} s "
                          f"(nearest multiples: {lower:.12g} s and {upper:.12g} s)")
    return q


def period_within_horizon(value: Any, T: float, field: str) -> float:
    """A sample period in s, refused (DesignError naming ``field``) when it is longer than the horizon T.

    A sampled-data controller whose period exceeds T never samples again
    within the run: it would hold its first reading to the end, and the
    metrics would describe no control at all.
    """
    seconds = _positive_float(value, field)
    if seconds > T * (1 + 1e-12):
        raise DesignError(field, value, f"a sample period no longer than the horizon T = {T:g} s (a longer one "
                          f"never samples within the run: the controller would hold its first reading to the end)")
    return seconds


def sample_steps(sampling: Any, dt: float) -> int:
    """RK4 steps per sample period of ``simulation.sampling`` (spec §14); 0 when absent (continuous)."""
    if not sampling or "period" not in sampling:
        return 0
    return whole_steps(sampling["period"], dt, "simulation.sampling.period", "a sample period")


def _checked_cases(doc: dict) -> dict:
    """A copy of ``cases`` (spec §8) after checking every number in it."""
    cases = doc.get("cases", {})
    for cname, params in cases.items():
        for key, value in params.items():
            if key != "on_loss":
                _float(value, f"cases.{cname}.{key}")
    if "data_loss" in cases:
        p = _exact(cases["data_loss"]["arrival_probability"], "cases.data_loss.arrival_probability")
        if not 0 <= p <= 1:
            raise DesignError("cases.data_loss.arrival_probability", cases["data_loss"]["arrival_probability"],
                              "a probability in [0, 1]")
    if "sensitivity" in cases:
        _positive(cases["sensitivity"]["factor"], "cases.sensitivity.factor")
    if "saturation" in cases:
        sat = cases["saturation"]
        if not _exact(sat["u_min"], "cases.saturation.u_min") < _exact(sat["u_max"], "cases.saturation.u_max"):
            raise DesignError("cases.saturation.u_max", sat["u_max"], f"a bound u_max > u_min = {sat['u_min']}")
    if "h" in cases.get("backlash", {}):
        _positive_float(cases["backlash"]["h"], "cases.backlash.h")
    return copy.deepcopy(cases)


def _validated_document(document: Any, valid: frozenset = frozenset()) -> dict:
    """A deep copy of ``document`` that satisfies the JSON Schema (else the best :class:`DesignError`);
    the top-level sections named in ``valid`` are known to satisfy theirs (see :func:`_validator`)."""
    jsonschema = _jsonschema()

    if not isinstance(document, Mapping):
        raise DesignError("", document, "a JSON object (a design document)")
    doc = copy.deepcopy(dict(document))
    _check_finite(doc, [])
    errors = sorted(_validator(valid).iter_errors(doc),
                    key=lambda e: (len(list(e.absolute_path)), list(map(str, e.absolute_path))))
    if errors:
        raise _schema_error(jsonschema.exceptions.best_match(errors))
    return doc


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
    doc = _validated_document(document, _valid_sections)
    n, m = int(doc["n"]), int(doc["m"])
    ctl = _controller_fields(doc)
    fuzzy_fields = _fuzzy_fields(doc, ctl["kind"])
    fuzzy_inputs, g_inputs = _partitions(doc, ctl["kind"])
    _check_rule_count(doc, ctl["kind"], fuzzy_inputs, g_inputs)
    per_rule = (n + m + 1) if ctl["kind"] == "oiaftsfc" else 1
    size_f = rule_count(fuzzy_inputs) * per_rule
    size_g = (rule_count(g_inputs) if g_inputs is not None else rule_count(fuzzy_inputs)) * per_rule
    sim = _simulation_fields(doc)
    design = Design(
        name=doc["name"], plant_model=_plant_model(doc, ctl["kind"], fuzzy_inputs, g_inputs, sim["u0"]),
        plant_params={k: _float(v, f"plant.params.{k}") for k, v in doc["plant"].get("params", {}).items()},
        n=n, m=m, **ctl, fuzzy_inputs=fuzzy_inputs, g_inputs=g_inputs, **fuzzy_fields,
        **_adaptation_fields(doc["adaptation"], size_f, size_g), **sim,
        cases=_checked_cases(doc), document=doc, source=source,
    )
    _check_projection_sets(design, doc["adaptation"])
    return design


#: Registry names of the expression plants already checked in this process, by their text,
#: parameter values and universes (:func:`_plant_model`; a sweep re-parses a design often).
_EXPRESSION_PLANTS: dict = {}


def _plant_model(doc: dict, kind: str, fuzzy_inputs: tuple, g_inputs: tuple | None, u0: np.ndarray) -> str:
    """``plant.model``; for a plant written in the file (``"expression"``) its registry name.

    An expression plant is parsed (:mod:`fuzzyhinf.expression`), registered
    (:func:`fuzzyhinf.plants.expression_plant`) and checked on the operating
    set: g > 0 and f, g finite on a grid over the universes of
    ``fuzzy.inputs`` (and of ``fuzzy.g_inputs`` when given), x_i on the
    universe of x̂_i and u^(j) on that of fuzzy input n + j; a variable without
    a universe (ū for the competitor, whose antecedents are x̂ only) is held
    at its initial value ``simulation.u0``.
    """
    n, m, plant = int(doc["n"]), int(doc["m"]), doc["plant"]
    if plant["model"].startswith("expression:"):  # the registry name of a file plant is not a model to write
        raise DesignError("plant.model", plant["model"], "'expression' (with plant.f and plant.g) or a registered "
                          "plant model; 'expression:<hash>' names a plant parsed in this process, not a model")
    if plant["model"] != "expression":
        for key in ("f", "g"):
            if key in plant:
                raise DesignError(f"plant.{key}", plant[key], f"no plant.{key} with model {plant['model']!r} "
                                  "(only a plant of model 'expression' is written in the file)")
        return plant["model"]
    for key in ("f", "g"):
        if key not in plant:
            raise DesignError(f"plant.{key}", None, f"a required field '{key}' (an expression) for model 'expression'")
    params = {k: _float(v, f"plant.params.{k}") for k, v in plant.get("params", {}).items()}
    grids = []
    for key, inputs in (("fuzzy.inputs", fuzzy_inputs), ("fuzzy.g_inputs", g_inputs)):
        if inputs is not None:
            axes = [(fi.lo, fi.hi) for fi in inputs[:n]]
            axes += [(inputs[n + j].lo, inputs[n + j].hi) if len(inputs) > n + j else float(u0[j]) for j in range(m)]
            grids.append((key, tuple(axes)))
    memo = json.dumps([plant["f"], plant["g"], n, m, list(params.items()), grids])
    if memo not in _EXPRESSION_PLANTS:
        from .expression import check_on_universes
        from .plants import expression_plant

        name, built = expression_plant(plant["f"], plant["g"], n, m, params)
        for key, axes in grids:
            held = any(isinstance(a, float) for a in axes)
            where = f"the universes of {key}" + (", ū held at simulation.u0" if held else "")
            check_on_universes(built, axes, {"plant.f": plant["f"], "plant.g": plant["g"]}, where)
        _EXPRESSION_PLANTS[memo] = name
    return _EXPRESSION_PLANTS[memo]


def _check_plant_order(model: str, n: int, m: int) -> None:
    """Refuse ``n`` or ``m`` other than a registered plant's own (an unregistered model is left to the build).

    Imports :mod:`fuzzyhinf.plants` (CasADi), so it runs only where a design is already refused (loading a
    design needs no CasADi); the closed loop checks the same when it is built.
    """
    from .plants import check_order, plant_order

    order = plant_order(model)
    if order is not None:
        check_order(model, order, n, m)


def projection_set_violation(epsilon, M_f, M_g, theta_f0, theta_g0, eps_indices) -> tuple | None:
    """The first rule of the projection sets of spec §6 that the values break, or None.

    The one definition of the rules (the design loader checks a design with
    it, an ensemble every row of its runs table):

    1. ``|b| = ε·sqrt(count) < M_g``, ``b`` holding ε on the ``count``
       components the ε rule applies to — the set has an interior and the
       step projection is defined; compared exactly, as ``ε²·count < M_g²``
       on the numbers as given (a float is the rational it holds);
    2. ``|θ_f(0)| ≤ M_f`` and 3. ``|θ_g(0)| ≤ M_g`` — the projection keeps the
       parameters in their balls only when they start there;
    4. ``θ_g,i(0) ≥ ε`` on those components — ĝ(0) above the lower bound.

    Parameters
    ----------
    epsilon, M_f, M_g : number (float, Fraction or sympy Rational)
    theta_f0, theta_g0 : ndarray
        θ_f(0) and θ_g(0).
    eps_indices : ndarray of int
        The components of θ_g the ε rule applies to (:meth:`Design.epsilon_indices`).

    Returns
    -------
    (field, expected) or None
        The design field at fault (``"adaptation.theta_f0"``,
        ``"adaptation.theta_g0"``, ``"adaptation.epsilon"``) and what it should be.
    """
    count = int(np.size(eps_indices))
    e, m = Fraction(epsilon), Fraction(M_g)
    if not e * e * count < m * m:
        return ("adaptation.epsilon", f"ε·sqrt({count}) < adaptation.M_g = {float(M_g):g}: the vector b holding ε "
                f"on the {count} components of θ_g the ε rule applies to has |b| = "
                f"{float(epsilon) * math.sqrt(count):.6g}, which must lie strictly inside the M_g ball "
                "(docs/design-files.md); "
                "lower epsilon or raise M_g")
    nf, ng = float(np.linalg.norm(theta_f0)), float(np.linalg.norm(theta_g0))
    if nf > float(M_f):
        return ("adaptation.theta_f0", f"θ_f(0) inside the projection ball |θ_f| ≤ M_f = {float(M_f):g} "
                f"(|θ_f(0)| = {nf:.6g} over {np.size(theta_f0)} components); lower theta_f0 or raise M_f")
    if ng > float(M_g):
        return ("adaptation.theta_g0", f"θ_g(0) inside the projection ball |θ_g| ≤ M_g = {float(M_g):g} "
                f"(|θ_g(0)| = {ng:.6g} over {np.size(theta_g0)} components); lower theta_g0 or raise M_g")
    low = np.asarray(theta_g0)[np.asarray(eps_indices, int)]
    if low.size and low.min() < float(epsilon):
        return ("adaptation.theta_g0", f"every θ_g,i(0) ≥ ε = {float(epsilon):g} (smallest is {low.min():g}): "
                "ĝ(0) must start positive, above the projection's lower bound")
    return None


def _check_projection_sets(design: Design, ad: Mapping) -> None:
    """:func:`projection_set_violation` of a design (ε and M_g exactly as written)."""
    found = projection_set_violation(_exact(ad["epsilon"], "adaptation.epsilon"), design.M_f,
                                     _exact(ad["M_g"], "adaptation.M_g"), design.initial_theta_f(),
                                     design.initial_theta_g(), design.epsilon_indices())
    if found is not None:
        field, expected = found
        raise DesignError(field, ad[field.split(".")[1]], expected)


def _check_finite(value: Any, path: list) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise DesignError(_path(path), value, "a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, path + [k])
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, path + [i])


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
        doc = _loads(text)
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
    """Case G of spec §8: every component of K, K0, γ, and α, λ times ``factor``.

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
    f = _exact(factor, "factor")
    if f <= 0:
        raise DesignError("factor", factor, "a number > 0")
    ctl = design.document["controller"]

    def scale(v, name):
        return to_json_number(_exact(v, name) * f)

    changes = {"controller": {
        "K": [scale(v, f"controller.K[{i}]") for i, v in enumerate(ctl["K"])],
        "K0": [scale(v, f"controller.K0[{i}]") for i, v in enumerate(ctl["K0"])],
        "gamma": [scale(v, f"controller.gamma[{i}]") for i, v in enumerate(ctl["gamma"])],
        "alpha": scale(ctl["alpha"], "controller.alpha"),
        "lambda": scale(ctl["lambda"], "controller.lambda"),
    }}
    return design.with_changes(changes)
