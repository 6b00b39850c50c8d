"""Closed-loop simulation of a design under a case of docs/equations.md §8: :func:`simulate`.

The run builds the symbolic closed loop (:mod:`fuzzyhinf.closedloop`),
integrates it with the chunked, compiled RK4 of
:mod:`fuzzyhinf.engine.integrator`, and evaluates every output signal from the
same SX expressions along the trajectory.  Built and compiled functions are
kept in memory for the process (keyed by the design, the scenario and the
options), and compiled libraries on disk (see
:func:`fuzzyhinf.engine.libcache.cache_dir`).
"""
from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .builds import (
    Run,
    build,
    build_many,
    cached_builds,
    check_run_size,
    clear_build_cache,
    max_run_memory,
    prepare_run,
    run_memory,
)
from .design import Design, DesignError, load_design
from .engine import SimulationDiverged
from .errors import OptionError
from .extras import require
from .files import atomic_write_bytes
from .kinds import kind_facts
from .memo import LRU
from .run_options import design_variant, run_options
from .universes import fuzzy_input_excursions

__all__ = ["simulate", "build", "build_many", "with_sample_time", "Result", "SimulationDiverged", "clear_build_cache",
           "cached_builds", "check_run_size", "run_memory", "max_run_memory"]

@dataclass
class Result:
    """One simulation run on the grid ``t_i = i·dt, i = 0..N``.

    Every signal is taken at the start of its step; ``v`` at ``t_N`` is the
    control law evaluated at the state at ``t_N``.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Time, s.
    y : ndarray, shape (N+1,)
        True output ``x1``.
    y_m : ndarray, shape (N+1,)
        Measurement the controller sees at the start of each step (noise,
        data loss).
    yd : ndarray, shape (N+1,)
        Reference ``y_d``.
    x, xhat : ndarray, shape (N+1, n)
        Plant and observer states.
    u : ndarray, shape (N+1, m)
        Controller input chain ``ū = (u, ..., u^(m−1))`` (before the actuator);
        shape (N+1, 0) for m = 0, whose u is ``v`` (also ``signals["u"]``).
    v : ndarray, shape (N+1,)
        Control ``v = u^(m)``.
    fhat, ghat : ndarray, shape (N+1,)
        Fuzzy estimates.
    f, g : ndarray, shape (N+1,)
        True ``f(x, ū)`` and ``g(x, ū)`` as the plant sees them (after the
        dead-zone in case F).
    theta_f, theta_g : ndarray, shape (N+1, M_f), (N+1, M_g)
        Consequent parameters.
    signals : dict of str to ndarray
        Every output of :data:`fuzzyhinf.closedloop.SIGNALS` (``uh``, ``us``,
        ``d``, ``u_plant`` ...) and the step inputs ``noise`` (ν_k),
        ``arrival`` (1/0) and ``held`` (held measurement at the start of step k).
        ``t``, and ``noise`` and ``arrival`` of a case without draws, are
        read-only arrays shared by the Results of the same horizon (copy them
        to modify them).
    MSE, MSEhat, MSEtilde, J1, J2 : float
        Metrics of :ref:`§9 <eq-s9>`; ``MSEhat`` and ``MSEtilde`` are None for a
        controller without an observer (pid, fl: :ref:`§15 <eq-s15>`), absent, not 0.
    Ts : float or None
        2 % settling time, s; ``None`` when not settled.
    design, case : str
    seed : int
    backend : str
        ``"compiled"`` or ``"casadi-vm"``.
    observer_form : str
    dt : float
    sample_time : float or None
        The sampled-data controller's period T_s (:ref:`§14 <eq-s14>`), s; None for
        continuous control.
    plant_model : str or None
        The design's ``plant_model`` (where :mod:`fuzzyhinf.plotting` finds
        the plant's units).
    universes : dict of str to dict
        Per fuzzy input, the fraction of the run outside its universe and
        the largest excursion (:func:`fuzzyhinf.universes.universe_excursions`;
        :ref:`§16 <eq-s16>` (c)); empty for a baseline, which has no fuzzy inputs.
    controller : str
        The design's ``controller.kind`` (:mod:`fuzzyhinf.kinds`: what it
        knows, whether it is realisable).

    An array the run was not asked to keep (``simulate(..., outputs=...)``)
    is None; ``t`` and the metrics are always there.
    """

    t: np.ndarray
    y: np.ndarray
    y_m: np.ndarray
    yd: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray
    v: np.ndarray
    fhat: np.ndarray
    ghat: np.ndarray
    f: np.ndarray
    g: np.ndarray
    theta_f: np.ndarray
    theta_g: np.ndarray
    MSE: float
    MSEhat: float
    MSEtilde: float
    J1: float
    J2: float
    Ts: float | None
    design: str
    case: str
    seed: int
    backend: str
    observer_form: str
    dt: float
    signals: dict = field(default_factory=dict, repr=False)
    sample_time: float | None = None
    plant_model: str | None = None
    universes: dict = field(default_factory=dict)
    controller: str = "ohinf"

    ARRAYS = ("t", "y", "y_m", "yd", "x", "xhat", "u", "v", "fhat", "ghat", "f", "g",
              "theta_f", "theta_g")

    def __repr__(self) -> str:
        """The run and its metrics in one line (no arrays; numbers by :mod:`fuzzyhinf.formatting`)."""
        from .formatting import number_text
        metrics = ", ".join(f"{k}={'None' if v is None else number_text(v, 6)}" for k, v in self.metrics().items())
        sampled = "" if self.sample_time is None else f", sample_time={number_text(self.sample_time)}"
        return (f"Result(design={self.design!r}, case={self.case!r}, seed={self.seed}, steps={self.t.size - 1}, "
                f"dt={number_text(self.dt)}{sampled}, {metrics}, backend={self.backend!r})")

    def metrics(self) -> dict:
        """``{"MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts"}`` (None where absent: Ts not settled, MSÊ
        and MSẼ of a controller without an observer)."""
        return {"MSE": self.MSE, "MSEhat": self.MSEhat, "MSEtilde": self.MSEtilde,
                "J1": self.J1, "J2": self.J2, "Ts": self.Ts}

    def summary(self) -> dict:
        """JSON-ready dict: metrics (None where absent), design, case, seed, the controller's kind, what it
        knows and whether it is realisable (:ref:`§15 <eq-s15>`), backend, horizon."""
        facts = kind_facts(self.controller)
        out = {"design": self.design, "case": self.case, "seed": int(self.seed), "diverged": False,
               "controller": self.controller, "knows": facts.knows, "realisable": facts.realisable}
        out.update(self.metrics())
        out.update({"settled": self.Ts is not None, "backend": self.backend,
                    "observer_form": self.observer_form, "dt": self.dt, "sample_time": self.sample_time,
                    "T": float(self.t[-1]),
                    "steps": int(self.t.size - 1),
                    "final_error": None if self.y is None or self.yd is None else float(self.yd[-1] - self.y[-1]),
                    "universes": self.universes})
        return out

    def to_pandas(self):
        """Time series as a ``pandas.DataFrame`` indexed by ``t``.

        Columns: ``y, y_m, yd, v, fhat, ghat, f, g``, ``x1..xn``,
        ``xhat1..xhatn`` (not for pid and fl, which have no observer), ``u`` (and ``u1..`` for m > 1; for m = 0 ``u``
        equals ``v``).  Needs pandas (``pip install 'fuzzyhinf[studies]'``;
        without it :class:`~fuzzyhinf.MissingExtraError` says so).
        """
        pd = require("pandas", feature="Result.to_pandas()")

        cols = {k: getattr(self, k) for k in ("y", "y_m", "yd", "v", "fhat", "ghat", "f", "g")}
        for i in range(self.x.shape[1]):
            cols[f"x{i + 1}"] = self.x[:, i]
            if i < self.xhat.shape[1]:  # pid and fl have no observer (docs/equations.md §15)
                cols[f"xhat{i + 1}"] = self.xhat[:, i]
        for k in range(self.u.shape[1]):
            cols["u" if k == 0 else f"u{k}"] = self.u[:, k]
        if self.u.shape[1] == 0:  # m = 0: no input chain, u is the control v (docs/equations.md §1)
            cols["u"] = self.v
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def save(self, path) -> os.PathLike:
        """Write the run to an ``.npz`` file atomically.

        Arrays under the attribute names above (those kept), the metrics as 0-d arrays
        (``Ts`` NaN when not settled, plus ``settled``), and ``design``,
        ``case``, ``seed``, ``backend``, ``observer_form``, ``dt`` and
        ``sample_time`` (NaN for continuous control) as 0-d arrays.

        Parameters
        ----------
        path : str or os.PathLike
            The ``.npz`` file to write (replaced atomically when it exists).

        Returns
        -------
        os.PathLike
            The path written.
        """
        data = {k: getattr(self, k) for k in self.ARRAYS if getattr(self, k) is not None}
        for k, v in self.metrics().items():
            data[k] = np.array(np.nan if v is None else v)
        data["settled"] = np.array(self.Ts is not None)
        for k in ("design", "case", "backend", "observer_form"):
            data[k] = np.array(getattr(self, k))
        data["seed"] = np.array(self.seed)
        data["dt"] = np.array(self.dt)
        data["sample_time"] = np.array(np.nan if self.sample_time is None else self.sample_time)
        bio = io.BytesIO()
        np.savez(bio, **data)
        return atomic_write_bytes(path, bio.getvalue())


def simulate(design: Design | str | os.PathLike, case: Any = "A", seed: int = 0, *,
             T: float | None = None, dt: float | None = None, observer_form: str | None = None,
             compensation: bool | None = None, on_loss: str | None = None,
             divergence_bound: float | None = None, compile: bool | None = None,
             chunk: int = 1000, cache=None, sample_time: float | None = None, alpha=None, lam=None, gamma=None,
             parameters: Mapping[str, float] | None = None, outputs=None) -> Result:
    """Simulate a design under a case of :ref:`§8 <eq-s8>` with fixed-step RK4.

    The cases (docs/simulation.md; their parameters come from the design's
    ``cases`` section, or the defaults of
    :func:`fuzzyhinf.scenarios.default_case_section` where it leaves one out):

    ====  ==========================================================================
    A     ideal: no disturbance, noise, data loss or actuator block
    B     sinusoidal disturbance ``d(t) = a sin(ω t)`` (default ``3 sin(20 t)``)
    C     pulse disturbance ``d = a`` on ``[start, end]``
    D     white Gaussian measurement noise at a signal-to-noise ratio (dB)
    E     lossy measurement link: Bernoulli arrivals, a lost sample held (or 0)
    F     asymmetric actuator dead-zone ``D(u)``
    G     sensitivity: K, K0, γ, α and λ lowered by a factor (default 0.9)
    H     actuator saturation ``min(max(u, u_min), u_max)`` (needs ``cases.saturation``)
    I     actuator backlash: a play operator of width 2h
    J     input delay: the plant sees the actuator output of τ = q·dt ago
    ====  ==========================================================================

    Letters combine: ``"D+F"`` is noise and a dead-zone in one run.

    Parameters
    ----------
    design : Design or path-like
        A loaded design or a design file.
    case : str or sequence of str, default "A"
        Case letters A–J (above), alone or combined (``"D+F"``, ``["D", "F"]``).
    seed : int, default 0
        Seed of ``numpy.random.default_rng`` for the noise and the arrivals.
    T, dt : float, optional
        Horizon and RK4 step, s (default: the design's ``simulation``).  Run
        values: the design and what it keeps are reused, no new design is
        made (a value that is structure for this design and case — dt of a
        sampled-data controller or of case J, T of case C's default pulse —
        goes into a design: :mod:`fuzzyhinf.run_options`).
    observer_form : {"error", "model"}, optional
        Default: the design's ``controller.observer_form``.
    compensation : bool, optional
        Switch the compensation term ``u_s`` on or off (default: the design).
    on_loss : {"hold", "zero"}, optional
        What a lost measurement becomes in case E (default: the design's
        ``cases.data_loss.on_loss``, else ``"hold"``).
    divergence_bound : float, optional
        Stop when any ``|state|`` exceeds it (default: the design's, 1e6).
    compile : bool or None, default None
        Compile the closed loop and its RK4 loop to C (``None``: when a
        compiler is found); ``False`` runs CasADi's virtual machine (same
        numbers, slower).
    chunk : int, default 1000
        RK4 steps per call of the virtual machine's chunk function (not used
        when compiled).
    cache : path-like, optional
        Folder of compiled libraries (default
        :func:`fuzzyhinf.engine.libcache.cache_dir`).
    sample_time : float, optional
        Run the sampled-data controller of :ref:`§14 <eq-s14>` with this period T_s (s;
        an integer multiple of dt), in place of the design's
        ``simulation.sampling.period`` (default: the design's; absent =
        continuous control).
    alpha : number, optional
        α > 0 of the filter ``L(s) = (s + α)^(n−1)``, 1/s, in place of the
        design's ``controller.alpha`` (read as the file's: a decimal or ratio
        string is read exactly).
    lam : number, optional
        λ > 0 of the H∞ term ``u_h = −ẽ1/λ``, in place of ``controller.lambda``.
    gamma : pair of numbers, optional
        ``(γ1, γ2)``, each > 0, in place of ``controller.gamma``.

        ``T``, ``dt``, ``divergence_bound``, ``alpha``, ``lam`` and ``gamma``
        give, to the last bit, the run of the design with the value written
        in its file (case G lowers α, λ and γ by its factor as it lowers the
        file's), at the cost of a run of the design itself: the value is a
        number of the run or an entry of its parameter column, checked as
        the design field is (an OptionError naming the option).
    parameters : mapping of str to float, optional
        Entries of the run's parameter column ``q`` replaced by name
        (:attr:`fuzzyhinf.closedloop.ClosedLoop.parameter_names`: ``"lambda"``,
        ``"gamma[0]"``, ``"plant.m"`` ...), for studies that need a value no
        design can hold, such as λ = ∞ (no u_h) in :mod:`fuzzyhinf.ablation`.
        An unknown name, or an entry ``alpha``, ``lam`` or ``gamma`` also
        sets, is an OptionError.
    outputs : sequence of str, optional
        The arrays of the :class:`Result` to keep (default: all of them):
        names among :attr:`Result.ARRAYS` (``"y"``, ``"yd"``, ``"u"``, ``"v"``,
        ``"x"``, ``"theta_f"`` ...) and the signals of
        :data:`fuzzyhinf.closedloop.SIGNALS` and ``"held"`` (into
        :attr:`Result.signals`).  The others are None (and absent from
        ``signals``); ``t``, ``signals["noise"]``, ``signals["arrival"]`` and the
        metrics are always there, the same numbers as a full run to the last
        bit.  A page or a tuner that shows y, u and v asks for
        ``("y", "yd", "u", "v")``: the run then keeps 3 of the 18 signals and
        the m columns of ū instead of the whole trajectory (docs/simulation.md).
        An unknown name is an OptionError.

    Returns
    -------
    Result

    Raises
    ------
    DesignError
        Bad design (naming the field); a horizon whose trajectory would need
        more memory than :func:`max_run_memory` (4 GiB unless
        ``$FUZZYHINF_MAX_RUN_MEMORY`` says otherwise), refused before anything
        is built.
    OptionError
        Bad case letter or option (naming it: ``T`` not a number > 0 or
        shorter than one step, ``dt`` not dividing the design's sample period,
        ``gamma`` not two numbers > 0 ...); a negative or non-integer seed.
    SimulationDiverged
        A state became non-finite or left the divergence bound, or ĝ ≤ 0
        was met; carries ``time``, ``state_name`` and ``value``.

    See Also
    --------
    fuzzyhinf.plotting.run_figures : the paper's figures of a run.
    fuzzyhinf.ensemble : many runs of one structure at once.

    Examples
    --------
    >>> import fuzzyhinf as fh
    >>> design = fh.load_design("design/trolley.json")              # doctest: +SKIP
    >>> result = fh.simulate(design, case="D+F", seed=1, T=0.5)     # doctest: +SKIP
    >>> result.MSE, result.Ts, result.y.shape                       # doctest: +SKIP
    >>> result.summary()["J2"]                                      # doctest: +SKIP
    """
    if not isinstance(design, Design):
        design = load_design(design)
    seed = _seed(seed)
    options = run_options(T=T, dt=dt, divergence_bound=divergence_bound, alpha=alpha, lam=lam, gamma=gamma)
    design, options = _with_structure(design, options, observer_form=observer_form, compensation=compensation,
                                      sample_time=sample_time)
    run = prepare_run(design, case, on_loss, chunk=chunk, compile=compile, cache=cache, options=options)
    q = _replaced(run.q, run.loop.parameter_names, parameters, options) if parameters else run.q
    noise, arrival = _step_inputs(run, seed, q)
    names, state_index, columns = _kept(run.loop, outputs)
    traj = run.integrator.run(run.s0, 0.0, run.steps, noise, arrival, float(run.design.x0[0]), bound=run.bound,
                              parameters=q, signals=names, metrics=True, dt=run.dt,
                              states=True if state_index is None else state_index)
    traj.signals = dict(traj.signals or {}, noise=noise, arrival=arrival)
    if traj.held is not None and (outputs is None or "held" in outputs):
        traj.signals["held"] = traj.held
    return _result(run, seed, traj, columns)


#: Time grids and constant step inputs of recent horizons (read-only arrays, shared by the Results).
_GRIDS = LRU(8)


def _shared(key, compute):
    """``compute()`` as read-only arrays, kept for the 8 most recent keys (thread-safe)."""
    def frozen():
        value = compute()
        for a in value:
            a.setflags(write=False)
        return value
    return _GRIDS.get(key, frozen)


def _grid(N: int, dt: float) -> np.ndarray:
    """The time grid ``t_i = i·dt``, i = 0..N (read-only, shared)."""
    return _shared(("t", N, dt), lambda: (dt * np.arange(N + 1),))[0]


def _constant_inputs(N: int) -> tuple:
    """``(ν, arrival)`` of a run without noise and data loss: N + 1 zeros and ones (read-only, shared);
    what :meth:`Scenario.sample` returns for such a scenario."""
    return _shared(("inputs", N), lambda: (np.zeros(N + 1), np.ones(N + 1)))


#: Reference grids (case D's noise power) kept per design, for its most recent horizons and references.
REFERENCE_GRIDS_KEPT = 8


def _step_inputs(run: Run, seed: int, q: np.ndarray) -> tuple:
    """``(ν, arrival)`` of the run's steps: the scenario's draws (case D's noise power from y_d on the grid,
    kept with the design per horizon, step and reference entries of ``q``), or zeros and ones without draws."""
    scenario, N = run.scenario, run.steps
    if not scenario.draws:  # nothing is drawn: ν = 0 and every measurement arrives
        return _constant_inputs(N)
    if scenario.noise is None:
        return scenario.sample(np.random.default_rng(seed), N, None)

    def reference():
        yd = run.integrator.reference_grid(N, q, dt=run.dt)[0]
        yd.setflags(write=False)
        return yd
    names = run.loop.parameter_names  # y_d reads the reference's entries of q alone (reference_sx)
    entries = [i for i, name in enumerate(names) if name.startswith("reference.")]
    kept = run.design.cached("simulation.reference_grids", lambda: LRU(REFERENCE_GRIDS_KEPT))
    yd = kept.get((N, run.dt, q[entries].tobytes()), reference)
    return scenario.sample(np.random.default_rng(seed), N, yd)


#: The Result arrays that are signals of the closed loop (name in the Result: signal name).
_SIGNAL_ARRAYS = {"y": "y", "y_m": "ym", "yd": "yd", "v": "v", "fhat": "fhat", "ghat": "ghat", "f": "f", "g": "g"}
#: The Result arrays that are blocks of the state (name in the Result: block of the closed loop's state).
_STATE_ARRAYS = {"x": "x", "xhat": "xhat", "u": "ubar", "theta_f": "theta_f", "theta_g": "theta_g"}


def _kept(cl, outputs) -> tuple:
    """``(signal names, state entries, columns)`` a run keeps for :func:`simulate`'s ``outputs``: None
    keeps every signal and the whole state (state entries None); else the signals asked for and the
    entries of the state blocks asked for (and always those of x̂ and ū, which the universes metric reads:
    ``_xhat``, ``_u``), ``columns`` their slices among the kept entries."""
    if outputs is None:
        return True, None, None
    names = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    known = set(Result.ARRAYS) | set(cl.signal_names) | {"held"}
    for name in names:
        if name not in known:
            raise OptionError("outputs", name, "names among the Result's arrays (" + ", ".join(Result.ARRAYS)
                              + "), the signals (" + ", ".join(cl.signal_names) + ") and 'held'")
    signals = [_SIGNAL_ARRAYS.get(n, n) for n in names if n in _SIGNAL_ARRAYS or n in cl.signal_names]
    index, columns = [], {}
    # x̂ and ū are always kept: the universes metric (docs/equations.md §16 (c)) is computed from them
    for name in dict.fromkeys([n for n in names if n in _STATE_ARRAYS] + ["xhat", "u"]):
        entries = range(cl.state_size)[cl.slices.get(_STATE_ARRAYS[name], slice(0))]  # a baseline's xhat: none
        columns[name] = slice(len(index), len(index) + len(entries))
        index += entries
    kept = {k: c for k, c in columns.items() if k in names}
    kept.update(_xhat=columns["xhat"], _u=columns["u"])  # for the metric, not the Result's arrays
    return tuple(dict.fromkeys(signals)), index, kept


def _replaced(q: np.ndarray, names, parameters: Mapping[str, float], options=None) -> np.ndarray:
    """``q`` with the entries named in ``parameters`` replaced (simulate's ``parameters``; an entry that a
    keyword ``alpha``, ``lam`` or ``gamma`` sets too is refused)."""
    from .parameter_column import parameter_entries
    from .run_options import CONTROLLER_OPTIONS

    q = q.copy()
    names = list(names)
    taken = {} if options is None else {entry: option for option, (path, _) in CONTROLLER_OPTIONS.items()
                                        if getattr(options, option) is not None
                                        for entry in parameter_entries(path, names)}
    for name, value in parameters.items():
        if name not in names:
            raise OptionError("parameters", name, f"an entry of the parameter column: {', '.join(names)}")
        if name in taken:
            raise OptionError("parameters", name, f"an entry the keyword {taken[name]} does not set too")
        q[names.index(name)] = float(value)
    return q


def _seed(seed) -> int:
    """The seed as a non-negative integer (what ``numpy.random.default_rng`` accepts)."""
    if isinstance(seed, bool):
        raise OptionError("seed", seed, "a non-negative integer")
    try:
        value = int(seed)
    except (TypeError, ValueError, OverflowError):
        raise OptionError("seed", seed, "a non-negative integer") from None
    if value != seed or value < 0:
        raise OptionError("seed", seed, "a non-negative integer")
    return value


def _with_structure(design: Design, options, *, observer_form, compensation, sample_time) -> tuple:
    """``(design, options)``: the design with simulate's options of structure that are given (an observer
    form, the compensation, a sample period; validated again, kept with the design for recent values,
    :func:`fuzzyhinf.run_options.design_variant`) and the run options left.  With ``sample_time`` the
    options' T and dt are written into the design too (the period is checked against them)."""
    changes: dict = {}
    if sample_time is not None:
        sim = {}
        if options is not None:
            options.check(design, sampled=False)
            sim = {k: getattr(options, k) for k in ("T", "dt") if getattr(options, k) is not None}
            options = replace(options, T=None, dt=None)
        sim["sampling"] = {"period": _sample_time(sample_time, sim.get("dt", design.dt), sim.get("T", design.T))}
        changes["simulation"] = sim
    if observer_form is not None:
        if observer_form not in ("error", "model"):
            raise OptionError("observer_form", observer_form, "'error' or 'model'")
        changes.setdefault("controller", {})["observer_form"] = observer_form
    if compensation is not None:
        changes.setdefault("controller", {})["compensation"] = bool(compensation)
    return (design_variant(design, changes) if changes else design), options


def with_sample_time(design: Design, sample_time: float) -> Design:
    """``design`` with ``simulation.sampling.period = sample_time`` (docs/equations.md §14).

    Raises
    ------
    OptionError
        Option ``sample_time`` when it is not a positive integer multiple of
        the design's dt (the message gives the nearest multiples) or when it
        is longer than the design's horizon T.
    """
    return _with_structure(design, None, observer_form=None, compensation=None, sample_time=sample_time)[0]


def _sample_time(value, dt: float, T: float) -> float:
    """``sample_time`` as seconds, refused (field ``sample_time``) unless an integer multiple of dt no longer
    than the horizon T."""
    from .design import period_within_horizon, whole_steps
    try:
        period_within_horizon(value, T, "sample_time")
        whole_steps(value, dt, "sample_time", "a sample period")
    except DesignError as err:
        raise OptionError("sample_time", value, err.expected) from None
    return float(value)


def _result(run: Run, seed: int, traj, columns=None) -> Result:
    """A :class:`Result` with the metrics of docs/equations.md §9 from a trajectory and its signals (``columns``: the
    state blocks kept and their columns in ``traj.states``, None for the whole state; arrays not kept None)."""
    cl, design, sig = run.loop, run.design, traj.signals
    arrays = {k: sig.get(name) for k, name in _SIGNAL_ARRAYS.items()}
    for k, block in _STATE_ARRAYS.items():
        if columns is None:
            arrays[k] = cl.block(traj.states, block)
        else:
            arrays[k] = traj.states[:, columns[k]] if k in columns else None
    if columns is None:
        universes = fuzzy_input_excursions(design, arrays["xhat"], arrays["u"])
    else:
        universes = fuzzy_input_excursions(design, traj.states[:, columns["_xhat"]], traj.states[:, columns["_u"]])
    # the §9 metrics (ê1 = y_d − x̂1 and ẽ1 = x̂1 − y are signals): metrics.grid_metrics bit for bit
    mse, msehat, msetilde, j1, j2, ts = traj.metrics[:6].tolist()
    if not kind_facts(design.kind).observer:  # pid, fl (docs/equations.md §15): no x̂, so no MSÊ, MSẼ (absent, not 0)
        msehat = msetilde = None
    return Result(
        t=_grid(run.steps, run.dt), **arrays,
        MSE=mse, MSEhat=msehat, MSEtilde=msetilde, J1=j1, J2=j2, Ts=None if math.isnan(ts) else ts,
        design=design.name, case=run.scenario.label, seed=seed, backend=run.integrator.backend,
        observer_form=cl.observer_form, dt=run.dt, signals=sig, sample_time=design.sample_period,
        plant_model=design.plant_model, universes=universes, controller=design.kind,
    )
