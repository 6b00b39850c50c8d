"""The step description as a CasADi MX Function, and runs of it in CasADi's virtual machine.

:class:`MXOps` is the MX backend of :func:`fuzzyhinf.engine.step.closed_loop_step`:
arithmetic is MX arithmetic, calls are calls of the closed loop's SX Functions,
the sample of a sampled-data controller is a short-circuit ``if_else`` on a
flag input, and the delay ring of case J is a shift register in the
accumulator (:class:`~fuzzyhinf.engine.step.DelayRing`, as the exported
plant's: oldest step first; the values of step k − d are read at a
parametric offset, d from the parameter column).  :func:`step_function`
wraps one step, :func:`point_function` a grid point without a step, and
:class:`VMRunner` repeats the step over chunks of steps with
``Function.mapaccum`` (no compiler needed; the same numbers as the compiled
engine, which prints C from the same description).
"""
from __future__ import annotations

import numpy as np

from .step import DelayRing, StepModel, closed_loop_step, grid_point

__all__ = ["MXOps", "step_function", "point_function", "VMRunner"]


class MXOps:
    """The MX backend of the step description (see the module docstring)."""

    def __init__(self, model: StepModel, ring=None, flag=None, delay=None):
        import casadi as ca
        self.ca, self.model, self.ring, self.flag, self.delay = ca, model, ring, flag, delay
        self.ring_next = None
        # case J: the step description's ring (stage j of step k sees stage j of step k − d)
        self._ring = (DelayRing(ring, model.actuator_size, model.delay_max, delay, self.vector)
                      if model.delay_max else None)

    def call(self, fn, args, optional=()):
        return fn.call(list(args))

    def fmin(self, a, b):
        return self.ca.fmin(a, b)

    def vector(self, items):
        return self.ca.vertcat(*items)

    def part(self, v, lo: int, hi: int):
        return v[lo:hi]

    def splice(self, base, lo: int, hi: int, middle):
        return self.ca.vertcat(base[:lo], middle, base[hi:])

    def sample(self, model, k, t, s, p, q):
        s_new, held_new = model.sample(t, s, p, q)
        held = p[2]
        return (self.ca.if_else(self.flag, s_new, s, True), self.ca.if_else(self.flag, held_new, held, True))

    def delayed(self, j: int) -> list:
        # the delay is an entry of q (checked to be an integer in [1, delay_max])
        return self._ring.delayed(j) if self._ring is not None else []

    def record(self, actuators) -> None:
        for j, values in enumerate(actuators):
            self._ring.record(j, values)
        self._ring.advance()
        self.ring_next = self._ring.values


def _symbols(model: StepModel):
    import casadi as ca
    ns, ring = model.state_size, model.ring_size
    acc = ca.MX.sym("acc", ns + 1 + ring)
    t, h, nu, arrival = (ca.MX.sym(name) for name in ("t", "h", "nu", "arrival"))
    q = ca.MX.sym("q", model.parameter_size)
    flag = ca.MX.sym("sample") if model.sample is not None else None
    return acc, t, h, nu, arrival, flag, q


def step_function(model: StepModel):
    """``step(acc, t, h, nu, arrival[, sample], q) -> (acc_next, guard, point, signals)``.

    ``acc = (s, held, ring)``; ``point = (s, held)`` after the step's sample
    (the grid point's state); ``signals`` those of the grid point.
    """
    import casadi as ca
    acc, t, h, nu, arrival, flag, q = _symbols(model)
    ns = model.state_size
    ops = MXOps(model, acc[ns + 1:], flag, q[model.delay_entry] if model.delay_max else None)
    out = closed_loop_step(ops, model, t, h, None, acc[:ns], acc[ns], nu, arrival, q)
    ring_next = [ops.ring_next] if model.delay_max else []
    inputs = [acc, t, h, nu, arrival] + ([flag] if flag is not None else []) + [q]
    names = ["acc", "t", "h", "nu", "arrival"] + (["sample"] if flag is not None else []) + ["q"]
    return ca.Function("rk4_step", inputs,
                       [ca.vertcat(out.s_next, out.held_next, *ring_next), out.guard, ca.vertcat(out.s, out.held),
                        out.signals], names, ["acc_next", "guard", "point", "signals"])


def point_function(model: StepModel):
    """``point(acc, t, nu, arrival[, sample], q) -> (point, signals)``: a grid point without a step."""
    import casadi as ca
    acc, t, _, nu, arrival, flag, q = _symbols(model)
    ns = model.state_size
    ops = MXOps(model, acc[ns + 1:], flag, q[model.delay_entry] if model.delay_max else None)
    s, held, signals = grid_point(ops, model, t, None, acc[:ns], acc[ns], nu, arrival, q)
    inputs = [acc, t, nu, arrival] + ([flag] if flag is not None else []) + [q]
    names = ["acc", "t", "nu", "arrival"] + (["sample"] if flag is not None else []) + ["q"]
    return ca.Function("grid_point", inputs, [ca.vertcat(s, held), signals], names, ["point", "signals"])


class VMRunner:
    """Runs of the step in CasADi's virtual machine, ``chunk`` steps per call (``mapaccum``).

    Parameters
    ----------
    model : StepModel
    chunk : int
        Steps per call of the chunk Function (the last call is padded, the extra steps discarded).
    """

    def __init__(self, model: StepModel, chunk: int):
        import casadi as ca
        self.model, self.chunk = model, int(chunk)
        step = step_function(model)
        self.point = point_function(model)
        fold = step.mapaccum("rk4_fold", self.chunk)
        acc0 = ca.MX.sym("acc0", step.size1_in(0))
        rows = [ca.MX.sym(name, 1, self.chunk) for name in ("t", "nu", "arrival")]
        flag = [ca.MX.sym("sample", 1, self.chunk)] if model.sample is not None else []
        h, q = ca.MX.sym("h"), ca.MX.sym("q", model.parameter_size)
        outs = fold(acc0, rows[0], h, rows[1], rows[2], *flag, q)  # h and q: one column for every step
        self.fold = ca.Function("rk4_chunk", [acc0, *rows, *flag, h, q], list(outs))
        self.delay_initial = model.delay_initial

    def initial(self, s0, held0, q) -> np.ndarray:
        """The accumulator ``(s0, held0, ring)`` of a run (the ring filled with u(0) held, case J)."""
        m = self.model
        ring = np.zeros(0)
        if m.delay_max:
            a0 = np.asarray(m.delay_initial(s0, q), float).reshape(-1)
            ring = np.tile(a0, 4 * m.delay_max)
        return np.concatenate([s0, [held0], ring])

    def run(self, s0, t0, dt, N, noise, arrival, held0, bound, q):
        """``(states, held, guards, signals, stop)``: N steps from s0; stop is the first bad step or None.

        ``states`` (N+1, ns), ``held`` (N+1,), ``guards`` (N,), ``signals``
        (nsig, N+1); after a stop at step k, rows up to k + 1 (states, held)
        and k (signals) are set.
        """
        m, L = self.model, self.chunk
        ns, nsig = m.state_size, len(m.signal_names)
        states, held, guards = np.empty((N + 1, ns)), np.empty(N + 1), np.empty(N)
        signals = np.full((nsig, N + 1), np.nan)
        acc = self.initial(np.asarray(s0, float), float(held0), q)
        for lo in range(0, N, L):
            valid = min(L, N - lo)
            k = np.arange(lo, lo + L)
            cols = [t0 + dt * k, _padded(noise, lo, L, 0.0), _padded(arrival, lo, L, 1.0)]
            flag = [(k % m.sample_steps == 0).astype(float)] if m.sample is not None else []
            out, guard, point, sig = (np.array(o) for o in self.fold(acc, *cols, *flag, dt, q))
            states[lo:lo + valid], held[lo:lo + valid] = point[:ns, :valid].T, point[ns, :valid]
            guards[lo:lo + valid] = guard[0, :valid]
            signals[:, lo:lo + valid] = sig[:, :valid]
            bad = ~(guard[0, :valid] > 0) | (~(np.abs(out[:ns, :valid]) <= bound)).any(axis=0)
            if bad.any():
                stop = lo + int(np.flatnonzero(bad)[0])
                states[stop + 1], held[stop + 1] = out[:ns, stop - lo], out[ns, stop - lo]
                return states, held, guards, signals, stop
            acc = out[:, valid - 1]
        flag = [float(N % m.sample_steps == 0)] if m.sample is not None else []
        point, sig = (np.array(o).ravel() for o in self.point(acc, t0 + dt * N, _at(noise, N, 0.0),
                                                                _at(arrival, N, 1.0), *flag, q))
        states[N], held[N], signals[:, N] = point[:ns], point[ns], sig
        return states, held, guards, signals, None


def _padded(values, lo: int, L: int, fill: float) -> np.ndarray:
    """``values[lo:lo + L]`` padded with ``fill``."""
    out = np.full(L, fill)
    part = np.asarray(values[lo:lo + L], float)
    out[:part.size] = part
    return out


def _at(values, k: int, fill: float) -> float:
    return float(values[k]) if len(values) > k else fill
