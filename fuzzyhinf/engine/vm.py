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

__all__ = ["MXOps", "step_function", "point_function", "VMRunner", "VMBackend"]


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

        from .inlining import written_out_model
        model = written_out_model(model)  # a call in the virtual machine costs ~0.4 µs: the rules written out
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


class VMBackend:
    """The virtual-machine backend of :class:`~fuzzyhinf.engine.RK4Integrator` (no compiler needed).

    Runs :class:`VMRunner` (built on first use); the same numbers as
    :class:`~fuzzyhinf.engine.compiled.CompiledBackend` to the last bit, and
    the same outputs (it computes every signal and state, and keeps those asked for).

    Parameters
    ----------
    model : StepModel
    chunk : int
        Steps per call of the chunk Function.
    closed_loop : object
        Its ``signals_parametric`` and ``reference_grid`` serve :meth:`signals_at` and :meth:`reference_grid`.
    state_names : sequence of str
    """

    name = "casadi-vm"
    library = None
    compile_flags = None
    lanes = 0
    batch_draws = False

    def __init__(self, model: StepModel, chunk: int, closed_loop, state_names):
        self.model, self.chunk, self.closed_loop, self.state_names = model, int(chunk), closed_loop, list(state_names)
        self._runner = None

    @property
    def runner(self) -> VMRunner:
        """The virtual machine's runner (built on first use)."""
        if self._runner is None:
            self._runner = VMRunner(self.model, self.chunk)
        return self._runner

    def run(self, s0, t0, dt, N, noise, arrival, held0, bound, q, keep, out=None):
        """One run (see :meth:`RK4Integrator.run`): a :class:`~fuzzyhinf.engine.results.Trajectory`."""
        from ..metrics import GRID_SIGNALS
        from .results import divergence, run_outputs
        states, held, guards, sig, stop = self.runner.run(s0, t0, dt, N, noise, arrival, held0, bound, q)
        if stop is not None:
            raise divergence(states[stop + 1], guards[stop], stop, t0, dt, bound, self.state_names)
        ns = self.model.state_size
        count = None if not keep.states else (ns if keep.state_index is None else len(keep.state_index))
        traj = run_outputs(N, count, keep.names, keep.metrics, out)
        if count is not None:
            traj.states[:] = states if keep.state_index is None else states[:, list(keep.state_index)]
            traj.held[:], traj.guard[:] = held, guards
        names = list(self.model.signal_names)
        for name in keep.names:
            traj.signals[name][:] = sig[names.index(name)]
        if keep.metrics:
            traj.metrics[:] = self.grid_metrics([sig[names.index(n)] for n in GRID_SIGNALS], dt)
        return traj

    def batch(self, s0, t0, dt, N, nu, ar, held, bound, q, names, skip, threads, lanes, drawn, metrics, out=None):
        """R runs one after the other (see :meth:`RK4Integrator.run_batch`)."""
        from ..metrics import GRID_SIGNALS
        from .results import batch_outputs, divergence
        result = batch_outputs(s0.shape[0], N, names, self.model.state_size, bound, metrics, out)
        block, signal_names = result.block, list(self.model.signal_names)
        index = [signal_names.index(n) for n in names]
        for r in range(s0.shape[0]):
            if skip[r]:
                result.final_states[r], block[:, r] = s0[r], np.nan
                continue
            i = r if nu.shape[0] > 1 else 0
            states, _, guards, sig, stop = self.runner.run(s0[r], t0, dt, N, nu[i], ar[i], held[r], bound, q[r])
            block[:, r] = sig[index]
            if stop is None:
                result.final_states[r] = states[N]
                if metrics:
                    result.metrics[r] = self.grid_metrics([sig[signal_names.index(n)] for n in GRID_SIGNALS], dt)
                continue
            result.final_states[r] = states[stop + 1]
            block[:, r, stop + 1:] = np.nan
            result.record(r, divergence(states[stop + 1], guards[stop], stop, t0, dt, bound, self.state_names))
        return result

    @staticmethod
    def grid_metrics(arrays, h: float) -> np.ndarray:
        """:func:`fuzzyhinf.metrics.grid_metrics` of one run's :data:`~fuzzyhinf.metrics.GRID_SIGNALS`."""
        from ..metrics import GRID_METRICS, GRID_SIGNALS, grid_metrics
        n = arrays[0].size
        values = grid_metrics(h * np.arange(n), {k: np.asarray(a)[np.newaxis] for k, a in zip(GRID_SIGNALS, arrays)},
                              h)
        return np.array([values[k][0] if n else np.nan for k in GRID_METRICS])

    def signals_at(self, t, states, p, q) -> dict:
        """The signals at the points ``(t_i, s_i, p_i)`` (the closed loop's signals Function, mapped)."""
        from .inlining import written_out
        fun = written_out(self.closed_loop.signals_parametric)
        outs = fun.map(t.size)(t.reshape(1, -1), states.T, p.T, np.tile(q.reshape(-1, 1), (1, t.size)))
        return {k: np.array(o).reshape(-1) for k, o in zip(self.model.signal_names, outs)}

    def reference_grid(self, N: int, q, h: float) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` at ``t_k = k·h``, k < N (the closed loop's own)."""
        return self.closed_loop.reference_grid(h * np.arange(N), q)
