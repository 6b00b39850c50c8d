"""The design fields of the baseline controllers (docs/equations.md §15), read and checked.

A baseline design (``controller.kind`` ``"pid"``, ``"smc"`` or ``"fl"``) has
no ``fuzzy`` and no ``adaptation`` section, and its ``controller`` section
holds only its own fields:

- ``pid``: ``controller.pid = {"kp", "ki", "kd", "tf", "tr", "anti_windup"}``
  (:class:`PIDGains`; ``tr`` for m ≥ 1 only, ``anti_windup`` optional);
- ``smc``: ``controller.smc = {"poles" | "coefficients", "k_linear",
  "k_switch", "boundary", "nominal"}`` (:class:`SlidingMode`) and
  ``controller.K0`` (realisable);
- ``fl``: ``controller.K``.

:func:`baseline_controller_fields` builds the :class:`~fuzzyhinf.design.Design`
fields of a baseline (the fuzzy controllers' fields get neutral values: no
rules, no θ, no α, λ, γ), :func:`check_baseline_sections` refuses the
sections and fields a kind does not have, naming them, and
:func:`keep_nominal` copies ``plant.params`` into ``controller.smc.nominal``
when the file leaves it out, so that the nominal model stays what the file
said when a run varies the plant (docs/equations.md §15.2).  :func:`sensitivity_document`
is case G for a baseline (docs/equations.md §15: the gains times the factor, time
constants and φ unchanged).  No CasADi here: the design loader stays light.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from .errors import DesignError, short_repr
from .exact import ExactNumber
from .kinds import BASELINE_KINDS

__all__ = ["AntiWindup", "PIDGains", "SlidingMode", "BASELINE_CONTROLLER_FIELDS", "check_baseline_sections",
           "keep_nominal", "baseline_controller_fields", "sliding_coefficients", "sensitivity_document",
           "SENSITIVITY_ENTRIES", "is_baseline"]

#: The fields of ``controller`` each baseline kind has (every other one is refused, naming it).
BASELINE_CONTROLLER_FIELDS = {"pid": ("kind", "pid"), "smc": ("kind", "smc", "K0", "observer_convention"),
                              "fl": ("kind", "K")}

#: What case G lowers for each baseline kind (docs/equations.md §15: "every gain named", time constants and φ
#: unchanged), as the design paths it scales.
SENSITIVITY_ENTRIES = {
    "pid": ("controller.pid.kp", "controller.pid.ki", "controller.pid.kd"),
    "smc": ("controller.K0", "controller.smc.coefficients", "controller.smc.k_linear", "controller.smc.k_switch"),
    "fl": ("controller.K",),
}


@dataclass(frozen=True)
class AntiWindup:
    """Back-calculation anti-windup of the PID (docs/equations.md §15.1): ``x_I' = e_y + (sat(u) − u)/(K_I T_t)``.

    Attributes
    ----------
    u_min, u_max : ExactNumber
        The actuator limits it assumes (unit of u), ``u_min < u_max``.
    tracking_time : ExactNumber
        ``T_t > 0``, s.
    """

    u_min: Any
    u_max: Any
    tracking_time: Any


@dataclass(frozen=True)
class PIDGains:
    """``controller.pid`` (docs/equations.md §15.1), exact numbers.

    Attributes
    ----------
    kp, ki, kd : ExactNumber
        ``K_P, K_I, K_D ≥ 0`` (K_I in 1/s, K_D in s, times the unit of u per unit of y).
    tf : ExactNumber
        Derivative filter time constant ``T_f > 0``, s.
    tr : ExactNumber or None
        Roll-off time constant ``T_r > 0``, s (m ≥ 1); None for m = 0.
    anti_windup : AntiWindup or None
    """

    kp: Any
    ki: Any
    kd: Any
    tf: Any
    tr: Any = None
    anti_windup: AntiWindup | None = None


@dataclass(frozen=True)
class SlidingMode:
    """``controller.smc`` (docs/equations.md §15.2), exact numbers.

    Attributes
    ----------
    coefficients : tuple of ExactNumber
        ``(c_1, ..., c_{n−1})`` of ``s = Σ c_i ê_i + ê_n``; the roots of
        ``z^{n−1} + c_{n−1} z^{n−2} + … + c_1`` are the sliding poles.
    poles : tuple of complex or None
        The sliding poles as the file gives them (None when it gives coefficients).
    k_linear, k_switch : ExactNumber
        ``k_l ≥ 0``, ``k_s ≥ 0``.
    boundary : ExactNumber
        ``φ > 0``.
    nominal : dict of str to float
        The nominal model's parameters as written (``controller.smc.nominal``;
        the plant's defaults fill the others when the loop is built).
    """

    coefficients: tuple
    poles: tuple | None
    k_linear: Any
    k_switch: Any
    boundary: Any
    nominal: dict


def _exact(value: Any, name: str):
    from .design_fields import exact_value
    return exact_value(value, name)


def _number(value: Any, name: str, *, positive: bool = False):
    """An exact number ``>= 0`` (``> 0`` with ``positive``), as an ExactNumber."""
    r = _exact(value, name)
    if r < 0 or (positive and r == 0):
        raise DesignError(name, value, "a number > 0" if positive else "a number >= 0")
    if positive and not float(r) > 0:
        raise DesignError(name, value, f"a number > 0 of magnitude at least {np.finfo(float).tiny:.4g} (float64)")
    return ExactNumber(r)


def check_baseline_sections(doc: dict, kind: str) -> None:
    """Refuse what a baseline design cannot have: a ``fuzzy`` or ``adaptation`` section, a controller field
    of another kind (naming it and the kind's own fields)."""
    why = f"for controller.kind {kind!r} (a baseline has no fuzzy systems and adapts nothing, docs/baselines.md)"
    if "fuzzy" in doc:
        raise DesignError("fuzzy", "{...}", f"no fuzzy section {why}")
    if "adaptation" in doc:
        raise DesignError("adaptation", "{...}", f"no adaptation section {why}")
    own = BASELINE_CONTROLLER_FIELDS[kind]
    for key, value in doc["controller"].items():
        if key not in own:
            raise DesignError(f"controller.{key}", value, f"no {key} for controller.kind {kind!r} (its fields: "
                              + ", ".join(own) + ")")


def keep_nominal(doc: dict) -> None:
    """``controller.smc.nominal`` := a copy of ``plant.params`` when the file leaves it out (in place).

    The nominal model is then part of the document: a design derived from it
    (:meth:`~fuzzyhinf.design.Design.with_changes`, a Monte Carlo row that
    varies ``plant.params``) keeps the nominal values, and only the plant
    moves (docs/equations.md §15.2).
    """
    smc = doc["controller"].get("smc")
    if smc is not None and "nominal" not in smc:
        smc["nominal"] = dict(doc["plant"].get("params", {}))


def baseline_controller_fields(doc: dict) -> dict:
    """The :class:`~fuzzyhinf.design.Design` fields of a baseline design's ``controller`` section.

    The fields of the fuzzy controllers get neutral values (K, K0 empty where
    the kind has none; no α, λ, γ; no compensation term); ``pid`` and
    ``smc`` hold :class:`PIDGains` and :class:`SlidingMode`.
    """
    from .design_fields import _shown, _vector

    n, m, ctl = int(doc["n"]), int(doc["m"]), doc["controller"]
    kind = ctl["kind"]
    check_baseline_sections(doc, kind)
    K = _vector(doc, ["controller", "K"], n, "K = (k_n, ..., k_1), one per state") if kind == "fl" else ()
    K0 = _vector(doc, ["controller", "K0"], n, "K0, one per state") if kind == "smc" else ()
    if ctl.get("observer_convention", "realizable") != "realizable":
        raise DesignError("controller.observer_convention", ctl["observer_convention"],
                          "'realizable' for controller.kind 'smc' (its K0 is the realisable gain, A2 = A0 − K0 Cᵀ)")
    return dict(kind=kind, K=_shown(K), K0_written=_shown(K0), observer_convention="realizable",
                observer_gain=_shown(K0), observer_form="model" if kind == "smc" else "none", alpha=None,
                lam=None, gamma=(), Q0=np.eye(n), compensation=False,
                pid=_pid(ctl["pid"], m) if kind == "pid" else None,
                smc=_smc(ctl["smc"], n) if kind == "smc" else None)


def _pid(section: dict, m: int) -> PIDGains:
    """:class:`PIDGains` of ``controller.pid`` (``tr`` required for m ≥ 1, refused for m = 0)."""
    base = "controller.pid"
    gains = {k: _number(section[k], f"{base}.{k}") for k in ("kp", "ki", "kd")}
    tf = _number(section["tf"], f"{base}.tf", positive=True)
    if m == 0 and "tr" in section:
        raise DesignError(f"{base}.tr", section["tr"], "no tr for m = 0 (u = u_c itself: there is no input chain "
                          "to roll off, docs/baselines.md)")
    if m >= 1 and "tr" not in section:
        raise DesignError(f"{base}.tr", None, f"a roll-off time constant tr > 0 (required for m = {m}: the input "
                          f"chain is the roll-off filter u = u_c/(tr s + 1)^{m})")
    tr = _number(section["tr"], f"{base}.tr", positive=True) if m >= 1 else None
    aw = section.get("anti_windup")
    if aw is not None:
        lo, hi = _exact(aw["u_min"], f"{base}.anti_windup.u_min"), _exact(aw["u_max"], f"{base}.anti_windup.u_max")
        if not lo < hi:
            raise DesignError(f"{base}.anti_windup.u_max", aw["u_max"], f"a limit u_max > u_min = {short_repr(aw['u_min'])}")
        if gains["ki"] == 0:
            raise DesignError(f"{base}.anti_windup", aw, "no anti-windup with ki = 0 (back-calculation acts on the "
                              "integrator, x_I' = e_y + (sat(u) − u)/(K_I T_t); without integral action there is "
                              "nothing to wind up)")
        aw = AntiWindup(ExactNumber(lo), ExactNumber(hi),
                        _number(aw["tracking_time"], f"{base}.anti_windup.tracking_time", positive=True))
    return PIDGains(**gains, tf=tf, tr=tr, anti_windup=aw)


def _smc(section: dict, n: int) -> SlidingMode:
    """:class:`SlidingMode` of ``controller.smc`` (poles or coefficients, n − 1 of them)."""
    base = "controller.smc"
    if ("poles" in section) == ("coefficients" in section):
        raise DesignError(f"{base}.poles", section.get("poles"), f"either poles or coefficients (the n − 1 = {n - 1} "
                          "sliding poles, or the surface's coefficients c_1..c_(n−1)), not both and not neither")
    poles = None
    if "poles" in section:
        poles = _poles(section["poles"], f"{base}.poles", n - 1)
        coefficients = sliding_coefficients(poles)
    else:
        values = section["coefficients"]
        if len(values) != n - 1:
            raise DesignError(f"{base}.coefficients", values, f"{n - 1} entries (c_1, ..., c_(n−1))")
        coefficients = tuple(_exact(v, f"{base}.coefficients[{i}]") for i, v in enumerate(values))
    nominal = {}
    for key, value in section.get("nominal", {}).items():
        nominal[key] = float(_exact(value, f"{base}.nominal.{key}"))
    return SlidingMode(coefficients=tuple(ExactNumber(c) for c in coefficients),
                       poles=None if poles is None else tuple(complex(float(p[0]), float(p[1])) for p in poles),
                       k_linear=_number(section["k_linear"], f"{base}.k_linear"),
                       k_switch=_number(section["k_switch"], f"{base}.k_switch"),
                       boundary=_number(section["boundary"], f"{base}.boundary", positive=True), nominal=nominal)


def _poles(values: list, name: str, count: int) -> list:
    """The poles ``[(re, im), ...]`` (exact) of a pole list: ``count`` entries, complex ones in conjugate pairs."""
    if len(values) != count:
        raise DesignError(name, values, f"{count} sliding poles (n − 1)")
    poles = []
    for i, p in enumerate(values):
        if isinstance(p, dict):
            poles.append((_exact(p["re"], f"{name}[{i}].re"), _exact(p["im"], f"{name}[{i}].im")))
        else:
            poles.append((_exact(p, f"{name}[{i}]"), Fraction(0)))
    rest = [p for p in poles if p[1] != 0]
    while rest:
        re, im = rest.pop(0)
        if (re, -im) not in rest:
            i = poles.index((re, im))
            raise DesignError(f"{name}[{i}]", values[i], f"a complex pole whose conjugate {{\"re\": {short_repr(values[i]['re'])}, "
                              f"\"im\": {_negated(values[i]['im'])}}} is in the list too (the surface's coefficients are real)")
        rest.remove((re, -im))
    return poles


def _negated(value) -> str:
    text = short_repr(value).strip("'\"")
    return text[1:] if text.startswith("-") else "-" + text


def sliding_coefficients(poles) -> tuple:
    """``(c_1, ..., c_{n−1})`` exactly, from the sliding poles ``[(re, im), ...]`` (conjugate pairs).

    The monic polynomial ``Π (z − p) = z^{n−1} + c_{n−1} z^{n−2} + … + c_1``,
    each conjugate pair as ``z² − 2 re z + re² + im²``.
    """
    poly = [Fraction(1)]  # highest power first
    pending = list(poles)
    while pending:
        re, im = pending.pop(0)
        if im == 0:
            factor = [Fraction(1), -re]
        else:
            pending.remove((re, -im))
            factor = [Fraction(1), -2 * re, re * re + im * im]
        out = [Fraction(0)] * (len(poly) + len(factor) - 1)
        for i, a in enumerate(poly):
            for j, b in enumerate(factor):
                out[i + j] += a * b
        poly = out
    return tuple(reversed(poly[1:]))  # c_1 first


def sensitivity_document(design, factor) -> dict:
    """Case G for a baseline design: its document with the entries of :data:`SENSITIVITY_ENTRIES`
    multiplied by ``factor`` (exactly, as written).

    pid: K_P, K_I, K_D (T_f, T_r and the anti-windup unchanged); smc: K0,
    the surface's coefficients c_i (written as ``coefficients`` in place of
    ``poles``, so its poles are those of the lowered polynomial, as A1's are
    for the fuzzy designs), k_l, k_s (φ and the nominal model unchanged); fl: K.
    """
    from .design_fields import to_json_number

    doc = design.to_document()
    ctl = doc["controller"]

    def scaled(value, name):
        return to_json_number(_exact(value, name) * factor)

    if design.kind == "pid":
        ctl["pid"].update({k: scaled(ctl["pid"][k], f"controller.pid.{k}") for k in ("kp", "ki", "kd")})
    elif design.kind == "fl":
        ctl["K"] = [scaled(v, f"controller.K[{i}]") for i, v in enumerate(ctl["K"])]
    else:
        smc = ctl["smc"]
        smc.pop("poles", None)
        smc["coefficients"] = [to_json_number(c * factor) for c in design.smc.coefficients]
        smc.update({k: scaled(smc[k], f"controller.smc.{k}") for k in ("k_linear", "k_switch")})
        ctl["K0"] = [scaled(v, f"controller.K0[{i}]") for i, v in enumerate(ctl["K0"])]
    return doc


def is_baseline(kind: str) -> bool:
    """Whether ``controller.kind`` is one of the baselines of docs/equations.md §15."""
    return kind in BASELINE_KINDS
