"""One integration step, described once.

Everything the engine computes in a step is written here, once, as Python
over an abstract backend ``ops``:

* :func:`rk4_step` — the classical fourth-order Runge–Kutta step, the one
  RK4 of the package (the closed loop, the exported controller's substeps and
  the exported plant use it);
* :func:`rk4_period` — one sample period of docs/equations.md §14: RK4 steps with the
  inputs held, the step projection after each, case J's ring moved on after
  each (:class:`DelayRing`): the one period of the controller on its own, the
  exported controller and plant, and the python-control systems;
* :func:`closed_loop_step` — one step of a closed loop (docs/equations.md §6, §8, §14): the
  sample of a sampled-data controller at ``k % sample_steps == 0``, the stage
  inputs ``p = (ν, arrival, held, delayed actuator values)``, the four RK4
  stages of the closed loop's stage Function (the signals of the grid point
  from the first), the held measurement after the step, the step projection
  of docs/equations.md §6, and the delay ring of case J (this step's actuator values in,
  those of ``delay`` steps ago out).

The backends interpret the same description:
:class:`fuzzyhinf.engine.vm.MXOps` builds a CasADi MX Function (CasADi's
virtual machine, the exported controller), :mod:`fuzzyhinf.engine.cstep`
prints C over one run (``double``) or over SIMD lanes of runs.  Arithmetic is
written with Python operators, so it is the backend's own (MX arithmetic, or
C expressions in the same order); ``ops`` supplies what is not arithmetic:
calls of the closed loop's SX Functions, ``fmin``, vectors, the sample and
the delay ring.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["rk4_step", "rk4_period", "DelayRing", "closed_loop_step", "grid_point", "StepModel", "StepOutput"]


def rk4_step(stage, t, x, h, fmin=None):
    """One classical RK4 step ``x(t) -> x(t + h)`` of ``x' = f(t, x)``.

    ``stage(j, t_j, x_j)`` returns ``(k_j, g_j)``: the derivative at stage j
    (0..3) and a guard value (None when there is none); the guard of the step
    is the smallest stage guard (``fmin`` of the backend).  The arithmetic, in
    this order, is what every backend computes (no fused multiply-add):
    ``x + (h/2) k1``, ``k1 + 2 k2``, ``x + (h/2) k2``, ``acc + 2 k3``,
    ``x + h k3``, ``x + (h/6)(acc + k4)``.

    Returns
    -------
    x_next, guard
        The state after the step, and the smallest guard (None without guards).
    """
    h2, h6 = h / 2, h / 6
    k1, g1 = stage(0, t, x)
    k2, g2 = stage(1, t + h2, x + h2 * k1)
    acc = k1 + 2. * k2
    k3, g3 = stage(2, t + h2, x + h2 * k2)
    acc = acc + 2. * k3
    k4, g4 = stage(3, t + h, x + h * k3)
    x_next = x + h6 * (acc + k4)
    if g1 is None:
        return x_next, None
    return x_next, fmin(fmin(g1, g2), fmin(g3, g4))



def rk4_period(stage, times, x, h, project=None, ring=None, trace=None):
    """One sample period (docs/equations.md §14): an RK4 step of ``h`` from each time of ``times``, the inputs held.

    The inputs a sampled-data period holds (v_k, y_k, r_k) are what ``stage``
    closes over; ``stage(j, t_j, x_j)`` returns ``(k_j, None)`` as for
    :func:`rk4_step`, and may read case J's delayed actuator values from
    ``ring`` (:meth:`DelayRing.delayed`) and record its own
    (:meth:`DelayRing.record`).  After each step: ``ring.advance()``, then
    ``x = project(x)`` (the step projection of docs/equations.md §6), then the state is
    appended to ``trace`` (a list, when given).

    Parameters
    ----------
    stage : callable
        ``stage(j, t, x) -> (x', None)``.
    times : sequence
        The start time of each step, s (``len(times)`` steps; the caller says
        how a time is computed, e.g. ``h·(k + i)`` as the simulator's grid).
    x : backend value
        The state at the start of the period.
    h : float or backend value
        The step, s.
    project, ring, trace : optional
        See above.

    Returns
    -------
    backend value
        The state at the end of the period.
    """
    for t in times:
        x, _ = rk4_step(stage, t, x, h)
        if ring is not None:
            ring.advance()
        if project is not None:
            x = project(x)
        if trace is not None:
            trace.append(x)
    return x


class DelayRing:
    """Case J's ring of delayed actuator values, as a shift register (oldest step first).

    ``values`` holds the actuator values (``width`` each) of the 4 RK4 stages
    of the last ``steps`` steps.  Stage j of a step sees stage j of the step
    ``delay`` steps before (:meth:`delayed`; ``1 ≤ delay ≤ steps``, a number
    or a symbol such as an entry of the parameter column); after the step,
    its own 4 stages' values (:meth:`record`) join and the oldest step's leave
    (:meth:`advance`).

    Parameters
    ----------
    values : backend column, length 4·width·steps
    width : int
        Actuator values per stage (m + 1).
    steps : int
    delay : int or backend value
    vector : callable
        ``vector(items) -> column`` of the backend (its vertcat).
    """

    def __init__(self, values, width: int, steps: int, delay, vector):
        self.values, self.width, self.steps, self.delay, self._vector = values, width, steps, delay, vector
        self._stages = [None] * 4

    def delayed(self, j: int) -> list:
        """The ``width`` values stage j of the step ``delay`` steps ago recorded."""
        first = (self.steps - self.delay) * (4 * self.width) + j * self.width
        return [self.values[first + a] for a in range(self.width)]

    def record(self, j: int, value) -> None:
        """This step's values of stage j (a column of ``width``)."""
        self._stages[j] = value

    def advance(self) -> None:
        """This step's 4 stages in, the oldest step out."""
        self.values = self._vector([self.values[4 * self.width:], *self._stages])
        self._stages = [None] * 4


@dataclass(frozen=True)
class StepModel:
    """What :func:`closed_loop_step` needs of a closed loop (its Functions and sizes).

    Attributes
    ----------
    state_size, parameter_size : int
    signal_names : tuple of str
        The stage's signals (its third output), in order.
    stage : casadi.Function
        ``(t, s, p, q) -> (ds, guard, signals[, actuator])``, SX.
    held : casadi.Function
        ``(s, p) -> held'``: the held measurement after a step starting at s.
    project : casadi.Function or None
        ``(θ, q) -> θ'``, the step projection of docs/equations.md §6 on the block
        ``project_block`` of the state (the adaptive parameters).
    sample : casadi.Function or None
        ``(t, s, p, q) -> (s', held')``, the sample of a sampled-data controller (docs/equations.md §14).
    sample_steps : int
        RK4 steps per sample period (0: continuous).
    reference : casadi.Function or None
        ``(t, q) -> (y_d, ..., y_d^(n))``.
    delay_max : int
        Case J: the ring keeps the actuator values of the last ``delay_max``
        steps (0: no delay).
    delay_entry : int
        Case J: the entry of q that holds the delay in steps (1 ≤ delay ≤ delay_max).
    actuator_size : int
        Actuator values per stage (m + 1) with a delay, else 0.
    delay_initial : casadi.Function or None
        ``(s, q) -> actuator values`` the plant sees before t = τ (u(0) held).
    """

    state_size: int
    parameter_size: int
    signal_names: tuple
    stage: object
    held: object
    project: object = None
    sample: object = None
    sample_steps: int = 0
    reference: object = None
    delay_max: int = 0
    delay_entry: int = -1
    actuator_size: int = 0
    delay_initial: object = None
    project_block: tuple = (0, 0)

    @property
    def input_size(self) -> int:
        """Length of the stage input p: 3, or 3 + actuator_size with a delay."""
        return 3 + (self.actuator_size if self.delay_max else 0)

    @property
    def ring_size(self) -> int:
        """Values the delay ring keeps: 4 stages × actuator_size × delay_max."""
        return 4 * self.actuator_size * self.delay_max


@dataclass
class StepOutput:
    """What one step computes (backend values).

    ``s``/``held``: the state and held measurement the step started from
    (after the sample); ``s_next``/``held_next`` after the step; ``guard`` the
    smallest stage guard; ``signals`` the grid point's signals (first stage).
    """

    s: object
    held: object
    s_next: object
    held_next: object
    guard: object
    signals: object


def closed_loop_step(ops, model: StepModel, t, h, k, s, held, nu, arrival, q) -> StepOutput:
    """One step of the closed loop from grid point k (see the module docstring).

    Parameters
    ----------
    ops : backend
        :class:`fuzzyhinf.engine.vm.MXOps` or :class:`fuzzyhinf.engine.cstep.COps`.
    model : StepModel
    t, h, k : backend values
        Start time t_k = t0 + k·dt (s), the step dt (s), and k (for the sample and the ring).
    s, held, nu, arrival, q : backend values
        State, held measurement, noise and arrival flag of the step, parameter column.
    """
    if model.sample is not None:  # docs/equations.md §14: read y_m and y_d, compute v_k, hold them over the period
        s, held = ops.sample(model, k, t, s, ops.vector([nu, arrival, held, *ops.delayed(0)]), q)
    p = [ops.vector([nu, arrival, held, *ops.delayed(j)]) for j in range(4)]
    signals, actuators = [], []

    def stage(j, t_j, s_j):
        outs = ops.call(model.stage, [t_j, s_j, p[j], q], optional=() if j == 0 else (2,))
        if j == 0:
            signals.append(outs[2])
        if model.delay_max:
            actuators.append(outs[3])
        return outs[0], outs[1]

    s_raw, guard = rk4_step(stage, t, s, h, ops.fmin)
    held_next = ops.call(model.held, [s, p[0]])[0]
    s_next = s_raw
    if model.project is not None:  # docs/equations.md §6: after the step, the parameters back onto their sets
        lo, hi = model.project_block
        s_next = ops.splice(s_raw, lo, hi, ops.call(model.project, [ops.part(s_raw, lo, hi), q])[0])
    if model.delay_max:
        ops.record(actuators)
    return StepOutput(s, held, s_next, held_next, guard, signals[0])


def grid_point(ops, model: StepModel, t, k, s, held, nu, arrival, q):
    """Grid point k without a step (the last one, t_N): its sample when due and its signals.

    Returns ``(s, held, signals)``: the state and held measurement after the
    sample, and the signals of the first stage of a step that would start there.
    """
    if model.sample is not None:
        s, held = ops.sample(model, k, t, s, ops.vector([nu, arrival, held, *ops.delayed(0)]), q)
    p = ops.vector([nu, arrival, held, *ops.delayed(0)])
    return s, held, ops.call(model.stage, [t, s, p, q], optional=())[2]
