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

import casadi as ca
import numpy as np

from . import fuzzy
from .controller import (
    SPHERE_TOLERANCE,
    adaptive_laws,
    control_law,
    controller_dynamics,
    epsilon_rule,
    filter_bank_rhs,
    fuzzy_regressors,
    observer_rhs,
    step_projection,
    tracking_errors,
    wang_projection,
)
from .design import Design, DesignError
from .layout import state_blocks
from .loop_signals import SIGNALS, measured_output, reference_sx
from .loop_structure import VALUE_FIELDS, is_value_path, structure_difference, structure_key, structure_view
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
from .plant_side import control_input, held_actuator, input_chain_rhs, plant_stage
from .plants import Plant, accepts_symbols, check_order, get_plant, plant_defaults, plant_values, symbolic_plant
from .scenarios import Scenario, build_scenario

__all__ = ["ClosedLoop", "reference_sx", "structure_key", "structure_view", "is_value_path",
           "structure_difference", "SIGNALS", "VALUE_FIELDS", "REFERENCE_VALUES", "state_layout",
           "parameter_names", "unpack_parameters", "measured_output", "tracking_errors",
           "fuzzy_regressors", "control_law", "observer_rhs", "input_chain_rhs", "control_input", "filter_bank_rhs",
           "wang_projection", "epsilon_rule", "adaptive_laws", "step_projection", "controller_dynamics",
           "controller_parameter_names", "controller_parameter_values", "fuzzy_parameter_names",
           "parameter_entries", "CONTROLLER_SCALARS", "SPHERE_TOLERANCE"]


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
        delayed = p[3:3 + self.actuator_size] if self.delay_max else None  # case J: the ring's values (p)
        side = plant_stage(plant, scenario, t, x, ub, v, w, delayed)  # behind the actuator (cases F, H, I)
        act = side.actuator if self.delay_max else None
        ub_p, v_p, dist = side.ubar, side.v, side.disturbance
        ds = ca.vertcat(side.dx, ctl["ds"], ca.SX.zeros(self.slices["sampled"].stop - self.slices["sampled"].start))
        if side.dw is not None:  # w is the last block of the state column: its derivative comes last
            ds = ca.vertcat(ds, side.dw)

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
        if self.delay_max:  # what the plant sees before t = τ: u(0) held
            self.delay_initial_parametric = ca.Function("delay_init_q", [s, q],
                                                        [held_actuator(scenario, block["ubar"], block.get("w"))],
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
