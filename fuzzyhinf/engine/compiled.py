"""The compiled backend of :class:`~fuzzyhinf.engine.RK4Integrator`: a model library and the driver.

:mod:`fuzzyhinf.engine.cstep` prints the closed loop's step as C (scalar,
and with ``lanes=True`` also over SIMD lanes of runs), compiled into a *model
library* per closed-loop structure (cached on disk by the SHA-256 of its
source, :mod:`fuzzyhinf.engine.libcache`); the *driver* (``driver.c``,
compiled once) loops over the steps, keeps the trajectory or the requested
signals, checks for divergence, computes the §9 metrics and runs batches on
threads (:mod:`fuzzyhinf.engine.native`).

Per call, the backend writes only what changed into a ``fzh_job`` it keeps per
thread: the job is built once, an array's address is looked up only when the
array is not the one of the previous call (``weakref``, so nothing is kept
alive), and the outputs of a run are views of one buffer
(:func:`fuzzyhinf.engine.results.run_outputs`), one address for all of them.
"""
from __future__ import annotations

import threading
import weakref

import numpy as np

from ..metrics import GRID_METRICS
from . import native
from .results import batch_outputs, divergence, output_offsets, run_outputs

__all__ = ["CompiledBackend", "check_status"]


class _JobState:
    """One thread's ``fzh_job`` of one kind of call: each field written only when its value changes."""

    def __init__(self, descriptor: int, state_size: int):
        self.job = native.Job(model=descriptor)
        self.values: dict = {"model": descriptor}
        self.seen: dict = {}  # field -> (weakref to the array, its address)
        self.status, self.stop = np.zeros(1, np.intc), np.full(1, -1, np.int64)
        self.held0, self.last, self.final = np.zeros(1), np.zeros(1), np.zeros(state_size)
        self.scratch = {name: native.address(getattr(self, name))
                        for name in ("status", "stop", "held0", "last", "final")}

    def address(self, field: str, a) -> int:
        """The address of array ``a`` (0 for None), looked up only when ``a`` is not the previous one."""
        if a is None:
            return 0
        seen = self.seen.get(field)
        if seen is not None and seen[0]() is a:
            return seen[1]
        value = native.address(a)
        self.seen[field] = (weakref.ref(a), value)
        return value

    def set(self, fields: dict) -> None:
        """Write the fields that differ from the job's."""
        values, job = self.values, self.job
        for key, value in fields.items():
            if values.get(key) != value:
                setattr(job, key, value)
                values[key] = value


class CompiledBackend:
    """Runs of a :class:`~fuzzyhinf.engine.step.StepModel` in its model library (see the module docstring).

    Parameters
    ----------
    model : StepModel
    source : str
        The model library's C (:func:`fuzzyhinf.engine.cstep.model_source`).
    compiler : str
    cache : path-like or None
    flags : tuple of str
    lanes : int
        Runs per SIMD block of the library's lane functions (0: none).
    metric_index : ndarray of int64
        The indices of :data:`fuzzyhinf.metrics.GRID_SIGNALS` among the signals (empty: no metrics).
    state_names : sequence of str
        For the messages of :class:`~fuzzyhinf.engine.results.SimulationDiverged`.
    """

    name = "compiled"

    def __init__(self, model, source: str, compiler: str, cache, flags: tuple, lanes: int, metric_index, state_names):
        self.model, self.state_names, self.lanes = model, list(state_names), int(lanes)
        self.driver = native.driver(compiler, cache)
        lib, self.descriptor = native.compile_model(source, compiler, cache, flags)
        self.handle, self.library, self.compile_flags = lib.handle, lib.path, lib.flags
        self.batch_draws = bool(self.driver.fzh_draws())
        self._signal_names = list(model.signal_names)
        self._metric_index = np.ascontiguousarray(metric_index, np.int64)
        self._indices: dict = {}
        self._lock = threading.Lock()
        self._local = threading.local()

    # -- the job ----------------------------------------------------------------------------------
    def _state(self, kind: str) -> _JobState:
        """This thread's job of ``kind`` ("run" or "batch"), built on its first call."""
        state = getattr(self._local, kind, None)
        if state is None:
            state = _JobState(self.descriptor, self.model.state_size)
            if kind == "run":  # what every single run has in common
                state.set(dict(runs=1, input_stride=0, held0=state.scratch["held0"],
                               final_state=state.scratch["final"], last_guard=state.scratch["last"],
                               status=state.scratch["status"], stop_step=state.scratch["stop"], threads=1))
            setattr(self._local, kind, state)
        return state

    def _index(self, key, values) -> tuple:
        """An int64 index array of ``values`` kept for the backend's life (one per key) and its address."""
        with self._lock:
            kept = self._indices.get(key)
            if kept is None:
                if len(self._indices) >= 256:  # (a job sets its index pointers before every call)
                    self._indices = {}
                array = np.ascontiguousarray(values, np.int64)
                kept = self._indices[key] = (array, native.address(array) if array.size else 0)
            return kept

    def _signal_index(self, names: tuple) -> int:
        kept = self._indices.get(("signals", names))  # (a dict read needs no lock)
        if kept is None:
            kept = self._index(("signals", names), [self._signal_names.index(n) for n in names])
        return kept[1] if names else 0

    def _metrics_pointer(self) -> int:
        return self._index("metrics", self._metric_index)[1]

    # -- one run ----------------------------------------------------------------------------------
    def run(self, s0, t0, dt, N, noise, arrival, held0, bound, q, keep, out=None):
        """One run (see :meth:`RK4Integrator.run`): a :class:`~fuzzyhinf.engine.results.Trajectory`."""
        ns = self.model.state_size
        count = None if not keep.states else (ns if keep.state_index is None else len(keep.state_index))
        traj = run_outputs(N, count, keep.names, keep.metrics, out)
        st = self._state("run")
        base = st.address("buffer", traj.buffer)
        off = [base + 8 * k for k in output_offsets(traj.layout)]
        st.held0[0], st.status[0], st.stop[0] = held0, 0, -1
        kept = count is not None
        st.set(dict(
            steps=N, t0=t0, dt=dt, bound=bound, s0=st.address("s0", s0), nu=st.address("nu", noise),
            arrival=st.address("arrival", arrival), q=st.address("q", q),
            signal_index=self._signal_index(keep.names), signal_count=len(keep.names),
            signals=off[3] if keep.names else 0, metric_index=self._metrics_pointer() if keep.metrics else 0,
            metrics=off[4] if keep.metrics else 0,
            state_index=(self._index(("states", keep.state_index), keep.state_index)[1]
                         if kept and keep.state_index is not None else 0),
            state_count=count or 0, states=off[0] if count else 0, held=off[1] if kept else 0,
            guards=off[2] if kept and N else 0))
        check_status(self.driver.fzh_run(native.ctypes.byref(st.job)), "RK4 run")
        if st.status[0] == 1:
            raise divergence(st.final.copy(), float(st.last[0]), int(st.stop[0]), t0, dt, bound, self.state_names)
        return traj

    # -- batches ----------------------------------------------------------------------------------
    def batch(self, s0, t0, dt, N, nu, ar, held, bound, q, names, skip, threads, lanes, drawn, metrics, out=None):
        """R runs (see :meth:`RK4Integrator.run_batch`): a :class:`~fuzzyhinf.engine.results.BatchTrajectory`."""
        R = s0.shape[0]
        result = batch_outputs(R, N, names, self.model.state_size, bound, metrics, out)
        last, status, stop = np.empty(R), skip.astype(np.intc), np.full(R, -1, np.int64)
        st = self._state("batch")
        fields = dict(
            runs=R, steps=N, t0=t0, dt=dt, bound=bound, s0=st.address("s0", s0), held0=st.address("held0", held),
            nu=st.address("nu", nu), arrival=st.address("arrival", ar),
            input_stride=(N + 1) if nu.shape[0] > 1 else 0, q=st.address("q", q),
            signal_index=self._signal_index(names), signal_count=len(names),
            signals=st.address("signals", result.block) if names else 0,
            metric_index=self._metrics_pointer() if metrics else 0,
            metrics=st.address("metrics", result.metrics) if metrics else 0, state_index=0, state_count=0,
            states=0, held=0, guards=0, final_state=st.address("final", result.final_states),
            last_guard=native.address(last), status=native.address(status), stop_step=native.address(stop),
            threads=threads, lanes=int(lanes), bitgen=0, sigma=0, prob=0)
        if drawn is not None:
            fields.update(bitgen=native.address(drawn[0]), sigma=native.address(drawn[1]),
                          prob=native.address(drawn[2]))
        st.set(fields)
        check_status(self.driver.fzh_run(native.ctypes.byref(st.job)), "RK4 batch")
        for r in np.flatnonzero((status == 1) & ~skip):
            result.record(r, divergence(result.final_states[r], float(last[r]), int(stop[r]), t0, dt, bound,
                                        self.state_names))
        return result

    # -- evaluations on given points ----------------------------------------------------------------
    def grid_metrics(self, arrays, h: float) -> np.ndarray:
        """The §9 metrics of one run from its :data:`~fuzzyhinf.metrics.GRID_SIGNALS` (arrays of N+1)."""
        out = np.empty(len(GRID_METRICS))
        self.driver.fzh_grid_metrics(1, arrays[0].size, h, *(native.address(a) for a in arrays), native.address(out))
        return out

    def signals_at(self, t, states, p, q) -> dict:
        """The signals at the points ``(t_i, s_i, p_i)``; dict of (N,) arrays."""
        out = np.empty((len(self._signal_names), t.size))
        check_status(self.driver.fzh_signals_at(self.descriptor, t.size, *(native.address(a) for a in
                                                                             (t, states, p, q, out))), "signals")
        return dict(zip(self._signal_names, out))

    def reference_grid(self, N: int, q, h: float) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` at ``t_k = k·h``, k < N; shape (n + 1, N)."""
        out = np.empty((self.model.reference.numel_out(0), N))
        check_status(self.driver.fzh_reference_grid(self.descriptor, N, 0.0, h, native.address(q),
                                                    native.address(out)), "reference grid")
        return out


def check_status(status: int, what: str) -> None:
    """Raise for a negative status of the driver (its meanings: ``fzh_run`` in ``driver.c``)."""
    if status == -2:
        raise MemoryError(f"{what}: the compiled engine could not allocate its work memory")
    if status == -1:
        raise RuntimeError(f"{what}: the model library does not match the driver (another fuzzyhinf version)")
    if status == -4:
        raise RuntimeError(f"{what}: the model library was generated for another SIMD lane width than the driver")
    if status < 0:
        raise RuntimeError(f"{what}: the driver reported {status}")
