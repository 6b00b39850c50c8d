"""The design space of :func:`fuzzyhinf.tune`: parameters, their ranges and the design of a point.

:func:`design_space` derives the space from the starting design (see the
docstring of :mod:`fuzzyhinf.tuning`), :func:`suggest` draws one Optuna
trial's parameters from it, :func:`candidate_design` is the design of a
point and :func:`start_point` the point nearest the starting design.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping

import numpy as np

from .design import Design, to_json_number
from .errors import OptionError

__all__ = ["design_space", "fuzzy_space_paths", "suggest", "candidate_design", "start_point", "factor_poles",
           "is_positive"]

_ZETA = (0.3, 3.0)


def factor_poles(K) -> tuple:
    """``(pairs, pole)``: the A1 poles of ``K`` as ``[(ω, ζ), ...]`` and the odd real pole magnitude (or None)."""
    roots = np.roots([1.0, *[float(k) for k in K][::-1]])
    pairs = [(float(abs(p)), float(-p.real / abs(p))) for p in roots if p.imag > 0]
    real = sorted(float(-p.real) for p in roots if p.imag == 0)
    pole = real.pop() if len(real) % 2 else None
    pairs += [(math.sqrt(a * b), (a + b) / (2 * math.sqrt(a * b))) for a, b in zip(real[::2], real[1::2])]
    return pairs, pole


def design_space(design: Design, space: Mapping | None = None) -> dict:
    """The search space of :func:`tune` for a starting design (see the module docstring).

    Parameters
    ----------
    design : Design
    space : mapping, optional
        Overrides by parameter name: ``[low, high]`` (log range), a number
        (fixed), a list of numbers under ``"alpha"`` (choices), and
        ``"observer": "spr" | "free"``.  ``"theta_g0": [low, high]`` adds θ_g(0).

    Returns
    -------
    dict
        Parameter name -> ``("log", low, high)`` / ``("choice", values)`` /
        ``("fixed", value)``; key ``"observer"`` -> ``"spr"`` or ``"free"``.

    Raises
    ------
    OptionError
        An unknown name or a bad value, naming ``space.<name>``.

    A baseline design (docs/equations.md §15) has its own space
    (:func:`fuzzyhinf.baseline_space.baseline_space`).
    """
    if design.is_baseline:
        from .baseline_space import baseline_space
        return baseline_space(design, space)
    n, alpha = design.n, float(design.alpha)
    pairs, pole = factor_poles(design.K)
    out: dict = {}
    for i, (w, _zeta) in enumerate(pairs):
        out[f"K.omega[{i}]"] = ("log", w / 4, w * 4)
        out[f"K.zeta[{i}]"] = ("log", *_ZETA)
    if pole is not None:
        out["K.pole"] = ("log", pole / 4, pole * 4)
    fast = float(design.observer_gain[0]) - (n - 1) * alpha
    fast = fast if fast > 0 else alpha
    out["K0.fast"] = ("log", fast / 4, fast * 4)
    out["alpha"] = ("choice", (alpha / 2, alpha, alpha * 2))
    if design.kind == "ohinf":
        out["lambda"] = ("log", float(design.lam) / 10, float(design.lam) * 10)
    for i, g in enumerate(design.gamma):
        out[f"gamma[{i}]"] = ("log", float(g) / 10, float(g) * 10)
    out["observer"] = "spr"
    for key, value in dict(space or {}).items():
        _override(out, design, key, value)
    if out["observer"] == "free":
        for i in range(n - 1):
            out.setdefault(f"K0.ratio[{i}]", ("log", 0.25, 4.0))
    return out


def fuzzy_space_paths(design: Design) -> tuple:
    """The fuzzy values a design space may include (design paths, see the module docstring)."""
    paths = []
    for key, inputs in (("inputs", design.fuzzy_inputs), ("g_inputs", design.g_inputs)):
        for j, fi in enumerate(inputs or ()):
            paths.append(f"fuzzy.{key}[{j}].width")
            paths += [f"fuzzy.{key}[{j}].fou.{value}" for value in (fi.fou.keys if fi.fou is not None else ())]
    if design.interval_type2 and design.type_reduction == "bmm":
        paths.append("fuzzy.bmm_weight")
    return tuple(paths)


def _fuzzy_value(design: Design, path: str) -> float:
    """The number at one of :func:`fuzzy_space_paths` in a design (η's default included)."""
    if path == "fuzzy.bmm_weight":
        return float(design.bmm_weight)
    key, index, field_ = re.fullmatch(r"fuzzy\.(\w+)\[(\d+)\]\.(.+)", path).groups()
    fi = getattr(design, "fuzzy_inputs" if key == "inputs" else "g_inputs")[int(index)]
    return float(fi.width if field_ == "width" else getattr(fi.fou, field_.split(".")[1]))


def _override(out: dict, design: Design, key: str, value) -> None:
    """Apply one ``space`` entry to the default space ``out`` (checked)."""
    name = f"space.{key}"
    known = (set(out) | {"theta_g0"} | {f"K0.ratio[{i}]" for i in range(design.n - 1)}
             | set(fuzzy_space_paths(design)))
    if key == "observer":
        if value not in ("spr", "free"):
            raise OptionError(name, value, "'spr' (SPR by construction) or 'free' (the exact proof decides)")
        out[key] = value
        return
    if key not in known:
        raise OptionError(name, value, "one of " + ", ".join(sorted(known | {"observer"})))
    if isinstance(value, bool):
        raise OptionError(name, value, "[low, high] with 0 < low <= high, or a number > 0")
    if isinstance(value, (int, float)):
        ok = math.isfinite(value) and value > 0
        if not ok:
            raise OptionError(name, value, "a finite number > 0")
        out[key] = ("fixed", float(value))
        return
    if key == "alpha" and isinstance(value, list) and value and all(is_positive(v) for v in value):
        out[key] = ("choice", tuple(float(v) for v in value))
        return
    if not (isinstance(value, list) and len(value) == 2 and all(is_positive(v) for v in value)
            and value[0] <= value[1]):
        raise OptionError(name, value, "[low, high] with 0 < low <= high (log range), or a number > 0 (fixed)"
                          + (", or a list of choices" if key == "alpha" else ""))
    out[key] = ("log", float(value[0]), float(value[1]))


def is_positive(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def suggest(trial, space: dict) -> dict:
    """The parameters of one Optuna trial (``trial.suggest_*`` in the space's order)."""
    params = {}
    for name, spec in space.items():
        if name == "observer":
            continue
        if spec[0] == "log":
            params[name] = trial.suggest_float(name, spec[1], spec[2], log=True) if spec[1] < spec[2] else spec[1]
        elif spec[0] == "choice":
            params[name] = trial.suggest_categorical(name, list(spec[1]))
        else:
            params[name] = spec[1]
    return params


def _pair_poles(w: float, z: float) -> list:
    """Roots of ``s² + 2ζω s + ω²``."""
    if z < 1:
        d = w * math.sqrt(1 - z * z)
        return [complex(-z * w, d), complex(-z * w, -d)]
    d = w * math.sqrt(z * z - 1)
    return [-z * w - d, -z * w + d]


def candidate_design(start: Design, params: Mapping, space: dict) -> Design:
    """The design of one point of the space (K0 written in the realisable convention).

    Raises
    ------
    ValueError
        Poles whose gains do not fit in double precision
        (:class:`fuzzyhinf.placement.PlacementError`), or a design the
        validation refuses (:class:`DesignError`).
    """
    if start.is_baseline:
        from .baseline_space import baseline_candidate
        return baseline_candidate(start, params, space)
    from .placement import feedback_gain, observer_gain, spr_observer_poles

    n = start.n
    poles = []
    for i in range(n // 2):
        poles += _pair_poles(params[f"K.omega[{i}]"], params[f"K.zeta[{i}]"])
    if n % 2:
        poles.append(-params["K.pole"])
    alpha = float(params["alpha"])
    if space.get("observer") == "free":
        observer = [-alpha * params[f"K0.ratio[{i}]"] for i in range(n - 1)] + [-params["K0.fast"]]
    else:
        observer = spr_observer_poles(alpha, n, params["K0.fast"])
    ctl = {"K": [to_json_number(k) for k in feedback_gain(poles)],
           "K0": [to_json_number(k) for k in observer_gain(observer)],
           "observer_convention": "realizable", "alpha": alpha}
    if "lambda" in params:
        ctl["lambda"] = params["lambda"]
    gammas = [params.get(f"gamma[{i}]", float(g)) for i, g in enumerate(start.gamma)]
    ctl["gamma"] = gammas
    changes: dict = {"controller": ctl}
    if "theta_g0" in params:
        changes["adaptation"] = {"theta_g0": params["theta_g0"]}
    from .sampling import set_path
    for name in params:
        if name.startswith("fuzzy."):  # the sets' widths, footprints and η: entries of q (docs/equations.md §13)
            set_path(changes, start.document, name, params[name])
    return start.with_changes(changes)


def start_point(design: Design, space: dict) -> dict:
    """The point of the space nearest the starting design, the first trial of a new study.

    Its A1 poles, ``K0.fast = K0[0] − (n−1)α`` (the sum of the observer poles
    with n − 1 of them at −α), α, λ, γ, each clipped into its range (the
    starting K0 itself is in the space only when its poles are of that form).
    """
    if design.is_baseline:
        from .baseline_space import baseline_start_point
        return baseline_start_point(design, space)
    pairs, pole = factor_poles(design.K)
    fast = float(design.observer_gain[0]) - (design.n - 1) * float(design.alpha)
    values = {f"K.omega[{i}]": w for i, (w, _) in enumerate(pairs)}
    values.update({f"K.zeta[{i}]": z for i, (_, z) in enumerate(pairs)})
    values.update({"K.pole": pole, "K0.fast": fast if fast > 0 else float(design.alpha),
                   "alpha": float(design.alpha), "lambda": float(design.lam), "theta_g0": None})
    values.update({f"gamma[{i}]": float(g) for i, g in enumerate(design.gamma)})
    values.update({f"K0.ratio[{i}]": 1.0 for i in range(design.n - 1)})
    values.update({path: _fuzzy_value(design, path) for path in fuzzy_space_paths(design) if path in space})
    out = {}
    for name, spec in space.items():
        v = values.get(name)
        if name == "observer" or v is None or spec[0] == "fixed" or (spec[0] == "log" and spec[1] == spec[2]):
            continue
        if spec[0] == "log":
            out[name] = min(max(v, spec[1]), spec[2])
        elif v in spec[1]:
            out[name] = v
    return out
