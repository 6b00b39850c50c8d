"""The closed loop of spec §1, §4–§6 (and the competitor of §11) in CasADi SX.

:class:`ClosedLoop` builds, once, the symbolic right-hand side of the whole
loop — plant, observer, input chain, L⁻¹(s) filter bank and adaptive laws —
and every signal a figure or a metric needs (v, f̂, ĝ, true f and g, y_m,
...) from the same SX expressions.  Nothing is re-implemented in NumPy.

Where each equation lives (one function per spec section)
--------------------------------------------------------
§1 plant and input chain: the plant's ``dynamics`` (:mod:`fuzzyhinf.plants`)
and :func:`input_chain_rhs` · §2 errors: :func:`tracking_errors` · §3 / §11
fuzzy systems: :func:`fuzzy_regressors` (basis in :mod:`fuzzyhinf.fuzzy`) ·
§4 / §11 control law, H∞ and compensation terms: :func:`control_law` · §5
observer: :func:`observer_rhs` · §6 filters L⁻¹(s): :func:`filter_bank_rhs`; adaptive laws: :func:`adaptive_laws` with
:func:`wang_projection` (θ_f and θ_g) and :func:`epsilon_rule`; the step
projection after every integration step: :func:`step_projection` · §8
measurement, noise and data loss: :func:`measured_output` (actuator and
disturbances in :mod:`fuzzyhinf.scenarios`).

State layout (one column ``s``)
-------------------------------
``x`` (n) plant state · ``xhat`` (n) observer · ``ubar`` (m) controller
input chain ``(u, ..., u^(m−1))`` (a block of length 0 for m = 0, whose
control law's v is u itself: no integrator chain, spec v3 §1) · ``theta_f`` (M_f) · ``theta_g`` (M_g) ·
``zf`` ((n−1)·M_f) filter states of ``L⁻¹(s) ξ_f`` · ``zg`` ((n−1)·M_g), only
when ĝ has its own partition or the design asks for the θ_g regressor
``L⁻¹(s)(ξ_g v)`` (``adaptation.g_regressor: "filtered_product"``; otherwise
one shared bank ``zf``).  Filter
states are stored component by component: entries ``j(n−1) .. j(n−1)+n−2``
belong to regressor component j.  With backlash in the scenario (case I) one
more entry ends the column: ``w`` (1), the play operator's output, so that no
other block moves.

Measurement input ``p = (ν, arrival, held)``
--------------------------------------------
The controller sees ``y_m = x1 + ν`` when ``arrival = 1``, and ``held``
(``on_loss="hold"``) or 0 (``"zero"``) when ``arrival = 0``.  ν, arrival
and held are constant over an integration step (see
:mod:`fuzzyhinf.engine.integrator`).  With an input delay (case J) ``p`` has m + 1
more entries, the actuator values ``(u, ..., u^(m−1), v)`` (after the other
actuator blocks) that the plant sees at this stage: those of the same RK4
stage ``delay.steps`` (an entry of ``q``) steps earlier, which the engine keeps in a ring
buffer (the stage function returns the current ones as its last output).

Sampled-data controller (spec §14)
----------------------------------
With ``simulation.sampling.period = q_s·dt`` the state column ends (before
``w``) with the block ``sampled = (y_m,k, v_k, y_d(t_k), ..., y_d^(n)(t_k))``
of zero derivative: the controller's blocks are integrated with these held
values, the plant with ``u^(m) = v_k`` and the true disturbance at the stage
times.  ``sample_update_parametric`` refreshes the block (and the held
measurement of case E) before every step k with ``k % q_s == 0``.
"""
from __future__ import annotations

import json
import math
import re

import casadi as ca
import numpy as np

from . import fuzzy
from .design import Design, DesignError
from .layout import state_blocks
from .linear import compensation_matrix, input_vector, shift_matrix, state_feedback_matrix
from .memo import LRU
from .plants import Plant, accepts_symbols, check_order, get_plant, plant_defaults, plant_values, symbolic_plant
from .scenarios import Scenario, build_scenario

__all__ = ["ClosedLoop", "reference_sx", "structure_key", "structure_view", "is_value_path",
           "structure_difference", "SIGNALS", "VALUE_FIELDS", "REFERENCE_VALUES", "state_layout",
           "parameter_names", "unpack_parameters", "measured_output", "tracking_errors",
           "fuzzy_regressors", "control_law", "observer_rhs", "input_chain_rhs", "control_input", "filter_bank_rhs",
           "wang_projection", "epsilon_rule", "adaptive_laws", "step_projection"]

#: Output signals of :attr:`ClosedLoop.signals`, in order.
SIGNALS = (
    "y",        # true output x1
    "ym",       # measurement the controller sees
    "yd",       # reference y_d
    "yd_n",     # y_d^(n)
    "ehat1",    # ê1 = y_d − x̂1
    "etilde1",  # measured ẽ1 = x̂1 − y_m (what the laws use)
    "etilde1_true",  # true ẽ1 = x̂1 − y
    "u",        # controller's u (first component of ū)
    "v",        # u^(m), the control law
    "fhat",
    "ghat",
    "f",        # true f(x, ū) as the plant sees it (after the dead-zone)
    "g",        # true g(x, ū) as the plant sees it
    "u_plant",  # D(u): the actuator output
    "v_plant",  # D'(u) v
    "uh",       # H∞ term u_h = −ẽ1/λ (0 for the competitor)
    "us",       # compensation term u_s = −(P0 K0)ᵀ ê (0 when off)
    "d",        # disturbance d(t)
)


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

#: Entries of a reference that are run-time values, by kind (``reference.<key>`` in ``q``).
REFERENCE_VALUES = {"step": ("value",), "sine": ("amplitude", "omega", "offset")}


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


def reference_sx(reference: dict, t, n: int, values: dict | None = None) -> list:
    """``(y_d, y_d', ..., y_d^(n))`` of the design's reference as SX expressions of t.

    ``{"kind": "step", "value": a}``: ``y_d = a``, derivatives 0 (for t ≥ 0).
    ``{"kind": "sine", "amplitude": a, "omega": ω, "offset": c}``:
    ``y_d = a sin(ω t) + c`` with ``ω`` in rad/s, so
    ``y_d^(k) = a ω^k sin(ω t + kπ/2)``.  ``values`` may give ``a``, ``ω``
    and ``c`` as SX symbols (:data:`REFERENCE_VALUES`); the numbers of
    ``reference`` are used otherwise.
    """
    values = values or {}
    kind = reference["kind"]
    if kind == "step":
        return [ca.SX(values.get("value", float(reference.get("value", 1.0))))] + [ca.SX(0.0)] * n
    if kind == "sine":
        a = values.get("amplitude", float(reference["amplitude"]))
        w = values.get("omega", float(reference["omega"]))
        c = values.get("offset", float(reference.get("offset", 0.0)))
        out = [a * ca.sin(w * t) + c]
        for k in range(1, n + 1):
            out.append(a * w ** k * ca.sin(w * t + k * math.pi / 2))
        return out
    raise DesignError("simulation.reference.kind", kind, "'step' or 'sine'")


# ---------------------------------------------------------------------------
# One function per spec section; ClosedLoop._build wires them together.
# ---------------------------------------------------------------------------

def state_layout(design: Design, scenario: Scenario | None = None) -> tuple[dict, list, int]:
    """Blocks of the closed-loop state column (see the module docstring).

    Parameters
    ----------
    design : Design
    scenario : Scenario, optional
        With a backlash component (case I) the column ends with ``w`` (1
        entry, the play operator's output, spec §8 I; no ``w`` key otherwise).

    Returns
    -------
    slices : dict of str to slice
        ``x``, ``xhat``, ``ubar``, ``theta_f``, ``theta_g``, ``zf``, ``zg``,
        ``sampled`` (the values a sampled-data controller holds over a
        period, spec §14: ``(y_m,k, v_k, y_d(t_k), ..., y_d^(n)(t_k))``, n + 3
        entries with zero derivative; empty for a continuous controller).
    names : list of str
        ``"x[0]"``, ``"theta_g[3]"`` ... one per entry.
    size : int
        Length of the state column.
    """
    sizes = state_blocks(design.n, design.m, design.regressor_size, design.theta_g_size, design.own_g_bank,
                         bool(design.sample_steps), scenario is not None and scenario.backlash is not None)
    slices, names, start = {}, [], 0
    for key, size in sizes:
        slices[key] = slice(start, start + size)
        names += [f"{key}[{i}]" for i in range(size)]
        start += size
    return slices, names, start


#: The controller's scalar entries of ``q`` after ``K``, ``K0`` and ``P0K0`` (spec §4–§6).
CONTROLLER_SCALARS = ("lambda", "gamma[0]", "gamma[1]", "M_f", "M_g", "epsilon", "alpha")


def _partitions(design: Design) -> tuple:
    """``(("inputs", f̂'s partition), ("g_inputs", ĝ's own partition))``, the second only when given."""
    parts = [("inputs", design.fuzzy_inputs)]
    if design.g_inputs is not None:
        parts.append(("g_inputs", design.g_inputs))
    return tuple(parts)


def fuzzy_parameter_names(design: Design) -> tuple:
    """The fuzzy systems' entries of ``q``: per input its set centres and its width (spec §3, §13).

    ``fuzzy.inputs[j].centre[k]`` (k < q_j) and ``fuzzy.inputs[j].width`` for
    every input j of f̂'s partition — for an interval type-2 system followed
    by its footprint, ``fuzzy.inputs[j].fou.lower`` and ``.fou.upper`` (kind
    ``"width"``) or ``fuzzy.inputs[j].fou.spread`` (kind ``"mean"``) — then
    the same for ``fuzzy.g_inputs`` when ĝ has its own partition, and last
    ``fuzzy.bmm_weight`` for the BMM type reducer (spec §3.1).  The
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
    """The controller's entries of ``q`` (spec §2–§6), in order (:func:`controller_parameter_values`).

    ``K[i]``, ``K0[i]``, ``P0K0[i]`` (i < n), :data:`CONTROLLER_SCALARS`
    (``lambda``, ``gamma[0]``, ``gamma[1]``, ``M_f``, ``M_g``, ``epsilon``,
    ``alpha``), then :func:`fuzzy_parameter_names`.  The exported controller
    and :class:`fuzzyhinf.controller_part.ControllerPart` have exactly these.
    """
    n = design.n
    return tuple([f"K[{i}]" for i in range(n)] + [f"K0[{i}]" for i in range(n)]
                 + [f"P0K0[{i}]" for i in range(n)] + list(CONTROLLER_SCALARS)) + fuzzy_parameter_names(design)


def parameter_names(design: Design, plant=(), reference_kind: str | None = None, scenario=()) -> tuple:
    """Entries of the closed loop's parameter column ``q``, in order (the one definition of its layout).

    :func:`controller_parameter_names`; then ``plant.<key>`` for each name in
    ``plant``; ``reference.<key>`` for the run-time entries of a reference
    of ``reference_kind`` (:data:`REFERENCE_VALUES`); then the scenario's
    values ``scenario`` (:meth:`fuzzyhinf.scenarios.Scenario.value_names`:
    disturbance amplitudes and times, dead-zone, saturation and backlash
    parameters).
    """
    return (controller_parameter_names(design) + tuple(f"plant.{key}" for key in plant)
            + tuple(f"reference.{key}" for key in REFERENCE_VALUES.get(reference_kind, ())) + tuple(scenario))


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
        ``K``, ``K0``, ``P0K0`` (SX columns of length n), ``lambda``,
        ``gamma1``, ``gamma2``, ``M_f``, ``M_g``, ``epsilon``, ``alpha``;
        ``fuzzy`` (partition key -> per input ``(centres, width)``, or
        ``(centres, width, footprint)`` for an interval type-2 system, what
        :func:`fuzzyhinf.fuzzy.basis_sx` takes; key ``"bmm_weight"`` -> η
        for the BMM type reducer), ``plant`` and ``reference``
        (dicts key -> SX) and ``scenario`` (list of SX, in the order of
        :meth:`fuzzyhinf.scenarios.Scenario.value_names`).
    """
    names = tuple(names)
    at = {name: q[i] for i, name in enumerate(names)}
    n = sum(name.startswith("K[") for name in names)
    out = {key: ca.vertcat(*[at[f"{key}[{i}]"] for i in range(n)]) for key in ("K", "K0", "P0K0")}
    out.update({"lambda": at["lambda"], "gamma1": at["gamma[0]"], "gamma2": at["gamma[1]"], "M_f": at["M_f"],
                "M_g": at["M_g"], "epsilon": at["epsilon"], "alpha": at["alpha"]})
    out.update(fuzzy=_unpack_fuzzy(names, at), plant={}, reference={}, scenario=[])
    for name in names[names.index("alpha") + 1:]:
        head, _, key = name.partition(".")
        if head in ("plant", "reference"):
            out[head][key] = at[name]
        elif head != "fuzzy":
            out["scenario"].append(at[name])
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


def measured_output(x1, p, on_loss: str):
    """What the controller sees (spec §1, §8 D–E) and the held value after the step.

    Parameters
    ----------
    x1 : SX
        True output ``y = x1``.
    p : SX, shape (3,)
        ``(ν, arrival, held)`` of the step.
    on_loss : {"hold", "zero"}

    Returns
    -------
    ym, held_next : SX
        ``y_m = x1 + ν`` on arrival, else ``held`` (or 0); the held value is
        updated to ``x1 + ν`` when the sample arrives.
    """
    nu, arrival, held = p[0], p[1], p[2]
    lost_value = held if on_loss == "hold" else ca.SX(0.0)
    ym = ca.if_else(arrival > 0.5, x1 + nu, lost_value)
    held_next = ca.if_else(arrival > 0.5, x1 + nu, held)
    return ym, held_next


def tracking_errors(Yd: list, xhat, ym):
    """Spec §2: ``ê = Y_d − x̂`` (column) and the measured ``ẽ1 = x̂1 − y_m``."""
    n = xhat.numel()
    ehat = ca.vertcat(*Yd[:n]) - xhat
    return ehat, xhat[0] - ym


def fuzzy_regressors(design: Design, xhat, ubar, par: dict | None = None):
    """Spec §3 (zero-order TS basis ξ(z), z = (x̂, ū)), §3.1 (interval type-2) or §11 (first-order regressor).

    ``par`` is :func:`unpack_parameters` of the parameter column: the set
    centres and widths, the footprints and η are its entries
    (``par["fuzzy"]``); without it, the numbers of the design.

    Returns
    -------
    xi_f, xi_g : SX columns
        Regressors of f̂ and ĝ; the same object when ĝ shares f̂'s partition.
    """
    values = (par or {}).get("fuzzy", {})
    inputs_f, inputs_g = design.fuzzy_inputs, design.g_inputs
    if design.kind == "oiaftsfc":
        xi_f = fuzzy.first_order_regressor_sx(xhat, ubar, inputs_f, values.get("inputs"))
        xi_g = xi_f if inputs_g is None else fuzzy.first_order_regressor_sx(xhat, ubar, inputs_g,
                                                                             values.get("g_inputs"))
    else:
        z = ca.vertcat(xhat, ubar)
        reducer = design.type_reduction if design.interval_type2 else None
        eta = values.get("bmm_weight", float(design.bmm_weight))
        xi_f = fuzzy.basis_sx(z, inputs_f, values.get("inputs"), reducer, eta)
        xi_g = xi_f if inputs_g is None else fuzzy.basis_sx(z, inputs_g, values.get("g_inputs"), reducer, eta)
    return xi_f, xi_g


def control_law(design: Design, fhat, ghat, yd_n, ehat, et1, par: dict) -> dict:
    """Spec §4 (OH∞IAZTSFC) or §11 (competitor): v = u^(m) and its robust terms.

    ``v = (−f̂ + y_d^(n) + Kᵀê − u_h − u_s) / ĝ`` with ``u_h = −ẽ1/λ`` and
    ``u_s = −(P0K0)ᵀê`` (``P0K0`` from the parameter column, 0 when the
    compensation term is off); v is NaN where ĝ ≤ 0 (``guard = ĝ``, reported
    as a divergence).  The competitor has neither term and floors ĝ at ε
    (``guard = 1``).

    Returns
    -------
    dict
        ``v``, ``uh``, ``us``, ``guard``, ``Kt_e`` (Kᵀê, which the error-form
        observer reuses).
    """
    Kt_e = ca.dot(par["K"], ehat)
    if design.kind == "oiaftsfc":
        v = (-fhat + yd_n + Kt_e) / ca.fmax(ghat, par["epsilon"])
        return {"v": v, "uh": ca.SX(0.0), "us": ca.SX(0.0), "guard": ca.SX(1.0), "Kt_e": Kt_e}
    uh = -et1 / par["lambda"]
    us = -ca.dot(par["P0K0"], ehat) if design.compensation else ca.SX(0.0)
    num = -fhat + yd_n + Kt_e - uh - us
    v = ca.if_else(ghat > 0, num / ghat, np.nan)
    return {"v": v, "uh": uh, "us": us, "guard": ghat, "Kt_e": Kt_e}


def observer_rhs(form: str, xhat, yd_n, Kt_e, fhat, ghat, v, K0, et1):
    """Spec §5: ``x̂'`` of the "error" or the "model" observer form.

    ``error``: ``A0 x̂ + B (y_d^(n) + Kᵀê) − K0 ẽ1``;
    ``model``: ``A0 x̂ + B (f̂ + ĝ v) − K0 ẽ1`` (K0 the realisable gain).
    """
    n = xhat.numel()
    A0 = ca.DM(shift_matrix(n))
    B = ca.DM(input_vector(n))
    drive = (yd_n + Kt_e) if form == "error" else (fhat + ghat * v)
    return ca.mtimes(A0, xhat) + B * drive - K0 * et1


def input_chain_rhs(ubar, v):
    """Spec §1: the controller's integrator chain ``ū' = (u', ..., u^(m−1), v)``.

    Empty (an SX column of length 0) for m = 0: there is no chain, v = u.
    """
    m = ubar.numel()
    if m == 0:
        return ca.SX(0, 1)
    return ca.vertcat(*[ubar[k] for k in range(1, m)], v) if m > 1 else ca.vertcat(v)


def control_input(ubar, v):
    """The controller's input u: ``ū_1``, or v itself for m = 0 (spec v3 §1, no input chain)."""
    return ubar[0] if ubar.numel() else v


def filter_bank_rhs(states, regressor, alpha, order: int):
    """Spec §6: every component of ``regressor`` through ``1/L(s) = 1/(s + α)^order`` (state space).

    The realisation is the cascade of ``order`` first-order lags ``1/(s + α)``:

        z_1' = −α z_1 + ξ,    z_k' = −α z_k + z_{k−1} (k = 2..order),    L⁻¹(s) ξ = z_order,

    so state ``z_k`` is ``ξ`` filtered k times.  α enters each state once and
    linearly (no binomial coefficients, no powers of α: every α is exact, and
    the states are scaled alike for a large α), and α is a run-time entry of
    the parameter column (spec §13); the realisation is the same
    ``1/(s + α)^order`` as any other (RK4 is invariant under a linear change
    of the state coordinates, so another realisation differs in rounding only).

    Parameters
    ----------
    states : SX, shape (order·M,)
        Filter states, component by component: entries ``j·order .. j·order
        + order − 1`` are ``z_1 .. z_order`` of regressor component j.
    regressor : SX, shape (M,)
    alpha : SX or float
        The filter pole −α (rad/s).
    order : int
        n − 1; 0 means no filter (n = 1).

    Returns
    -------
    filtered, dstates : SX
        ``L⁻¹(s) regressor`` (shape (M,)) and the filter states' derivative.
    """
    if order == 0:
        return regressor, ca.SX(0, 1)
    gain = -alpha
    filtered, rates = [], []
    for j in range(regressor.numel()):
        z = [states[j * order + k] for k in range(order)]
        drive = [regressor[j]] + z[:-1]
        rates += [gain * z[k] + drive[k] for k in range(order)]
        filtered.append(z[-1])
    return ca.vertcat(*filtered), ca.vertcat(*rates)


#: Relative band ``|θ|² ≥ M²(1 − SPHERE_TOLERANCE)`` in which the norm rules treat θ as on the
#: sphere when the step projection is on (see :func:`wang_projection`).
SPHERE_TOLERANCE = 1e-12


def wang_projection(theta, rate, regressor, bound, sphere_tolerance: float = 0.0):
    """Spec §6: the law ``θ' = −rate · regressor`` kept inside the ball ``|θ| ≤ bound``.

    When ``|θ| ≥ bound`` and the law points outward (``rate·θᵀregressor < 0``)
    its radial part is removed: ``θ' = −rate·regressor + rate·θ θᵀregressor/|θ|²``.
    ``rate = γ1 ẽ1`` with the regressor ξ_f' for θ_f; ``γ2 ẽ1 v`` with ξ_g'
    (v1 law) or ``γ2 ẽ1`` with φ_g = L⁻¹(ξ_g v) (v2 law) for θ_g.

    ``sphere_tolerance`` widens the test to ``|θ|² ≥ bound²(1 − tol)``.  With
    the step projection on, θ is put back *on* the sphere after every step,
    exact only to rounding; read literally, the rule would then be decided by
    the last bit of |θ|², and the choice changes the next step at first order
    (the θ_g retraction is not radial).  The closed loop passes
    :data:`SPHERE_TOLERANCE` then, and 0 (the literal v1 rule) otherwise.
    """
    norm2 = ca.dot(theta, theta)
    along = ca.dot(theta, regressor)
    limit = bound ** 2 if sphere_tolerance == 0 else bound ** 2 * (1.0 - sphere_tolerance)
    outward = ca.logic_and(norm2 >= limit, rate * along < 0)
    coef = ca.if_else(outward, rate * along / ca.fmax(norm2, 1e-300), 0.0)
    return (-rate) * regressor + coef * theta


def epsilon_rule(theta, law, indices, eps):
    """Spec §6: a component ``θ_i ≤ ε`` (i in ``indices``) whose law would decrease it stays put."""
    rows = [law[i] for i in range(law.numel())]
    for i in indices:
        i = int(i)
        rows[i] = ca.if_else(ca.logic_or(theta[i] > eps, rows[i] >= 0), rows[i], 0.0)
    return ca.vertcat(*rows)


def adaptive_laws(design: Design, theta_f, theta_g, xif_filt, phi_g, et1, v, par: dict):
    """Spec §6: ``θ_f'`` and ``θ_g'`` with the Wang projection (norm rule first, ε rule last).

    ``phi_g`` is ``ξ_g'`` (``g_regressor = "spec"``, multiplied by v in the
    law) or ``φ_g = L⁻¹(s)(ξ_g v)`` (``"filtered_product"``, the v2 default).
    """
    et1_g2 = par["gamma2"] * et1
    rate_g = et1_g2 if design.g_regressor == "filtered_product" else et1_g2 * v
    tol = SPHERE_TOLERANCE if design.step_projection else 0.0
    dthf = wang_projection(theta_f, par["gamma1"] * et1, xif_filt, par["M_f"], tol)
    dthg = wang_projection(theta_g, rate_g, phi_g, par["M_g"], tol)
    return dthf, epsilon_rule(theta_g, dthg, design.epsilon_indices(), par["epsilon"])


def step_projection(theta_f, theta_g, eps_indices, par: dict):
    """Spec §6 "step projection": retract θ onto its constraint sets after a step.

    θ_f: ``θ_f·M_f/|θ_f|`` when ``|θ_f| > M_f``.  θ_g: ``max(θ_g,i, ε)`` on
    ``eps_indices``; then, when ``|θ_g| > M_g``, ``b + r w`` with ``b`` = ε on
    those components and 0 elsewhere, ``w = θ_g − b`` and ``r`` the larger
    root of ``|b + r w|² = M_g²`` (needs ``|b| < M_g``, which the design
    loader ensures).

    Returns
    -------
    theta_f, theta_g : SX
        The retracted parameter vectors.
    """
    Mf, Mg, eps = par["M_f"], par["M_g"], par["epsilon"]
    nf = ca.norm_2(theta_f)
    thf = theta_f * ca.if_else(nf > Mf, Mf / nf, 1.0)  # θ_f · 1.0 = θ_f: one scale for every component
    mask = np.zeros(theta_g.numel())
    mask[np.asarray(eps_indices, int)] = 1.0
    rows = [ca.fmax(theta_g[i], eps) if mask[i] else theta_g[i] for i in range(theta_g.numel())]
    floored = ca.vertcat(*rows)
    b = ca.DM(mask) * eps
    w = floored - b
    a, beta, c = ca.dot(w, w), ca.dot(b, w), ca.dot(b, b) - Mg ** 2
    root = ca.sqrt(beta ** 2 - a * c)
    # larger root of a r² + 2 β r + c = 0 (c < 0), in the form without cancellation
    r = ca.if_else(beta >= 0, -c / (beta + root), (root - beta) / ca.fmax(a, 1e-300))
    thg = ca.if_else(ca.dot(floored, floored) > Mg ** 2, b + r * w, floored)
    return thf, thg


def controller_dynamics(design: Design, observer_form: str, block: dict, ym, Yd: list, par: dict,
                        v_held=None) -> dict:
    """The controller part of the loop (spec §2–§6) wired once: its law and its states' derivative.

    Parameters
    ----------
    design : Design
    observer_form : {"error", "model"}
    block : dict of str to SX
        The controller's state blocks ``xhat``, ``ubar``, ``theta_f``,
        ``theta_g``, ``zf``, ``zg`` (see :func:`state_layout`).
    ym : SX
        The measurement the controller sees.
    Yd : list of SX, length n + 1
        ``(y_d, ..., y_d^(n))``.
    par : dict
        :func:`unpack_parameters` of the parameter column (gains, α, the fuzzy
        systems' centres and widths ...).
    v_held : SX, optional
        The v the states are integrated with; default the law's own v (the
        continuous loop).  A sampled-data controller (spec §14) holds the v of
        the last sample.

    Returns
    -------
    dict
        ``ds`` (the derivative of ``(x̂, ū, θ_f, θ_g, z_f, z_g)``, in the
        state order), ``v`` (the v the states see), ``law``
        (:func:`control_law`), ``fhat``, ``ghat``, ``ehat``, ``et1``.
    """
    n = design.n
    xh, ub, thf, thg = (block[k] for k in ("xhat", "ubar", "theta_f", "theta_g"))
    ehat, et1 = tracking_errors(Yd, xh, ym)
    xi_f, xi_g = fuzzy_regressors(design, xh, ub, par)
    fhat, ghat = ca.dot(thf, xi_f), ca.dot(thg, xi_g)
    law = control_law(design, fhat, ghat, Yd[n], ehat, et1, par)
    v = law["v"] if v_held is None else v_held
    dxh = observer_rhs(observer_form, xh, Yd[n], law["Kt_e"], fhat, ghat, v, par["K0"], et1)
    xif_filt, dzf = filter_bank_rhs(block["zf"], xi_f, par["alpha"], n - 1)
    if design.own_g_bank:  # with g_regressor "filtered_product" this bank filters ξ_g·v
        product = design.g_regressor == "filtered_product"
        phi_g, dzg = filter_bank_rhs(block["zg"], xi_g * v if product else xi_g, par["alpha"], n - 1)
    else:
        phi_g, dzg = xif_filt, ca.SX(0, 1)
    dthf, dthg = adaptive_laws(design, thf, thg, xif_filt, phi_g, et1, v, par)
    ds = ca.vertcat(dxh, input_chain_rhs(ub, v), dthf, dthg, dzf, dzg)
    return {"ds": ds, "v": v, "law": law, "fhat": fhat, "ghat": ghat, "ehat": ehat, "et1": et1}


class ClosedLoop:
    """Symbolic closed loop of one design under one scenario.

    Parameters
    ----------
    design : Design
        The design as it is simulated (apply the case-G variant before).
    scenario : Scenario, optional
        Disturbance, dead-zone and loss behaviour (default: case A).
    observer_form : {"error", "model"}, optional
        Overrides ``design.observer_form``.
    plant : Plant, optional
        Overrides the registered ``design.plant_model`` (its numbers are then
        baked into the loop: ``q`` has no plant entries).

    Attributes
    ----------
    n, m : int
    state_size : int
    state_names : list of str
        ``"x[0]"``, ``"xhat[1]"``, ``"theta_g[3]"``, ``"zf[5]"`` ...
    slices : dict of str to slice
        Where each block lives in the state column.
    rhs : casadi.Function
        ``(t, s, p) -> ds``, the right-hand side (spec §1, §4–§6).
    stage : casadi.Function
        ``(t, s, p) -> (ds, guard)``; ``guard`` is ĝ for the proposed
        controller (v is NaN when ĝ ≤ 0, reported as a divergence) and 1 for
        the competitor (whose law floors ĝ at ε).
    signals : casadi.Function
        ``(t, s, p) -> (y, ym, yd, ...)``, the outputs :data:`SIGNALS`.
    plant : Plant
        The plant with this design's numbers (checked by
        :func:`~fuzzyhinf.plants.get_plant`).
    plant_parameters : tuple of str
        The plant parameters that are entries ``plant.<key>`` of ``q`` (the
        registered defaults' names when the factory accepts symbols,
        :func:`~fuzzyhinf.plants.accepts_symbols`; else empty).
    parameter_names : tuple of str
        Entries of the parameter column ``q`` (:func:`parameter_names`):
        ``K[i]``, ``K0[i]``, ``P0K0[i]``, ``lambda``, ``gamma[0]``,
        ``gamma[1]``, ``M_f``, ``M_g``, ``epsilon``, then ``plant.<key>``,
        ``reference.value`` (step) or ``reference.amplitude``,
        ``reference.offset`` (sine), then ``sine_disturbance.amplitude`` /
        ``pulse_disturbance.amplitude`` when case B / C is in the scenario.
    stage_parametric, signals_parametric : casadi.Function
        ``stage`` and ``signals`` with ``q`` as a fourth input
        ``(t, s, p, q)``; ``stage``, ``rhs`` and ``signals`` are these with
        this design's :meth:`parameter_values` substituted.  The integrator
        compiles the parametric ones, so one library serves every design of
        the same :func:`structure_key`.
    stage_signals_parametric : casadi.Function
        ``(t, s, p, q) -> (ds, guard, signals)``, both in one Function
        (``signals`` the column of :data:`SIGNALS`); the compiled integrator
        evaluates it at every RK4 stage and keeps the signals of the first.
    held_update : casadi.Function
        ``(s, p) -> held'``: the held measurement after a step starting at s
        (unchanged over a step for a sampled-data controller: it changes at
        the samples only).
    sample_steps : int
        RK4 steps per sample period (spec §14), 0 for continuous control.
    sample_update_parametric : casadi.Function or None
        ``(t, s, p, q) -> (s', held')``: the sample at t: the controller reads
        ``y_m`` (noise, loss) and ``y_d, ..., y_d^(n)`` and computes ``v_k``
        from its state; ``s'`` is ``s`` with the ``sampled`` block replaced.
    delay_max : int
        Case J: the ring's length in steps, the largest delay (``delay.steps``
        in ``q``) this closed loop serves; 0 without a delay.
    input_size : int
        Length of the stage input ``p``: 3, or 3 + m + 1 with a delay.
    actuator_size : int
        m + 1, the delayed actuator values per stage.
    delay_initial_parametric : casadi.Function or None
        ``(s, q) -> (u, 0, ..., 0)`` after the actuator blocks: what the plant
        sees before t = τ (u(0) held).
    reference_parametric : casadi.Function
        ``(t, q) -> (y_d, ..., y_d^(n))``, column of length n + 1 (see
        :meth:`reference_grid`).  There is no ``reference`` Function of t
        alone: the integrator would compile the design's numbers into its
        library.
    """

    def __init__(self, design: Design, scenario: Scenario | None = None,
                 observer_form: str | None = None, plant: Plant | None = None):
        self.design = design
        self.scenario = scenario if scenario is not None else Scenario()
        self.observer_form = observer_form or design.observer_form
        if self.observer_form not in ("error", "model"):
            raise DesignError("controller.observer_form", self.observer_form, "'error' or 'model'")
        self.plant = plant if plant is not None else get_plant(design.plant_model, design.plant_params)
        symbolic = plant is None and accepts_symbols(design.plant_model)
        self.plant_parameters = tuple(plant_defaults(design.plant_model)) if symbolic else ()
        check_order(self.plant.name, (self.plant.n, self.plant.m), design.n, design.m)
        self.kind = design.kind
        self.n, self.m = design.n, design.m
        self._structure = structure_key(design)
        self._build()

    # ------------------------------------------------------------------
    def _build(self) -> None:
        """Wire the spec sections into the stage, signal and projection Functions."""
        d = self.design
        n = self.n
        self.slices, self.state_names, self.state_size = state_layout(d, self.scenario)
        self.rules_f = fuzzy.rule_count(d.fuzzy_inputs)
        self.rules_g = fuzzy.rule_count(d.g_inputs if d.g_inputs is not None else d.fuzzy_inputs)
        self.theta_f_size, self.theta_g_size = d.regressor_size, d.theta_g_size
        self.parameter_names = parameter_names(d, self.plant_parameters, d.reference["kind"],
                                               self.scenario.value_names())
        # spec §14 sampled-data controller (RK4 steps per period, 0: continuous) and case J delay
        self.sample_steps, self.delay_max = d.sample_steps, self.scenario.delay_max
        self.actuator_size = self.m + 1  # (u, ..., u^(m-1), v) as the plant sees them
        self.input_size = 3 + (self.actuator_size if self.delay_max else 0)
        self.signal_names = SIGNALS
        t = ca.SX.sym("t")
        s = ca.SX.sym("s", self.state_size)
        p = ca.SX.sym("p", self.input_size)
        q = ca.SX.sym("q", len(self.parameter_names))
        par = unpack_parameters(q, self.parameter_names)
        block = {key: s[sl] for key, sl in self.slices.items()}
        x, xh, ub = (block[k] for k in ("x", "xhat", "ubar"))
        # the plant, the reference and the disturbances with q entries in place of their numbers
        plant = symbolic_plant(d.plant_model, par["plant"]) if self.plant_parameters else self.plant
        scenario = self.scenario.with_values(par["scenario"]) if par["scenario"] else self.scenario

        Yd = reference_sx(d.reference, t, n, par["reference"])
        ym, held_next = measured_output(x[0], p, self.scenario.on_loss)
        Yd_c, v_held = Yd, None
        if self.sample_steps:  # the controller sees what it read at the last sample (sample_update)
            held_block = block["sampled"]
            ym, v_held, Yd_c = held_block[0], held_block[1], [held_block[2 + i] for i in range(n + 1)]
            held_next = p[2]  # the held measurement of case E changes only at a sample
        ctl = controller_dynamics(d, self.observer_form, block, ym, Yd_c, par, v_held)
        law, v, fhat, ghat = ctl["law"], ctl["v"], ctl["fhat"], ctl["ghat"]
        ehat, et1 = ctl["ehat"], ctl["et1"]
        w = block.get("w")  # the play operator's output (case I), else None
        ub_p, v_p = scenario.actuator(ub, v, w)  # the plant behind the actuator (cases F, H, I)
        act = None
        if self.delay_max:  # case J: the plant sees the actuator values of delay.steps steps ago (p)
            act = ca.vertcat(ub_p, v_p)
            ub_p, v_p = p[3:3 + self.m], p[3 + self.m]
        dist = scenario.disturbance(t)
        dx = plant.dynamics(x, ub_p, v_p, dist)
        ds = ca.vertcat(dx, ctl["ds"], ca.SX.zeros(self.slices["sampled"].stop - self.slices["sampled"].start))
        if w is not None:  # w is the last block of the state column: its derivative comes last
            ds = ca.vertcat(ds, scenario.backlash_rate(ub, v, w))

        values = {
            "y": x[0], "ym": ym, "yd": Yd[0], "yd_n": Yd[n], "ehat1": ehat[0], "etilde1": et1,
            "etilde1_true": xh[0] - x[0], "u": control_input(ub, v), "v": v, "fhat": fhat, "ghat": ghat,
            "f": ca.SX(plant.f(x, ub_p)), "g": ca.SX(plant.g(x, ub_p)),
            "u_plant": control_input(ub_p, v_p), "v_plant": v_p, "uh": law["uh"], "us": law["us"], "d": dist,
        }
        self._make_functions(t, s, p, q, ds, law["guard"], [ca.SX(values[k]) for k in SIGNALS],
                             held_next, Yd, par, act)
        self._make_sampled_functions(t, s, p, q, Yd, par, block, scenario)

    def _make_sampled_functions(self, t, s, p, q, Yd, par, block, scenario) -> None:
        """``sample_update_parametric`` (spec §14) and ``delay_initial_parametric`` (case J), or None."""
        self.sample_update_parametric = self.delay_initial_parametric = None
        if self.sample_steps:
            ym_k, held_k = measured_output(block["x"][0], p, self.scenario.on_loss)
            v_k = controller_dynamics(self.design, self.observer_form, block, ym_k, Yd, par)["v"]
            sl = self.slices["sampled"]
            s_new = ca.vertcat(s[:sl.start], ym_k, v_k, *Yd, s[sl.stop:])
            self.sample_update_parametric = ca.Function("sample_q", [t, s, p, q], [s_new, held_k],
                                                        ["t", "s", "p", "q"], ["s_sampled", "held"])
        if self.delay_max:
            ub = block["ubar"]
            # u(0) held, zero derivatives; for m = 0 (no input chain) the actuator at rest, u = 0
            ub0 = ca.vertcat(ub[0], ca.SX.zeros(self.m - 1)) if self.m else ca.SX(0, 1)
            extra = {"w": block["w"]} if getattr(scenario, "backlash", None) is not None else {}
            a_u, a_v = scenario.actuator(ub0, ca.SX(0.0), **extra)
            self.delay_initial_parametric = ca.Function("delay_init_q", [s, q], [ca.vertcat(a_u, a_v)],
                                                        ["s", "q"], ["actuator"])

    def _make_functions(self, t, s, p, q, ds, guard, sig, held_next, Yd, par, act=None) -> None:
        """The casadi Functions of the closed loop (see the class docstring)."""
        names = ["t", "s", "p", "q"]
        extra, extra_names = ([act], ["actuator"]) if act is not None else ([], [])
        self.stage_parametric = ca.Function("stage_q", [t, s, p, q], [ds, guard] + extra, names,
                                            ["ds", "guard"] + extra_names)
        self.signals_parametric = ca.Function("signals_q", [t, s, p, q], sig, names, list(SIGNALS))
        # both from the same expressions (shared subexpressions computed once): the compiled
        # integrator takes the signals of grid point k from the first RK4 stage of step k
        self.stage_signals_parametric = ca.Function("stage_signals_q", [t, s, p, q],
                                                    [ds, guard, ca.vertcat(*sig)] + extra, names,
                                                    ["ds", "guard", "signals"] + extra_names)
        self.step_projection_parametric = None
        lo, mid, hi = self.slices["theta_f"].start, self.slices["theta_g"].start, self.slices["theta_g"].stop
        self.projection_block = (lo, hi)
        if self.design.step_projection:  # on the (θ_f, θ_g) block of the state only
            theta = ca.SX.sym("theta", hi - lo)
            thf, thg = step_projection(theta[:mid - lo], theta[mid - lo:], self.design.epsilon_indices(), par)
            self.step_projection_parametric = ca.Function("project_q", [theta, q], [ca.vertcat(thf, thg)],
                                                          ["theta", "q"], ["theta_projected"])
        # the same expressions with this design's numbers in place of q
        q0 = ca.DM(self.parameter_values())
        ds0, guard0 = (ca.substitute(e, q, q0) for e in (ds, guard))
        self.rhs = ca.Function("rhs", [t, s, p], [ds0], ["t", "s", "p"], ["ds"])
        self.stage = ca.Function("stage", [t, s, p], [ds0, guard0], ["t", "s", "p"], ["ds", "guard"])
        self.held_update = ca.Function("held_update", [s, p], [held_next], ["s", "p"], ["held"])
        self.reference_parametric = ca.Function("reference_q", [t, q], [ca.vertcat(*Yd)], ["t", "q"], ["Yd"])
        self.signals = ca.Function("signals", [t, s, p], [ca.substitute(e, q, q0) for e in sig],
                                   ["t", "s", "p"], list(SIGNALS))
        self.symbols = {"t": t, "s": s, "p": p, "q": q}

    # ------------------------------------------------------------------
    def _same_structure(self, design: Design | None) -> Design:
        """``design`` (default: the closed loop's own), refused when its structure differs."""
        if design is None or design is self.design:
            return self.design
        if structure_key(design) != self._structure:
            key = structure_difference(self.design, design)
            raise ValueError(f"design {design.name!r} has another structure than the closed loop's "
                             f"({self.design.name!r}): {key!r} differs, and it fixes the compiled loop; "
                             f"only run-time values (closedloop.VALUE_FIELDS) may differ")
        return design

    def parameter_values(self, design: Design | None = None, scenario: Scenario | None = None) -> np.ndarray:
        """Numeric value of the parameter column ``q`` for a design, shape (len(parameter_names),).

        ``(K, K0, P0 K0, λ, γ1, γ2, M_f, M_g, ε)`` (K0 the realisable gain, P0
        from ``A1ᵀP0 + P0A1 = −Q0``; ``P0 K0 = 0`` when the compensation term
        is off or for the competitor), then the plant parameters (checked by
        :func:`~fuzzyhinf.plants.plant_values`), the reference values and the
        disturbance amplitudes of ``scenario``, in the order of
        :attr:`parameter_names`.  ``design`` defaults to the closed loop's
        own; another design must have the same structure
        (:func:`structure_key`), which :func:`fuzzyhinf.simulate` ensures.
        ``scenario`` defaults to the closed loop's own for its own design and
        to the design's ``cases`` read for the closed loop's case letters for
        another design.

        Raises
        ------
        ValueError
            A design of another structure (naming the key), or a scenario
            whose disturbances are not the closed loop's.
        DesignError
            Plant parameters the plant refuses (``plant.params.<key>``).
        """
        d = self._same_structure(design)
        values = dict(zip(self.parameter_names, self._controller_values(d)))
        if self.plant_parameters:
            values.update((f"plant.{k}", v) for k, v in plant_values(d.plant_model, d.plant_params).items())
        defaults = {"value": 1.0, "offset": 0.0}
        for key in REFERENCE_VALUES.get(d.reference["kind"], ()):
            values[f"reference.{key}"] = float(d.reference.get(key, defaults.get(key)))
        scenario = self._scenario_of(d, scenario)
        values.update(zip(scenario.value_names(), scenario.values()))
        if self.delay_max and not 1 <= values["delay.steps"] <= self.delay_max:
            raise DesignError("cases.delay.tau", values["delay.steps"] * d.dt,
                              f"a delay of at most {self.delay_max} steps dt (cases.delay.max_tau of the build); "
                              "declare a larger max_tau")
        return np.array([values[name] for name in self.parameter_names], float)

    def _controller_values(self, d: Design) -> np.ndarray:
        """The controller entries of ``q`` for a design (:func:`controller_parameter_values`)."""
        return controller_parameter_values(d)

    def _scenario_of(self, design: Design, scenario: Scenario | None) -> Scenario:
        """The scenario whose values go into ``q`` (see :meth:`parameter_values`)."""
        if scenario is None:
            own = design is self.design or not self.scenario.value_names()
            scenario = self.scenario if own else build_scenario(design, self.scenario.letters,
                                                                 on_loss=self.scenario.on_loss)
        if scenario.value_names() != self.scenario.value_names():
            raise ValueError(f"scenario {scenario.label!r} has the values "
                             f"{list(scenario.value_names())}, the closed loop "
                             f"{list(self.scenario.value_names())}; pass the scenario it was built for")
        return scenario

    def reference_grid(self, t, parameters=None) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` on a time grid, shape (n + 1, N), CasADi's virtual machine.

        Parameters
        ----------
        t : array_like, shape (N,)
            Times, s.
        parameters : ndarray, optional
            The parameter column ``q`` (default: :meth:`parameter_values`).
        """
        t = np.asarray(t, float).reshape(1, -1)
        q = self.parameter_values() if parameters is None else np.asarray(parameters, float).reshape(-1, 1)
        return np.array(self._mapped_reference(t.shape[1])(t, q))

    def _mapped_reference(self, count: int):
        """``reference_parametric`` mapped over ``count`` points, kept for the last 8 counts.

        Building the map costs about 10 ms, more than evaluating it over 10 000
        points: it is built once per length.
        """
        if count <= 1:
            return self.reference_parametric
        maps = self.__dict__.setdefault("_reference_maps", LRU(8))
        return maps.get(count, lambda: self.reference_parametric.map(count))

    # ------------------------------------------------------------------
    def initial_state(self, design: Design | None = None) -> np.ndarray:
        """Initial state column from the design, shape (state_size,).

        ``x(0)``, ``x̂(0)``, ``ū(0)`` from ``simulation``; ``θ_f(0)``,
        ``θ_g(0)`` from ``adaptation`` (a scalar fills every component — for
        the competitor only the constant-term entries, spec §11); filter
        states 0; with backlash ``w(0) = u(0)``.  ``design`` defaults to the closed loop's own (another one
        must have the same structure, :func:`structure_key`).
        """
        d = self._same_structure(design)
        s0 = np.zeros(self.state_size)
        sl = self.slices
        s0[sl["x"]] = d.x0
        s0[sl["xhat"]] = d.xhat0
        s0[sl["ubar"]] = d.u0
        s0[sl["theta_f"]] = d.initial_theta_f()
        s0[sl["theta_g"]] = d.initial_theta_g()
        if "w" in sl:
            s0[sl["w"]] = d.u0[0]  # the play starts centred on u(0) (spec §8 I)
        return s0

    def block(self, states: np.ndarray, name: str) -> np.ndarray:
        """The columns of one block (``"x"``, ``"theta_g"`` ...) of a (N, state_size) array."""
        return np.asarray(states)[..., self.slices[name]]

    def evaluate_signals(self, t, states, p) -> dict:
        """Evaluate :attr:`signals` along a trajectory.

        Parameters
        ----------
        t : ndarray, shape (N,)
        states : ndarray, shape (N, state_size)
        p : ndarray, shape (N, input_size)
            ``(ν, arrival, held)`` per point (and the delayed actuator
            values with case J).

        Returns
        -------
        dict of str to ndarray, shape (N,)
        """
        t = np.asarray(t, float).reshape(1, -1)
        N = t.shape[1]
        fun = self.signals.map(N) if N > 1 else self.signals
        outs = fun(t, np.asarray(states, float).T, np.asarray(p, float).T)
        return {k: np.array(o).reshape(-1) for k, o in zip(SIGNALS, outs)}
