"""A design's fields read and checked, section by section (format ``fuzzyhinf.design/1``).

Every number is read exactly from its decimal text (:func:`exact_value`), then
as float64 where the simulation needs it (:func:`float_value`).  One function
per section builds the :class:`~fuzzyhinf.design.Design` fields of that
section (:func:`controller_fields`, :func:`fuzzy_fields`, :func:`partitions`,
:func:`adaptation_fields`, :func:`simulation_fields`, :func:`checked_cases`,
:func:`plant_model`), each raising a :class:`~fuzzyhinf.errors.DesignError`
that names the field, the value and what was expected.  The step rules
(:func:`whole_steps`, :func:`period_within_horizon`, :func:`sample_steps`)
are shared with the options of :func:`fuzzyhinf.simulate`.
"""
from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from .design_json import REAL_EXPECTED, DecimalText, json_path
from .errors import DesignError, short_repr
from .exact import ExactNumber
from .memo import LRU

__all__ = ["G_REGRESSOR_DEFAULT", "MAX_STEPS", "Footprint", "FuzzyInput", "exact_value", "float_value",
           "to_json_number", "positive_value", "positive_float", "check_horizon", "whole_steps",
           "period_within_horizon", "sample_steps", "controller_fields",
           "fuzzy_fields", "partitions", "adaptation_fields", "simulation_fields", "checked_cases", "plant_model",
           "check_plant_order", "EXPRESSION_PLANTS_KEPT"]

#: ``adaptation.g_regressor`` when the file does not say (docs/equations.md §6: the filtered product L⁻¹(s)(ξ_g v)).
G_REGRESSOR_DEFAULT = "filtered_product"


#: Largest number of RK4 steps ``round(T/dt)`` a design may ask for: beyond 2**53 the step
#: counter and ``t = k·dt`` are no longer exact in float64.  (The grid points and memory of an
#: actual run are limited by :func:`fuzzyhinf.simulate`.)
MAX_STEPS = 2**53


def exact_value(value: Any, field: str):
    """The exact value (a Fraction) of a design number, read by :func:`fuzzyhinf.exact.as_rational`.

    A JSON number is read from the decimal text it was written as; a value
    that is not a number is a :class:`DesignError` naming ``field``.
    """
    from .exact import as_rational

    text = value.text if isinstance(value, DecimalText) else value
    try:
        exact = as_rational(text, field)
    except (ValueError, TypeError):
        raise DesignError(field, value, REAL_EXPECTED) from None
    try:
        finite = math.isfinite(float(exact))
    except OverflowError:
        finite = False
    if not finite:  # e.g. "1e400": exact, but every float use would be inf
        raise DesignError(field, value, f"a number of magnitude at most {np.finfo(float).max:.4g} (float64)")
    return exact


def float_value(value: Any, field: str) -> float:
    """A design number as float64 (finite: :func:`exact_value` refuses magnitudes beyond float64)."""
    return float(exact_value(value, field))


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
    """The footprint of uncertainty of one input's sets (docs/equations.md §3.1, ``fuzzy.inputs[j].fou``).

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
    """One input of the zero-order TS grid (docs/equations.md §3).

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
        width the type-1 twin (the competitor, docs/equations.md §11) uses.
    fou : Footprint or None
        The footprint of uncertainty (interval type-2 systems only, docs/equations.md §3.1).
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


def _vector(doc: dict, path: list, length: int | None, what: str) -> tuple:
    """The exact entries of the list at ``path`` (of ``length`` entries when given)."""
    value = doc
    for p in path:
        value = value[p]
    name = json_path(path)
    if length is not None and len(value) != length:
        raise DesignError(name, value, f"{length} entries ({what})")
    return tuple(exact_value(v, f"{name}[{i}]") for i, v in enumerate(value))


def _float_vector(doc: dict, path: list, length: int, what: str) -> np.ndarray:
    """:func:`_vector` as float64, shape (length,), each entry finite."""
    name = json_path(path)
    values = _vector(doc, path, length, what)
    return np.array([float_value(v, f"{name}[{i}]") for i, v in enumerate(values)])


def _positive(value: Any, name: str, *, allow_zero: bool = False):
    """The exact value of a number that must be > 0 (>= 0 with ``allow_zero``)."""
    r = exact_value(value, name)
    if r < 0 or (r == 0 and not allow_zero):
        raise DesignError(name, value, "a number >= 0" if allow_zero else "a number > 0")
    return r


def _positive_float(value: Any, name: str) -> float:
    """A number > 0 as a finite float64 that is > 0 too (``"1e-400"`` would round to 0)."""
    _positive(value, name)
    x = float_value(value, name)
    if x <= 0:
        raise DesignError(name, value, f"a number > 0 of magnitude at least {np.finfo(float).tiny:.4g} (float64)")
    return x


def positive_value(value: Any, field: str):
    """The exact value (a Fraction) of a number that must be > 0, as ``controller.alpha``, ``lambda`` and
    ``gamma`` are read; else a :class:`DesignError` naming ``field``."""
    return _positive(value, field)


def positive_float(value: Any, field: str) -> float:
    """A number > 0 as a float64 > 0, as ``simulation.T``, ``dt`` and ``divergence_bound`` are read; else a
    :class:`DesignError` naming ``field``."""
    return _positive_float(value, field)


def check_horizon(T: float, dt: float, field: str, value: Any) -> None:
    """Refuse a horizon ``T`` (s) shorter than one step ``dt`` or of more than :data:`MAX_STEPS` steps.

    A :class:`DesignError` naming ``field`` (``"simulation.T"``, or the option ``"T"``) with ``value``.
    """
    if T < dt:
        raise DesignError(field, value, f"a horizon of at least one step dt = {dt}")
    if T / dt > MAX_STEPS:
        raise DesignError(field, value, f"at most MAX_STEPS = 2**53 RK4 steps of dt = {dt:g} s "
                          f"(T/dt = {T / dt:.4g})")


def _fuzzy_inputs(items: list, base: str, fuzzy_type: str = "type1") -> tuple:
    """The :class:`FuzzyInput` of each entry of ``fuzzy.inputs`` (or ``fuzzy.g_inputs``)."""
    out = []
    for i, item in enumerate(items):
        name = f"{base}[{i}]"
        lo = float_value(item["range"][0], f"{name}.range[0]")
        hi = float_value(item["range"][1], f"{name}.range[1]")
        if not hi > lo and item["sets"] > 1:
            raise DesignError(f"{name}.range", item["range"], "[lo, hi] with lo < hi")
        width = _positive_float(item["width"], f"{name}.width")
        fou = _footprint(item.get("fou"), f"{name}.fou", fuzzy_type)
        out.append(FuzzyInput(item["name"], lo, hi, int(item["sets"]), width, fou))
    return tuple(out)


def _footprint(fou: Mapping | None, name: str, fuzzy_type: str) -> Footprint | None:
    """The :class:`Footprint` of one input (docs/equations.md §3.1): required under ``interval_type2``, refused under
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
        return Footprint("mean", spread=float_value(fou["spread"], f"{name}.spread"))
    lower = _positive_float(fou["lower"], f"{name}.lower")
    upper = _positive_float(fou["upper"], f"{name}.upper")
    if exact_value(fou["lower"], f"{name}.lower") > exact_value(fou["upper"], f"{name}.upper"):
        raise DesignError(f"{name}.lower", fou["lower"], f"a lower width δ_lo <= the upper width "
                          f"fou.upper = {short_repr(fou['upper'])} (the lower membership lies under the upper)")
    return Footprint("width", lower=lower, upper=upper)


def fuzzy_fields(doc: dict, kind: str) -> dict:
    """``fuzzy_type``, ``type_reduction``, ``bmm_weight`` of the :class:`Design` (docs/equations.md §3.1), checked."""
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
    eta = exact_value(weight, "fuzzy.bmm_weight")
    if not 0 <= eta <= 1:
        raise DesignError("fuzzy.bmm_weight", weight, "a BMM weight η in [0, 1]")
    return dict(fuzzy_type=fuzzy_type, type_reduction=fz.get("type_reduction", "nie_tan"),
                bmm_weight=float_value(weight, "fuzzy.bmm_weight"))


def partitions(doc: dict, kind: str) -> tuple:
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
            check_plant_order(doc["plant"]["model"], n, m)  # a wrong m (or n) is the cause to name first
            raise DesignError(f"fuzzy.{key}", [fi.name for fi in inputs], f"{want} inputs ({what})")
        out.append(inputs)
    return tuple(out)



def _theta0(value: Any, size: int, name: str):
    """An initial θ: a float, or for a list an array of ``size`` entries."""
    if isinstance(value, list):
        if len(value) != size:
            raise DesignError(name, value, f"a number or a list of M = {size} numbers (one per rule)")
        return np.array([float_value(v, f"{name}[{i}]") for i, v in enumerate(value)])
    return float_value(value, name)


def _q0_matrix(Q0: Any, n: int) -> np.ndarray:
    """``controller.Q0`` as a symmetric positive definite (n, n) array (identity when null)."""
    if Q0 is None:
        return np.eye(n)
    if len(Q0) != n or any(len(row) != n for row in Q0):
        raise DesignError("controller.Q0", Q0, f"null or an {n}×{n} matrix (list of {n} rows)")
    Q0m = np.array([[float_value(x, f"controller.Q0[{i}][{j}]") for j, x in enumerate(row)]
                    for i, row in enumerate(Q0)])
    if not np.allclose(Q0m, Q0m.T, rtol=0, atol=1e-12 * max(1.0, np.abs(Q0m).max())):
        raise DesignError("controller.Q0", Q0, "a symmetric matrix")
    if np.linalg.eigvalsh(Q0m).min() <= 0:
        raise DesignError("controller.Q0", Q0, "a positive definite matrix")
    return Q0m


def controller_fields(doc: dict) -> dict:
    """The :class:`Design` fields read from ``controller`` (gains exact; K0 made realisable, docs/equations.md §5)."""
    from .linear import paper_to_realizable_gain

    n, ctl = int(doc["n"]), doc["controller"]
    K = _vector(doc, ["controller", "K"], n, "K = (k_n, ..., k_1), one per state")
    K0w = _vector(doc, ["controller", "K0"], n, "K0, one per state")
    convention = ctl.get("observer_convention", "realizable")
    K0 = paper_to_realizable_gain(K, K0w) if convention == "paper" else K0w
    return dict(
        kind=ctl.get("kind", "ohinf"), K=_shown(K), K0_written=_shown(K0w), observer_convention=convention,
        observer_gain=_shown(K0), observer_form=ctl.get("observer_form", "error"),
        alpha=ExactNumber(positive_value(ctl["alpha"], "controller.alpha")),
        lam=ExactNumber(positive_value(ctl["lambda"], "controller.lambda")),
        gamma=_shown(positive_value(g, f"controller.gamma[{i}]") for i, g in enumerate(ctl["gamma"])),
        Q0=_q0_matrix(ctl.get("Q0"), n), compensation=bool(ctl.get("compensation", True)),
    )


def _shown(values) -> tuple:
    """Exact numbers that print as decimals (:class:`fuzzyhinf.exact.ExactNumber`), as a tuple."""
    return tuple(ExactNumber(v) for v in values)


def adaptation_fields(ad: dict, size_f: int, size_g: int) -> dict:
    """The :class:`Design` fields read from ``adaptation`` (docs/equations.md §6; v2 defaults)."""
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
            reference[key] = float_value(reference[key], f"simulation.reference.{key}")
    if reference["kind"] == "step":
        reference.setdefault("value", 1.0)
    for key in {"step": ("value",), "sine": ("amplitude", "omega")}[reference["kind"]]:
        if key not in reference:
            raise DesignError(f"simulation.reference.{key}", None,
                              f"a number (required for a {reference['kind']} reference)")
    return reference


def simulation_fields(doc: dict) -> dict:
    """The :class:`Design` fields read from ``simulation`` (horizon and step checked)."""
    n, m, sim = int(doc["n"]), int(doc["m"]), doc["simulation"]
    dt = positive_float(sim["dt"], "simulation.dt")
    T = positive_float(sim["T"], "simulation.T")
    check_horizon(T, dt, "simulation.T", sim["T"])
    if sim.get("sampling") and "period" in sim["sampling"]:
        period_within_horizon(sim["sampling"]["period"], T, "simulation.sampling.period")
    sample_steps(sim.get("sampling"), dt)
    if "tau" in doc.get("cases", {}).get("delay", {}):
        whole_steps(doc["cases"]["delay"]["tau"], dt, "cases.delay.tau", "an input delay")
    return dict(
        dt=dt, T=T,
        x0=_float_vector(doc, ["simulation", "x0"], n, "the initial plant state x(0)"),
        xhat0=_initial_estimate(doc, n),
        u0=_initial_inputs(doc, m),
        reference=_reference(sim),
        divergence_bound=positive_float(sim.get("divergence_bound", 1e6), "simulation.divergence_bound"),
    )


def _initial_estimate(doc: dict, n: int) -> np.ndarray:
    """``simulation.xhat0``, shape (n,); shape (0,) for the controllers without an observer (pid, fl,
    docs/equations.md §15), which refuse the field."""
    kind = doc["controller"].get("kind", "ohinf")
    if kind in ("pid", "fl"):
        if "xhat0" in doc["simulation"]:
            raise DesignError("simulation.xhat0", doc["simulation"]["xhat0"], f"no xhat0 for controller.kind "
                              f"{kind!r} (it has no observer; {'it feeds back the true state x' if kind == 'fl' else 'it feeds back the measured error'})")
        return np.zeros(0)
    return _float_vector(doc, ["simulation", "xhat0"], n, "the initial observer state x̂(0)")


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
    """RK4 steps per sample period of ``simulation.sampling`` (docs/equations.md §14); 0 when absent (continuous)."""
    if not sampling or "period" not in sampling:
        return 0
    return whole_steps(sampling["period"], dt, "simulation.sampling.period", "a sample period")


def checked_cases(doc: dict) -> dict:
    """A copy of ``cases`` (docs/equations.md §8) after checking every number in it."""
    cases = doc.get("cases", {})
    for cname, params in cases.items():
        for key, value in params.items():
            if key != "on_loss":
                float_value(value, f"cases.{cname}.{key}")
    if "data_loss" in cases:
        p = exact_value(cases["data_loss"]["arrival_probability"], "cases.data_loss.arrival_probability")
        if not 0 <= p <= 1:
            raise DesignError("cases.data_loss.arrival_probability", cases["data_loss"]["arrival_probability"],
                              "a probability in [0, 1]")
    if "sensitivity" in cases:
        _positive(cases["sensitivity"]["factor"], "cases.sensitivity.factor")
    if "saturation" in cases:
        sat = cases["saturation"]
        if not exact_value(sat["u_min"], "cases.saturation.u_min") < exact_value(sat["u_max"], "cases.saturation.u_max"):
            raise DesignError("cases.saturation.u_max", sat["u_max"], f"a bound u_max > u_min = {sat['u_min']}")
    if "h" in cases.get("backlash", {}):
        _positive_float(cases["backlash"]["h"], "cases.backlash.h")
    return copy.deepcopy(cases)


#: How many checked expression plants :func:`plant_model` remembers (the least recently used is
#: checked again when it comes back).
EXPRESSION_PLANTS_KEPT = 64
#: Registry names of the expression plants checked in this process, by their text, parameter values
#: and universes (:func:`plant_model`; a sweep re-parses a design often).
_EXPRESSION_PLANTS = LRU(EXPRESSION_PLANTS_KEPT)


def plant_model(doc: dict, kind: str, fuzzy_inputs: tuple, g_inputs: tuple | None, u0: np.ndarray) -> str:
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
    params = {k: float_value(v, f"plant.params.{k}") for k, v in plant.get("params", {}).items()}
    grids = []
    for key, inputs in (("fuzzy.inputs", fuzzy_inputs), ("fuzzy.g_inputs", g_inputs)):
        if inputs is not None:
            axes = [(fi.lo, fi.hi) for fi in inputs[:n]]
            axes += [(inputs[n + j].lo, inputs[n + j].hi) if len(inputs) > n + j else float(u0[j]) for j in range(m)]
            grids.append((key, tuple(axes)))
    memo = json.dumps([plant["f"], plant["g"], n, m, list(params.items()), grids])
    return _EXPRESSION_PLANTS.get(memo, lambda: _checked_expression_plant(plant, n, m, params, grids))


def _checked_expression_plant(plant: dict, n: int, m: int, params: dict, grids: list) -> str:
    """Register the plant of ``plant.f``, ``plant.g`` and check it on each grid of ``grids``; its registry name."""
    from .expression import check_on_universes
    from .plants import expression_plant

    name, built = expression_plant(plant["f"], plant["g"], n, m, params)
    for key, axes in grids:
        held = any(isinstance(a, float) for a in axes)
        where = f"the universes of {key}" + (", ū held at simulation.u0" if held else "")
        check_on_universes(built, axes, {"plant.f": plant["f"], "plant.g": plant["g"]}, where)
    return name


def check_plant_order(model: str, n: int, m: int) -> None:
    """Refuse ``n`` or ``m`` other than a registered plant's own (an unregistered model is left to the build).

    Imports :mod:`fuzzyhinf.plants` (CasADi), so it runs only where a design is already refused (loading a
    design needs no CasADi); the closed loop checks the same when it is built.
    """
    from .plants import check_order, plant_order

    order = plant_order(model)
    if order is not None:
        check_order(model, order, n, m)
