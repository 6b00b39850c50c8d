"""The design spaces of the baselines for :func:`fuzzyhinf.tune` (docs/equations.md §15.4; docs/baselines.md, "Tuning").

Each entry is an Optuna parameter as in :mod:`fuzzyhinf.tuning_space`
(``("log", low, high)``, ``("fixed", value)``), derived from the starting
design:

- **pid**: ``pid.kp``, ``pid.ki``, ``pid.kd`` on log scales ×/÷ 10 around the
  starting gains, ``pid.tf`` and ``pid.tr`` (m ≥ 1) ×/÷ 4 (a gain that starts
  at 0 stays 0 unless the ``space`` mapping gives it a range); the anti-windup
  is kept as the design writes it.
- **smc**: the sliding poles as the factors of their polynomial
  (``smc.omega[i]``, ``smc.zeta[i]`` for each pair of the n − 1 poles,
  ``smc.pole`` for the odd real one: ω and the pole ×/÷ 4, ζ in [0.3, 3], as
  the tuner's K), the observer poles the same way (``K0.omega[i]``,
  ``K0.zeta[i]``, ``K0.pole``), ``smc.k_linear``, ``smc.k_switch`` and
  ``smc.boundary`` ×/÷ 10.
- **fl**: the poles of A1 as the tuner's K (``K.omega[i]``, ``K.zeta[i]``,
  ``K.pole``).

Every pole parametrisation is Hurwitz by construction; the kind's own
checks (:func:`fuzzyhinf.baseline_verification.baseline_checks`) screen every
candidate all the same (docs/equations.md §15.4's hard constraints: A2 Hurwitz for smc,
A1 Hurwitz for fl), then the runs (no divergence, the user bounds).
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .design import Design, parse_design, to_json_number
from .errors import OptionError

__all__ = ["baseline_space", "baseline_candidate", "baseline_start_point"]

_ZETA = (0.3, 3.0)


def _poles_space(prefix: str, monic_tail, out: dict) -> dict:
    """The factor parameters of the roots of ``z^k + a_1 z^(k−1) + … + a_k`` (``monic_tail``) into ``out``;
    returns their starting values."""
    from .tuning_space import factor_poles
    pairs, pole = factor_poles(list(monic_tail)[::-1])  # factor_poles reads K = (k_n, ..., k_1)
    start = {}
    for i, (w, z) in enumerate(pairs):
        out[f"{prefix}.omega[{i}]"] = ("log", w / 4, w * 4)
        out[f"{prefix}.zeta[{i}]"] = ("log", *_ZETA)
        start.update({f"{prefix}.omega[{i}]": w, f"{prefix}.zeta[{i}]": z})
    if pole is not None:
        out[f"{prefix}.pole"] = ("log", pole / 4, pole * 4)
        start[f"{prefix}.pole"] = pole
    return start


def _scaled(out: dict, start: dict, name: str, value: float, factor: float) -> None:
    out[name] = ("log", value / factor, value * factor) if value > 0 else ("fixed", 0.0)
    start[name] = value


def _space_and_start(design: Design) -> tuple:
    """``(space, start values)`` of a baseline design (see the module docstring)."""
    out, start = {}, {}
    if design.kind == "pid":
        p = design.pid
        for key, factor in (("kp", 10), ("ki", 10), ("kd", 10), ("tf", 4)) + ((("tr", 4),) if design.m else ()):
            _scaled(out, start, f"pid.{key}", float(getattr(p, key)), factor)
    elif design.kind == "smc":
        s = design.smc
        start.update(_poles_space("smc", [float(c) for c in reversed(s.coefficients)], out))
        start.update(_poles_space("K0", list(design.observer_gain_array), out))
        for key in ("k_linear", "k_switch", "boundary"):
            _scaled(out, start, f"smc.{key}", float(getattr(s, key)), 10)
    else:
        start.update(_poles_space("K", list(design.K_array[::-1]), out))
    return out, start


def baseline_space(design: Design, space: Mapping | None = None) -> dict:
    """The search space of a baseline design (the module docstring), with the ``space`` overrides.

    ``space`` maps a parameter name to ``[low, high]`` (log range) or a number
    (fixed), as for the fuzzy controllers.

    Raises
    ------
    OptionError
        An unknown name or a bad value, naming ``space.<name>``.
    """
    from .tuning_space import is_positive
    out, _ = _space_and_start(design)
    for key, value in dict(space or {}).items():
        name = f"space.{key}"
        if key not in out:
            raise OptionError(name, value, f"one of {', '.join(sorted(out))} (the space of controller.kind "
                              f"{design.kind!r}, docs/baselines.md)")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0:
            out[key] = ("fixed", float(value))
        elif isinstance(value, list) and len(value) == 2 and all(is_positive(v) for v in value) and value[0] <= value[1]:
            out[key] = ("log", float(value[0]), float(value[1]))
        else:
            raise OptionError(name, value, "[low, high] with 0 < low <= high (log range), or a number >= 0 (fixed)")
    return out


def baseline_start_point(design: Design, space: dict) -> dict:
    """The point of the space nearest the starting design (each value clipped into its range)."""
    _, values = _space_and_start(design)
    out = {}
    for name, spec in space.items():
        v = values.get(name)
        if v is None or spec[0] != "log" or spec[1] == spec[2]:
            continue
        out[name] = min(max(v, spec[1]), spec[2])
    return out


def _roots(params: Mapping, prefix: str, count: int) -> list:
    """The ``count`` roots of a factored polynomial (``prefix.omega[i]``, ``.zeta[i]``, ``.pole``)."""
    from .tuning_space import _pair_poles
    poles = []
    for i in range(count // 2):
        poles += _pair_poles(params[f"{prefix}.omega[{i}]"], params[f"{prefix}.zeta[{i}]"])
    if count % 2:
        poles.append(-params[f"{prefix}.pole"])
    return poles


def _coefficients(poles) -> list:
    """``[a_1, ..., a_k]`` of ``Π (z − p)``, as JSON numbers (12 significant digits)."""
    coefficients = np.real(np.poly(poles))[1:] if len(poles) else np.zeros(0)
    if not np.all(np.isfinite(coefficients)):
        raise ValueError(f"poles {list(poles)} give coefficients that are not finite")
    return [to_json_number(float(f"{c:.12g}")) for c in coefficients]


def baseline_candidate(start: Design, params: Mapping, space: dict) -> Design:
    """The design of one point of a baseline's space (the rest of the document as the start's).

    Raises
    ------
    ValueError
        A design the validation refuses (:class:`~fuzzyhinf.design.DesignError`), or coefficients
        that are not finite.
    """
    doc = start.to_document()
    ctl = doc["controller"]
    n = start.n
    if start.kind == "pid":
        ctl["pid"].update({name.split(".", 1)[1]: to_json_number(float(params[name])) for name in params
                           if name.startswith("pid.")})
    elif start.kind == "smc":
        smc = {k: v for k, v in ctl["smc"].items() if k not in ("poles", "coefficients")}
        smc["coefficients"] = _coefficients(_roots(params, "smc", n - 1))[::-1]  # c_1 first
        smc.update({key: to_json_number(float(params[f"smc.{key}"])) for key in ("k_linear", "k_switch", "boundary")})
        ctl["smc"] = smc
        ctl["K0"] = _coefficients(_roots(params, "K0", n))
    else:
        ctl["K"] = _coefficients(_roots(params, "K", n))[::-1]
    return parse_design(doc, source=start.source)
