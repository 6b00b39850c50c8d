"""Fixed-step RK4 of a closed loop: :class:`RK4Integrator`, compiled or in CasADi's virtual machine.

One step of the closed loop is described once (:mod:`fuzzyhinf.engine.step`);
two backends interpret that description behind one interface
(:class:`Backend`):

``"compiled"`` — :class:`fuzzyhinf.engine.compiled.CompiledBackend`
    the step printed as C (:mod:`fuzzyhinf.engine.cstep`), compiled into a
    model library per closed-loop structure and run by the driver
    (``driver.c``, compiled once: steps, outputs, divergence, §9 metrics,
    threads and SIMD lanes of batches).
``"casadi-vm"`` — :class:`fuzzyhinf.engine.vm.VMBackend`
    the step as a CasADi MX Function, repeated over chunks of steps in
    CasADi's virtual machine (no compiler needed).

Both give the same numbers to the last bit (the C is compiled without FMA
contraction and performs the virtual machine's operations in its order).
The step length dt, like everything in the parameter column, is a run-time
value: one library serves every run of a structure.

What a run keeps is chosen per call: the trajectory (every state, some state
entries, or none), any of the signals, the §9 metrics; and a previous call's
result of the same layout can be passed as ``out`` to be written again
(no fresh arrays: a tuner or a page that runs the same horizon again).

Divergence: a non-finite state, a state beyond the divergence bound, or a
ĝ ≤ 0 at a stage stops the run at that step (:class:`SimulationDiverged`; a
batch records it instead and goes on with the other runs).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..environment import env_int
from ..errors import OptionError
from ..metrics import GRID_SIGNALS
from . import native
from .compiler import find_compiler
from .results import BatchTrajectory, SimulationDiverged, Trajectory, initial_divergence, out_of_bounds
from .step import StepModel

__all__ = ["RK4Integrator", "Backend", "Outputs", "step_model", "batch_threads", "THREADS_ENV",
           "SimulationDiverged", "Trajectory", "BatchTrajectory"]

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


@dataclass(frozen=True)
class Outputs:
    """What one run keeps: the trajectory (``states``; all entries, or ``state_index``), the signals
    ``names``, and the §9 ``metrics``."""

    states: bool
    state_index: tuple | None
    names: tuple
    metrics: bool


class Backend(Protocol):
    """What :class:`RK4Integrator` asks of a backend (arguments checked and converted by it)."""

    name: str
    library: object
    compile_flags: object
    lanes: int
    batch_draws: bool

    def run(self, s0, t0, dt, N, noise, arrival, held0, bound, q, keep: Outputs, out=None) -> Trajectory:
        """One run of N steps; raises :class:`SimulationDiverged`."""

    def batch(self, s0, t0, dt, N, nu, ar, held, bound, q, names, skip, threads, lanes, drawn, metrics,
              out=None) -> BatchTrajectory:
        """R runs; a run that diverges is recorded in the result."""

    def grid_metrics(self, arrays, h: float) -> np.ndarray:
        """The §9 metrics of one run from its grid signals."""

    def signals_at(self, t, states, p, q) -> dict:
        """The signals at given points."""

    def reference_grid(self, N: int, q, h: float) -> np.ndarray:
        """The reference and its derivatives on the grid."""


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
        blocks of :data:`fuzzyhinf.engine.abi.LANES` runs at once); about
        doubles the compile time, hence off for single runs.

    Attributes
    ----------
    backend : str
        ``"compiled"`` or ``"casadi-vm"`` (the :class:`Backend` in use: :attr:`engine`).
    engine : Backend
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
        compiler = find_compiler()
        if compile is True and compiler is None:
            raise RuntimeError("compile=True but no C compiler was found (set $CC or install gcc)")
        self.engine: Backend | None = None
        if (compile is None and compiler) or compile:
            self.engine = self._compiled(compiler, cache, tuple(optimization_flags), bool(lanes))
        if self.engine is None:
            from .vm import VMBackend
            self.engine = VMBackend(self.model, self.chunk, closed_loop, closed_loop.state_names)

    def _compiled(self, compiler, cache, flags, lanes):
        """The compiled backend, or None when the closed loop has an operation without a C form."""
        from .compiled import CompiledBackend
        from .csource import LANES, UnsupportedOperation
        from .cstep import model_source
        try:
            source = model_source(self.model, lanes=lanes)
        except UnsupportedOperation as exc:  # an operation without a C form: the virtual machine runs it
            import warnings
            warnings.warn(f"fuzzyhinf: {exc}; running in CasADi's virtual machine", RuntimeWarning, stacklevel=4)
            return None
        return CompiledBackend(self.model, source, compiler, cache, flags, LANES if lanes else 0, self._metric_index,
                               self.closed_loop.state_names)

    @property
    def backend(self) -> str:
        """``"compiled"`` or ``"casadi-vm"``."""
        return self.engine.name

    @property
    def library(self):
        """The model library in use (None in the virtual machine)."""
        return self.engine.library

    @property
    def compile_flags(self):
        """The model library's compiler flags (None in the virtual machine)."""
        return self.engine.compile_flags

    @property
    def lanes(self) -> int:
        """Runs per SIMD block of :meth:`run_batch` (0: no lane functions)."""
        return self.engine.lanes

    @property
    def batch_draws(self) -> bool:
        """Whether :meth:`run_batch` can draw noise and arrivals in its threads."""
        return self.engine.batch_draws

    # -- inputs -----------------------------------------------------------------------------------
    def _parameters(self, parameters) -> np.ndarray:
        q = self._default_parameters if parameters is None else _flat(parameters)
        if q.size != self.parameter_size:
            raise ValueError(f"parameters has {q.size} entries, expected {self.parameter_size} "
                             f"({', '.join(getattr(self.closed_loop, 'parameter_names', ()))})")
        return q

    def _step(self, dt) -> float:
        return self.dt if dt is None else float(dt)

    def _outputs(self, signals, states, metrics) -> Outputs:
        """The :class:`Outputs` of :meth:`run`'s ``signals``, ``states`` and ``metrics`` (checked)."""
        if signals is True:
            names = tuple(self._signal_names)
            if not names:
                raise ValueError("signals=True, but the closed loop has no signals function")
        else:
            names = self._signal_names_of(signals or ())
        if metrics and not self._metric_index.size:
            raise ValueError(f"metrics=True, but the closed loop has not the signals {', '.join(GRID_SIGNALS)}")
        index = None
        if states is not True and states is not False:
            index = tuple(int(i) for i in np.asarray(states, np.int64).reshape(-1))
            if any(not 0 <= i < self.state_size for i in index):
                raise ValueError(f"states: indices {index} outside 0..{self.state_size - 1}")
        return Outputs(states is not False, index, names, bool(metrics))

    # -- one run ----------------------------------------------------------------------------------
    def run(self, s0, t0: float, steps: int, noise, arrival, held0: float, bound: float = 1e6, parameters=None,
            signals=False, metrics: bool = False, dt: float | None = None, states=True,
            out: Trajectory | None = None) -> Trajectory:
        """Integrate ``steps`` RK4 steps from ``s0`` at ``t0``.

        Parameters
        ----------
        s0 : array_like, shape (state_size,)
        t0 : float
            Initial time, s; step k starts at ``t0 + k·dt``.
        steps : int
            N.
        noise, arrival : array_like, shape (≥ N,)
            ν_k and arrival flags (1.0/0.0) per step; with signals or metrics
            shape (≥ N+1,), the last entries for the signals at ``t_N``.
        held0 : float
            Held measurement before the first step.
        bound : float, default 1e6
            Divergence bound on ``|state|``.
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design).
        signals : bool or sequence of str, default False
            Also return the signals on the grid (:attr:`Trajectory.signals`):
            ``True`` every one, or the names to keep.
        metrics : bool, default False
            Also the run's §9 metrics (:attr:`Trajectory.metrics`; computed
            from the signals whether they are kept or not).
        dt : float, optional
            Step, s (default: the integrator's).
        states : bool or sequence of int, default True
            Keep the trajectory (:attr:`Trajectory.states`, ``held``,
            ``guard``): ``True`` every state entry, a sequence the entries to
            keep (the columns of ``states``, in that order), ``False`` none.
        out : Trajectory, optional
            The result of an earlier call with the same steps and outputs: its
            arrays are written again and it is returned (no fresh arrays;
            a result of another layout is not used).

        Raises
        ------
        SimulationDiverged
        """
        N, ns, h = int(steps), self.state_size, self._step(dt)
        keep = self._outputs(signals, states, metrics)
        noise, arrival = _inputs(noise, arrival, N + 1 if keep.names or keep.metrics else N)
        s0 = _flat(s0)
        if s0.size != ns:
            raise ValueError(f"s0 has {s0.size} entries, expected the state size {ns}")
        diverged = initial_divergence(s0, self.closed_loop.state_names, bound, t0)
        if diverged is not None:
            raise diverged
        nu, ar = _padded(noise, N + 1, 0.0), _padded(arrival, N + 1, 1.0)
        return self.engine.run(s0, float(t0), h, N, nu, ar, float(held0), float(bound), self._parameters(parameters),
                               keep, out)

    # -- batches ----------------------------------------------------------------------------------
    def run_batch(self, s0, t0: float, steps: int, noise, arrival, held0, *, bound: float, parameters=None,
                  signals=("y",), threads=None, metrics: bool = False, lanes: bool = True, draws=None,
                  dt: float | None = None, out: BatchTrajectory | None = None) -> BatchTrajectory:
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
        out : BatchTrajectory, optional
            The result of an earlier call with the same runs, steps, signals
            and metrics: written again and returned (no fresh arrays).
        """
        N, bound, h = int(steps), float(bound), self._step(dt)
        names = self._signal_names_of(signals)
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
        skip = out_of_bounds(s0, bound).any(axis=1)
        result = self.engine.batch(np.ascontiguousarray(s0), float(t0), h, N, nu, ar, held, bound, q, names, skip,
                                   nthreads, bool(lanes) and self.lanes > 0, drawn, bool(metrics), out)
        for r in np.flatnonzero(skip):
            result.record(r, initial_divergence(s0[r], self.closed_loop.state_names, bound, float(t0)))
        return result

    def _signal_names_of(self, signals) -> tuple:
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
        if n == 0:
            from .vm import VMBackend
            return VMBackend.grid_metrics(arrays, h)
        return self.engine.grid_metrics(arrays, h)

    def evaluate_signals(self, t, states, p, parameters=None) -> dict:
        """The closed loop's signals at given points ``(t_i, s_i, p_i)``; dict of (N,) arrays.

        ``p`` (N, input_size) is the stage input ``(ν, arrival, held[, delayed actuator values])``.
        """
        q = self._parameters(parameters)
        t = np.ascontiguousarray(t, float).reshape(-1)
        states = np.ascontiguousarray(states, float).reshape(t.size, self.state_size)
        p = np.ascontiguousarray(p, float).reshape(t.size, self.input_size)
        return self.engine.signals_at(t, states, p, q)

    def reference_grid(self, steps: int, parameters=None, dt: float | None = None) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` at ``t_k = k·dt``, k = 0..steps, shape (n + 1, steps + 1)."""
        return self.engine.reference_grid(int(steps) + 1, self._parameters(parameters), self._step(dt))


def _flat(values) -> np.ndarray:
    """``values`` as a C-contiguous float64 vector (the array itself when it is one: its address is known)."""
    a = np.ascontiguousarray(values, float)
    return a if a.ndim == 1 else a.reshape(-1)


def _inputs(noise, arrival, need: int) -> tuple:
    noise, arrival = _flat(noise), _flat(arrival)
    for name, arr in (("noise", noise), ("arrival", arrival)):
        if arr.size < need:
            raise ValueError(f"{name} has {arr.size} entries, expected at least {need}")
    return noise, arrival


def _padded(values: np.ndarray, n: int, fill: float) -> np.ndarray:
    """The first n entries of ``values`` (one more than given filled with ``fill``), C-contiguous."""
    if values.size == n:
        return np.ascontiguousarray(values)
    if values.size > n:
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
