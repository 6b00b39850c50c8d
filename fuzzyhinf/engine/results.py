"""What a run of the engine returns: trajectories, batches, and the divergence of a run."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimulationDiverged", "Trajectory", "BatchTrajectory", "divergence", "out_of_bounds"]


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
    """States on the time grid produced by :meth:`~fuzzyhinf.engine.RK4Integrator.run`.

    Attributes
    ----------
    states : ndarray, shape (N+1, state_size)
        ``s(t_i)``, i = 0..N (at a sample of a sampled-data controller, spec
        §14, the state after the sample: what step i starts from).
    held : ndarray, shape (N+1,)
        Held measurement at grid point i (after its sample).
    guard : ndarray, shape (N,)
        Smallest ĝ met in each step (1 for the competitor).
    signals : dict of str to ndarray, shape (N+1,), or None
        The closed loop's signals at the grid points (``run(..., signals=True)``),
        those of the first RK4 stage of the step that starts there.
    metrics : ndarray, shape (8,), or None
        With ``run(..., metrics=True)``: :data:`fuzzyhinf.metrics.GRID_METRICS`
        of the run (Ts NaN when not settled).
    """

    states: np.ndarray
    held: np.ndarray
    guard: np.ndarray
    signals: dict | None = None
    metrics: np.ndarray | None = None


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

    @classmethod
    def empty(cls, block: np.ndarray, names, state_size: int, bound: float) -> "BatchTrajectory":
        """R runs, none diverged, on ``block`` (K, R, N+1) of signals (values not set)."""
        R = block.shape[1]
        return cls(dict(zip(names, block)), np.empty((R, state_size)), np.zeros(R, bool), np.full(R, -1, np.int64),
                   np.full(R, np.nan), np.full(R, np.nan), [None] * R, [None] * R, float(bound))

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
