"""The closed loop of spec §1, §4–§6 (and the competitor of §11) in CasADi SX.

:class:`ClosedLoop` builds, once, the symbolic right-hand side of the whole
loop — plant, observer, input chain, L⁻¹(s) filter bank and adaptive laws —
and every signal a figure or a metric needs (v, f̂, ĝ, true f and g, y_m,
...) from the same SX expressions.  Nothing is re-implemented in NumPy.

State layout (one column ``s``)
-------------------------------
``x`` (n) plant state · ``xhat`` (n) observer · ``ubar`` (m) controller
input chain ``(u, ..., u^(m−1))`` · ``theta_f`` (M_f) · ``theta_g`` (M_g) ·
``zf`` ((n−1)·M_f) filter states of ``L⁻¹(s) ξ_f`` · ``zg`` ((n−1)·M_g), only
when ĝ has its own partition or the design asks for the θ_g regressor
``L⁻¹(s)(ξ_g v)`` (``adaptation.g_regressor: "filtered_product"``; otherwise
one shared bank ``zf``).  Filter
states are stored component by component: entries ``j(n−1) .. j(n−1)+n−2``
belong to regressor component j.

Measurement input ``p = (ν, arrival, held)``
--------------------------------------------
The controller sees ``y_m = x1 + ν`` when ``arrival = 1``, and ``held``
(``on_loss="hold"``) or 0 (``"zero"``) when ``arrival = 0``.  ν, arrival
and held are constant over an integration step (see
:mod:`fuzzyhinf.integrator`).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from . import fuzzy
from .design import Design, DesignError
from .linear import (compensation_matrix, input_vector, shift_matrix,
                     state_feedback_matrix)
from .plants import Plant, get_plant
from .scenarios import Scenario

__all__ = ["ClosedLoop", "filter_realization", "reference_sx", "structure_key", "SIGNALS",
           "VALUE_FIELDS"]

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
#: parameter column ``q`` (:meth:`ClosedLoop.parameter_values`), the initial
#: state, the horizon or the divergence check — so that designs differing only
#: in them share one built (and compiled) closed loop.
VALUE_FIELDS = {
    "": ("name", "description", "notes"),
    "controller": ("K", "K0", "observer_convention", "lambda", "gamma", "Q0"),
    "adaptation": ("theta_f0", "theta_g0", "M_f", "M_g", "epsilon"),
    "simulation": ("T", "x0", "xhat0", "u0", "divergence_bound"),
}


def structure_key(design: Design) -> str:
    """What fixes the symbolic closed loop of a design, as a canonical JSON string.

    The design document without :data:`VALUE_FIELDS`: two designs with the
    same key have the same SX expressions and differ only in the parameter
    column ``q`` and the initial state (plant, n, m, kind, observer form, α,
    compensation on/off, the fuzzy partitions, dt, the reference and the
    cases stay in the key).
    """
    doc = design.document  # read only: a filtered shallow view, no copy of the whole document
    top = VALUE_FIELDS[""]
    view = {}
    for key, value in doc.items():
        if key in top:
            continue
        drop = VALUE_FIELDS.get(key)
        if drop and isinstance(value, dict):
            value = {k: v for k, v in value.items() if k not in drop}
        view[key] = value
    return json.dumps(view, sort_keys=True, default=str)


def filter_realization(alpha: float, n: int):
    """State-space realisation of ``1/L(s) = 1/(s + α)^(n−1)`` (python-control).

    Parameters
    ----------
    alpha : float
        Filter pole ``−α`` (rad/s).
    n : int
        Plant order; the filter has order n − 1.

    Returns
    -------
    A, B, C, D : ndarray or None
        Shapes (n−1, n−1), (n−1, 1), (1, n−1), (1, 1); ``None`` when n = 1
        (no filter).
    """
    if n < 2:
        return None
    den = [math.comb(n - 1, k) * float(alpha) ** k for k in range(n)]
    sys = control.tf2ss(control.tf([1.0], den))
    return (np.asarray(sys.A, float), np.asarray(sys.B, float),
            np.asarray(sys.C, float), np.asarray(sys.D, float))


def reference_sx(reference: dict, t, n: int) -> list:
    """``(y_d, y_d', ..., y_d^(n))`` of the design's reference as SX expressions of t.

    ``{"kind": "step", "value": a}``: ``y_d = a``, derivatives 0 (for t ≥ 0).
    ``{"kind": "sine", "amplitude": a, "omega": ω, "offset": c}``:
    ``y_d = a sin(ω t) + c`` with ``ω`` in rad/s, so
    ``y_d^(k) = a ω^k sin(ω t + kπ/2)``.
    """
    kind = reference["kind"]
    if kind == "step":
        return [ca.SX(float(reference.get("value", 1.0)))] + [ca.SX(0.0)] * n
    if kind == "sine":
        a = float(reference["amplitude"])
        w = float(reference["omega"])
        c = float(reference.get("offset", 0.0))
        out = [a * ca.sin(w * t) + c]
        for k in range(1, n + 1):
            out.append(a * w ** k * ca.sin(w * t + k * math.pi / 2))
        return out
    raise DesignError("simulation.reference.kind", kind, "'step' or 'sine'")


@dataclass(frozen=True)
class _Slices:
    x: slice
    xhat: slice
    ubar: slice
    theta_f: slice
    theta_g: slice
    zf: slice
    zg: slice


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
        Overrides the registered ``design.plant_model``.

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
    parameter_names : tuple of str
        Entries of the parameter column ``q``: ``K[i]``, ``K0[i]``,
        ``P0K0[i]``, ``lambda``, ``gamma[0]``, ``gamma[1]``, ``M_f``, ``M_g``,
        ``epsilon``.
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
        ``(s, p) -> held'``: the held measurement after a step starting at s.
    reference : casadi.Function
        ``t -> (y_d, ..., y_d^(n))`` column of length n + 1.
    """

    def __init__(self, design: Design, scenario: Scenario | None = None,
                 observer_form: str | None = None, plant: Plant | None = None):
        self.design = design
        self.scenario = scenario if scenario is not None else Scenario()
        self.observer_form = observer_form or design.observer_form
        if self.observer_form not in ("error", "model"):
            raise DesignError("controller.observer_form", self.observer_form, "'error' or 'model'")
        self.plant = plant if plant is not None else get_plant(design.plant_model, design.plant_params)
        if self.plant.n != design.n or self.plant.m != design.m:
            raise DesignError("n", design.n, f"n = {self.plant.n}, m = {self.plant.m} as the plant "
                              f"{self.plant.name!r} has (design says n = {design.n}, m = {design.m})")
        self.kind = design.kind
        self.n, self.m = design.n, design.m
        self._structure = structure_key(design)
        self._build()

    # ------------------------------------------------------------------
    def _build(self) -> None:
        d = self.design
        n, m = self.n, self.m
        first_order = self.kind == "oiaftsfc"
        inputs_f = d.fuzzy_inputs
        inputs_g = d.g_inputs if d.g_inputs is not None else d.fuzzy_inputs
        shared = d.g_inputs is None
        product = d.g_regressor == "filtered_product"  # θ_g regressor L⁻¹(ξ_g v) instead of (L⁻¹ξ_g) v
        own_g_bank = not shared or product
        rules_f = fuzzy.rule_count(inputs_f)
        rules_g = fuzzy.rule_count(inputs_g)
        size_f, size_g = d.regressor_size, d.theta_g_size
        nf = n - 1  # filter order
        sizes = [("x", n), ("xhat", n), ("ubar", m), ("theta_f", size_f), ("theta_g", size_g),
                 ("zf", nf * size_f), ("zg", nf * size_g if own_g_bank else 0)]
        slices, names, start = {}, [], 0
        for key, size in sizes:
            slices[key] = slice(start, start + size)
            names += [f"{key}[{i}]" for i in range(size)]
            start += size
        self.slices = slices
        self.state_names = names
        self.state_size = start
        self.rules_f, self.rules_g = rules_f, rules_g
        self.theta_f_size, self.theta_g_size = size_f, size_g

        t = ca.SX.sym("t")
        s = ca.SX.sym("s", self.state_size)
        p = ca.SX.sym("p", 3)
        # design numbers that enter only as values (spec §4–§6): inputs of the parametric
        # Functions, so that one compiled library serves a sweep over them
        q_names = ([f"K[{i}]" for i in range(n)] + [f"K0[{i}]" for i in range(n)]
                   + [f"P0K0[{i}]" for i in range(n)] + ["lambda", "gamma[0]", "gamma[1]", "M_f", "M_g", "epsilon"])
        q = ca.SX.sym("q", len(q_names))
        self.parameter_names = tuple(q_names)
        qK, qK0, qPK = q[0:n], q[n:2 * n], q[2 * n:3 * n]
        q_lam, q_g1, q_g2, q_Mf, q_Mg, q_eps = (q[3 * n + i] for i in range(6))
        nu, arrival, held = p[0], p[1], p[2]
        x = s[slices["x"]]
        xh = s[slices["xhat"]]
        ub = s[slices["ubar"]]
        thf = s[slices["theta_f"]]
        thg = s[slices["theta_g"]]

        # reference and errors (spec §2)
        Yd = reference_sx(d.reference, t, n)
        yd_vec = ca.vertcat(*Yd[:n])
        yd_n = Yd[n]
        ehat = yd_vec - xh
        lost_value = held if self.scenario.on_loss == "hold" else ca.SX(0.0)
        ym = ca.if_else(arrival > 0.5, x[0] + nu, lost_value)
        et1 = xh[0] - ym

        # fuzzy systems (spec §3 / §11)
        if first_order:
            xi_f = fuzzy.first_order_regressor_sx(xh, ub, inputs_f)
            xi_g = xi_f if shared else fuzzy.first_order_regressor_sx(xh, ub, inputs_g)
        else:
            z = ca.vertcat(xh, ub)
            xi_f = fuzzy.basis_sx(z, inputs_f)
            xi_g = xi_f if shared else fuzzy.basis_sx(z, inputs_g)
        fhat = ca.dot(thf, xi_f)
        ghat = ca.dot(thg, xi_g)

        # control law (spec §4 / §11)
        Kt_e = ca.dot(qK, ehat)
        if first_order:
            uh = ca.SX(0.0)
            us = ca.SX(0.0)
            v = (-fhat + yd_n + Kt_e) / ca.fmax(ghat, q_eps)
            guard = ca.SX(1.0)
        else:
            uh = -et1 / q_lam
            if d.compensation:
                us = -ca.dot(qPK, ehat)  # P0 K0 with A1ᵀP0 + P0A1 = −Q0 (parameter_values)
            else:
                us = ca.SX(0.0)
            num = -fhat + yd_n + Kt_e - uh - us
            v = ca.if_else(ghat > 0, num / ghat, np.nan)
            guard = ghat

        # plant (spec §1) behind the actuator (dead-zone, case F)
        ub_p, v_p = self.scenario.actuator(ub, v)
        dist = self.scenario.disturbance(t)
        dx = self.plant.dynamics(x, ub_p, v_p, dist)
        f_true = ca.SX(self.plant.f(x, ub_p))
        g_true = ca.SX(self.plant.g(x, ub_p))

        # observer (spec §5)
        A0 = ca.DM(shift_matrix(n))
        B = ca.DM(input_vector(n))
        if self.observer_form == "error":
            dxh = ca.mtimes(A0, xh) + B * (yd_n + Kt_e) - qK0 * et1
        else:
            dxh = ca.mtimes(A0, xh) + B * (fhat + ghat * v) - qK0 * et1

        # input chain: ū' = (u', ..., u^(m−1), v)
        dub = ca.vertcat(*[ub[k] for k in range(1, m)], v) if m > 1 else ca.vertcat(v)

        # filters L⁻¹(s) (spec §6)
        real = filter_realization(float(d.alpha), n)
        self.filter = real

        def filter_bank(block: slice, regressor, size):
            if real is None:
                return regressor, ca.SX(0, 1)
            Af, Bf, Cf, _ = real
            Z = ca.reshape(s[block], nf, size)  # column j = component j's states
            dZ = ca.mtimes(ca.DM(Af), Z) + ca.mtimes(ca.DM(Bf), ca.transpose(regressor))
            filtered = ca.transpose(ca.mtimes(ca.DM(Cf), Z))
            return filtered, ca.reshape(dZ, nf * size, 1)

        xif_filt, dzf = filter_bank(slices["zf"], xi_f, size_f)
        if not own_g_bank:
            xig_filt, dzg = xif_filt, ca.SX(0, 1)
        else:  # with g_regressor "filtered_product" this bank filters ξ_g·v
            xig_filt, dzg = filter_bank(slices["zg"], xi_g * v if product else xi_g, size_g)

        # adaptive laws with projection (spec §6)
        g1, g2 = q_g1, q_g2
        tiny = 1e-300
        nf2 = ca.dot(thf, thf)
        thf_xif = ca.dot(thf, xif_filt)
        out_f = ca.logic_and(nf2 >= q_Mf ** 2, et1 * thf_xif < 0)
        # θ_f' = −γ1 ẽ1 ξ_f' (+ γ1 ẽ1 θ_f θ_fᵀξ_f'/|θ_f|² when the law points outward at |θ_f| ≥ M_f)
        coef_f = ca.if_else(out_f, g1 * et1 * thf_xif / ca.fmax(nf2, tiny), 0.0)
        dthf = (-g1 * et1) * xif_filt + coef_f * thf

        ng2 = ca.dot(thg, thg)
        thg_xig = ca.dot(thg, xig_filt)
        # spec §6: θ_g' = −γ2 ẽ1 v ξ_g' (+ γ2 ẽ1 v θ_g θ_gᵀξ_g'/|θ_g|² when the norm rule is active);
        # with "filtered_product" the regressor v ξ_g' becomes φ_g = L⁻¹(s)(ξ_g v), already in xig_filt
        vg = ca.SX(1.0) if product else v
        out_g = ca.logic_and(ng2 >= q_Mg ** 2, et1 * thg_xig * vg < 0)
        coef_g = ca.if_else(out_g, g2 * et1 * vg * thg_xig / ca.fmax(ng2, tiny), 0.0)
        dthg = (-g2 * et1 * vg) * xig_filt + coef_g * thg          # norm rule first
        eps_idx = d.epsilon_indices()
        rows = [dthg[i] for i in range(size_g)]
        for i in eps_idx:                                          # ε rule last
            i = int(i)
            keep = ca.logic_or(thg[i] > q_eps, rows[i] >= 0)
            rows[i] = ca.if_else(keep, rows[i], 0.0)
        dthg = ca.vertcat(*rows)

        ds = ca.vertcat(dx, dxh, dub, dthf, dthg, dzf, dzg)
        held_next = ca.if_else(arrival > 0.5, x[0] + nu, held)

        values = {
            "y": x[0], "ym": ym, "yd": Yd[0], "yd_n": yd_n, "ehat1": ehat[0], "etilde1": et1,
            "etilde1_true": xh[0] - x[0], "u": ub[0], "v": v, "fhat": fhat, "ghat": ghat,
            "f": f_true, "g": g_true, "u_plant": ub_p[0], "v_plant": v_p, "uh": uh, "us": us,
            "d": dist,
        }
        sig = [ca.SX(values[k]) for k in SIGNALS]
        self.stage_parametric = ca.Function("stage_q", [t, s, p, q], [ds, guard],
                                            ["t", "s", "p", "q"], ["ds", "guard"])
        self.signals_parametric = ca.Function("signals_q", [t, s, p, q], sig,
                                              ["t", "s", "p", "q"], list(SIGNALS))
        # both from the same expressions (shared subexpressions computed once): the compiled
        # integrator takes the signals of grid point k from the first RK4 stage of step k
        self.stage_signals_parametric = ca.Function("stage_signals_q", [t, s, p, q],
                                                    [ds, guard, ca.vertcat(*sig)],
                                                    ["t", "s", "p", "q"], ["ds", "guard", "signals"])
        # the same expressions with this design's numbers in place of q
        q0 = ca.DM(self.parameter_values())
        ds0, guard0 = (ca.substitute(e, q, q0) for e in (ds, guard))
        self.rhs = ca.Function("rhs", [t, s, p], [ds0], ["t", "s", "p"], ["ds"])
        self.stage = ca.Function("stage", [t, s, p], [ds0, guard0], ["t", "s", "p"], ["ds", "guard"])
        self.held_update = ca.Function("held_update", [s, p], [held_next], ["s", "p"], ["held"])
        self.reference = ca.Function("reference", [t], [ca.vertcat(*Yd)], ["t"], ["Yd"])
        self.signals = ca.Function("signals", [t, s, p], [ca.substitute(e, q, q0) for e in sig],
                                   ["t", "s", "p"], list(SIGNALS))
        self.symbols = {"t": t, "s": s, "p": p, "q": q}

    # ------------------------------------------------------------------
    def _same_structure(self, design: Design | None) -> Design:
        """``design`` (default: the closed loop's own), refused when its structure differs."""
        if design is None or design is self.design:
            return self.design
        if structure_key(design) != self._structure:
            raise ValueError(f"design {design.name!r} has another structure than the closed loop's "
                             f"({self.design.name!r}): only the fields of VALUE_FIELDS may differ")
        return design

    def parameter_values(self, design: Design | None = None) -> np.ndarray:
        """Numeric value of the parameter column ``q`` for a design, shape (3n + 6,).

        ``q = (K, K0, P0 K0, λ, γ1, γ2, M_f, M_g, ε)`` (names in
        :attr:`parameter_names`; K0 the realisable gain, P0 from
        ``A1ᵀP0 + P0A1 = −Q0``; ``P0 K0 = 0`` when the compensation term is
        off or for the competitor).  ``design`` defaults to the closed loop's
        own; another design must have the same structure
        (:func:`structure_key`), which :func:`fuzzyhinf.simulate` ensures.
        """
        d = self._same_structure(design)
        K0 = d.observer_gain_array
        if self.kind == "ohinf" and d.compensation:
            pk = compensation_matrix(state_feedback_matrix(d.K), d.Q0) @ K0
        else:
            pk = np.zeros(self.n)
        return np.concatenate([d.K_array, K0, pk,
                               [float(d.lam), float(d.gamma[0]), float(d.gamma[1]), d.M_f, d.M_g, d.epsilon]])

    # ------------------------------------------------------------------
    def initial_state(self, design: Design | None = None) -> np.ndarray:
        """Initial state column from the design, shape (state_size,).

        ``x(0)``, ``x̂(0)``, ``ū(0)`` from ``simulation``; ``θ_f(0)``,
        ``θ_g(0)`` from ``adaptation`` (a scalar fills every component — for
        the competitor only the constant-term entries, spec §11); filter
        states 0.  ``design`` defaults to the closed loop's own (another one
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
        p : ndarray, shape (N, 3)
            ``(ν, arrival, held)`` per point.

        Returns
        -------
        dict of str to ndarray, shape (N,)
        """
        t = np.asarray(t, float).reshape(1, -1)
        N = t.shape[1]
        fun = self.signals.map(N) if N > 1 else self.signals
        outs = fun(t, np.asarray(states, float).T, np.asarray(p, float).T)
        return {k: np.array(o).reshape(-1) for k, o in zip(SIGNALS, outs)}
