"""The plant side of the closed loop (docs/equations.md §1, §8), described once.

:func:`plant_stage` is the one builder of the plant side at one RK4 stage:
the plant's dynamics behind the actuator blocks of the scenario (play
operator I, dead-zone F, saturation H), its disturbance d(t) (B, C) and case
J's delay (the actuator values of ``delay`` steps ago in place of the
present ones), with the play operator's rate.  Every user of a plant builds
on it: the simulator's closed loop (:class:`fuzzyhinf.closedloop.ClosedLoop`,
whose input chain is the controller's), the exported plant C
(:mod:`fuzzyhinf.export.plantcode`, on the host and on the firmware) and the
python-control plant (:mod:`fuzzyhinf.iosystem`), the last two through the
plant's own state :func:`plant_state_rhs` and its sample period
:func:`plant_period`.

The plant's own state is ``xp = (x, ū, w)``: the plant's n states, its copy
of the input chain ``ū = (u, ..., u^(m−1))`` (docs/equations.md §1, :func:`input_chain_rhs`)
and the play operator's output w (case I; derivative 0 in the other cases).
Over a sample period (docs/equations.md §14) ``ū(t_k)`` is the controller's, ``v_k`` is
held, and the RK4 steps are :func:`fuzzyhinf.engine.step.rk4_period`'s, so
that the plant sees what the simulator's sampled-data loop integrates.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["input_chain_rhs", "control_input", "PlantStage", "plant_stage", "held_actuator", "plant_state_rhs",
           "plant_state_function", "plant_period", "initial_plant_state", "parametric_case"]


def input_chain_rhs(ubar, v):
    """docs/equations.md §1: the controller's integrator chain ``ū' = (u', ..., u^(m−1), v)``.

    Empty (an SX column of length 0) for m = 0: there is no chain, v = u.
    """
    m = ubar.numel()
    if m == 0:
        return ca.SX(0, 1)
    return ca.vertcat(*[ubar[k] for k in range(1, m)], v) if m > 1 else ca.vertcat(v)


def control_input(ubar, v):
    """The controller's input u: ``ū_1``, or v itself for m = 0 (docs/equations.md §1, no input chain)."""
    return ubar[0] if ubar.numel() else v


@dataclass(frozen=True)
class PlantStage:
    """The plant side at one stage (:func:`plant_stage`).

    Attributes
    ----------
    dx : SX, shape (n,)
        The plant's ``x'``.
    dw : SX or None
        ``w'`` of the play operator (case I); None without backlash.
    actuator : SX, shape (m + 1,)
        ``(ū, v)`` behind the actuator blocks, before the delay: what case J's
        ring records.
    ubar, v : SX
        ``(ū, v)`` as the plant sees them (after the delay).
    disturbance : SX
        d(t).
    f, g : SX
        The true ``f(x, ū)`` and ``g(x, ū)`` as the plant sees them (behind the actuator blocks).
    """

    dx: object
    dw: object
    actuator: object
    ubar: object
    v: object
    disturbance: object
    f: object
    g: object


def plant_stage(plant, scenario, t, x, ubar, v, w=None, delayed=None) -> PlantStage:
    """docs/equations.md §8: the plant behind the actuator blocks, with its disturbance and case J's delay.

    Parameters
    ----------
    plant : Plant
    scenario : Scenario
    t : SX
        Time of the stage, s.
    x : SX, shape (n,)
    ubar, v : SX
        The controller's ``(u, ..., u^(m−1))`` and ``u^(m)`` (docs/equations.md §1).
    w : SX, optional
        The play operator's output (required with backlash, case I).
    delayed : SX, shape (m + 1,), optional
        Case J: the actuator values of the step ``delay`` steps ago (the
        plant sees them in place of this stage's).
    """
    ub_p, v_p = scenario.actuator(ubar, v, w)
    actuator = ca.vertcat(ub_p, v_p)
    if delayed is not None:
        m = ubar.numel()
        ub_p, v_p = delayed[:m], delayed[m]
    d = scenario.disturbance(t)
    dw = scenario.backlash_rate(ubar, v, w) if scenario.backlash is not None else None
    return PlantStage(plant.dynamics(x, ub_p, v_p, d), dw, actuator, ub_p, v_p, d, ca.SX(plant.f(x, ub_p)),
                      ca.SX(plant.g(x, ub_p)))


def held_actuator(scenario, ubar, w=None):
    """Case J: the actuator values the plant sees before t = τ: u(0) held (zero derivatives), behind the
    other actuator blocks; for m = 0 (no input chain) the actuator at rest, u = 0.  Shape (m + 1,)."""
    m = ubar.numel()
    ub0 = ca.vertcat(ubar[0], ca.SX.zeros(m - 1)) if m else ca.SX(0, 1)
    a_u, a_v = scenario.actuator(ub0, ca.SX(0.0), w if scenario.backlash is not None else None)
    return ca.vertcat(a_u, a_v)


def plant_state_rhs(plant, scenario, t, xp, v, delayed=None) -> tuple:
    """``(xp', actuator)`` of the plant's own state ``xp = (x, ū, w)`` with ``u^(m) = v`` (see the module
    docstring); ``actuator`` as :attr:`PlantStage.actuator`."""
    n, m = plant.n, plant.m
    x, ub, w = xp[:n], xp[n:n + m], xp[n + m]
    stage = plant_stage(plant, scenario, t, x, ub, v, w if scenario.backlash is not None else None, delayed)
    dw = stage.dw if stage.dw is not None else ca.SX(0.0)
    return ca.vertcat(stage.dx, input_chain_rhs(ub, v), dw), stage.actuator


def plant_state_function(plant, scenario, pp=None, delay: bool = False, name: str = "plant_stage"):
    """:func:`plant_state_rhs` as a casadi Function ``(t, xp, v, delayed, pp) -> (xp', actuator)``.

    ``pp`` is the SX column of run-time values the plant and the scenario were
    built from (:func:`parametric_case`; default none); ``delayed`` has m + 1
    entries with ``delay`` (case J), else none.
    """
    m = plant.m
    pp = pp if pp is not None else ca.SX(0, 1)
    t, v, xp = ca.SX.sym("t"), ca.SX.sym("v"), ca.SX.sym("xp", plant.n + m + 1)
    delayed = ca.SX.sym("delayed", m + 1 if delay else 0)
    dxp, act = plant_state_rhs(plant, scenario, t, xp, v, delayed if delay else None)
    return ca.Function(name, [t, xp, v, delayed, pp], [dxp, act], ["t", "xp", "v", "delayed", "pp"],
                       ["dxp", "actuator"])


def plant_period(stage_fn, times, xp, ubar, v, h, n: int, m: int, ring=None, bound=None, pp=None):
    """One sample period of the plant (docs/equations.md §14): ``ū(t_k)`` the controller's, ``v_k`` held.

    Parameters
    ----------
    stage_fn : casadi.Function
        ``(t, xp, v, delayed, pp) -> (xp', actuator)``: :func:`plant_state_rhs`
        as a Function (called, not inlined, at every stage when the period is MX).
    times : sequence
        The start time of each RK4 step of the period, s.
    xp : SX or MX, shape (n + m + 1,)
        The plant state at t_k (its ū is replaced by ``ubar``).
    ubar, v : SX or MX
        The controller's ``ū(t_k)`` (m) and ``v_k``.
    h : float
        The RK4 step, s.
    n, m : int
    ring : DelayRing, optional
        Case J's ring (:class:`fuzzyhinf.engine.step.DelayRing`).
    bound : float, optional
        The divergence bound: ``ok`` is 1 when every entry of the state after
        every step is finite and within it.
    pp : SX or MX, optional
        The plant's and the case's run-time values (``stage_fn``'s last input).

    Returns
    -------
    xp_next, ok
        The state at ``t_k + len(times)·h``, and ``ok`` (None without ``bound``).
    """
    from .engine.step import rk4_period
    pp = pp if pp is not None else ca.DM(0, 1)
    empty = ca.DM(0, 1)

    def stage(j, t, z):
        dz, act = stage_fn(t, z, v, ca.vertcat(*ring.delayed(j)) if ring is not None else empty, pp)
        if ring is not None:
            ring.record(j, act)
        return dz, None

    trace = [] if bound is not None else None
    start = ca.vertcat(xp[:n], ubar, xp[n + m:])
    end = rk4_period(stage, times, start, h, ring=ring, trace=trace)
    if bound is None:
        return end, None
    ok = 1
    for z in trace:
        ok = ok * ca.mmin(ca.fabs(z) <= bound)
    return end, ok


def initial_plant_state(design) -> np.ndarray:
    """``xp(0) = (x(0), ū(0), w(0) = u(0))`` (w as the simulator starts the play operator, docs/equations.md §8 I)."""
    w0 = design.u0[:1] if design.m else np.zeros(1)
    return np.concatenate([design.x0, design.u0, w0]).astype(float)


def parametric_case(plant_model: str, plant, plant_symbols: dict, scenario, scenario_symbols) -> tuple:
    """``(plant, scenario)`` with run-time symbols in place of their numbers (docs/equations.md §13).

    The plant rebuilt from ``plant_symbols`` (name -> symbol, empty: ``plant``
    itself, a plant whose numbers are constants) and the scenario with
    ``scenario_symbols`` for its values (:meth:`~fuzzyhinf.scenarios.Scenario.value_names`;
    empty: the scenario itself) — what the simulator's parameter column and
    the exported plant's ``pp`` hold.
    """
    from .plants import symbolic_plant
    plant = symbolic_plant(plant_model, plant_symbols) if plant_symbols else plant
    scenario = scenario.with_values(list(scenario_symbols)) if len(scenario_symbols) else scenario
    return plant, scenario
