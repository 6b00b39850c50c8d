"""What fixes a closed loop's symbolic equations, and what enters it only as numbers (docs/equations.md §13).

A design's *structure* is its document without :data:`VALUE_FIELDS`:
two designs of one structure have the same SX expressions, differ only in
the parameter column ``q`` (:mod:`fuzzyhinf.parameter_column`) and the
initial state, and share one built and compiled closed loop
(:func:`structure_key` is the key of the build memo, :mod:`fuzzyhinf.builds`).

:func:`resolve_loop` reads once, from a design and a scenario, everything the
closed-loop builder needs (a :class:`LoopStructure`: the controller's kind and
structure, the plant, the scenario's blocks, the reference, the state column
and the parameter column's layout), so that the builder asks the design, the
plant registry and the scenario nothing more.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .controller import ControllerKind, ControllerStructure, controller_kind, controller_structure
from .design import Design, DesignError
from .layout import loop_blocks
from .parameter_column import parameter_names, reference_names, reference_values
from .plants import Plant, accepts_symbols, check_order, get_plant, plant_defaults, plant_values
from .scenarios import Scenario

__all__ = ["VALUE_FIELDS", "structure_view", "is_value_path", "structure_key", "structure_difference",
           "LoopStructure", "resolve_loop"]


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
    "controller": ("K", "K0", "observer_convention", "lambda", "gamma", "Q0", "alpha",
                   # the baselines' numbers (docs/equations.md §15): entries pid.*, smc.*, nominal.* of q
                   "pid.kp", "pid.ki", "pid.kd", "pid.tf", "pid.tr", "pid.anti_windup.u_min",
                   "pid.anti_windup.u_max", "pid.anti_windup.tracking_time", "smc.poles", "smc.coefficients",
                   "smc.k_linear", "smc.k_switch", "smc.boundary", "smc.nominal"),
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
        if key == "controller" and not accepts_symbols(design.plant_model):
            drop = tuple(f for f in drop if f != "smc.nominal")  # so is smc's nominal model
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
    if section == "controller" and rest.startswith("smc.nominal") and not accepts_symbols(design.plant_model):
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



@dataclass(frozen=True, eq=False)
class LoopStructure:
    """A design's closed loop under a scenario, resolved once (:func:`resolve_loop`).

    Attributes
    ----------
    design_name : str
    controller : ControllerStructure
        What the controller's equations read of the design.
    kind : ControllerKind
        The controller's kind (:data:`fuzzyhinf.controller.CONTROLLER_KINDS`).
    plant : Plant
        The plant with the design's numbers.
    plant_model : str
    plant_parameters : tuple of str
        The plant parameters that are entries ``plant.<key>`` of ``q``
        (empty when the plant's numbers are constants of the loop).
    scenario : Scenario
    reference : dict
        ``simulation.reference``.
    sample_steps : int
        RK4 steps per sample period (docs/equations.md §14), 0 for continuous control.
    blocks : tuple of (str, int)
        The state column's blocks, in order (:func:`fuzzyhinf.layout.loop_blocks`).
    parameter_names : tuple of str
        The entries of ``q`` (:func:`fuzzyhinf.parameter_column.parameter_names`).
    rules : tuple of int
        The rules of f̂'s and of ĝ's partition.
    """

    design_name: str
    controller: ControllerStructure
    kind: ControllerKind
    plant: Plant
    plant_model: str
    plant_parameters: tuple
    scenario: Scenario
    reference: dict
    sample_steps: int
    blocks: tuple
    parameter_names: tuple
    rules: tuple

    @property
    def n(self) -> int:
        return self.controller.n

    @property
    def m(self) -> int:
        return self.controller.m

    @property
    def delay_max(self) -> int:
        """Case J: the ring's length in steps (0 without a delay)."""
        return self.scenario.delay_max

    @cached_property
    def slices(self) -> dict:
        """Block name -> its slice of the state column."""
        out, start = {}, 0
        for key, size in self.blocks:
            out[key], start = slice(start, start + size), start + size
        return out

    @cached_property
    def state_names(self) -> list:
        """``"x[0]"``, ``"theta_g[3]"`` ... one per entry of the state column."""
        return [f"{key}[{i}]" for key, size in self.blocks for i in range(size)]

    @property
    def state_size(self) -> int:
        return sum(size for _, size in self.blocks)

    def parameter_values(self, design: Design, scenario: Scenario) -> np.ndarray:
        """The numbers of ``q`` for a design of this structure under ``scenario`` (its values
        :meth:`~fuzzyhinf.scenarios.Scenario.value_names` those of this structure's scenario).

        The controller's (its kind's ``parameter_values``), the plant
        parameters (checked by :func:`~fuzzyhinf.plants.plant_values`), the
        reference values and the scenario's, in the order of
        :attr:`parameter_names`.

        Raises
        ------
        DesignError
            Plant parameters the plant refuses; a delay longer than the ring (``cases.delay.tau``).
        """
        values = dict(zip(self.parameter_names, self.kind.parameter_values(design)))
        if self.plant_parameters:
            values.update((f"plant.{k}", v) for k, v in plant_values(design.plant_model, design.plant_params).items())
        values.update(zip(reference_names(design.reference["kind"]), reference_values(design)))
        values.update(zip(scenario.value_names(), scenario.values()))
        if self.delay_max and not 1 <= values["delay.steps"] <= self.delay_max:
            raise DesignError("cases.delay.tau", values["delay.steps"] * design.dt,
                              f"a delay of at most {self.delay_max} steps dt (cases.delay.max_tau of the build); "
                              "declare a larger max_tau")
        return np.array([values[name] for name in self.parameter_names], float)

    def initial_state(self, design: Design) -> np.ndarray:
        """The state column at t = 0 for a design of this structure: ``x(0)``, the controller kind's
        initial blocks (the others 0), with backlash ``w(0) = u(0)`` (the play starts centred,
        docs/equations.md §8 I)."""
        s0 = np.zeros(self.state_size)
        s0[self.slices["x"]] = design.x0
        for key, value in self.kind.initial_state(design).items():
            s0[self.slices[key]] = value
        if "w" in self.slices:
            s0[self.slices["w"]] = design.u0[0]
        return s0


def resolve_loop(design: Design, scenario: Scenario | None = None, observer_form: str | None = None,
                 plant: Plant | None = None) -> LoopStructure:
    """The :class:`LoopStructure` of a design under a scenario (default case A).

    ``observer_form`` overrides the design's; ``plant`` the registered
    ``design.plant_model`` (its numbers are then constants of the loop: ``q``
    has no plant entries).

    Raises
    ------
    DesignError
        A bad observer form, unknown plant or controller kind, or a plant
        whose order is not the design's n, m.
    """
    scenario = scenario if scenario is not None else Scenario()
    cs = controller_structure(design, observer_form)
    kind = controller_kind(design.kind)
    numbers = plant if plant is not None else get_plant(design.plant_model, design.plant_params)
    symbolic = plant is None and accepts_symbols(design.plant_model)
    plant_parameters = tuple(plant_defaults(design.plant_model)) if symbolic else ()
    check_order(numbers.name, (numbers.n, numbers.m), design.n, design.m)
    names = parameter_names(cs, plant_parameters, design.reference["kind"], scenario.value_names(),
                            controller=kind.parameter_names(cs))
    blocks = loop_blocks(design.n, kind.blocks(cs), bool(design.sample_steps), scenario.backlash is not None)
    return LoopStructure(design_name=design.name, controller=cs, kind=kind, plant=numbers,
                         plant_model=design.plant_model, plant_parameters=plant_parameters, scenario=scenario,
                         reference=design.reference, sample_steps=design.sample_steps, blocks=blocks,
                         parameter_names=names, rules=(design.rules, design.rules_g))
