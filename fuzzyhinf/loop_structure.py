"""What fixes a closed loop's symbolic equations, and what enters it only as numbers (spec §13).

A design's *structure* is its document without :data:`VALUE_FIELDS`:
two designs of one structure have the same SX expressions, differ only in
the parameter column ``q`` (:mod:`fuzzyhinf.parameter_column`) and the
initial state, and share one built and compiled closed loop
(:func:`structure_key` is the key of the build memo, :mod:`fuzzyhinf.builds`).
"""
from __future__ import annotations

import json
import re

from .design import Design
from .plants import accepts_symbols

__all__ = ["VALUE_FIELDS", "structure_view", "is_value_path", "structure_key", "structure_difference"]


#: Design fields that enter the closed loop only as numbers — through the
#: parameter column ``q`` (:meth:`ClosedLoop.parameter_values`: gains, α,
#: adaptation values, the fuzzy systems' universes and widths, plant
#: parameters, the reference's values, the disturbances, dead-zone,
#: saturation and backlash parameters), the initial state, the horizon, the
#: divergence check or the sampling of cases D and E — so that designs
#: differing only in them share one built (and compiled) closed loop (spec
#: §13: everything but the equations' shape is a run-time value).  A dotted
#: entry (``"reference.value"``) names a field inside a sub-section;
#: ``"inputs[].width"`` the field of every item of a list.  ``plant.params``
#: is a value only for a plant whose factory accepts CasADi symbols
#: (:func:`fuzzyhinf.plants.accepts_symbols`, the built-in plants); for
#: another plant it stays in the structure key.
VALUE_FIELDS = {
    "": ("name", "description", "notes", "tuning"),
    "plant": ("params",),
    "controller": ("K", "K0", "observer_convention", "lambda", "gamma", "Q0", "alpha"),
    "adaptation": ("theta_f0", "theta_g0", "M_f", "M_g", "epsilon"),
    "fuzzy": ("inputs[].range", "inputs[].width", "g_inputs[].range", "g_inputs[].width",
              "inputs[].fou.lower", "inputs[].fou.upper", "inputs[].fou.spread",
              "g_inputs[].fou.lower", "g_inputs[].fou.upper", "g_inputs[].fou.spread", "bmm_weight"),
    "simulation": ("T", "dt", "x0", "xhat0", "u0", "divergence_bound",
                   "reference.value", "reference.amplitude", "reference.offset", "reference.omega"),
    "cases": ("sine_disturbance.amplitude", "sine_disturbance.omega", "pulse_disturbance.amplitude",
              "pulse_disturbance.start", "pulse_disturbance.end", "noise.snr_db",
              "data_loss.arrival_probability", "dead_zone.m_r", "dead_zone.m_l", "dead_zone.b_r",
              "dead_zone.b_l", "saturation.u_min", "saturation.u_max", "backlash.h", "sensitivity.factor",
              "delay.tau"),
}


def structure_view(design: Design) -> dict:
    """The design document without :data:`VALUE_FIELDS` (what fixes the symbolic closed loop).

    Only the sections along a dropped field are copied; the document is not changed.
    """
    view = {}
    for key, value in design.document.items():
        if key in VALUE_FIELDS[""]:
            continue
        drop = VALUE_FIELDS.get(key, ())
        if key == "plant" and not accepts_symbols(design.plant_model):
            drop = ()  # a factory that needs numbers: its parameters are baked into the loop
        view[key] = _without(value, drop) if drop and isinstance(value, dict) else value
    # dt is a value; the steps of a sample period are structure
    view["simulation"] = dict(view.get("simulation", {}), sampling_steps=design.sample_steps)
    return view


def _without(section: dict, paths) -> dict:
    """A copy of ``section`` without the dotted ``paths`` (only the dicts and lists along a path are
    copied; ``"key[]"`` stands for every item of the list ``key``)."""
    out = dict(section)
    for path in paths:
        head, _, rest = path.partition(".")
        key = head[:-2] if head.endswith("[]") else head
        if key not in out:
            continue
        if head.endswith("[]") and isinstance(out[key], list):
            out[key] = [_without(item, [rest]) if isinstance(item, dict) else item for item in out[key]]
        elif not rest:
            del out[key]
        elif isinstance(out[key], dict):
            out[key] = _without(out[key], [rest])
    return out


def is_value_path(design: Design, path: str) -> bool:
    """Whether a dotted design path (``"controller.alpha"``, ``"fuzzy.inputs[1].width"``,
    ``"controller.K[0]"``) lies inside a field of :data:`VALUE_FIELDS`: a run-time value, which an
    ensemble may vary without another build of the closed loop."""
    keys = re.sub(r"\[\d+\]", "[]", path).split(".")
    if len(keys) == 1:
        return keys[0] in VALUE_FIELDS[""]
    section, rest = keys[0], ".".join(keys[1:])
    if section == "plant" and not accepts_symbols(design.plant_model):
        return False
    return any(rest == f or rest.startswith(f + ".") or rest.startswith(f + "[")
               for f in VALUE_FIELDS.get(section, ()))


def structure_key(design: Design) -> str:
    """What fixes the symbolic closed loop of a design, as a canonical JSON string.

    :func:`structure_view` as JSON: two designs with the same key have the
    same SX expressions and differ only in the parameter column ``q`` and
    the initial state (plant model, n, m, kind, observer form, compensation
    on/off, the θ_g regressor and step projection, the fuzzy inputs and
    their numbers of sets, dt, the reference's kind, the delay and the
    loss rule of the cases stay in the key).
    """
    return design.cached("closedloop.structure_key",
                         lambda: json.dumps(structure_view(design), sort_keys=True, default=str))


def structure_difference(a: Design, b: Design) -> str | None:
    """The first dotted key (``"controller.alpha"``, ``"fuzzy.inputs[0].sets"``) in which the
    structures of two designs differ, in sorted key order; None when they have the same structure."""
    return _first_difference(structure_view(a), structure_view(b), "")


def _first_difference(a, b, path: str) -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            sub = f"{path}.{key}" if path else str(key)
            if key not in a or key not in b:
                return sub
            found = _first_difference(a[key], b[key], sub)
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            found = _first_difference(x, y, f"{path}[{i}]")
            if found:
                return found
        return None
    same = json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)
    return None if same else (path or "(the document)")
