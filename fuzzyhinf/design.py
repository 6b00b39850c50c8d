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
import threading
from dataclasses import dataclass, field
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import jsonschema
import numpy as np
import sympy

from .files import atomic_write_text
from .fuzzy import first_order_constant_indices
from .linear import paper_to_realizable_gain
from .spr import as_rational

__all__ = [
    "FORMAT",
    "DesignError",
    "FuzzyInput",
    "Design",
    "design_schema",
    "load_design",
    "parse_design",
    "save_design",
    "sensitivity_variant",
    "to_json_number",
]

FORMAT = "fuzzyhinf.design/1"


class DesignError(ValueError):
    """A design document that cannot be used.

    Attributes
    ----------
    field : str
        Dotted path of the offending field (``"controller.K[1]"``), or ``""``
        for the whole document.
    value : object
        The offending value as it was read.
    expected : str
        What the field should hold.
    """

    def __init__(self, field: str, value: Any, expected: str):
        self.field = field
        self.value = value
        self.expected = expected
        where = f"field '{field}'" if field else "design"
        shown = _show(value)
        super().__init__(f"{where}: got {shown}; expected {expected}")


def _show(value: Any) -> str:
    text = json.dumps(value, default=str) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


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


def _loads(text: str) -> Any:
    return json.loads(text, parse_float=_DecimalText, parse_constant=_reject_constant)


def design_schema() -> dict:
    """The JSON Schema of ``fuzzyhinf.design/1`` as a dict."""
    with resources.files("fuzzyhinf.schema").joinpath("design-1.json").open("r", encoding="utf-8") as fh:
        return json.load(fh)


_VALIDATOR = None


def _validator() -> jsonschema.protocols.Validator:
    global _VALIDATOR
    if _VALIDATOR is None:
        schema = design_schema()
        cls = jsonschema.validators.validator_for(schema)
        cls.check_schema(schema)
        _VALIDATOR = cls(schema)
    return _VALIDATOR


def _path(parts) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


_REAL = "a finite number or a string holding a decimal or a ratio such as '0.01' or '1/3'"


def _schema_error(err: jsonschema.ValidationError) -> DesignError:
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
    return DesignError(path, err.instance, err.message)


def _exact(value: Any, field: str) -> sympy.Rational:
    if isinstance(value, bool):
        raise DesignError(field, value, _REAL)
    if isinstance(value, _DecimalText):
        value = value.text
    if isinstance(value, float) and not math.isfinite(value):
        raise DesignError(field, value, "a finite number")
    try:
        return as_rational(value, field)
    except (ValueError, TypeError):
        raise DesignError(field, value, _REAL) from None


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
    r = sympy.Rational(value) if not isinstance(value, Fraction) else sympy.Rational(value.numerator, value.denominator)
    if r.q == 1:
        return int(r.p)
    q = int(r.q)
    while q % 2 == 0:
        q //= 2
    while q % 5 == 0:
        q //= 5
    if q == 1:
        f = float(r)
        if sympy.Rational(repr(f)) == r:
            return f
    return f"{r.p}/{r.q}"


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
        Gaussian width ``δ_j`` (same unit as the input).
    """

    name: str
    lo: float
    hi: float
    sets: int
    width: float

    @property
    def centres(self) -> np.ndarray:
        """Centres ``c_j``, shape (sets,) (the midpoint when ``sets == 1``)."""
        if self.sets == 1:
            return np.array([0.5 * (self.lo + self.hi)])
        return np.linspace(self.lo, self.hi, self.sets)


@dataclass(frozen=True, eq=False)
class Design:
    """A validated design (spec §4–§10).  Build it with :func:`load_design`.

    Exact gains are sympy Rationals read from the decimal text of the file;
    the ``*_array`` properties give float64 arrays for simulation.

    Attributes
    ----------
    name : str
    plant_model : str
        Name of a registered plant (``"trolley"``, ``"third_order"``).
    plant_params : dict of str to float
    n, m : int
        Plant order and order of the highest input derivative.
    kind : {"ohinf", "oiaftsfc"}
        The proposed controller or the first-order TS competitor (spec §11).
    K : tuple of Rational
        State-feedback gain ``K = (k_n, ..., k_1)``.
    K0_written : tuple of Rational
        Observer gain as written in the file.
    observer_convention : {"paper", "realizable"}
        How ``K0_written`` is to be read (spec §5).
    observer_gain : tuple of Rational
        Realisable observer gain (``A2 = A0 - K0 Cᵀ``); equals ``K0_written``
        in the realisable convention, its conversion in the paper convention.
    observer_form : {"error", "model"}
    alpha : Rational
        ``L(s) = (s + α)^(n-1)``.
    lam : Rational
        H∞ parameter λ (``u_h = -ẽ1/λ``).
    gamma : tuple of Rational
        Adaptation gains ``(γ1, γ2)``.
    Q0 : ndarray, shape (n, n)
        Weight of the Lyapunov equation for ``P0`` (identity by default).
    compensation : bool
        Whether the compensation term ``u_s`` is applied.
    fuzzy_inputs : tuple of FuzzyInput
        Partition of ``z = (x̂1..x̂n, u, ..., u^(m-1))`` for f̂ (and ĝ).
    g_inputs : tuple of FuzzyInput or None
        A separate partition for ĝ, when the design gives one.
    theta_f0, theta_g0 : float or ndarray
        Initial consequents (a scalar means every component).
    M_f, M_g, epsilon : float
        Projection bounds ``|θ_f| ≤ M_f``, ``|θ_g| ≤ M_g``, ``θ_g,i ≥ ε``.
    g_regressor : {"spec", "filtered_product"}
        Regressor of the θ_g law: ``(L⁻¹(s) ξ_g)·v`` as spec §6 prints it, or
        ``L⁻¹(s)(ξ_g v)`` (see docs/simulation.md).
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
    theta_f0: Any
    theta_g0: Any
    M_f: float
    M_g: float
    epsilon: float
    g_regressor: str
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
        """Number of rules ``M = Π q_j`` of the f̂ partition."""
        return int(np.prod([fi.sets for fi in self.fuzzy_inputs]))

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
        inputs = self.g_inputs if self.g_inputs is not None else self.fuzzy_inputs
        return int(np.prod([fi.sets for fi in inputs])) * self._entries_per_rule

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

    def with_changes(self, changes: Mapping) -> "Design":
        """A new design from this one's document with ``changes`` merged in.

        ``changes`` is a nested mapping merged key by key into a copy of the
        document (a value replaces, a mapping merges); the result is validated
        again like a loaded file.
        """
        doc = copy.deepcopy(self.document)
        _merge(doc, changes)
        return parse_design(doc, source=self.source)

    def to_document(self) -> dict:
        """A deep copy of the JSON document of this design."""
        return copy.deepcopy(self.document)


def _merge(doc: dict, changes: Mapping) -> None:
    for k, v in changes.items():
        if isinstance(v, Mapping) and isinstance(doc.get(k), dict):
            _merge(doc[k], v)
        else:
            doc[k] = copy.deepcopy(v)


def _vector(doc: dict, path: list, length: int | None, what: str) -> tuple:
    value = doc
    for p in path:
        value = value[p]
    name = _path(path)
    if length is not None and len(value) != length:
        raise DesignError(name, value, f"{length} entries ({what})")
    return tuple(_exact(v, f"{name}[{i}]") for i, v in enumerate(value))


def _positive(value: Any, name: str, *, allow_zero: bool = False) -> sympy.Rational:
    r = _exact(value, name)
    if r < 0 or (r == 0 and not allow_zero):
        raise DesignError(name, value, "a number >= 0" if allow_zero else "a number > 0")
    return r


def _fuzzy_inputs(items: list, base: str) -> tuple:
    out = []
    for i, item in enumerate(items):
        name = f"{base}[{i}]"
        lo = float(_exact(item["range"][0], f"{name}.range[0]"))
        hi = float(_exact(item["range"][1], f"{name}.range[1]"))
        if not hi > lo and item["sets"] > 1:
            raise DesignError(f"{name}.range", item["range"], "[lo, hi] with lo < hi")
        width = float(_positive(item["width"], f"{name}.width"))
        out.append(FuzzyInput(item["name"], lo, hi, int(item["sets"]), width))
    return tuple(out)


def _theta0(value: Any, rules: int, name: str):
    if isinstance(value, list):
        if len(value) != rules:
            raise DesignError(name, value, f"a number or a list of M = {rules} numbers (one per rule)")
        return np.array([float(_exact(v, f"{name}[{i}]")) for i, v in enumerate(value)])
    return float(_exact(value, name))


def parse_design(document: Mapping, source: str | None = None) -> Design:
    """Validate a design document (a dict as read from JSON) and build a :class:`Design`.

    Parameters
    ----------
    document : mapping
        The JSON document (format ``fuzzyhinf.design/1``).
    source : str, optional
        Where it came from, for messages.

    Raises
    ------
    DesignError
        On the first violation found, naming the field, the value and what
        was expected.
    """
    if not isinstance(document, Mapping):
        raise DesignError("", document, "a JSON object (a design document)")
    doc = copy.deepcopy(dict(document))
    _check_finite(doc, [])
    errors = sorted(_validator().iter_errors(doc), key=lambda e: (len(list(e.absolute_path)), list(map(str, e.absolute_path))))
    if errors:
        best = jsonschema.exceptions.best_match(errors)
        raise _schema_error(best)

    n, m = int(doc["n"]), int(doc["m"])
    ctl = doc["controller"]
    kind = ctl.get("kind", "ohinf")
    K = _vector(doc, ["controller", "K"], n, "K = (k_n, ..., k_1), one per state")
    K0w = _vector(doc, ["controller", "K0"], n, "K0, one per state")
    convention = ctl.get("observer_convention", "realizable")
    if convention == "paper":
        K0 = paper_to_realizable_gain(K, K0w)
    else:
        K0 = K0w
    alpha = _positive(ctl["alpha"], "controller.alpha")
    lam = _positive(ctl["lambda"], "controller.lambda")
    gamma = tuple(_positive(g, f"controller.gamma[{i}]") for i, g in enumerate(ctl["gamma"]))
    Q0 = ctl.get("Q0")
    if Q0 is None:
        Q0m = np.eye(n)
    else:
        if len(Q0) != n or any(len(row) != n for row in Q0):
            raise DesignError("controller.Q0", Q0, f"null or an {n}×{n} matrix (list of {n} rows)")
        Q0m = np.array([[float(_exact(x, f"controller.Q0[{i}][{j}]")) for j, x in enumerate(row)]
                        for i, row in enumerate(Q0)])
        if not np.allclose(Q0m, Q0m.T, rtol=0, atol=1e-12 * max(1.0, np.abs(Q0m).max())):
            raise DesignError("controller.Q0", Q0, "a symmetric matrix")
        if np.linalg.eigvalsh(Q0m).min() <= 0:
            raise DesignError("controller.Q0", Q0, "a positive definite matrix")

    fz = doc["fuzzy"]
    fuzzy_inputs = _fuzzy_inputs(fz["inputs"], "fuzzy.inputs")
    g_inputs = _fuzzy_inputs(fz["g_inputs"], "fuzzy.g_inputs") if "g_inputs" in fz else None
    want = n if kind == "oiaftsfc" else n + m
    what = ("the competitor's antecedents x̂1..x̂n" if kind == "oiaftsfc"
            else "z = (x̂1..x̂n, u, ..., u^(m-1)), n + m inputs")
    if len(fuzzy_inputs) != want:
        raise DesignError("fuzzy.inputs", [fi.name for fi in fuzzy_inputs], f"{want} inputs ({what})")
    if g_inputs is not None and len(g_inputs) != want:
        raise DesignError("fuzzy.g_inputs", [fi.name for fi in g_inputs], f"{want} inputs ({what})")
    rules = int(np.prod([fi.sets for fi in fuzzy_inputs]))
    rules_g = int(np.prod([fi.sets for fi in (g_inputs or fuzzy_inputs)]))
    if kind == "oiaftsfc":
        rules, rules_g = rules * (n + m + 1), rules_g * (n + m + 1)

    ad = doc["adaptation"]
    theta_f0 = _theta0(ad["theta_f0"], rules, "adaptation.theta_f0")
    theta_g0 = _theta0(ad["theta_g0"], rules_g, "adaptation.theta_g0")
    M_f = float(_positive(ad["M_f"], "adaptation.M_f"))
    M_g = float(_positive(ad["M_g"], "adaptation.M_g"))
    eps = float(_positive(ad["epsilon"], "adaptation.epsilon"))
    if eps >= M_g:
        raise DesignError("adaptation.epsilon", ad["epsilon"], f"a lower bound ε < M_g = {M_g}")

    sim = doc["simulation"]
    dt = float(_positive(sim["dt"], "simulation.dt"))
    T = float(_positive(sim["T"], "simulation.T"))
    if T < dt:
        raise DesignError("simulation.T", sim["T"], f"a horizon of at least one step dt = {dt}")
    x0 = np.array([float(v) for v in _vector(doc, ["simulation", "x0"], n, "the initial plant state x(0)")])
    xhat0 = np.array([float(v) for v in _vector(doc, ["simulation", "xhat0"], n, "the initial observer state x̂(0)")])
    if "u0" in sim:
        u0 = np.array([float(v) for v in _vector(doc, ["simulation", "u0"], m, "the initial (u, ..., u^(m-1))")])
    else:
        u0 = np.zeros(m)
    reference = dict(sim.get("reference", {"kind": "step", "value": 1}))
    ref_fields = {"step": ("value",), "sine": ("amplitude", "omega")}[reference["kind"]]
    for key in list(reference):
        if key != "kind":
            reference[key] = float(_exact(reference[key], f"simulation.reference.{key}"))
    for key in ref_fields:
        if key not in reference:
            if reference["kind"] == "step" and key == "value":
                reference["value"] = 1.0
            else:
                raise DesignError(f"simulation.reference.{key}", None,
                                  f"a number (required for a {reference['kind']} reference)")
    bound = float(_positive(sim.get("divergence_bound", 1e6), "simulation.divergence_bound"))

    cases = doc.get("cases", {})
    for cname, params in cases.items():
        for key, value in params.items():
            if key != "on_loss":
                _exact(value, f"cases.{cname}.{key}")
    if "data_loss" in cases:
        p = _exact(cases["data_loss"]["arrival_probability"], "cases.data_loss.arrival_probability")
        if not 0 <= p <= 1:
            raise DesignError("cases.data_loss.arrival_probability", cases["data_loss"]["arrival_probability"],
                              "a probability in [0, 1]")
    if "sensitivity" in cases:
        _positive(cases["sensitivity"]["factor"], "cases.sensitivity.factor")

    design = Design(
        name=doc["name"], plant_model=doc["plant"]["model"],
        plant_params={k: float(_exact(v, f"plant.params.{k}")) for k, v in doc["plant"].get("params", {}).items()},
        n=n, m=m, kind=kind, K=K, K0_written=K0w, observer_convention=convention, observer_gain=K0,
        observer_form=ctl.get("observer_form", "error"), alpha=alpha, lam=lam, gamma=gamma, Q0=Q0m,
        compensation=bool(ctl.get("compensation", True)), fuzzy_inputs=fuzzy_inputs, g_inputs=g_inputs,
        theta_f0=theta_f0, theta_g0=theta_g0, M_f=M_f, M_g=M_g, epsilon=eps,
        g_regressor=ad.get("g_regressor", "spec"), dt=dt, T=T,
        x0=x0, xhat0=xhat0, u0=u0, reference=reference, divergence_bound=bound, cases=copy.deepcopy(cases),
        document=doc, source=source,
    )
    _check_initial_parameters(design, ad)
    return design


def _check_initial_parameters(design: Design, ad: Mapping) -> None:
    """θ_f(0) and θ_g(0) must start inside the projection sets of spec §6.

    The projection keeps the parameters in ``|θ_f| ≤ M_f``, ``|θ_g| ≤ M_g``,
    ``θ_g,i ≥ ε`` only when they start there (Wang's projection argument);
    a start outside is refused rather than silently pulled in.
    """
    thf, thg = design.initial_theta_f(), design.initial_theta_g()
    nf, ng = float(np.linalg.norm(thf)), float(np.linalg.norm(thg))
    if nf > design.M_f:
        raise DesignError("adaptation.theta_f0", ad["theta_f0"],
                          f"θ_f(0) inside the projection ball |θ_f| ≤ M_f = {design.M_f:g} "
                          f"(|θ_f(0)| = {nf:.6g} over {thf.size} components); lower theta_f0 or raise M_f")
    if ng > design.M_g:
        raise DesignError("adaptation.theta_g0", ad["theta_g0"],
                          f"θ_g(0) inside the projection ball |θ_g| ≤ M_g = {design.M_g:g} "
                          f"(|θ_g(0)| = {ng:.6g} over {thg.size} components); lower theta_g0 or raise M_g")
    low = thg[design.epsilon_indices()]
    if low.size and low.min() < design.epsilon:
        raise DesignError("adaptation.theta_g0", ad["theta_g0"],
                          f"every θ_g,i(0) ≥ ε = {design.epsilon:g} (smallest is {low.min():g}): "
                          "ĝ(0) must start positive, above the projection's lower bound")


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
        A JSON file of format ``fuzzyhinf.design/1``.

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        When the file cannot be read, is not JSON, or violates the schema or
        the dimensions; the message names the field and what was expected.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DesignError("", str(p), "an existing design file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DesignError("", str(p), f"a readable UTF-8 JSON file ({exc})") from None
    try:
        doc = _loads(text)
    except json.JSONDecodeError as exc:
        raise DesignError("", str(p), f"valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return parse_design(doc, source=str(p))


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
    doc = design.to_document() if isinstance(design, Design) else parse_design(design).to_document()
    text = json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
    return atomic_write_text(path, text)


def current_umask() -> int:
    """The process's umask (read by setting and restoring it, under a lock)."""
    with _UMASK_LOCK:
        umask = os.umask(0o022)
        os.umask(umask)
    return umask


_UMASK_LOCK = threading.Lock()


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
