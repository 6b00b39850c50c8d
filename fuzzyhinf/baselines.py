"""The baseline controllers of docs/equations.md §15 in CasADi SX, one function per equation.

§15.1 ``pid`` (knows nothing of the plant): the measured error
:func:`output_error`, the filtered PID :func:`pid_output` with its states'
derivative :func:`pid_states_rhs` (integral, derivative filter, optional
back-calculation anti-windup), and the roll-off of the input chain
:func:`roll_off_rate` (``u = u_c/(T_r s + 1)^m``).  §15.2 ``smc`` (knows the
nominal model): the sliding variable :func:`sliding_variable`, the law
:func:`sliding_mode_law` and the model-form observer with f0, g0
(:func:`fuzzyhinf.controller.observer_rhs`, the one observer of docs/equations.md §5).
§15.3 ``fl`` (knows the exact model and the true state):
:func:`feedback_linearising_law`.

Each kind's equations (:func:`pid_equations`, :func:`smc_equations`,
:func:`fl_equations`) return what :class:`fuzzyhinf.controller.ControllerKind`
asks of ``equations``: its states' derivative, the v its states see, the
divergence guard and the signals; :data:`fuzzyhinf.controller.CONTROLLER_KINDS`
holds the kinds, and the closed loop (:class:`fuzzyhinf.closedloop.ClosedLoop`),
the controller part (:class:`fuzzyhinf.controller_part.ControllerPart`: the C
and FMU export) and python-control's systems derive from them as from the
fuzzy controllers.  Signals a baseline does not have are NaN (ê1, ẽ1 without
an observer, f̂ and ĝ without a model), so their metrics are absent, never 0;
u_h and u_s are 0.

Parameter column entries (:func:`baseline_parameter_names`): ``pid.kp``,
``pid.ki``, ``pid.kd``, ``pid.tf``, ``pid.tr`` (m ≥ 1), ``pid.u_min``,
``pid.u_max``, ``pid.tracking_time`` (anti-windup); ``smc.c[i]`` (i < n − 1),
``K0[i]``, ``smc.k_linear``, ``smc.k_switch``, ``smc.boundary``,
``nominal.<key>`` (the nominal model's parameters, when the plant takes them
as run-time values); ``K[i]`` for fl.
"""
from __future__ import annotations

from math import comb

import casadi as ca
import numpy as np

from .design import Design
from .layout import baseline_blocks
from .plant_side import control_input, input_chain_rhs

__all__ = ["output_error", "pid_output", "roll_off_rate", "pid_states_rhs", "saturation", "sliding_variable",
           "sliding_mode_law", "feedback_linearising_law", "baseline_parameter_names", "baseline_parameter_values",
           "baseline_initial_state", "pid_equations", "smc_equations", "fl_equations", "nominal_plant",
           "NOMINAL_PREFIX", "reference_start"]

#: Prefix of the nominal model's entries of the parameter column (``nominal.m`` ...).
NOMINAL_PREFIX = "nominal."
_NAN = float("nan")


def output_error(Yd: list, ym):
    """docs/equations.md §15: the measured tracking error ``e_y = y_d − y_m``."""
    return Yd[0] - ym


def pid_output(e_y, x_I, x_D, par: dict):
    """docs/equations.md §15.1: ``u_c = K_P e_y + K_I x_I + K_D (e_y − x_D)/T_f`` and the filtered derivative
    ``(e_y − x_D)/T_f`` (which is also ``x_D'``)."""
    p = par["pid"]
    derivative = (e_y - x_D) / p["tf"]
    return p["kp"] * e_y + p["ki"] * x_I + p["kd"] * derivative, derivative


def roll_off_rate(u_c, ubar, tr):
    """docs/equations.md §15.1, m ≥ 1: ``v = u^(m) = (u_c − Σ_{k=0}^{m−1} C(m,k) T_r^k u^(k)) / T_r^m``.

    With ``ū = (u, ..., u^(m−1))`` the input chain's states, so that
    ``u = u_c/(T_r s + 1)^m``.
    """
    m = ubar.numel()
    chain = sum((comb(m, k) * tr ** k * ubar[k] for k in range(m)), ca.SX(0.0))
    return (u_c - chain) / tr ** m


def saturation(u, lower, upper):
    """``sat_[lower, upper](u) = min(max(u, lower), upper)``."""
    return ca.fmin(ca.fmax(u, lower), upper)


def pid_states_rhs(e_y, derivative, u, par: dict, anti_windup: bool):
    """docs/equations.md §15.1: ``(x_I', x_D')``; ``x_I' = e_y``, with back-calculation anti-windup
    ``x_I' = e_y + (sat_[u_min,u_max](u) − u)/(K_I T_t)``; ``x_D' = (e_y − x_D)/T_f``."""
    rate = e_y
    if anti_windup:
        p = par["pid"]
        rate = e_y + (saturation(u, p["u_min"], p["u_max"]) - u) / (p["ki"] * p["tracking_time"])
    return ca.vertcat(rate, derivative)


def sliding_variable(ehat, coefficients):
    """docs/equations.md §15.2: ``s = Σ_{i=1}^{n} c_i ê_i`` with ``c_n = 1`` (``coefficients`` = c_1..c_{n−1})."""
    n = ehat.numel()
    return sum((coefficients[i] * ehat[i] for i in range(n - 1)), ca.SX(0.0)) + ehat[n - 1]


def sliding_mode_law(yd_n, f0, g0, ehat, et1, s, coefficients, K0, par: dict):
    """docs/equations.md §15.2: ``v = (y_d^(n) − f0 + Σ_{i<n} c_i ê_{i+1} + (c̄ᵀK0) ẽ1 + k_l s + k_s sat(s/φ)) / g0``.

    ``c̄ = (c_1, ..., c_{n−1}, 1)``; v is NaN where ``g0 ≤ 0`` (the run is
    then diverged, ``guard = g0``).  Returns ``(v, guard)``.
    """
    n = ehat.numel()
    p = par["smc"]
    along = sum((coefficients[i] * ehat[i + 1] for i in range(n - 1)), ca.SX(0.0))
    cbar_K0 = sum((coefficients[i] * K0[i] for i in range(n - 1)), ca.SX(0.0)) + K0[n - 1]
    reach = p["k_linear"] * s + p["k_switch"] * saturation(s / p["boundary"], -1.0, 1.0)
    num = yd_n - f0 + along + cbar_K0 * et1 + reach
    return ca.if_else(g0 > 0, num / g0, _NAN), g0


def feedback_linearising_law(yd_n, f, g, e, K):
    """docs/equations.md §15.3: ``v = (y_d^(n) − f(x, ū) + Kᵀe) / g(x, ū)``, ``e = Y_d − x`` the true error; NaN where
    ``g ≤ 0`` (``guard = g``).  Returns ``(v, guard)``."""
    return ca.if_else(g > 0, (yd_n - f + ca.dot(K, e)) / g, _NAN), g


# ---------------------------------------------------------------------------
# The kinds' equations (ControllerKind.equations)
# ---------------------------------------------------------------------------

def _signals(**given) -> dict:
    """The controller's signals (:func:`fuzzyhinf.controller.controller_dynamics`), NaN where absent."""
    out = {"ehat1": ca.SX(_NAN), "etilde1": ca.SX(_NAN), "fhat": ca.SX(_NAN), "ghat": ca.SX(_NAN),
           "uh": ca.SX(0.0), "us": ca.SX(0.0), "output_estimate": ca.SX(_NAN)}
    out.update(given)
    return out


def pid_equations(cs, block: dict, ym, Yd: list, par: dict, v_held=None, plant=None) -> dict:
    """docs/equations.md §15.1 wired: the PID's law and its states' derivative (``x_I``, ``x_D``, ``ū``).

    ``v_held`` (a sampled-data controller, docs/equations.md §14) is the v the roll-off
    chain integrates (and the u the anti-windup sees for m = 0).
    """
    e_y = output_error(Yd, ym)
    ub = block["ubar"]
    u_c, derivative = pid_output(e_y, block["x_I"][0], block["x_D"][0], par)
    v = u_c if cs.m == 0 else roll_off_rate(u_c, ub, par["pid"]["tr"])
    v_s = v if v_held is None else v_held
    dx = pid_states_rhs(e_y, derivative, control_input(ub, v_s), par, cs.anti_windup)
    return {"ds": ca.vertcat(dx, input_chain_rhs(ub, v_s)), "v": v_s, "guard": ca.SX(1.0), "signals": _signals()}


def nominal_plant(cs, par: dict):
    """The nominal model of docs/equations.md §15.2: the design's plant with ``controller.smc.nominal``'s values
    (the ``nominal.<key>`` entries of ``q`` for a plant that takes run-time parameters, else the numbers)."""
    from .plants import get_plant, symbolic_plant
    if par.get("nominal"):
        return symbolic_plant(cs.plant_model, par["nominal"])
    return get_plant(cs.plant_model, dict(cs.nominal))


def smc_equations(cs, block: dict, ym, Yd: list, par: dict, v_held=None, plant=None) -> dict:
    """docs/equations.md §15.2 wired: the sliding-mode law and its model-form observer on the nominal f0, g0."""
    from .controller import observer_rhs, tracking_errors
    n = cs.n
    xh, ub = block["xhat"], block["ubar"]
    ehat, et1 = tracking_errors(Yd, xh, ym)
    model = nominal_plant(cs, par)
    f0, g0 = ca.SX(model.f(xh, ub)), ca.SX(model.g(xh, ub))
    c = par["smc"]["c"]
    s = sliding_variable(ehat, c)
    v, guard = sliding_mode_law(Yd[n], f0, g0, ehat, et1, s, c, par["K0"], par)
    v_s = v if v_held is None else v_held
    dxh = observer_rhs("model", xh, Yd[n], None, f0, g0, v_s, par["K0"], et1)
    return {"ds": ca.vertcat(dxh, input_chain_rhs(ub, v_s)), "v": v_s, "guard": guard,
            "signals": _signals(ehat1=ehat[0], etilde1=et1, fhat=f0, ghat=g0, output_estimate=xh[0])}


def fl_equations(cs, block: dict, ym, Yd: list, par: dict, v_held=None, plant=None) -> dict:
    """docs/equations.md §15.3 wired: feedback linearisation with the run's own plant ``plant`` and the true state
    ``block["x"]`` (ym is not read: the bound does not measure, it knows)."""
    if plant is None or "x" not in block:
        raise ValueError("fl needs the plant and its true state: it is the bound of model-based control, "
                         "not a controller that runs on the measurement alone")
    n, x, ub = cs.n, block["x"], block["ubar"]
    e = ca.vertcat(*Yd[:n]) - x
    f, g = ca.SX(plant.f(x, ub)), ca.SX(plant.g(x, ub))
    v, guard = feedback_linearising_law(Yd[n], f, g, e, par["K"])
    v_s = v if v_held is None else v_held
    return {"ds": input_chain_rhs(ub, v_s), "v": v_s, "guard": guard, "signals": _signals(fhat=f, ghat=g)}


# ---------------------------------------------------------------------------
# Their blocks, entries of q and initial states
# ---------------------------------------------------------------------------

def kind_blocks(cs) -> tuple:
    """The baseline's state blocks (:func:`fuzzyhinf.layout.baseline_blocks`)."""
    return baseline_blocks(cs.kind, cs.n, cs.m)


def baseline_parameter_names(cs) -> tuple:
    """The baseline's entries of ``q`` (see the module docstring), in order."""
    n = cs.n
    if cs.kind == "pid":
        names = ["pid.kp", "pid.ki", "pid.kd", "pid.tf"] + (["pid.tr"] if cs.m else [])
        return tuple(names + (["pid.u_min", "pid.u_max", "pid.tracking_time"] if cs.anti_windup else []))
    if cs.kind == "smc":
        return tuple([f"smc.c[{i}]" for i in range(n - 1)] + [f"K0[{i}]" for i in range(n)]
                     + ["smc.k_linear", "smc.k_switch", "smc.boundary"]
                     + [NOMINAL_PREFIX + key for key, _ in cs.nominal if cs.symbolic_nominal])
    return tuple(f"K[{i}]" for i in range(n))


def baseline_parameter_values(design: Design) -> np.ndarray:
    """The numbers of :func:`baseline_parameter_names` for a design (computed once per design)."""
    return design.cached(f"baselines.parameter_values.{design.kind}", lambda: _parameter_values(design)).copy()


def _parameter_values(design: Design) -> np.ndarray:
    from .controller import controller_structure
    cs = controller_structure(design)
    if design.kind == "pid":
        p = design.pid
        values = [p.kp, p.ki, p.kd, p.tf] + ([p.tr] if design.m else [])
        if p.anti_windup is not None:
            values += [p.anti_windup.u_min, p.anti_windup.u_max, p.anti_windup.tracking_time]
        return np.array([float(v) for v in values])
    if design.kind == "smc":
        smc = design.smc
        values = [float(c) for c in smc.coefficients] + list(design.observer_gain_array)
        values += [float(smc.k_linear), float(smc.k_switch), float(smc.boundary)]
        return np.array(values + ([v for _, v in cs.nominal] if cs.symbolic_nominal else []), float)
    return design.K_array


def reference_start(design: Design) -> float:
    """``y_d(0)`` of the design's reference: the step's value, or the sine's offset (``a sin 0 = 0``)."""
    ref = design.reference
    return float(ref.get("value", 1.0)) if ref["kind"] == "step" else float(ref.get("offset", 0.0))


def baseline_initial_state(design: Design) -> dict:
    """Initial blocks: ``ū(0)`` from ``simulation.u0``; pid ``x_I(0) = 0``, ``x_D(0) = y_d(0) − y(0)``
    (docs/equations.md §15.1: no derivative kick at t = 0; y(0) = x1(0), the measurement without the noise of the first
    step, docs/baselines.md); smc ``x̂(0)`` from ``simulation.xhat0``."""
    out = {"ubar": design.u0}
    if design.kind == "pid":
        out.update(x_I=np.zeros(1), x_D=np.array([reference_start(design) - float(design.x0[0])]))
    elif design.kind == "smc":
        out["xhat"] = design.xhat0
    return out
