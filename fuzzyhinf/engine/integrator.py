"""Fixed-step RK4 of a closed loop: :class:`RK4Integrator`, compiled or in CasADi's virtual machine.

One step of the closed loop is described once (:mod:`fuzzyhinf.engine.step`);
the two backends interpret that description:

``"compiled"``
    :mod:`fuzzyhinf.engine.cstep` prints the step as C (scalar, and with
    ``lanes=True`` also over SIMD lanes of runs), compiled into a *model
    library* per closed-loop structure (cached on disk by the SHA-256 of its
    source, :mod:`fuzzyhinf.engine.libcache`); the *driver* (``driver.c``,
    compiled once) loops over the steps, keeps the trajectory or the requested
    signals, checks for divergence, computes the §9 metrics and runs batches on
    threads (:mod:`fuzzyhinf.engine.native`).
``"casadi-vm"``
    :mod:`fuzzyhinf.engine.vm` builds the step as a CasADi MX Function and
    repeats it over chunks of steps in CasADi's virtual machine (no compiler
    needed).

Both give the same numbers to the last bit (the C is compiled without FMA
contraction and performs the virtual machine's operations in its order).
The step length dt, like everything in the parameter column, is a run-time
value: one library serves every run of a structure.

Divergence: a non-finite state, a state beyond the divergence bound, or a
ĝ ≤ 0 at a stage stops the run at that step (:class:`SimulationDiverged`; a
batch records it instead and goes on with the other runs).
"""
from __future__ import annotations

import numpy as np

from .. import metrics as metrics_module
from ..environment import env_int
from ..errors import OptionError
from ..metrics import GRID_METRICS, GRID_SIGNALS
from . import native
from .compiler import find_compiler
from .results import BatchTrajectory, SimulationDiverged, Trajectory, divergence, initial_divergence, out_of_bounds
from .step import StepModel

__all__ = ["RK4Integrator", "step_model", "batch_threads", "THREADS_ENV", "SimulationDiverged", "Trajectory",
           "BatchTrajectory"]

#: Environment variable with the default number of threads of :meth:`RK4Integrator.run_batch`.
THREADS_ENV = "FUZZYHINF_THREADS"


def batch_threads(threads=None) -> int:
    """The number of threads a batch runs on.

    Parameters
    ----------
    threads : int or None, default None
        A positive number is used as it is; None or ≤ 0 means the default:
        ``$FUZZYHINF_THREADS`` when set, else ``os.cpu_count()``.

    Raises
    ------
    OptionError
        ``threads`` is not an integer, or ``$FUZZYHINF_THREADS`` is not a
        positive integer (the message names the variable and its value).
    """
    import os
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise OptionError("threads", threads, "an integer number of threads (None or <= 0: the default)")
        if threads > 0:
            return int(threads)
    return env_int(THREADS_ENV, os.cpu_count() or 1, "a positive integer number of threads")


def step_model(closed_loop) -> StepModel:
    """The :class:`~fuzzyhinf.engine.step.StepModel` of a :class:`fuzzyhinf.closedloop.ClosedLoop`.

    Any object with ``stage`` (``(t, s, p) -> (ds, guard)``, SX),
    ``held_update`` (``(s, p) -> held'``), ``state_size`` and ``state_names``
    will do too (no parameter column, no signals): a plain ODE for tests.
    """
    cl = closed_loop
    if not hasattr(cl, "stage_signals_parametric"):
        return _plain_model(cl)
    delay = int(getattr(cl, "delay_max", 0) or 0)
    return StepModel(
        state_size=cl.state_size, parameter_size=len(cl.parameter_names), signal_names=tuple(cl.signal_names),
        stage=cl.stage_signals_parametric, held=cl.held_update, project=cl.step_projection_parametric,
        sample=cl.sample_update_parametric if cl.sample_steps else None, sample_steps=int(cl.sample_steps),
        reference=cl.reference_parametric, delay_max=delay,
        delay_entry=cl.parameter_names.index("delay.steps") if delay else -1,
        actuator_size=cl.actuator_size if delay else 0,
        delay_initial=cl.delay_initial_parametric if delay else None, project_block=cl.projection_block)


def _plain_model(loop) -> StepModel:
    """A StepModel of a loop with a stage ``(t, s, p) -> (ds, guard)`` and no parameter column."""
    import casadi as ca
    t, s, p, q = (ca.SX.sym(n, k) for n, k in (("t", 1), ("s", loop.state_size), ("p", 3), ("q", 0)))
    ds, guard = loop.stage(t, s, p)
    stage = ca.Function("stage", [t, s, p, q], [ds, guard, ca.SX(0, 1)])
    return StepModel(loop.state_size, 0, (), stage, loop.held_update)


class RK4Integrator:
    """Fixed-step RK4 of a closed loop (see the module docstring).

    Parameters
    ----------
    closed_loop : ClosedLoop
    dt : float
        Default step, s (every run may give its own).
    chunk : int, default 1000
        Steps per call of the virtual machine's chunk Function (not used when compiled).
    compile : bool or None, default None
        ``True`` compile (error when no compiler), ``False`` CasADi's virtual
        machine, ``None`` compile when a compiler is found.
    cache : path-like, optional
        Library cache folder (default :func:`fuzzyhinf.engine.libcache.cache_dir`).
    optimization_flags : sequence of str, default native.MODEL_FLAGS
        Compiler flags of the model library (``-ffp-contract=off`` keeps the
        numbers equal to the virtual machine's).
    lanes : bool, default False
        Also compile the lane functions (:meth:`run_batch` then advances
        blocks of :data:`fuzzyhinf.engine.csource.LANES` runs at once); about
        doubles the compile time, hence off for single runs.

    Attributes
    ----------
    backend : str
        ``"compiled"`` or ``"casadi-vm"``.
    model : StepModel
    library : pathlib.Path or None
        The model library in use.
    lanes : int
        Runs per SIMD block of :meth:`run_batch` (0: no lane functions).
    batch_draws : bool
        Whether :meth:`run_batch` can draw noise and arrivals in its threads.
    """

    def __init__(self, closed_loop, dt: float, chunk: int = 1000, compile: bool | None = None, cache=None,
                 optimization_flags=native.MODEL_FLAGS, lanes: bool = False):
        if int(chunk) < 1:
            raise ValueError(f"chunk = {chunk}: expected a positive number of steps")
        self.closed_loop, self.dt, self.chunk = closed_loop, float(dt), int(chunk)
        self.model = step_model(closed_loop)
        self.state_size, self.parameter_size = self.model.state_size, self.model.parameter_size
        self.sample_steps, self.delay_steps = self.model.sample_steps, self.model.delay_max
        self.input_size = self.model.input_size
        self._signal_names = list(self.model.signal_names)
        self._metric_index = np.array([self._signal_names.index(n) for n in GRID_SIGNALS]
                                      if set(GRID_SIGNALS) <= set(self._signal_names) else [], np.int64)
        values = getattr(closed_loop, "parameter_values", None)
        self._default_parameters = np.asarray(values() if values else [], float)
        self.library, self.lanes, self.batch_draws = None, 0, False
        compiler = find_compiler()
        if compile is True and compiler is None:
            raise RuntimeError("compile=True but no C compiler was found (set $CC or install gcc)")
        self.backend = "compiled" if (compile is None and compiler) or compile else "casadi-vm"
        self._vm = None
        if self.backend == "compiled":
            self._build_compiled(compiler, cache, tuple(optimization_flags), bool(lanes))

    def _build_compiled(self, compiler, cache, flags, lanes) -> None:
        from .csource import LANES, UnsupportedOperation
        from .cstep import model_source
        try:
            source = model_source(self.model, lanes=lanes)
        except UnsupportedOperation as exc:  # an operation without a C form: the virtual machine runs it
            import warnings
            warnings.warn(f"fuzzyhinf: {exc}; running in CasADi's virtual machine", RuntimeWarning, stacklevel=3)
            self.backend = "casadi-vm"
            return
        self._driver = native.driver(compiler, cache)
        lib, self._descriptor = native.compile_model(source, compiler, cache, flags)
        self._handle, self.library, self.compile_flags = lib.handle, lib.path, lib.flags
        self.lanes = LANES if lanes else 0
        self.batch_draws = bool(self._driver.fzh_draws())

    @property
    def vm(self):
        """The virtual machine's runner (built on first use)."""
        if self._vm is None:
            from .vm import VMRunner
            self._vm = VMRunner(self.model, self.chunk)
        return self._vm

    # -- inputs -----------------------------------------------------------------------------------
    def _parameters(self, parameters) -> np.ndarray:
        q = self._default_parameters if parameters is None else np.ascontiguousarray(parameters, float).reshape(-1)
        if q.size != self.parameter_size:
            raise ValueError(f"parameters has {q.size} entries, expected {self.parameter_size} "
                             f"({', '.join(getattr(self.closed_loop, 'parameter_names', ()))})")
        return np.ascontiguousarray(q, float)

    def _step(self, dt) -> float:
        return self.dt if dt is None else float(dt)

    # -- one run ----------------------------------------------------------------------------------
    def run(self, s0, t0: float, steps: int, noise, arrival, held0: float, bound: float = 1e6, parameters=None,
            signals: bool = False, metrics: bool = False, dt: float | None = None) -> Trajectory:
        """Integrate ``steps`` RK4 steps from ``s0`` at ``t0``.

        Parameters
        ----------
        s0 : array_like, shape (state_size,)
        t0 : float
            Initial time, s; step k starts at ``t0 + k·dt``.
        steps : int
            N.
        noise, arrival : array_like, shape (≥ N,)
            ν_k and arrival flags (1.0/0.0) per step; with ``signals=True``
            shape (≥ N+1,), the last entries for the signals at ``t_N``.
        held0 : float
            Held measurement before the first step.
        bound : float, default 1e6
            Divergence bound on ``|state|``.
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design).
        signals : bool, default False
            Also return the signals on the grid (:attr:`Trajectory.signals`).
        metrics : bool, default False
            With ``signals``, also the run's §9 metrics (:attr:`Trajectory.metrics`).
        dt : float, optional
            Step, s (default: the integrator's).

        Raises
        ------
        SimulationDiverged
        """
        N, ns, h = int(steps), self.state_size, self._step(dt)
        noise, arrival = _inputs(noise, arrival, N + 1 if signals else N)
        s0 = np.ascontiguousarray(s0, float).reshape(-1)
        if s0.size != ns:
            raise ValueError(f"s0 has {s0.size} entries, expected the state size {ns}")
        if metrics and not signals:
            raise ValueError("metrics=True needs signals=True (the metrics are computed from the signals)")
        if signals and not self._signal_names:
            raise ValueError("signals=True, but the closed loop has no signals function")
        if metrics and not self._metric_index.size:
            raise ValueError(f"metrics=True, but the closed loop has not the signals {', '.join(GRID_SIGNALS)}")
        diverged = initial_divergence(s0, self.closed_loop.state_names, bound, t0)
        if diverged is not None:
            raise diverged
        q = self._parameters(parameters)
        if self.backend == "compiled":
            return self._run_compiled(s0, float(t0), h, N, noise, arrival, float(held0), float(bound), q, signals,
                                      metrics)
        states, held, guards, sig, stop = self.vm.run(s0, float(t0), h, N, noise, arrival, float(held0),
                                                      float(bound), q)
        if stop is not None:
            raise divergence(states[stop + 1], guards[stop], stop, t0, h, bound, self.closed_loop.state_names)
        traj = Trajectory(states, held, guards)
        if signals:
            traj.signals = dict(zip(self._signal_names, sig))
        if metrics:
            traj.metrics = self.grid_metrics(traj.signals, h)
        return traj

    def _job(self, R: int, N: int, t0: float, dt: float, bound: float, s0, held0, nu, arrival, q, **fields):
        """A :class:`native.Job` over the arrays (kept alive by the caller)."""
        job = native.Job(model=self._descriptor, runs=R, steps=N, t0=t0, dt=dt, bound=bound, s0=native.ptr(s0),
                         held0=native.ptr(held0), nu=native.ptr(nu), arrival=native.ptr(arrival),
                         input_stride=(N + 1) if nu.ndim == 2 and nu.shape[0] > 1 else 0, q=native.ptr(q))
        for key, value in fields.items():
            setattr(job, key, value)
        return job

    def _run_compiled(self, s0, t0, dt, N, noise, arrival, held0, bound, q, signals, metrics) -> Trajectory:
        ns, nsig = self.state_size, len(self._signal_names)
        states, held, guards = np.empty((N + 1, ns)), np.empty(N + 1), np.empty(N)
        sig = np.empty((nsig, N + 1)) if signals else None
        index = np.arange(nsig, dtype=np.int64)
        values = np.full(len(GRID_METRICS), np.nan) if metrics else None
        final, last, status, stop = np.empty(ns), np.empty(1), np.zeros(1, np.intc), np.full(1, -1, np.int64)
        nu, ar, h0 = _padded(noise, N + 1, 0.0), _padded(arrival, N + 1, 1.0), np.array([held0])
        job = self._job(1, N, t0, dt, bound, s0, h0, nu, ar, q, states=native.ptr(states), held=native.ptr(held),
                        guards=native.ptr(guards), final_state=native.ptr(final), last_guard=native.ptr(last),
                        status=status.ctypes.data_as(native.ctypes.POINTER(native.ctypes.c_int)),
                        stop_step=native.i64(stop), threads=1, signal_index=native.i64(index) if signals else None,
                        signal_count=nsig if signals else 0, signals=native.ptr(sig),
                        metric_index=native.i64(self._metric_index) if metrics else None,
                        metrics=native.ptr(values))
        _check(self._driver.fzh_run(native.ctypes.byref(job)), "RK4 run")
        if status[0] == 1:
            k = int(stop[0])
            raise divergence(final, float(last[0]), k, t0, dt, bound, self.closed_loop.state_names)
        traj = Trajectory(states, held, guards, metrics=values)
        if signals:
            traj.signals = dict(zip(self._signal_names, sig))
        return traj

    # -- batches ----------------------------------------------------------------------------------
    def run_batch(self, s0, t0: float, steps: int, noise, arrival, held0, *, bound: float, parameters=None,
                  signals=("y",), threads=None, metrics: bool = False, lanes: bool = True, draws=None,
                  dt: float | None = None) -> BatchTrajectory:
        """R independent runs of ``steps`` RK4 steps from ``t0``, in one call.

        Run r computes what ``run(s0[r], t0, steps, noise[r], arrival[r],
        held0[r], bound, parameters[r], signals=True)`` computes, to the last
        bit, but keeps only the requested signals and the final state, and a
        run that diverges is recorded in the result instead of raising.

        Parameters
        ----------
        s0 : array_like, shape (R, state_size)
        t0 : float
        steps : int
        noise, arrival : array_like, shape (R, ≥ N+1), or (≥ N+1,) for all runs
            (with ``signals=()`` and no metrics N entries suffice; ignored with ``draws``).
        held0 : float or array_like, shape (R,)
        bound : float
        parameters : array_like, shape (R, parameter_size) or (parameter_size,), optional
        signals : sequence of str, default ("y",)
            Names among the closed loop's signals to keep (``()``: none).
        threads : int, optional
            Threads (:func:`batch_threads`); the virtual machine runs on one.
        metrics : bool, default False
            Also compute every run's §9 metrics (:attr:`BatchTrajectory.metrics`).
        lanes : bool, default True
            Let a thread advance blocks of :attr:`lanes` runs at once (the same
            numbers to the last bit) when the library has lane functions.
        draws : tuple, optional
            ``(bit_generators, sigma, probability)``: R NumPy bit generators and
            per run σ of the noise and the arrival probability (NaN: absent);
            each run then draws its own ν and arrivals in its thread, the
            numbers :meth:`fuzzyhinf.scenarios.Scenario.sample` draws from that
            generator.  Needs :attr:`batch_draws`.
        dt : float, optional
            Step, s (default: the integrator's).
        """
        N, bound, h = int(steps), float(bound), self._step(dt)
        names = self._batch_signal_names(signals)
        nthreads = batch_threads(threads)
        s0 = np.asarray(s0, float)
        if s0.ndim != 2 or s0.shape[1] != self.state_size:
            raise ValueError(f"s0 has shape {s0.shape}, expected (runs, {self.state_size}): one initial state per row")
        R = s0.shape[0]
        drawn = self._batch_draws(draws, R)
        if drawn is not None:
            noise, arrival = np.zeros(N + 1), np.ones(N + 1)
        need = N + 1 if names or metrics else N
        nu, ar = _batch_rows("noise", noise, R, need, N + 1), _batch_rows("arrival", arrival, R, need, N + 1)
        if nu.shape[0] != ar.shape[0]:
            nu, ar = (np.ascontiguousarray(np.broadcast_to(a, (R, N + 1))) for a in (nu, ar))
        held, q = _batch_column("held0", held0, R), self._batch_parameters(parameters, R)
        block = np.empty((len(names), R, N + 1))
        out = BatchTrajectory.empty(block, names, self.state_size, bound)
        if metrics:
            out.metrics = np.full((R, len(GRID_METRICS)), np.nan)
        skip = out_of_bounds(s0, bound).any(axis=1)
        for r in np.flatnonzero(skip):
            out.record(r, initial_divergence(s0[r], self.closed_loop.state_names, bound, float(t0)))
        s0 = np.ascontiguousarray(s0)
        if self.backend == "compiled":
            self._batch_compiled(out, block, s0, float(t0), h, N, nu, ar, held, bound, q, names, skip,
                                 nthreads, bool(lanes) and self.lanes > 0, drawn)
        else:
            self._batch_vm(out, block, s0, float(t0), h, N, nu, ar, held, bound, q, names, skip)
        return out

    def _batch_compiled(self, out, block, s0, t0, dt, N, nu, ar, held, bound, q, names, skip, nthreads, lanes,
                        drawn) -> None:
        R = s0.shape[0]
        last, status, stop = np.empty(R), skip.astype(np.intc), np.full(R, -1, np.int64)
        index = np.array([self._signal_names.index(n) for n in names], np.int64)
        fields = dict(signal_index=native.i64(index) if names else None, signal_count=len(names),
                      signals=native.ptr(block) if names else None, final_state=native.ptr(out.final_states),
                      last_guard=native.ptr(last), status=status.ctypes.data_as(native.ctypes.POINTER(native.ctypes.c_int)),
                      stop_step=native.i64(stop), threads=nthreads, lanes=int(lanes))
        if out.metrics is not None:
            fields.update(metric_index=native.i64(self._metric_index), metrics=native.ptr(out.metrics))
        if drawn is not None:
            fields.update(bitgen=native.i64(drawn[0]), sigma=native.ptr(drawn[1]), prob=native.ptr(drawn[2]))
        job = self._job(R, N, t0, dt, bound, s0, held, nu, ar, q, **fields)
        _check(self._driver.fzh_run(native.ctypes.byref(job)), "RK4 batch")
        for r in np.flatnonzero((status == 1) & ~skip):
            out.record(r, divergence(out.final_states[r], float(last[r]), int(stop[r]), t0, dt, bound,
                                     self.closed_loop.state_names))

    def _batch_vm(self, out, block, s0, t0, dt, N, nu, ar, held, bound, q, names, skip) -> None:
        index = [self._signal_names.index(n) for n in names]
        for r in range(s0.shape[0]):
            if skip[r]:
                out.final_states[r], block[:, r] = s0[r], np.nan
                continue
            i = r if nu.shape[0] > 1 else 0
            states, _, guards, sig, stop = self.vm.run(s0[r], t0, dt, N, nu[i], ar[i], held[r], bound, q[r])
            block[:, r] = sig[index]
            if stop is None:
                out.final_states[r] = states[N]
                if out.metrics is not None:
                    out.metrics[r] = self.grid_metrics(dict(zip(self._signal_names, sig)), dt)
                continue
            out.final_states[r] = states[stop + 1]
            block[:, r, stop + 1:] = np.nan
            out.record(r, divergence(states[stop + 1], guards[stop], stop, t0, dt, bound,
                                     self.closed_loop.state_names))

    def _batch_signal_names(self, signals) -> tuple:
        names = (signals,) if isinstance(signals, str) else tuple(signals)
        unknown = [n for n in names if n not in self._signal_names]
        if unknown:
            raise ValueError(f"signals: unknown {', '.join(map(repr, unknown))}; expected names among "
                             f"{', '.join(self._signal_names)}")
        return names

    def _batch_parameters(self, parameters, runs: int) -> np.ndarray:
        q = self._default_parameters if parameters is None else np.asarray(parameters, float)
        if q.ndim == 1:
            q = np.broadcast_to(q, (runs, q.size))
        if q.shape != (runs, self.parameter_size):
            raise ValueError(f"parameters has shape {np.shape(parameters)}, expected ({runs}, "
                             f"{self.parameter_size}) or ({self.parameter_size},)")
        return np.ascontiguousarray(q)

    def _batch_draws(self, draws, runs: int):
        """``(addresses, sigma, probability, generators)`` of ``run_batch``'s ``draws`` (checked), or None."""
        if draws is None:
            return None
        if not self.batch_draws:
            raise ValueError("draws: this integrator cannot draw in its batch threads (its driver has no NumPy "
                             "random library; pass noise and arrival instead)")
        generators, sigma, prob = draws
        sigma, prob = (np.ascontiguousarray(np.asarray(a, float).reshape(-1)) for a in (sigma, prob))
        if not (len(generators) == sigma.size == prob.size == runs):
            raise ValueError(f"draws: expected {runs} bit generators, sigmas and probabilities, got "
                             f"{len(generators)}, {sigma.size}, {prob.size}")
        addresses = np.array([g.ctypes.bit_generator.value for g in generators], np.int64)
        return addresses, sigma, prob, list(generators)  # the generators stay alive during the call

    # -- evaluations on given points ------------------------------------------------------------------
    def grid_metrics(self, signals, dt: float | None = None) -> np.ndarray:
        """The §9 metrics (:data:`fuzzyhinf.metrics.GRID_METRICS`) of one run from its signals on the grid.

        Compiled: the driver's kernel (the one the batch threads use); else
        :func:`fuzzyhinf.metrics.grid_metrics` — equal bit for bit.
        """
        h = self._step(dt)
        arrays = [np.ascontiguousarray(signals[name], dtype=float) for name in GRID_SIGNALS]
        n = arrays[0].size
        if any(a.shape != (n,) for a in arrays):
            raise ValueError(f"grid_metrics: expected the signals {', '.join(GRID_SIGNALS)} as arrays of one "
                             f"shape (N+1,), got {[a.shape for a in arrays]}")
        if self.backend != "compiled" or n == 0:
            values = metrics_module.grid_metrics(h * np.arange(n), {k: a[np.newaxis] for k, a in
                                                                  zip(GRID_SIGNALS, arrays)}, h)
            return np.array([values[k][0] if n else np.nan for k in GRID_METRICS])
        out = np.empty(len(GRID_METRICS))
        self._driver.fzh_grid_metrics(1, n, h, *(native.ptr(a) for a in arrays), native.ptr(out))
        return out

    def evaluate_signals(self, t, states, p, parameters=None) -> dict:
        """The closed loop's signals at given points ``(t_i, s_i, p_i)``; dict of (N,) arrays.

        ``p`` (N, input_size) is the stage input ``(ν, arrival, held[, delayed actuator values])``.
        """
        q = self._parameters(parameters)
        t = np.ascontiguousarray(t, float).reshape(-1)
        states = np.ascontiguousarray(states, float).reshape(t.size, self.state_size)
        p = np.ascontiguousarray(p, float).reshape(t.size, self.input_size)
        if self.backend == "compiled":
            out = np.empty((len(self._signal_names), t.size))
            _check(self._driver.fzh_signals_at(self._descriptor, t.size, native.ptr(t), native.ptr(states),
                                               native.ptr(p), native.ptr(q), native.ptr(out)), "signals")
            return dict(zip(self._signal_names, out))
        fun = self.closed_loop.signals_parametric
        outs = fun.map(t.size)(t.reshape(1, -1), states.T, p.T, np.tile(q.reshape(-1, 1), (1, t.size)))
        return {k: np.array(o).reshape(-1) for k, o in zip(self._signal_names, outs)}

    def reference_grid(self, steps: int, parameters=None, dt: float | None = None) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` at ``t_k = k·dt``, k = 0..steps, shape (n + 1, steps + 1)."""
        N, q, h = int(steps) + 1, self._parameters(parameters), self._step(dt)
        if self.backend != "compiled":
            return self.closed_loop.reference_grid(h * np.arange(N), q)
        out = np.empty((self.model.reference.numel_out(0), N))
        _check(self._driver.fzh_reference_grid(self._descriptor, N, 0.0, h, native.ptr(q), native.ptr(out)),
               "reference grid")
        return out


def _inputs(noise, arrival, need: int) -> tuple:
    noise = np.asarray(noise, float).reshape(-1)
    arrival = np.asarray(arrival, float).reshape(-1)
    for name, arr in (("noise", noise), ("arrival", arrival)):
        if arr.size < need:
            raise ValueError(f"{name} has {arr.size} entries, expected at least {need}")
    return noise, arrival


def _padded(values: np.ndarray, n: int, fill: float) -> np.ndarray:
    """The first n entries of ``values`` (one more than given filled with ``fill``), C-contiguous."""
    if values.size >= n:
        return np.ascontiguousarray(values[:n])
    return np.ascontiguousarray(np.append(values[:n - 1], fill))


def _batch_rows(name: str, values, runs: int, need: int, width: int) -> np.ndarray:
    """``values`` (runs, ≥ need) as (runs, width), or (≥ need,) as (1, width), zero padded."""
    a = np.asarray(values, float)
    if a.ndim == 1:
        a = a[np.newaxis]
        runs = 1
    if a.ndim != 2 or a.shape[0] != runs or a.shape[1] < need:
        raise ValueError(f"{name} has shape {np.shape(values)}, expected ({runs}, >= {need}) or (>= {need},) "
                         f"for {runs} runs of {width - 1} steps")
    if a.shape[1] < width:
        a = np.concatenate([a, np.zeros((runs, width - a.shape[1]))], axis=1)
    return np.ascontiguousarray(a[:, :width])


def _batch_column(name: str, values, runs: int) -> np.ndarray:
    a = np.asarray(values, float)
    if a.ndim == 0:
        return np.full(runs, float(a))
    if a.shape != (runs,):
        raise ValueError(f"{name} has shape {a.shape}, expected a number or ({runs},) for {runs} runs")
    return np.ascontiguousarray(a)


def _check(status: int, what: str) -> None:
    if status == -2:
        raise MemoryError(f"{what}: the compiled engine could not allocate its work memory")
    if status == -1:
        raise RuntimeError(f"{what}: the model library does not match the driver (another fuzzyhinf version)")
    if status < 0:
        raise RuntimeError(f"{what}: the driver reported {status}")

