"""What a run of the engine returns: trajectories, batches, and the divergence of a run."""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import accumulate

import numpy as np

from ..metrics import GRID_METRICS

__all__ = ["SimulationDiverged", "Trajectory", "BatchTrajectory", "divergence", "out_of_bounds", "run_outputs",
           "batch_outputs", "output_offsets"]


class SimulationDiverged(RuntimeError):
    """A simulation left the region where its numbers mean anything.

    Attributes
    ----------
    time : float
        Time (s) of the first offending grid point: the end of the step
        whose result is non-finite or out of bounds, or the start of the step
        in which ĝ ≤ 0 was met.
    state_name : str
        ``"x[0]"``, ``"theta_g[3]"``, ... or ``"ghat"``.
    value : float
        The offending value.
    step : int
        Index of the RK4 step (0-based).
    bound : float
        The divergence bound in force.
    reason : str
        Why the run stopped, in words (``"non-finite"``, ``"|value| > divergence
        bound 1e+06"``, ``"initial state out of bounds"``, the ĝ ≤ 0 guard), or ``""``.
    """

    def __init__(self, time: float, state_name: str, value: float, step: int, bound: float,
                 reason: str = ""):
        self.time = float(time)
        self.state_name = state_name
        self.value = float(value)
        self.step = int(step)
        self.bound = float(bound)
        self.reason = reason
        super().__init__(f"simulation diverged at t = {self.time:.6g} s: {state_name} = {self.value:.6g}"
                         + (f" ({reason})" if reason else ""))


@dataclass
class Trajectory:
    """What :meth:`~fuzzyhinf.engine.RK4Integrator.run` keeps of a run on the time grid.

    Attributes
    ----------
    states : ndarray, shape (N+1, state_size) or (N+1, K), or None
        ``s(t_i)``, i = 0..N (at a sample of a sampled-data controller, docs/equations.md
        §14, the state after the sample: what step i starts from); with
        ``run(..., states=index)`` only the K columns ``index``; None with
        ``states=False``.
    held : ndarray, shape (N+1,), or None
        Held measurement at grid point i (after its sample); None with ``states=False``.
    guard : ndarray, shape (N,), or None
        Smallest ĝ met in each step (1 for the competitor); None with ``states=False``.
    signals : dict of str to ndarray, shape (N+1,), or None
        The closed loop's signals at the grid points (``run(..., signals=True)``
        or the names asked for), those of the first RK4 stage of the step that
        starts there.
    metrics : ndarray, shape (8,), or None
        With ``run(..., metrics=True)``: :data:`fuzzyhinf.metrics.GRID_METRICS`
        of the run (Ts NaN when not settled).
    layout : tuple
        What was kept (steps, state columns, signal names, metrics): a later
        ``run(..., out=this)`` of the same layout writes into these arrays.
    """

    states: np.ndarray | None
    held: np.ndarray | None
    guard: np.ndarray | None
    signals: dict | None = None
    metrics: np.ndarray | None = None
    layout: tuple = field(default=(), repr=False, compare=False)
    buffer: np.ndarray | None = field(default=None, repr=False, compare=False)


def run_outputs(steps: int, state_count: int | None, names: tuple, metrics: bool, out=None) -> Trajectory:
    """The output arrays of one run, views of one buffer (``out``'s when it has the same layout).

    ``state_count`` None keeps no trajectory (no states, held measurements
    or guards); ``names`` the signals kept.  The buffer holds, in order, the
    states ((N+1) x state_count), the held measurements (N+1), the guards
    (N), the signals (K x (N+1)) and the metrics, so that the compiled
    engine passes one address (and a reused ``out`` none at all).
    """
    N, n = int(steps), int(steps) + 1
    layout = (N, None if state_count is None else int(state_count), tuple(names), bool(metrics))
    if out is not None and out.layout == layout and out.buffer is not None:
        return out
    ends = list(accumulate(_sizes(layout), initial=0))
    buffer = np.empty(ends[-1])
    part = [buffer[a:b] for a, b in zip(ends[:-1], ends[1:])]
    kept = state_count is not None
    return Trajectory(part[0].reshape(n, int(state_count)) if kept else None, part[1] if kept else None,
                      part[2] if kept else None, dict(zip(names, part[3].reshape(len(names), n))) if names else None,
                      part[4] if metrics else None, layout, buffer)


def _sizes(layout: tuple) -> list:
    """Entries of the states, held measurements, guards, signals and metrics of a run's buffer."""
    N, state_count, names, metrics = layout
    n, kept = N + 1, state_count is not None
    return [n * state_count if kept else 0, n if kept else 0, N if kept else 0, len(names) * n,
            len(GRID_METRICS) if metrics else 0]


def output_offsets(layout: tuple) -> list:
    """Where the five parts of a run's buffer start (entries; see :func:`run_outputs`)."""
    return list(accumulate(_sizes(layout), initial=0))[:-1]


@dataclass
class BatchTrajectory:
    """What :meth:`~fuzzyhinf.engine.RK4Integrator.run_batch` keeps of R runs (no state trajectories).

    Attributes
    ----------
    signals : dict of str to ndarray, shape (R, N+1)
        The requested signals on the grid, one row per run; NaN after the
        step at which a run diverged (from its first point for a run whose
        initial state is out of bounds).
    final_states : ndarray, shape (R, state_size)
        The state after the last step run: ``s(t_N)``, or for a diverged run
        the state at the end of its offending step (``s0`` when the initial
        state is out of bounds).
    diverged : ndarray of bool, shape (R,)
    step : ndarray of int, shape (R,)
        :attr:`SimulationDiverged.step` of a diverged run, -1 for the others.
    time : ndarray, shape (R,)
        :attr:`SimulationDiverged.time` (s), NaN when not diverged.
    value : ndarray, shape (R,)
        :attr:`SimulationDiverged.value`, NaN when not diverged.
    state_name : list of str or None, length R
    reason : list of str or None, length R
    bound : float
        The divergence bound in force.
    metrics : ndarray, shape (R, 8), or None
        With ``run_batch(..., metrics=True)``: each run's
        :data:`fuzzyhinf.metrics.GRID_METRICS`, NaN for a diverged run; equal
        bit for bit to :func:`fuzzyhinf.metrics.grid_metrics` of its signals.
    """

    signals: dict
    final_states: np.ndarray
    diverged: np.ndarray
    step: np.ndarray
    time: np.ndarray
    value: np.ndarray
    state_name: list
    reason: list
    bound: float
    metrics: np.ndarray | None = None

    block: np.ndarray | None = field(default=None, repr=False, compare=False)

    @classmethod
    def empty(cls, block: np.ndarray, names, state_size: int, bound: float) -> BatchTrajectory:
        """R runs, none diverged, on ``block`` (K, R, N+1) of signals (values not set)."""
        R = block.shape[1]
        return cls(dict(zip(names, block)), np.empty((R, state_size)), np.zeros(R, bool), np.full(R, -1, np.int64),
                   np.full(R, np.nan), np.full(R, np.nan), [None] * R, [None] * R, float(bound), block=block)

    def reset(self, bound: float) -> None:
        """Mark every run as not diverged again (before this result's arrays are reused)."""
        self.diverged[:] = False
        self.step[:] = -1
        self.time[:] = np.nan
        self.value[:] = np.nan
        self.state_name[:] = [None] * len(self.state_name)
        self.reason[:] = [None] * len(self.reason)
        self.bound = float(bound)

    def error(self, run: int) -> SimulationDiverged | None:
        """The :class:`SimulationDiverged` that ``run`` raises for this run, or None."""
        if not self.diverged[run]:
            return None
        return SimulationDiverged(self.time[run], self.state_name[run], self.value[run], self.step[run],
                                  self.bound, self.reason[run])

    def record(self, run: int, diverged: SimulationDiverged) -> None:
        """Mark ``run`` as diverged with the place and value of ``diverged``."""
        self.diverged[run] = True
        self.step[run] = diverged.step
        self.time[run] = diverged.time
        self.value[run] = diverged.value
        self.state_name[run] = diverged.state_name
        self.reason[run] = diverged.reason


def batch_outputs(runs: int, steps: int, names: tuple, state_size: int, bound: float, metrics: bool,
                  out=None) -> BatchTrajectory:
    """The outputs of a batch: a fresh :class:`BatchTrajectory`, or ``out`` (reset) when it has the same shape."""
    R, n, names = int(runs), int(steps) + 1, tuple(names)
    if (out is not None and out.block is not None and out.block.shape == (len(names), R, n)
            and tuple(out.signals) == names and out.final_states.shape == (R, state_size)
            and (out.metrics is not None) == bool(metrics)):
        out.reset(bound)
        if metrics:
            out.metrics[:] = np.nan
        return out
    out = BatchTrajectory.empty(np.empty((len(names), R, n)), names, state_size, bound)
    if metrics:
        out.metrics = np.full((R, len(GRID_METRICS)), np.nan)
    return out


def out_of_bounds(values: np.ndarray, bound: float) -> np.ndarray:
    """Where a state is non-finite or beyond the divergence bound (the driver's rule)."""
    return ~(np.abs(values) <= bound)


def divergence(state: np.ndarray, guard: float, step: int, t0: float, dt: float, bound: float,
               names) -> SimulationDiverged:
    """The :class:`SimulationDiverged` of a step that stopped a run.

    ``state`` is the state at the end of step ``step``, ``guard`` the
    step's smallest ĝ: ĝ ≤ 0 at a stage is reported at the step's start, a
    state that is non-finite or beyond ``bound`` at its end.
    """
    if guard <= 0:
        return SimulationDiverged(t0 + step * dt, "ghat", guard, step, bound,
                                  "ĝ ≤ 0 at an RK4 stage; v = (...)/ĝ is undefined")
    bad = np.flatnonzero(out_of_bounds(state, bound))
    if bad.size == 0:  # a NaN guard with every state finite
        return SimulationDiverged(t0 + step * dt, "ghat", guard, step, bound, "non-finite ĝ")
    row = int(bad[0])
    value = state[row]
    reason = "non-finite" if not np.isfinite(value) else f"|value| > divergence bound {bound:g}"
    return SimulationDiverged(t0 + (step + 1) * dt, names[row], value, step, bound, reason)


def initial_divergence(s0: np.ndarray, names, bound: float, t0: float) -> SimulationDiverged | None:
    """The :class:`SimulationDiverged` of an initial state out of bounds, or None."""
    bad = np.flatnonzero(out_of_bounds(s0, bound))
    if not bad.size:
        return None
    i = int(bad[0])
    return SimulationDiverged(t0, names[i], s0[i], 0, bound, "initial state out of bounds")
