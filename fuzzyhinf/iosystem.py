"""A design's controller, plant and closed loop as python-control systems (docs/equations.md §14).

:func:`to_iosystem` returns a :class:`control.NonlinearIOSystem` with named
inputs, outputs and states, so the controller can be closed around a plant
written with :func:`control.nlsys`, linearised, or simulated with
:func:`control.input_output_response` next to the rest of a model.

Signals
-------
controller
    inputs ``y`` (the measurement), ``r[0] .. r[n]`` (``y_d`` and its n
    derivatives); outputs the input chain ``u`` (``du``, ``d2u`` ... when
    m > 1) and ``v = u^(m)``, or for m = 0 the one output ``u`` (= the law's
    v, no input chain); states :attr:`ControllerPart.state_names`
    (``xhat[0]``, ``ubar[0]``, ``theta_f[3]`` ...; pid ``x_I[0]``,
    ``x_D[0]``, ``ubar[0]``; smc ``xhat[i]``, ``ubar[0]``, docs/equations.md §15).  fl
    (docs/equations.md §15.3, not realisable) is a state feedback: inputs ``x[0] ..
    x[n-1]`` in place of ``y`` (:func:`state_feedback_system`), and its
    plant system outputs them.
plant
    inputs ``u`` (``du`` ...) and ``v`` as the controller sends them (``u``
    alone for m = 0; the
    case's actuator, dead-zone F or saturation H, and its disturbance d(t),
    B or C, are inside the plant system); output ``y``;
    states ``x[0] .. x[n-1]``.
closed_loop
    :func:`control.interconnect` of the plant, the controller and a
    reference source (outputs ``r[0] .. r[n]`` from the design's
    ``simulation.reference``), connected by these names; no inputs; outputs
    ``y``, ``u`` (...), ``v``, ``yd``; states ``plant_x[0]`` ...,
    ``controller_xhat[0]`` ....  :func:`initial_state` gives x(0).

Continuous and sampled
----------------------
Without a sample time the systems are continuous (``dt = 0``): the
controller's right-hand side is :attr:`ControllerPart.rhs` with v the law's
own (the simulator's continuous controller).  With ``sample_time = T_s``
they are discrete with ``dt = T_s``: the controller's update is
:attr:`ControllerPart.period_step` (docs/equations.md §14), its outputs ``u(t_k)`` and
``v_k``; the plant's update integrates ``(x, ū)`` over one period with the
same RK4 (``q`` substeps, ū starting from the controller's ``ū(t_k)``,
``u^(m) = v_k`` held, ``d(t)`` at the stage times), which is what the
simulator's sampled-data mode does to the plant.

The equations are CasADi Functions (the controller part's, the plant's
:meth:`~fuzzyhinf.plants.Plant.dynamics`, the scenario's actuator and
disturbance) evaluated by CasADi's virtual machine; python-control sees
NumPy arrays.

Limitations
-----------
The simulator's step projection (docs/equations.md §6, ``adaptation.step_projection``)
retracts θ onto its bounds after every RK4 step; a continuous ODE has no
steps, so the continuous systems have the Wang projection of the adaptive
laws only.  A continuous run matches :func:`fuzzyhinf.simulate` while θ
stays inside its bounds (``|θ_f| < M_f``, ``|θ_g| < M_g``, ``θ_g,i > ε``);
the discrete controller applies the step projection after each substep, as
the simulator does.  Cases with per-step random inputs or extra states
(noise D, data loss E, backlash I, input delay J) have no form as these
systems and are refused.
"""
from __future__ import annotations

import os

import numpy as np

from .design import Design, load_design
from .errors import OptionError

__all__ = ["to_iosystem", "initial_state", "controller_system", "plant_system", "reference_system",
           "closed_loop_system", "PARTS", "input_chain_names", "reference_names"]

#: The parts :func:`to_iosystem` builds.
PARTS = ("controller", "plant", "closed_loop")

#: Scenario components that a system of python-control can hold (deterministic, no extra state).
_SUPPORTED_COMPONENTS = ("SineDisturbance", "PulseDisturbance", "DeadZone", "Saturation", "Sensitivity")


def input_chain_names(m: int) -> list:
    """Names of the controller's outputs and the plant's inputs: ``u``, ``du``, ``d2u`` ... (m of them), ``v``.

    For m = 0 the one signal ``u``: there is no input chain and the law's v is u itself (docs/equations.md §1).
    """
    if m == 0:
        return ["u"]
    return ["u"] + [("du" if k == 1 else f"d{k}u") for k in range(1, m)] + ["v"]


def reference_names(n: int) -> list:
    """``r[0] .. r[n]``: ``y_d`` and its n derivatives."""
    return [f"r[{i}]" for i in range(n + 1)]


def to_iosystem(design, part: str = "controller", *, sample_time: float | None = None,
                substeps: int | None = None, case="A", observer_form: str | None = None,
                name: str | None = None):
    """A python-control system of a design's controller, plant or closed loop.

    Parameters
    ----------
    design : Design or path-like
    part : {"controller", "plant", "closed_loop"}
    sample_time : float, optional
        ``T_s`` in s: a discrete-time system with ``dt = T_s`` (the
        sampled-data controller of :ref:`§14 <eq-s14>`).  Default: the design's
        ``simulation.sampling.period`` when it has one, else continuous;
        ``0`` asks for the continuous system (python-control's convention).
    substeps : int, optional
        RK4 steps per period (default ``T_s / dt``, which must then be an
        integer; :func:`fuzzyhinf.controller_part.substep_count`).
    case : str or sequence of str, default "A"
        A case of :ref:`§8 <eq-s8>` without random inputs or extra states: A, B, C
        (d(t) inside the plant), F, H (dead-zone, saturation: the actuator
        inside the plant), G (the lowered gains of the controller), combined
        as :func:`fuzzyhinf.simulate` takes them.
    observer_form : {"error", "model"}, optional
        Overrides the design's.
    name : str, optional
        The system's name (default: ``part``).

    Returns
    -------
    control.NonlinearIOSystem
        Named signals as in the module docstring; for ``"closed_loop"`` an
        :class:`control.InterconnectedSystem`.

    Raises
    ------
    OptionError
        Option ``part``, ``case`` (noise D, data loss E, backlash I, delay J),
        ``sample_time`` or ``substeps`` with what was expected.
    """
    if not isinstance(design, Design):
        design = load_design(os.fspath(design))
    if part not in PARTS:
        raise OptionError("part", part, "'controller', 'plant' or 'closed_loop'")
    scenario = _deterministic_scenario(design, case)
    run = scenario.apply_to_design(design)
    ts = _sample_time(run, sample_time)
    if part == "controller":
        return controller_system(run, ts, substeps, observer_form, name or "controller")
    if part == "plant":
        return plant_system(run, scenario, ts, substeps, name or "plant")
    return closed_loop_system(run, scenario, ts, substeps, observer_form, name or "closed_loop")


def _deterministic_scenario(design: Design, case):
    """The scenario of ``case``, refused (OptionError on ``case``) when it has random inputs or extra states."""
    from .scenarios import build_scenario
    scenario = build_scenario(design, case)
    bad = sorted({type(c).__name__ for c in scenario.components} - set(_SUPPORTED_COMPONENTS))
    if bad:
        raise OptionError("case", case, "a case without random inputs or extra states (A, B, C, F, G, H and "
                          f"their combinations); {', '.join(bad)} has no python-control system form")
    return scenario


def _sample_time(design: Design, sample_time) -> float:
    """``T_s`` in s, 0.0 for continuous (default: the design's sampling period, else 0)."""
    if sample_time is None:
        return float(getattr(design, "sample_period", None) or 0.0)
    try:
        ts = float(sample_time)
    except (TypeError, ValueError):
        raise OptionError("sample_time", sample_time, "a number of seconds (0: continuous)") from None
    if isinstance(sample_time, bool) or not np.isfinite(ts) or ts < 0:
        raise OptionError("sample_time", sample_time, "a positive number of seconds (0: continuous)")
    return ts


def _numpy(function):
    """``(t, x, u, params) -> ndarray`` evaluating a casadi Function of ``(t, x, u)`` (one dense output).

    Through the Function's numeric buffer (``Function.buffer``: preallocated
    arguments and result, ~15 times faster than a call with NumPy arrays);
    the result is a fresh array.  Not thread-safe (one buffer per Function).
    """
    args = [np.zeros(function.nnz_in(i)) for i in range(3)]
    result = np.zeros(function.nnz_out(0))
    buffer, trigger = function.buffer()
    for i, a in enumerate(args):
        buffer.set_arg(i, memoryview(a))
    buffer.set_res(0, memoryview(result))

    def evaluate(t, x, u, params=None):
        args[0][:] = t
        args[1][:] = np.ravel(x)
        args[2][:] = np.ravel(u)
        trigger()
        return result.copy()
    evaluate.keep = (function, buffer, args, result)  # trigger points into these: keep them alive
    return evaluate


def controller_system(design: Design, sample_time: float = 0.0, substeps: int | None = None,
                      observer_form: str | None = None, name: str = "controller"):
    """The controller part (:class:`~fuzzyhinf.controller_part.ControllerPart`) as a python-control system.

    Continuous (``sample_time = 0``): ``x_c' = rhs(x_c, y, r, v)`` with v the
    law's own.  Discrete (``dt = T_s``): ``x_c[k+1] = period_step(x_c[k], y_k, r_k)``.
    Outputs ``(ū, v)`` at the state and inputs of the call (v from the law).
    """
    import casadi as ca
    import control

    from .controller_part import ControllerPart
    if design.kind == "fl":
        return state_feedback_system(design, sample_time, substeps, name)
    part = ControllerPart(design, sample_time=sample_time or None, substeps=substeps if sample_time else None,
                          observer_form=observer_form)
    n, size = design.n, part.state_size
    t, xc, w = ca.MX.sym("t"), ca.MX.sym("xc", size), ca.MX.sym("w", n + 2)
    y, r, q = w[0], w[1:], ca.DM(part.parameters)
    v = part.law(xc, y, r, q)[0]
    nxt = part.rhs(xc, y, r, v, q) if not sample_time else part.period_step(xc, y, r, q)[0]
    update = ca.Function("controller_update", [t, xc, w], [nxt]).expand()
    output = ca.Function("controller_output", [t, xc, w], [ca.vertcat(xc[part.slices["ubar"]], v)]).expand()
    return control.nlsys(_numpy(update), _numpy(output), inputs=["y"] + reference_names(n),
                         outputs=input_chain_names(design.m), states=list(part.state_names),
                         dt=sample_time or 0, name=name)


def state_feedback_system(design: Design, sample_time: float = 0.0, substeps: int | None = None,
                          name: str = "controller"):
    """fl (docs/equations.md §15.3) as a python-control system: a state feedback, not a controller of y alone.

    Inputs ``x[0] .. x[n-1]`` (the plant's true state, which the plant system
    of an fl design outputs) and ``r[0] .. r[n]``; states its input chain
    ``ubar[i]``; outputs ``u`` (...), ``v``.  The law is
    :func:`fuzzyhinf.baselines.fl_equations` with the design's plant (its
    parameters as numbers).  Discrete (``dt = T_s``): v_k at the sample, the
    chain integrated over the period with it held, by the one RK4 period.
    """
    import casadi as ca
    import control

    from .baselines import fl_equations
    from .controller import controller_structure
    from .engine.step import rk4_period
    from .parameter_column import unpack_parameters
    from .plant_side import control_input, input_chain_rhs
    from .plants import get_plant
    n, m = design.n, design.m
    t, xs, w = ca.SX.sym("t"), ca.SX.sym("ubar", m), ca.SX.sym("w", 2 * n + 1)
    x, r = w[:n], w[n:]
    q = ca.SX.sym("q", n)
    par = unpack_parameters(q, [f"K[{i}]" for i in range(n)])
    law = fl_equations(controller_structure(design), {"x": x, "ubar": xs}, None, [r[i] for i in range(n + 1)],
                       par, plant=get_plant(design.plant_model, design.plant_params))
    v = ca.substitute(law["v"], q, ca.DM(design.K_array))
    if not sample_time:
        nxt = input_chain_rhs(xs, v)
    else:
        from .controller_part import substep_count
        steps = substep_count(design, sample_time, substeps)
        nxt = rk4_period(lambda j, _, z: (input_chain_rhs(z, v), None), [0.0] * steps, xs, sample_time / steps)
    outputs = ca.vertcat(xs, v) if m else ca.vertcat(control_input(xs, v))
    update = ca.Function("fl_update", [t, xs, w], [nxt])
    output = ca.Function("fl_output", [t, xs, w], [outputs])
    return control.nlsys(_numpy(update), _numpy(output), inputs=[f"x[{i}]" for i in range(n)] + reference_names(n),
                         outputs=input_chain_names(m), states=[f"ubar[{i}]" for i in range(m)],
                         dt=sample_time or 0, name=name)


def _plant_update(design: Design, scenario, sample_time: float, substeps: int | None):
    """``(t, x, ū, v) -> x'`` (continuous) or ``-> x_{k+1}`` (one period): the design's plant side (SX Function).

    The plant side of :func:`fuzzyhinf.plant_side.plant_stage` (the plant
    behind the scenario's actuator, with its d(t)); a period is
    :func:`fuzzyhinf.plant_side.plant_period` (the RK4 steps of
    :func:`fuzzyhinf.engine.step.rk4_period`, ū from the controller's
    ``ū(t_k)``, ``u^(m) = v_k`` held, stage times ``t + i·h``, ``+ h/2``, ``+ h``
    for d(t)), so the plant sees the ū of the sampled-data controller inside
    the period.
    """
    import casadi as ca

    from .plant_side import plant_period, plant_stage, plant_state_function
    from .plants import get_plant
    plant = get_plant(design.plant_model, design.plant_params)
    n, m = design.n, design.m
    t, x, ub, v = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("ubar", m), ca.SX.sym("v")
    if not sample_time:
        out = plant_stage(plant, scenario, t, x, ub, v).dx
    else:
        from .controller_part import substep_count
        q = substep_count(design, sample_time, substeps)
        h = sample_time / q
        xp = ca.vertcat(x, ub, ca.SX(0.0))  # no play operator here: w unused
        stage_fn = plant_state_function(plant, scenario)
        out = plant_period(stage_fn, [t + i * h for i in range(q)], xp, ub, v, h, n, m)[0][:n]
    return ca.Function("plant_update", [t, x, ub, v], [out], ["t", "x", "ubar", "v"], ["x_next"])


def plant_system(design: Design, scenario, sample_time: float = 0.0, substeps: int | None = None,
                 name: str = "plant"):
    """The design's plant (with the case's actuator and disturbance) as a python-control system.

    Inputs ``u`` (``du`` ...), ``v``; output ``y = x[0]`` (for an fl design also
    ``x[0] .. x[n-1]``, the state its law feeds back); states ``x[i]``.
    Continuous: ``x' = dynamics(x, ū, v, d(t))``; discrete (``dt = T_s``): one
    period of :func:`fuzzyhinf.plant_side.plant_period`.
    """
    import casadi as ca
    import control
    n, m = design.n, design.m
    step = _plant_update(design, scenario, sample_time, substeps)
    t, x, w = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("w", m + 1)
    update = ca.Function("plant_update", [t, x, w], [step(t, x, w[:m], w[m])])
    state_out = design.kind == "fl"  # fl feeds back the true state: the plant gives it (docs/equations.md §15.3)
    output = ca.Function("plant_output", [t, x, w], [ca.vertcat(x[0], x) if state_out else x[0]])
    outputs = ["y"] + ([f"x[{i}]" for i in range(n)] if state_out else [])
    return control.nlsys(_numpy(update), _numpy(output), inputs=input_chain_names(m), outputs=outputs,
                         states=[f"x[{i}]" for i in range(n)], dt=sample_time or 0, name=name)


def reference_system(design: Design, sample_time: float = 0.0, name: str = "reference"):
    """The design's reference as a static python-control system: outputs ``r[0] .. r[n]`` of t."""
    import casadi as ca
    import control

    from .loop_signals import reference_sx
    n = design.n
    t, x, w = ca.SX.sym("t"), ca.SX.sym("x", 0), ca.SX.sym("w", 0)
    ref = ca.Function("reference", [t, x, w], [ca.vertcat(*reference_sx(design.reference, t, n))])
    return control.nlsys(None, _numpy(ref), inputs=0, outputs=reference_names(n), dt=sample_time or 0,
                         name=name)


def closed_loop_system(design: Design, scenario, sample_time: float = 0.0, substeps: int | None = None,
                       observer_form: str | None = None, name: str = "closed_loop"):
    """Plant, controller and reference connected by signal name (:func:`control.interconnect`).

    No inputs; outputs ``y``, ``u`` (...), ``v``, ``yd``; states the plant's
    then the controller's, prefixed ``plant_`` and ``controller_``.
    """
    import control
    plant = plant_system(design, scenario, sample_time, substeps)
    ctrl = controller_system(design, sample_time, substeps, observer_form)
    ref = reference_system(design, sample_time)
    chain = input_chain_names(design.m)
    return control.interconnect([plant, ctrl, ref], inplist=[], outlist=["y"] + chain + ["r[0]"],
                                outputs=["y"] + chain + ["yd"], name=name)


def initial_state(design, part: str = "closed_loop", *, case="A") -> np.ndarray:
    """x(0) of :func:`to_iosystem`'s system, in its state order, from the design's ``simulation``.

    Plant ``x(0)``; controller ``(x̂(0), ū(0), θ_f(0), θ_g(0), 0)``
    (:meth:`~fuzzyhinf.controller_part.ControllerPart.initial_state`);
    closed loop both, plant first.  ``case`` G changes the controller's
    design (the sensitivity variant).

    Parameters
    ----------
    design : Design or str or os.PathLike
        The design, or a design file to load.
    part : {"closed_loop", "controller", "plant"}, default "closed_loop"
        The system of :func:`to_iosystem` the state belongs to.
    case : str, default "A"
        The deterministic case whose design the system has (A, B, C, F, G, H
        and their combinations).

    Returns
    -------
    numpy.ndarray
        The initial state, 1-D, in the system's state order.

    Raises
    ------
    OptionError
        Option ``part`` for an unknown part; ``case`` for a case the systems
        cannot take.
    """
    if not isinstance(design, Design):
        design = load_design(os.fspath(design))
    if part not in PARTS:
        raise OptionError("part", part, "'controller', 'plant' or 'closed_loop'")
    run = _deterministic_scenario(design, case).apply_to_design(design)
    x0 = np.asarray(run.x0, float)
    if part == "plant":
        return x0
    from .controller_part import ControllerPart
    xc0 = np.asarray(run.u0, float) if run.kind == "fl" else ControllerPart(run).initial_state()
    return xc0 if part == "controller" else np.concatenate([x0, xc0])
