"""The closed loop's parameter column ``q``: its entries, their names and their numbers (docs/equations.md §13).

Everything of a run that is not structure (:mod:`fuzzyhinf.loop_structure`)
is an entry of ``q``: the controller's gains, λ, γ, the projection bounds, α,
the fuzzy systems' centres, widths and footprints, the plant parameters, the
reference's values and the scenario's values.  :func:`parameter_names` is
the one definition of its layout; :func:`unpack_parameters` reads an SX
column back as named pieces; :func:`controller_parameter_values` gives the
controller's numbers of a design.
"""
from __future__ import annotations

import re

import casadi as ca
import numpy as np

from . import fuzzy
from .design import Design
from .linear import compensation_matrix, state_feedback_matrix

__all__ = ["REFERENCE_VALUES", "REFERENCE_DEFAULTS", "reference_names", "reference_values", "CONTROLLER_SCALARS", "fuzzy_parameter_names", "controller_parameter_names",
           "parameter_names", "parameter_entries", "unpack_parameters", "controller_parameter_values"]

#: Entries of a reference that are run-time values, by kind (``reference.<key>`` in ``q``).
REFERENCE_VALUES = {"step": ("value",), "sine": ("amplitude", "omega", "offset")}
#: The values of a reference entry the design leaves out.
REFERENCE_DEFAULTS = {"value": 1.0, "offset": 0.0}


def reference_names(reference_kind: str | None) -> tuple:
    """``reference.<key>``: the entries of ``q`` of a reference of this kind (:data:`REFERENCE_VALUES`)."""
    return tuple(f"reference.{key}" for key in REFERENCE_VALUES.get(reference_kind, ()))


def reference_values(design: Design) -> np.ndarray:
    """The numbers of the reference's entries of ``q`` (:data:`REFERENCE_VALUES` of its kind), in order."""
    keys = REFERENCE_VALUES.get(design.reference["kind"], ())
    return np.array([float(design.reference.get(k, REFERENCE_DEFAULTS.get(k))) for k in keys])


#: The controller's scalar entries of ``q`` after ``K``, ``K0`` and ``P0K0`` (docs/equations.md §4–§6).
CONTROLLER_SCALARS = ("lambda", "gamma[0]", "gamma[1]", "M_f", "M_g", "epsilon", "alpha")


def _partitions(design: Design) -> tuple:
    """``(("inputs", f̂'s partition), ("g_inputs", ĝ's own partition))``, the second only when given."""
    parts = [("inputs", design.fuzzy_inputs)]
    if design.g_inputs is not None:
        parts.append(("g_inputs", design.g_inputs))
    return tuple(parts)


def fuzzy_parameter_names(design: Design) -> tuple:
    """The fuzzy systems' entries of ``q``: per input its set centres and its width (docs/equations.md §3, §13).

    ``fuzzy.inputs[j].centre[k]`` (k < q_j) and ``fuzzy.inputs[j].width`` for
    every input j of f̂'s partition — for an interval type-2 system followed
    by its footprint, ``fuzzy.inputs[j].fou.lower`` and ``.fou.upper`` (kind
    ``"width"``) or ``fuzzy.inputs[j].fou.spread`` (kind ``"mean"``) — then
    the same for ``fuzzy.g_inputs`` when ĝ has its own partition, and last
    ``fuzzy.bmm_weight`` for the BMM type reducer (docs/equations.md §3.1).  The
    universes, widths, footprints and η are run-time values: the number of
    sets per input, the footprint's kind and the type reducer are structure.
    """
    names = []
    for key, inputs in _partitions(design):
        for j, fi in enumerate(inputs):
            names += [f"fuzzy.{key}[{j}].centre[{k}]" for k in range(int(fi.sets))]
            names.append(f"fuzzy.{key}[{j}].width")
            if fi.fou is not None:
                names += [f"fuzzy.{key}[{j}].fou.{value}" for value in fi.fou.keys]
    if design.interval_type2 and design.type_reduction == "bmm":
        names.append("fuzzy.bmm_weight")
    return tuple(names)


def controller_parameter_names(design: Design) -> tuple:
    """The controller's entries of ``q`` (docs/equations.md §2–§6), in order (:func:`controller_parameter_values`).

    ``K[i]``, ``K0[i]``, ``P0K0[i]`` (i < n), :data:`CONTROLLER_SCALARS`
    (``lambda``, ``gamma[0]``, ``gamma[1]``, ``M_f``, ``M_g``, ``epsilon``,
    ``alpha``), then :func:`fuzzy_parameter_names`.  The exported controller
    and :class:`fuzzyhinf.controller_part.ControllerPart` have exactly these.
    """
    n = design.n
    return tuple([f"K[{i}]" for i in range(n)] + [f"K0[{i}]" for i in range(n)]
                 + [f"P0K0[{i}]" for i in range(n)] + list(CONTROLLER_SCALARS)) + fuzzy_parameter_names(design)


def parameter_names(design: Design, plant=(), reference_kind: str | None = None, scenario=(),
                    controller=None) -> tuple:
    """Entries of the closed loop's parameter column ``q``, in order (the one definition of its layout).

    The controller's entries ``controller`` (default
    :func:`controller_parameter_names` of ``design``, the adaptive fuzzy
    controllers'); then ``plant.<key>`` for each name in ``plant``;
    ``reference.<key>`` for the run-time entries of a reference of
    ``reference_kind`` (:data:`REFERENCE_VALUES`); then the scenario's values
    ``scenario`` (:meth:`fuzzyhinf.scenarios.Scenario.value_names`:
    disturbance amplitudes and times, dead-zone, saturation and backlash
    parameters).
    """
    controller = controller_parameter_names(design) if controller is None else tuple(controller)
    return (controller + tuple(f"plant.{key}" for key in plant)
            + reference_names(reference_kind) + tuple(scenario))


#: Design paths whose values are entries of ``q`` (vector paths: one name per entry).
_PATH_ENTRIES = {"controller.lambda": ("lambda",), "controller.gamma": ("gamma[0]", "gamma[1]"),
                 "controller.alpha": ("alpha",), "adaptation.M_f": ("M_f",), "adaptation.M_g": ("M_g",),
                 "adaptation.epsilon": ("epsilon",)}


def parameter_entries(path: str, names) -> tuple:
    """The entries of the parameter column ``q`` that a design path sets one to one.

    Parameters
    ----------
    path : str
        A dotted design path: ``"controller.lambda"``, ``"controller.gamma"``,
        ``"controller.alpha"``, ``"adaptation.M_g"``, ``"plant.params.m"``,
        ``"simulation.reference.value"``, ``"cases.sine_disturbance.amplitude"``,
        ``"cases.dead_zone.b_r"``, ``"fuzzy.inputs[1].width"``.
    names : collection of str
        :func:`parameter_names` of the closed loop (plant, reference and
        scenario entries exist only where the loop has them).

    Returns
    -------
    tuple of str
        The entry names (``("gamma[0]", "gamma[1]")`` for a vector), or ()
        when the path is not one entry of this ``q`` (K and K0 enter through
        the controller entries computed from the design, a universe through
        the set centres computed from it).
    """
    if path in _PATH_ENTRIES:
        return _PATH_ENTRIES[path]
    keys = path.split(".")
    if path.startswith("plant.params.") and len(keys) == 3:
        name = f"plant.{keys[2]}"
    elif path.startswith("simulation.reference.") and len(keys) == 3:
        name = f"reference.{keys[2]}"
    elif path.startswith("cases.") and len(keys) == 3:
        name = f"{keys[1]}.{keys[2]}"
    elif path.startswith("fuzzy.") and path.endswith(".width"):
        name = path
    else:
        return ()
    return (name,) if name in names else ()


def unpack_parameters(q, names) -> dict:
    """The parameter column ``q`` (SX) as named pieces.

    Parameters
    ----------
    q : SX column
    names : tuple of str
        :func:`parameter_names` (or :func:`controller_parameter_names`) of the column.

    Returns
    -------
    dict
        ``K``, ``K0``, ``P0K0`` (SX columns of length n, or 0 where the
        column has none), ``lambda``, ``gamma1``, ``gamma2``, ``M_f``,
        ``M_g``, ``epsilon``, ``alpha`` (where the column has them);
        ``pid``, ``smc`` and ``nominal`` (dicts key -> SX: the baselines'
        entries ``pid.<key>``, ``smc.<key>`` with ``smc["c"]`` the list of
        ``smc.c[i]``, and the nominal model's ``nominal.<key>``, docs/equations.md §15);
        ``fuzzy`` (partition key -> per input ``(centres, width)``, or
        ``(centres, width, footprint)`` for an interval type-2 system, what
        :func:`fuzzyhinf.fuzzy.basis_sx` takes; key ``"bmm_weight"`` -> η
        for the BMM type reducer), ``plant`` and ``reference``
        (dicts key -> SX) and ``scenario`` (list of SX, in the order of
        :meth:`fuzzyhinf.scenarios.Scenario.value_names`).
    """
    names = tuple(names)
    at = {name: q[i] for i, name in enumerate(names)}
    out = {key: ca.vertcat(*_indexed(at, key)) for key in ("K", "K0", "P0K0")}
    out.update({key: at[name] for key, name in _SCALARS.items() if name in at})
    out.update(fuzzy=_unpack_fuzzy(names, at), plant={}, reference={}, scenario=[], pid={}, smc={}, nominal={})
    for name in names:
        head, _, key = name.partition(".")
        if name in _CONTROLLER_NAMES or re.fullmatch(r"(K|K0|P0K0)\[\d+\]", name) or head == "fuzzy":
            continue
        if head in ("plant", "reference", "pid", "smc", "nominal"):
            out[head][key] = at[name]
        else:
            out["scenario"].append(at[name])
    if "c[0]" in out["smc"] or "k_linear" in out["smc"]:  # the sliding surface's coefficients as a list
        out["smc"]["c"] = _indexed(at, "smc.c")
    return out


#: The scalar entries of the fuzzy controllers' ``q`` and their keys in :func:`unpack_parameters`.
_SCALARS = {"lambda": "lambda", "gamma1": "gamma[0]", "gamma2": "gamma[1]", "M_f": "M_f", "M_g": "M_g",
            "epsilon": "epsilon", "alpha": "alpha"}
_CONTROLLER_NAMES = frozenset(_SCALARS.values())


def _indexed(at: dict, key: str) -> list:
    """``[at["key[0]"], at["key[1]"], ...]`` while the entries exist."""
    out = []
    while f"{key}[{len(out)}]" in at:
        out.append(at[f"{key}[{len(out)}]"])
    return out


def _unpack_fuzzy(names: tuple, at: dict) -> dict:
    """``{"inputs": [(centres, width), ...], "g_inputs": [...]}`` from the ``fuzzy.*`` entries of ``q``
    (``(centres, width, footprint)`` per input with a footprint; ``"bmm_weight"`` when ``q`` has it)."""
    out = {}
    for name in names:
        if not (name.startswith("fuzzy.") and name.endswith(".width")):
            continue
        head = name[:-len(".width")]  # "fuzzy.inputs[j]"
        key = head[len("fuzzy."):head.index("[")]
        centres = [at[c] for c in names if c.startswith(head + ".centre[")]
        footprint = tuple(at[f"{head}.fou.{v}"] for v in ("lower", "upper", "spread") if f"{head}.fou.{v}" in at)
        out.setdefault(key, []).append((centres, at[name]) + ((footprint,) if footprint else ()))
    if "fuzzy.bmm_weight" in at:
        out["bmm_weight"] = at["fuzzy.bmm_weight"]
    return out


def controller_parameter_values(design: Design) -> np.ndarray:
    """The controller's entries of ``q`` for a design (:func:`controller_parameter_names`).

    ``(K, K0, P0 K0, λ, γ1, γ2, M_f, M_g, ε, α)``, then the set centres and
    widths of the fuzzy systems: K0 the realisable gain, ``P0 K0`` with
    ``A1ᵀP0 + P0A1 = −Q0`` (0 when the compensation term is off or for the
    competitor).  Computed once per (immutable) design: P0 is a Lyapunov
    solve.
    """
    d = design

    def compute():
        K0 = d.observer_gain_array
        if d.kind == "ohinf" and d.compensation:
            pk = compensation_matrix(state_feedback_matrix(d.K), d.Q0) @ K0
        else:
            pk = np.zeros(d.n)
        fuzzy_values = [v for _, inputs in _partitions(d) for centres, width, *footprint in fuzzy.set_parameters(inputs)
                        for v in (*centres, width, *(footprint[0] if footprint else ()))]
        if d.interval_type2 and d.type_reduction == "bmm":
            fuzzy_values.append(float(d.bmm_weight))
        return np.concatenate([d.K_array, K0, pk, [float(d.lam), float(d.gamma[0]), float(d.gamma[1]),
                                                   d.M_f, d.M_g, d.epsilon, float(d.alpha)], fuzzy_values])
    return d.cached(f"closedloop.controller_values.{d.kind}", compute).copy()
