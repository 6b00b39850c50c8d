"""The closed loop of docs/equations.md §1, §4–§6 (and the competitor of §11) in CasADi SX.

:class:`ClosedLoop` builds, once, the symbolic right-hand side of the whole
loop — plant, observer, input chain, L⁻¹(s) filter bank and adaptive laws —
and every signal a figure or a metric needs (v, f̂, ĝ, true f and g, y_m,
...) from the same SX expressions.  Nothing is re-implemented in NumPy.

Where each equation lives (one function per section of docs/equations.md)
-------------------------------------------------------------------------
The builder wires two descriptions, each written once: the controller's kind
(:mod:`fuzzyhinf.controller`: §2 errors, §3 / §11 fuzzy systems, §4 / §11
control law, §5 observer, §6 filters, adaptive laws and step projection) and
the plant side (:mod:`fuzzyhinf.plant_side`: §1 plant and input chain, §8
actuator blocks, disturbances and delay), from what
:func:`fuzzyhinf.loop_structure.resolve_loop` read of the design and the
scenario once.  §2 reference and §8 measurement: :mod:`fuzzyhinf.loop_signals`;
the parameter column ``q``: :mod:`fuzzyhinf.parameter_column`; what fixes the
loop's structure: :mod:`fuzzyhinf.loop_structure`.

State layout (one column ``s``)
-------------------------------
``x`` (n) plant state · ``xhat`` (n) observer · ``ubar`` (m) controller
input chain ``(u, ..., u^(m−1))`` (a block of length 0 for m = 0, whose
control law's v is u itself: no integrator chain, docs/equations.md §1) · ``theta_f`` (M_f) · ``theta_g`` (M_g) ·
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

Sampled-data controller (docs/equations.md §14)
----------------------------------
With ``simulation.sampling.period = q_s·dt`` the state column ends (before
``w``) with the block ``sampled = (y_m,k, v_k, y_d(t_k), ..., y_d^(n)(t_k))``
of zero derivative: the controller's blocks are integrated with these held
values, the plant with ``u^(m) = v_k`` and the true disturbance at the stage
times.  ``sample_update_parametric`` refreshes the block (and the held
measurement of case E) before every step k with ``k % q_s == 0``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .controller import (
    SPHERE_TOLERANCE,
    ControllerKind,
    adaptive_laws,
    control_law,
    controller_dynamics,
    controller_kind,
    controller_structure,
    epsilon_rule,
    filter_bank_rhs,
    fuzzy_regressors,
    observer_rhs,
    step_projection,
    tracking_errors,
    wang_projection,
)
from .design import Design
from .layout import loop_blocks
from .loop_signals import SIGNALS, measured_output, reference_sx
from .loop_structure import (
    VALUE_FIELDS,
    LoopStructure,
    is_value_path,
    resolve_loop,
    structure_difference,
    structure_key,
    structure_view,
)
from .memo import LRU
from .parameter_column import (
    CONTROLLER_SCALARS,
    REFERENCE_VALUES,
    controller_parameter_names,
    controller_parameter_values,
    fuzzy_parameter_names,
    parameter_entries,
    parameter_names,
    unpack_parameters,
)
from .plant_side import control_input, held_actuator, input_chain_rhs, parametric_case, plant_stage
from .plants import Plant
from .scenarios import Scenario, build_scenario

__all__ = ["ClosedLoop", "reference_sx", "structure_key", "structure_view", "is_value_path",
           "structure_difference", "SIGNALS", "VALUE_FIELDS", "REFERENCE_VALUES", "state_layout",
           "parameter_names", "unpack_parameters", "measured_output", "tracking_errors",
           "fuzzy_regressors", "control_law", "observer_rhs", "input_chain_rhs", "control_input", "filter_bank_rhs",
           "wang_projection", "epsilon_rule", "adaptive_laws", "step_projection", "controller_dynamics",
           "controller_parameter_names", "controller_parameter_values", "fuzzy_parameter_names",
           "parameter_entries", "CONTROLLER_SCALARS", "SPHERE_TOLERANCE", "LoopStructure", "resolve_loop",
           "ControllerKind", "controller_kind", "controller_structure"]


def state_layout(design: Design, scenario: Scenario | None = None) -> tuple[dict, list, int]:
    """Blocks of the closed-loop state column (see the module docstring).

    Parameters
    ----------
    design : Design
    scenario : Scenario, optional
        With a backlash component (case I) the column ends with ``w`` (1
        entry, the play operator's output, docs/equations.md §8 I; no ``w`` key otherwise).

    Returns
    -------
    slices : dict of str to slice
        ``x``, ``xhat``, ``ubar``, ``theta_f``, ``theta_g``, ``zf``, ``zg``,
        ``sampled`` (the values a sampled-data controller holds over a
        period, docs/equations.md §14: ``(y_m,k, v_k, y_d(t_k), ..., y_d^(n)(t_k))``, n + 3
        entries with zero derivative; empty for a continuous controller).
    names : list of str
        ``"x[0]"``, ``"theta_g[3]"`` ... one per entry.
    size : int
        Length of the state column.
    """
    blocks = loop_blocks(design.n, controller_kind(design.kind).blocks(controller_structure(design)),
                         bool(design.sample_steps), scenario is not None and scenario.backlash is not None)
    slices, names, start = {}, [], 0
    for key, size in blocks:
        slices[key] = slice(start, start + size)
        names += [f"{key}[{i}]" for i in range(size)]
        start += size
    return slices, names, start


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
    structure : LoopStructure, optional
        The loop already resolved (:func:`~fuzzyhinf.loop_structure.resolve_loop`
        of these arguments; the build memo resolves it once); ``scenario``,
        ``observer_form`` and ``plant`` are then not read.

    Attributes
    ----------
    n, m : int
    state_size : int
    state_names : list of str
        ``"x[0]"``, ``"xhat[1]"``, ``"theta_g[3]"``, ``"zf[5]"`` ...
    slices : dict of str to slice
        Where each block lives in the state column.
    rhs : casadi.Function
        ``(t, s, p) -> ds``, the right-hand side (docs/equations.md §1, §4–§6).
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
        Entries of the parameter column ``q`` (:func:`parameter_names`: the
        controller's, ``plant.<key>``, ``reference.<key>``, the scenario's).
    structure : LoopStructure
        What the loop was built from.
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
        RK4 steps per sample period (docs/equations.md §14), 0 for continuous control.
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
                 observer_form: str | None = None, plant: Plant | None = None, *,
                 structure: LoopStructure | None = None):
        self.design = design
        if structure is None:
            structure = resolve_loop(design, scenario, observer_form, plant)
        self.structure = st = structure
        self.scenario, self.observer_form, self.plant = st.scenario, st.controller.observer_form, st.plant
        self.plant_parameters, self.kind, self.n, self.m = st.plant_parameters, st.controller.kind, st.n, st.m
        self.slices, self.state_names, self.state_size = st.slices, st.state_names, st.state_size
        self.parameter_names, (self.rules_f, self.rules_g) = st.parameter_names, st.rules
        self.theta_f_size, self.theta_g_size = st.controller.regressor_size, st.controller.theta_g_size
        # docs/equations.md §14 sampled-data controller (RK4 steps per period, 0: continuous) and case J delay
        self.sample_steps, self.delay_max = st.sample_steps, st.delay_max
        self.actuator_size = self.m + 1  # (u, ..., u^(m-1), v) as the plant sees them
        self.input_size = 3 + (self.actuator_size if self.delay_max else 0)
        self.signal_names = SIGNALS
        self._build()

    # ------------------------------------------------------------------
    def _build(self) -> None:
        """Wire the controller's kind and the plant side into the stage, signal and projection Functions."""
        st, n = self.structure, self.n
        t, s = ca.SX.sym("t"), ca.SX.sym("s", self.state_size)
        p, q = ca.SX.sym("p", self.input_size), ca.SX.sym("q", len(self.parameter_names))
        par = unpack_parameters(q, self.parameter_names)
        block = {key: s[sl] for key, sl in self.slices.items()}
        x, ub, w = block["x"], block["ubar"], block.get("w")  # w: the play operator's output (case I)
        # the plant, the reference and the disturbances with q entries in place of their numbers
        plant, scenario = parametric_case(st.plant_model, st.plant, par["plant"], st.scenario, par["scenario"])
        Yd = reference_sx(st.reference, t, n, par["reference"])
        ym, held_next = measured_output(x[0], p, st.scenario.on_loss)
        Yd_c, v_held = Yd, None
        if self.sample_steps:  # the controller sees what it read at the last sample (sample_update)
            held_block = block["sampled"]
            ym, v_held, Yd_c = held_block[0], held_block[1], [held_block[2 + i] for i in range(n + 1)]
            held_next = p[2]  # the held measurement of case E changes only at a sample
        ctl = st.kind.equations(st.controller, block, ym, Yd_c, par, v_held, plant=plant)
        v = ctl["v"]
        delayed = p[3:3 + self.actuator_size] if self.delay_max else None  # case J: the ring's values (p)
        side = plant_stage(plant, scenario, t, x, ub, v, w, delayed)
        ds = ca.vertcat(side.dx, ctl["ds"], ca.SX.zeros(self.slices["sampled"].stop - self.slices["sampled"].start))
        if side.dw is not None:  # w is the last block of the state column: its derivative comes last
            ds = ca.vertcat(ds, side.dw)
        sig = ctl["signals"]
        values = {
            "y": x[0], "ym": ym, "yd": Yd[0], "yd_n": Yd[n], "ehat1": sig["ehat1"], "etilde1": sig["etilde1"],
            "etilde1_true": sig["output_estimate"] - x[0], "u": control_input(ub, v), "v": v, "fhat": sig["fhat"],
            "ghat": sig["ghat"], "f": side.f, "g": side.g,
            "u_plant": control_input(side.ubar, side.v), "v_plant": side.v, "uh": sig["uh"], "us": sig["us"],
            "d": side.disturbance,
        }
        self.symbols = {"t": t, "s": s, "p": p, "q": q}
        self._make_functions(ds, ctl["guard"], [ca.SX(values[k]) for k in SIGNALS], held_next, Yd, par,
                             side.actuator if self.delay_max else None)
        self._make_projection(par)
        self._make_sampled_functions(Yd, par, block, scenario, plant)

    def _make_sampled_functions(self, Yd, par, block, scenario, plant) -> None:
        """``sample_update_parametric`` (docs/equations.md §14) and ``delay_initial_parametric`` (case J), or None."""
        t, s, p, q = (self.symbols[k] for k in "tspq")
        self.sample_update_parametric = self.delay_initial_parametric = None
        if self.sample_steps:
            ym_k, held_k = measured_output(block["x"][0], p, self.scenario.on_loss)
            v_k = self.structure.kind.equations(self.structure.controller, block, ym_k, Yd, par, plant=plant)["v"]
            sl = self.slices["sampled"]
            s_new = ca.vertcat(s[:sl.start], ym_k, v_k, *Yd, s[sl.stop:])
            self.sample_update_parametric = ca.Function("sample_q", [t, s, p, q], [s_new, held_k],
                                                        ["t", "s", "p", "q"], ["s_sampled", "held"])
        if self.delay_max:  # what the plant sees before t = τ: u(0) held
            self.delay_initial_parametric = ca.Function("delay_init_q", [s, q],
                                                        [held_actuator(scenario, block["ubar"], block.get("w"))],
                                                        ["s", "q"], ["actuator"])

    def _make_projection(self, par) -> None:
        """Set ``step_projection_parametric`` on the kind's adaptive blocks (docs/equations.md §6), or None,
        and ``projection_block``."""
        kind, q = self.structure.kind, self.symbols["q"]
        self.step_projection_parametric, self.projection_block = None, (0, 0)
        if not kind.adaptive:
            return
        lo, hi = self.slices[kind.adaptive[0]].start, self.slices[kind.adaptive[-1]].stop
        self.projection_block = (lo, hi)
        theta = ca.SX.sym("theta", hi - lo)
        part = {key: theta[self.slices[key].start - lo:self.slices[key].stop - lo] for key in kind.adaptive}
        projected = kind.projection(self.structure.controller, part, par) if kind.projection else None
        if projected is not None:  # on the adaptive blocks of the state only
            self.step_projection_parametric = ca.Function("project_q", [theta, q],
                                                          [ca.vertcat(*(projected[k] for k in kind.adaptive))],
                                                          ["theta", "q"], ["theta_projected"])

    def _make_functions(self, ds, guard, sig, held_next, Yd, par, act=None) -> None:
        """The casadi Functions of the closed loop (see the class docstring)."""
        t, s, p, q = (self.symbols[k] for k in "tspq")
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
        # the same expressions with this design's numbers in place of q
        q0 = ca.DM(self.structure.parameter_values(self.design, self.scenario))
        ds0, guard0 = (ca.substitute(e, q, q0) for e in (ds, guard))
        self.rhs = ca.Function("rhs", [t, s, p], [ds0], ["t", "s", "p"], ["ds"])
        self.stage = ca.Function("stage", [t, s, p], [ds0, guard0], ["t", "s", "p"], ["ds", "guard"])
        self.held_update = ca.Function("held_update", [s, p], [held_next], ["s", "p"], ["held"])
        self.reference_parametric = ca.Function("reference_q", [t, q], [ca.vertcat(*Yd)], ["t", "q"], ["Yd"])
        self.signals = ca.Function("signals", [t, s, p], [ca.substitute(e, q, q0) for e in sig],
                                   ["t", "s", "p"], list(SIGNALS))

    # ------------------------------------------------------------------
    def _same_structure(self, design: Design | None) -> Design:
        """``design`` (default: the closed loop's own), refused when its structure differs."""
        if design is None or design is self.design:
            return self.design
        if structure_key(design) != structure_key(self.design):
            key = structure_difference(self.design, design)
            raise ValueError(f"design {design.name!r} has another structure than the closed loop's "
                             f"({self.design.name!r}): {key!r} differs, and it fixes the compiled loop; "
                             f"only run-time values (closedloop.VALUE_FIELDS) may differ")
        return design

    def parameter_values(self, design: Design | None = None, scenario: Scenario | None = None) -> np.ndarray:
        """Numeric value of the parameter column ``q`` for a design, shape (len(parameter_names),).

        :meth:`LoopStructure.parameter_values` (the controller's numbers, the
        plant parameters, the reference's and the scenario's values).
        ``design`` defaults to the closed loop's own; another design must
        have the same structure (:func:`structure_key`).  ``scenario``
        defaults to the closed loop's own for its own design and to the
        design's ``cases`` read for the closed loop's case letters for another.

        Raises
        ------
        ValueError
            A design of another structure (naming the key), or a scenario
            whose disturbances are not the closed loop's.
        DesignError
            Plant parameters the plant refuses (``plant.params.<key>``).
        """
        d = self._same_structure(design)
        return self.structure.parameter_values(d, self._scenario_of(d, scenario))

    def _scenario_of(self, design: Design, scenario: Scenario | None) -> Scenario:
        """The scenario whose values go into ``q`` (see :meth:`parameter_values`)."""
        if scenario is None:
            own = design is self.design or not self.scenario.value_names()
            scenario = self.scenario if own else build_scenario(design, self.scenario.letters,
                                                                 on_loss=self.scenario.on_loss)
        return self._same_values(scenario)

    def _same_values(self, scenario: Scenario) -> Scenario:
        """``scenario``, refused (ValueError) when its values are not the closed loop's scenario's."""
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
        """Initial state column from the design, shape (state_size,) (:meth:`LoopStructure.initial_state`:
        ``x(0)``, the controller's initial blocks, ``w(0) = u(0)`` with backlash).  ``design`` defaults to
        the closed loop's own (another one must have the same structure, :func:`structure_key`)."""
        return self.structure.initial_state(self._same_structure(design))

    def run_values(self, design: Design, scenario: Scenario) -> tuple:
        """``(q, s0)`` of a run: :meth:`parameter_values` and :meth:`initial_state` of a design of this
        structure under the scenario the closed loop was built for (or one with the same values).

        The design's structure is not checked: the caller took this closed loop from the build memo
        for it (:func:`fuzzyhinf.builds.prepare_run`), whose key is the structure.
        """
        return (self.structure.parameter_values(design, self._same_values(scenario)),
                self.structure.initial_state(design))

    def block(self, states: np.ndarray, name: str) -> np.ndarray:
        """The columns of one block (``"x"``, ``"theta_g"`` ...) of a (N, state_size) array; no columns
        for a block the loop's controller does not have (a baseline's ``xhat``, ``theta_f`` ...,
        docs/equations.md §15)."""
        states = np.asarray(states)
        if name not in self.slices:
            return states[..., :0]
        return states[..., self.slices[name]]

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
