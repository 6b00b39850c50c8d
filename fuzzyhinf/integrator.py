"""Fixed-step RK4 of a :class:`~fuzzyhinf.closedloop.ClosedLoop`, compiled to C.

One RK4 step is written in CasADi (an MX graph calling the SX stage function
of the closed loop four times, :func:`rk4_step_sx`),

    step(acc, t_k, ν_k, a_k) -> (acc', guard),   acc = (s, held),

with ``s`` the closed-loop state, ``held`` the last arrived measurement,
``ν_k``/``a_k`` the noise sample and arrival flag held over the step, and
``guard`` the smallest ĝ met at the four stages.

Compilation
-----------
With a C compiler available (``$CC`` or ``gcc``/``cc`` on ``PATH``),
``casadi.CodeGenerator`` writes C for the closed loop's functions (the
stage together with the output signals, the held-measurement update and the
step projection) and the loop around them is ``rk4_driver.c``, a short C file of
this package that repeats :func:`rk4_step_sx` operation for operation.  Both
go into one translation unit, compiled with
:data:`DEFAULT_OPTIMIZATION_FLAGS` (``-O3 -ffp-contract=off
-fno-semantic-interposition -march=native``: no fused multiply-add, so the
numbers equal the CasADi virtual machine's to the last bit; direct calls
inside the library; code for the host CPU), falling back to ``-O2
-ffp-contract=off`` when the compiler refuses them, and called through
``ctypes`` once for the whole horizon.  The signals of grid point k are the
outputs of the first stage of step k, so no second pass over the trajectory
is needed.  Compiling, caching and loading are :mod:`fuzzyhinf.libcache`'s
(:func:`~fuzzyhinf.libcache.compiled_library`): libraries are cached under
``$FUZZYHINF_CACHE`` (default ``$XDG_CACHE_HOME/fuzzyhinf`` or
``~/.cache/fuzzyhinf``), named by the SHA-256 of the C source, the compiler
command and (for ``-march=native``) the host CPU, so a design compiled once
loads instantly next time; a library is loaded only from a folder no other
user can write to and when its bytes have the SHA-256 recorded at build
time; the folder keeps the :func:`cache_limit` (``$FUZZYHINF_CACHE_MAX``,
default 256) most recently used libraries; and the compiler never outlives
the command.

Without a compiler, or with ``compile=False``, ``Function.mapaccum`` repeats
the same step over chunks of ``chunk`` steps in CasADi's virtual machine
(Python calls the chunk function repeatedly, so the build cost and the memory
do not grow with the horizon) and gives the same numbers.

Divergence
----------
A non-finite state, a state beyond the divergence bound, or a ĝ ≤ 0 at a
stage stops the run with :class:`SimulationDiverged`, located at the first
offending step (compiled: checked after every step; virtual machine: after
every chunk).

Sampled-data controller and input delay
---------------------------------------
A closed loop with ``sample_steps = q_s > 0`` (spec §14) is sampled before
every step k with ``k % q_s == 0`` (and at ``t_N`` when ``N % q_s == 0``) by
its ``sample_update_parametric`` Function: the held block of the state and
the held measurement are refreshed, then the step runs; ``states[k]`` is the
state after the sample.  A closed loop with ``delay_steps = q > 0`` (case J)
reads, at stage j of step k, the actuator values of stage j of step k − q
from a ring buffer of 4·q·(m + 1) values (filled with the initial input held
before t = τ); the compiled driver keeps it in each run's work memory, the
virtual machine in the accumulator.  Both are structure (compile-time macros
of ``rk4_driver.c``), like dt.

Batches
-------
:meth:`RK4Integrator.run_batch` integrates R runs of the same closed loop
(one row each of initial state, noise, arrival and parameter column) in one
call of the library, on POSIX threads over the runs (:func:`batch_threads`,
``$FUZZYHINF_THREADS``), each run equal to its :meth:`RK4Integrator.run` to
the last bit (the two share the driver's one RK4 step); it keeps the
requested signals and the final states only, and records a diverging run
(:class:`BatchTrajectory`) instead of raising, so the others go on.  With
``metrics=True`` each thread also computes its runs' §9 metrics in C right
after the run (``fzh_metrics``: NumPy's pairwise summation addition for
addition, so equal to :func:`fuzzyhinf.metrics.grid_metrics` bit for bit).
Built with ``lanes=True``, the library also holds the stage, the held update
and the step projection over SIMD lanes (:mod:`fuzzyhinf.lanes`), and a batch
thread advances :data:`fuzzyhinf.lanes.LANES` runs at once, each to the last
bit its one-at-a-time run.
"""
from __future__ import annotations

import ctypes
import os
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import metrics as metrics_module
from .libcache import (DEFAULT_OPTIMIZATION_FLAGS, PORTABLE_OPTIMIZATION_FLAGS, cache_dir, cache_limit,
                       compiled_library, find_compiler, host_cpu, load_library)
from .lanes import LANE_PRELUDE, LANES, lane_source
from .metrics import GRID_METRICS, GRID_SIGNALS

__all__ = ["SimulationDiverged", "RK4Integrator", "rk4_step_sx", "find_compiler", "cache_dir",
           "cache_limit", "host_cpu", "Trajectory", "BatchTrajectory", "batch_threads", "THREADS_ENV",
           "DEFAULT_OPTIMIZATION_FLAGS", "PORTABLE_OPTIMIZATION_FLAGS"]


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


def rk4_step_sx(stage: ca.Function, held_update: ca.Function, state_size: int, dt: float,
                parameter_size: int = 0, projection: ca.Function | None = None, *,
                sample: ca.Function | None = None, delay_steps: int = 0, actuator_size: int = 0):
    """Symbolic RK4 step of a closed loop.

    The step is an MX graph with four calls of the SX ``stage`` Function, so
    the generated C contains the right-hand side once (compile time stays
    small) and the stage arithmetic is the SX expression of the closed loop.

    Parameters
    ----------
    stage : casadi.Function
        ``(t, s, p) -> (ds, guard)``, or ``(t, s, p, q) -> (ds, guard)``
        when ``parameter_size > 0``; with ``delay_steps`` a third output, the
        actuator values of the stage (``actuator_size`` entries).
    held_update : casadi.Function
        ``(s, p) -> held'``.
    state_size : int
    dt : float
        Step, s.
    parameter_size : int, default 0
        Length of the parameter column ``q`` passed through to ``stage``.
    projection : casadi.Function, optional
        ``(s, q) -> s`` applied to the state after the step (the step
        projection of spec §6); needs ``parameter_size > 0``.
    sample : casadi.Function, optional
        ``(t, s, p, q) -> (s', held')``, the sample of a sampled-data
        controller (spec §14), applied before the RK4 stages when the step's
        ``sample`` input is 1 (the step then has that input after ``arrival``).
    delay_steps, actuator_size : int, default 0
        Case J: ``acc`` also holds a ring of the actuator values of the four
        stages of the last ``delay_steps`` steps (oldest first); stage j sees
        ``p = (ν, arrival, held, ring[stage j of step k − delay_steps])``.

    Returns
    -------
    casadi.Function
        ``step(acc, t, nu, arrival[, sample][, q]) -> (acc_next, guard[, point])``
        with ``acc = (s, held[, ring])``; ``point = (s, held, p[3:])`` at the
        step's start after its sample (only with ``sample`` or a delay): the
        state and inputs of the grid point's signals.
    """
    na = int(actuator_size) if delay_steps else 0
    ring_size = 4 * int(delay_steps) * na
    acc = ca.MX.sym("acc", state_size + 1 + ring_size)
    t = ca.MX.sym("t")
    nu = ca.MX.sym("nu")
    arrival = ca.MX.sym("arrival")
    flag = [ca.MX.sym("sample")] if sample is not None else []
    q = [ca.MX.sym("q", parameter_size)] if parameter_size else []
    s = acc[:state_size]
    held = acc[state_size]
    ring = acc[state_size + 1:]
    delayed = [ring[j * na:(j + 1) * na] for j in range(4)] if na else [ca.MX(0, 1)] * 4
    if sample is not None:
        s_new, held_new = sample(t, s, ca.vertcat(nu, arrival, held, delayed[0]), *q)
        s = ca.if_else(flag[0], s_new, s, True)
        held = ca.if_else(flag[0], held_new, held, True)
    p = [ca.vertcat(nu, arrival, held, delayed[j]) for j in range(4)]
    h = float(dt)
    k1, g1, *a1 = stage(t, s, p[0], *q)
    k2, g2, *a2 = stage(t + h / 2, s + (h / 2) * k1, p[1], *q)
    k3, g3, *a3 = stage(t + h / 2, s + (h / 2) * k2, p[2], *q)
    k4, g4, *a4 = stage(t + h, s + h * k3, p[3], *q)
    s_next = s + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    if projection is not None:
        s_next = projection(s_next, *q)
    guard = ca.fmin(ca.fmin(g1, g2), ca.fmin(g3, g4))
    held_next = held_update(s, p[0])
    acc_next = [s_next, held_next]
    if na:
        acc_next += [ring[4 * na:], a1[0], a2[0], a3[0], a4[0]]
    outputs, out_names = [ca.vertcat(*acc_next), guard], ["acc_next", "guard"]
    if sample is not None or na:
        outputs.append(ca.vertcat(s, held, delayed[0]))
        out_names.append("point")
    return ca.Function("rk4_step", [acc, t, nu, arrival, *flag, *q], outputs,
                       ["acc", "t", "nu", "arrival"] + (["sample"] if flag else []) + (["q"] if q else []),
                       out_names)


_LOCK = threading.Lock()

#: The hand-written RK4 loop compiled with the generated closed loop (package data).
DRIVER_SOURCE = Path(__file__).with_name("rk4_driver.c")


def _c_source(funs: list, defines: dict, extra: str = "") -> bytes:
    """One C translation unit: CasADi's code for ``funs``, then ``defines``, ``extra`` (the lane
    functions) and the RK4 driver."""
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-cg-") as tmp:
        cg = ca.CodeGenerator("fzh_rk4.c", {"with_header": False})
        for fun in funs:
            cg.add(fun)
        cg.generate(tmp + os.sep)
        generated = Path(tmp, "fzh_rk4.c").read_text()
    # the generated file closes an ``extern "C" {`` block for C++ compilers; the driver goes
    # before that end, in the same translation unit (direct calls, no PLT)
    marker = "#ifdef __cplusplus\n} /* extern \"C\" */\n#endif"
    head, sep, tail = generated.rpartition(marker)
    if not sep:
        head, tail = generated, ""
    macros = "".join(f"#define {k} {v}\n" for k, v in defines.items())
    return (head + "\n/* ---- fuzzyhinf RK4 driver ---- */\n" + macros + extra
            + DRIVER_SOURCE.read_text() + "\n" + sep + tail).encode()


#: Libraries :func:`_compile` has verified and loaded, by path (taken by :func:`_load`).
_LOADED: dict = {}


def _compile(funs: list, defines: dict, compiler: str, flags=DEFAULT_OPTIMIZATION_FLAGS,
             directory: Path | None = None, extra: str = "", libraries=()) -> tuple:
    """Generate C for ``funs``, append the RK4 driver, compile into one (cached) library.

    ``defines`` are the ``FZH_*`` macros the driver needs (see
    ``rk4_driver.c``).  Compiling, the cache and its checks are
    :func:`fuzzyhinf.libcache.compiled_library`'s (when the compiler refuses
    ``flags``, the :data:`PORTABLE_OPTIMIZATION_FLAGS` are tried).  The
    library is loaded here, under its cache lock, and handed to
    :func:`_load`.  Returns ``(path of the shared library, the optimisation
    flags used)``.
    """
    lib = compiled_library(_c_source(funs, defines, extra), compiler, flags, directory, libraries=libraries)
    _LOADED[lib.path] = lib.handle
    return lib.path, lib.flags


def _renamed(fun: ca.Function, name: str) -> ca.Function:
    """``fun`` under another name: the same SX expressions (or an MX call of ``fun``)."""
    args = fun.sx_in() if fun.is_a("SXFunction") else fun.mx_in()
    return ca.Function(name, args, fun.call(args), list(fun.name_in()), list(fun.name_out()))


_P = ctypes.POINTER(ctypes.c_double)
_I64 = ctypes.POINTER(ctypes.c_longlong)


def numpy_random_library() -> Path | None:
    """NumPy's static library of its random distributions (``numpy/random/lib/libnpyrandom.a``), or None.

    Linked into a compiled closed loop, it lets the threads of a batch draw each run's noise and
    arrivals with the very C functions ``numpy.random.Generator`` uses
    (:meth:`RK4Integrator.run_batch`'s ``draws``).
    """
    path = Path(np.__file__).resolve().parent / "random" / "lib" / "libnpyrandom.a"
    return path if path.is_file() else None


def _load(path: Path):
    """The library at ``path`` (loaded by :func:`_compile`, else checked and loaded) with its C signatures."""
    lib = _LOADED.get(Path(path)) or load_library(path)
    lib.fzh_rk4_run.restype = ctypes.c_int
    lib.fzh_rk4_run.argtypes = [ctypes.c_longlong, ctypes.c_double, ctypes.c_double, _P, ctypes.c_double,
                                _P, _P, _P, ctypes.c_double, _P, _P, _P, _P,
                                ctypes.POINTER(ctypes.c_longlong), _I64, _P]
    lib.fzh_rk4_batch.restype = ctypes.c_int
    lib.fzh_rk4_batch.argtypes = [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_double, ctypes.c_double,
                                  _P, _P, _P, _P, ctypes.c_longlong, _P, ctypes.c_double, _I64, ctypes.c_longlong,
                                  _P, _I64, _P,
                                  _P, _P, ctypes.POINTER(ctypes.c_int), _I64, ctypes.c_longlong, ctypes.c_int,
                                  _I64, _P, _P]
    lib.fzh_grid_metrics.restype = ctypes.c_int
    lib.fzh_grid_metrics.argtypes = [ctypes.c_longlong, ctypes.c_longlong, ctypes.c_double] + [_P] * 7
    if hasattr(lib, "fzh_reference_grid"):
        lib.fzh_reference_grid.restype = ctypes.c_int
        lib.fzh_reference_grid.argtypes = [ctypes.c_longlong, ctypes.c_double, ctypes.c_double, _P, _P]
    lib.fzh_stage_points.restype = ctypes.c_int
    lib.fzh_stage_points.argtypes = [ctypes.c_longlong, _P, _P, _P, _P, _P, _P, _P]
    return lib


def _ptr(a: np.ndarray | None):
    """A ctypes double pointer to a C-contiguous float64 array (None: NULL)."""
    if a is None:
        return None
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise TypeError(f"internal: expected a C-contiguous float64 array, got {a.dtype} {a.flags}")
    return a.ctypes.data_as(_P)


def _check_status(status: int, what: str) -> None:
    if status == -2:
        raise MemoryError(f"{what}: the compiled closed loop could not allocate its work memory")
    if status < 0:
        raise RuntimeError(f"{what}: a generated closed-loop function reported an error ({status})")


@dataclass
class Trajectory:
    """States on the time grid produced by :meth:`RK4Integrator.run`.

    Attributes
    ----------
    states : ndarray, shape (N+1, state_size)
        ``s(t_i)``, i = 0..N.
    held : ndarray, shape (N+1,)
        Held measurement at the start of step i (``held[N]`` after the last step).
    guard : ndarray, shape (N,)
        Smallest ĝ met in each step (1 for the competitor).
    signals : dict of str to ndarray, shape (N+1,), or None
        The closed loop's signals at the grid points (``run(...,
        signals=True)``), evaluated at ``(t_i, s_i, (ν_i, a_i, held_i))``.
    inputs : ndarray, shape (N+1, input_size), or None
        The stage input p of each grid point's first stage (virtual machine
        only): ``(ν_i, a_i, held_i)`` and, with an input delay (case J), the
        delayed actuator values.
    metrics : ndarray, shape (8,), or None
        With ``run(..., metrics=True)``: :data:`fuzzyhinf.metrics.GRID_METRICS`
        of the run (Ts NaN when not settled).

    With a sampled-data controller (spec §14) ``states[i]`` and ``held[i]``
    at a sample are the values after the sample (what step i starts from).
    """

    states: np.ndarray
    held: np.ndarray
    guard: np.ndarray
    signals: dict | None = None
    inputs: np.ndarray | None = None
    metrics: np.ndarray | None = None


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
    ValueError
        ``threads`` is not an integer, or ``$FUZZYHINF_THREADS`` is not a
        positive integer (the message names the variable and its value).
    """
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise ValueError(f"threads = {threads!r}: expected an integer number of threads "
                             "(None or <= 0: the default)")
        if threads > 0:
            return int(threads)
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return os.cpu_count() or 1
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"${THREADS_ENV} = {raw!r}: expected a positive integer number of threads")
    return value


@dataclass
class BatchTrajectory:
    """What :meth:`RK4Integrator.run_batch` keeps of R runs (no state trajectories).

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
        :attr:`SimulationDiverged.state_name` (None when not diverged).
    reason : list of str or None, length R
    bound : float
        The divergence bound in force.
    metrics : ndarray, shape (R, 8), or None
        With ``run_batch(..., metrics=True)``: each run's
        :data:`fuzzyhinf.metrics.GRID_METRICS` (MSE, MSEhat, MSEtilde, J1, J2,
        Ts, max |u|, max |v|; Ts NaN when not settled), NaN for a diverged
        run; equal bit for bit to :func:`fuzzyhinf.metrics.grid_metrics` of
        its signals.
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

    def error(self, run: int) -> SimulationDiverged | None:
        """The :class:`SimulationDiverged` that :meth:`RK4Integrator.run` raises for ``run``, or None."""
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


def _empty_batch(block: np.ndarray, names, state_size: int, bound: float) -> BatchTrajectory:
    """A :class:`BatchTrajectory` of R runs, none diverged, on ``block`` (K, R, N+1) (values not set)."""
    R = block.shape[1]
    return BatchTrajectory(dict(zip(names, block)), np.empty((R, state_size)), np.zeros(R, bool),
                           np.full(R, -1, np.int64), np.full(R, np.nan), np.full(R, np.nan), [None] * R,
                           [None] * R, float(bound))


def _batch_rows(name: str, values, runs: int, need: int, width: int) -> np.ndarray:
    """``values`` (runs, ≥ need) as a C-contiguous (runs, width) array, or (≥ need,) as (1, width), one row
    for every run (zero padded)."""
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
    """A scalar or (runs,) ``values`` as a C-contiguous (runs,) array."""
    a = np.asarray(values, float)
    if a.ndim == 0:
        return np.full(runs, float(a))
    if a.shape != (runs,):
        raise ValueError(f"{name} has shape {a.shape}, expected a number or ({runs},) for {runs} runs")
    return np.ascontiguousarray(a)


class RK4Integrator:
    """Fixed-step RK4 of a closed loop, compiled when possible.

    Two backends give the same numbers (tested to 1e-12; in practice equal
    to the last bit):

    ``"compiled"``
        CasADi generates C for the closed loop's functions (the stage with
        its signals, the held-measurement update, the step projection); the RK4
        loop around them is ``rk4_driver.c`` (the same operations as
        :func:`rk4_step_sx`, in the same order), compiled into the same
        library and called through ``ctypes`` for the whole horizon at once.
        The divergence check runs after every step inside the loop, and the
        signals of grid point k come from the first stage of step k.
    ``"casadi-vm"``
        :func:`rk4_step_sx` repeated by ``Function.mapaccum`` over chunks of
        ``chunk`` steps in CasADi's virtual machine (no compiler needed); the
        states are checked after each chunk and the signals evaluated after
        the run.

    Parameters
    ----------
    closed_loop : ClosedLoop
        Or any object with ``stage``, ``held_update``, ``state_size`` and
        ``state_names``; ``stage_parametric`` / ``signals_parametric`` /
        ``stage_signals_parametric``, ``step_projection_parametric``,
        ``parameter_values`` and ``signals`` are used when present.
    dt : float
        Step, s.
    chunk : int, default 1000
        Steps per call of the virtual machine's chunk function (the last
        call is padded and the extra steps discarded); not used when
        compiled.
    compile : bool or None, default None
        ``True`` compile (error when no compiler), ``False`` CasADi virtual
        machine, ``None`` compile when a compiler is found.
    cache : path-like, optional
        Library cache folder (default :func:`cache_dir`).
    optimization_flags : sequence of str, default DEFAULT_OPTIMIZATION_FLAGS
        ``("-O3", "-ffp-contract=off", "-fno-semantic-interposition",
        "-march=native")``: compiler flags before ``-fPIC -shared -pthread``; when the
        compiler refuses them, :data:`PORTABLE_OPTIMIZATION_FLAGS` ``("-O2",
        "-ffp-contract=off")`` are used (for experiments; flags that
        reassociate floating point, such as ``-ffast-math``, or allow FMA
        contraction break the equality of compiled and virtual-machine runs).
    lanes : bool, default False
        Also compile the stage, the held update and the step projection over
        SIMD lanes (:mod:`fuzzyhinf.lanes`), so that :meth:`run_batch`
        advances blocks of :data:`fuzzyhinf.lanes.LANES` runs at once (about
        1.5 times the runs per second, the same numbers to the last bit); it
        about doubles the compile time, hence off for single runs.  Ignored
        for the virtual machine, a sampled-data controller and an input delay.

    Attributes
    ----------
    step : casadi.Function
        One RK4 step (:func:`rk4_step_sx`).
    chunk_function : casadi.Function or None
        ``(acc0, T, NU, A[, q]) -> (ACC, GUARD)`` over ``chunk`` steps
        (virtual machine only).
    parameter_size : int
        Length of the closed loop's parameter column ``q`` (0 when it has
        none): when the closed loop offers ``stage_parametric``, that is
        integrated and ``q`` is an input of :meth:`run`, so one library
        serves every design of the same structure.
    backend : str
        ``"compiled"`` or ``"casadi-vm"``.
    library : pathlib.Path or None
        The shared library in use.
    compile_flags : tuple of str or None
        The optimisation flags the library was compiled with.
    lanes : int
        Runs per SIMD block of :meth:`run_batch` (0: the library has no lane
        functions, every run goes alone).
    """

    def __init__(self, closed_loop, dt: float, chunk: int = 1000, compile: bool | None = None,
                 cache=None, optimization_flags=DEFAULT_OPTIMIZATION_FLAGS, lanes: bool = False):
        if int(chunk) < 1:
            raise ValueError(f"chunk = {chunk}: expected a positive number of steps")
        self.closed_loop = closed_loop
        self.dt = float(dt)
        self.chunk = int(chunk)
        self.state_size = closed_loop.state_size
        stage = getattr(closed_loop, "stage_parametric", None)
        if stage is None:
            stage, self.parameter_size = closed_loop.stage, 0
            signals = getattr(closed_loop, "signals", None)
            fused = None
        else:
            self.parameter_size = int(stage.size1_in(3))
            signals = closed_loop.signals_parametric
            fused = getattr(closed_loop, "stage_signals_parametric", None)
        self._signal_names = list(signals.name_out()) if signals is not None else []
        self.lanes = 0  # runs per SIMD block of a batch (set when compiled with lane functions)
        self.batch_draws = False  # run_batch(draws=...) available (compiled with NumPy's distributions)
        # where the metrics' signals are among them (the C kernel's arguments; empty without them)
        self._metric_index = np.array([self._signal_names.index(n) for n in GRID_SIGNALS]
                                      if set(GRID_SIGNALS) <= set(self._signal_names) else [], np.int64)
        self._default_parameters = (np.asarray(closed_loop.parameter_values(), float)
                                    if self.parameter_size else np.zeros(0))
        # spec §6 step projection (None: off, or a closed loop without a parameter column)
        self.projection = (getattr(closed_loop, "step_projection_parametric", None)
                           if self.parameter_size else None)
        self._sampled_structure(closed_loop)
        self.step = rk4_step_sx(stage, closed_loop.held_update, self.state_size, self.dt, self.parameter_size,
                                self.projection, sample=self.sample_function, delay_steps=self.delay_steps,
                                actuator_size=self.actuator_size)
        self.library = None
        self.compile_flags = None
        self.chunk_function = None
        compiler = find_compiler()
        if compile is True and compiler is None:
            raise RuntimeError("compile=True but no C compiler was found (set $CC or install gcc)")
        if compile is None:
            compile = compiler is not None
        if compile:
            self._build_compiled(stage, fused, signals, compiler, optimization_flags, cache, bool(lanes))
            self.backend = "compiled"
        else:
            self._build_vm(signals)
            self.backend = "casadi-vm"

    def _sampled_structure(self, closed_loop) -> None:
        """The sampled-data period (spec §14) and the input delay (case J) of the closed loop, if any."""
        self.sample_steps = int(getattr(closed_loop, "sample_steps", 0) or 0)
        self.delay_steps = int(getattr(closed_loop, "delay_steps", 0) or 0)
        self.input_size = int(getattr(closed_loop, "input_size", 3))
        self.actuator_size = int(getattr(closed_loop, "actuator_size", 0)) if self.delay_steps else 0
        self.sample_function = closed_loop.sample_update_parametric if self.sample_steps else None
        self.delay_initial = closed_loop.delay_initial_parametric if self.delay_steps else None
        if (self.sample_steps or self.delay_steps) and not self.parameter_size:
            raise ValueError("a sampled-data controller or an input delay needs a closed loop with a "
                             "parameter column (stage_parametric)")
        self._ring_size = 4 * self.delay_steps * self.actuator_size
        self._points = bool(self.sample_steps or self.delay_steps)

    def _initial_ring(self, s0, q) -> np.ndarray:
        """Case J: the ring of delayed actuator values before t = τ (u(0) held), shape (ring size,)."""
        if not self.delay_steps:
            return np.zeros(0)
        a0 = np.asarray(self.delay_initial(s0, q), float).reshape(-1)
        return np.tile(a0, 4 * self.delay_steps)

    # -- the compiled backend ------------------------------------------------------------------
    def _build_compiled(self, stage, fused, signals, compiler, optimization_flags, cache, lanes=False):
        if fused is None and signals is not None:  # fuse the two Functions (shared subexpressions kept)
            args = stage.sx_in() if stage.is_a("SXFunction") else stage.mx_in()
            sig = signals.call(args)
            fused = ca.Function(stage.name() + "_signals", args, stage.call(args) + [ca.vertcat(*sig)])
        the_stage = fused if fused is not None else stage
        if fused is not None and fused.numel_out(2) != len(self._signal_names):
            raise ValueError(f"the stage's signals output has {fused.numel_out(2)} entries, "
                             f"expected one per signal ({len(self._signal_names)})")
        # fixed names in the generated C (a user's Function names could clash with C identifiers)
        funs = [_renamed(the_stage, "fzh_cl_stage"), _renamed(self.closed_loop.held_update, "fzh_cl_held")]
        if self.projection is not None:
            funs.append(_renamed(self.projection, "fzh_cl_project"))
        if self.sample_function is not None:
            funs.append(_renamed(self.sample_function, "fzh_cl_sample"))
        if self.delay_initial is not None:
            funs.append(_renamed(self.delay_initial, "fzh_cl_delay_init"))
        reference = getattr(self.closed_loop, "reference_parametric", None)
        if reference is not None:
            funs.append(_renamed(reference, "fzh_cl_reference"))
        defines = {"FZH_NS": self.state_size, "FZH_NQ": self.parameter_size,
                   "FZH_NSIG": len(self._signal_names), "FZH_PROJECT_ON": int(self.projection is not None),
                   "FZH_STAGE": "fzh_cl_stage", "FZH_HELD": "fzh_cl_held", "FZH_PROJECT": "fzh_cl_project",
                   "FZH_NP": self.input_size, "FZH_SAMPLE_Q": self.sample_steps, "FZH_SAMPLE": "fzh_cl_sample",
                   "FZH_DELAY_Q": self.delay_steps, "FZH_NA": self.actuator_size,
                   "FZH_DELAY_INIT": "fzh_cl_delay_init"}
        if reference is not None:
            defines.update(FZH_REFERENCE="fzh_cl_reference", FZH_NR=reference.numel_out(0))
        extra = self._lane_functions(the_stage) if lanes else ""
        if extra:
            defines.update(FZH_LANES=1, FZH_LSTAGE="fzh_lane_cl_stage", FZH_LHELD="fzh_lane_cl_held",
                           FZH_LPROJECT="fzh_lane_cl_project")
        self.lanes = LANES if extra else 0
        random_lib = numpy_random_library()
        with _LOCK:
            try:
                if random_lib is None:
                    raise RuntimeError("no NumPy random library")
                # NumPy's version in the source: a new NumPy gets a new library
                with_random = dict(defines, FZH_NPYRANDOM=1, FZH_NUMPY_VERSION=f'"{np.__version__}"')
                self.library, self.compile_flags = _compile(funs, with_random, compiler, tuple(optimization_flags),
                                                            directory=cache, extra=extra, libraries=(random_lib,))
                self.batch_draws = True
            except RuntimeError:  # not installed, or it does not link here: batches get their draws from Python
                self.library, self.compile_flags = _compile(funs, defines, compiler, tuple(optimization_flags),
                                                            directory=cache, extra=extra)
        self._lib = _load(self.library)

    def _lane_functions(self, stage) -> str:
        """C of the stage, the held update and the step projection over SIMD lanes
        (:mod:`fuzzyhinf.lanes`), or "" when a batch cannot use them (sampling, an input delay, an
        operation the lanes do not have)."""
        if self.sample_function is not None or self.delay_initial is not None or stage.n_out() > 3:
            return ""
        parts = [(stage, "fzh_lane_cl_stage"), (self.closed_loop.held_update, "fzh_lane_cl_held")]
        if self.projection is not None:
            parts.append((self.projection, "fzh_lane_cl_project"))
        sources = [lane_source(fun, name) for fun, name in parts]
        if any(src is None for src in sources):
            return ""
        return LANE_PRELUDE + "\n".join(sources) + "\n"

    # -- the virtual-machine backend -----------------------------------------------------------
    def _build_vm(self, signals):
        base = self.step.mapaccum("rk4_fold", self.chunk)
        acc0 = ca.MX.sym("acc0", self.state_size + 1 + self._ring_size)
        T = ca.MX.sym("T", 1, self.chunk)
        NU = ca.MX.sym("NU", 1, self.chunk)
        A = ca.MX.sym("A", 1, self.chunk)
        F = [ca.MX.sym("F", 1, self.chunk)] if self.sample_steps else []  # 1 at a sample step
        Q = [ca.MX.sym("q", self.parameter_size)] if self.parameter_size else []
        outs = base(acc0, T, NU, A, *F, *Q)  # q (one column) is repeated over the chunk
        self.chunk_function = ca.Function("rk4_chunk", [acc0, T, NU, A, *F, *Q], list(outs),
                                          ["acc0", "t", "nu", "arrival"] + (["sample"] if F else [])
                                          + (["q"] if Q else []),
                                          ["acc", "guard"] + (["point"] if self._points else []))
        self._vm_signals = None
        if signals is not None:
            mapped = signals.map(self.chunk)
            args = mapped.mx_in()
            if self.parameter_size:
                args[3] = ca.MX.sym("q", self.parameter_size)  # one column, not one per point
            self._vm_signals = ca.Function("vm_signals", args, mapped.call(args),
                                           list(signals.name_in()), signals.name_out())

    def _parameters(self, parameters) -> np.ndarray:
        if not self.parameter_size:
            return np.zeros(0)
        q = self._default_parameters if parameters is None else np.ascontiguousarray(parameters, float).reshape(-1)
        if q.size != self.parameter_size:
            raise ValueError(f"parameters has {q.size} entries, expected {self.parameter_size} "
                             f"({', '.join(self.closed_loop.parameter_names)})")
        return q.copy()

    def _chunked(self, fun, inputs, n_out_rows, constants=()):
        """Evaluate a mapped VM Function chunk by chunk on (rows, N) inputs; returns list of (rows, N).

        ``constants`` are further inputs passed whole to every chunk.
        """
        L = self.chunk
        N = inputs[0].shape[1]
        total = -(-N // L) * L
        ins = [np.zeros((L, a.shape[0])) for a in inputs]  # row-major (L, rows) == column-major (rows, L)
        outs = [np.empty((L, r)) for r in n_out_rows]
        results = [np.empty((r, N)) for r in n_out_rows]
        buf, evaluate = fun.buffer()
        for i, arr in enumerate(list(ins) + list(constants)):
            buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(outs):
            buf.set_res(i, memoryview(arr))
        for lo in range(0, total, L):
            valid = min(L, N - lo)
            for arr, src in zip(ins, inputs):
                arr[:valid] = src[:, lo:lo + valid].T
                if valid < L:
                    arr[valid:] = arr[valid - 1]  # padding, discarded
            evaluate()
            for res, arr in zip(results, outs):
                res[:, lo:lo + valid] = arr[:valid].T
        return results

    def reference_grid(self, steps: int, parameters=None) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` at ``t_k = k·dt``, k = 0..steps, shape (n + 1, steps + 1).

        The closed loop's ``reference_parametric`` evaluated in the compiled
        library when there is one (a loop in C), else by
        :meth:`fuzzyhinf.closedloop.ClosedLoop.reference_grid` in CasADi's
        virtual machine; the same numbers either way.  ``parameters`` is the
        parameter column ``q`` (default: the closed loop's own design).
        """
        N = int(steps) + 1
        q = self._parameters(parameters)
        lib = getattr(self, "_lib", None)
        if lib is None or not hasattr(lib, "fzh_reference_grid"):
            return self.closed_loop.reference_grid(self.dt * np.arange(N), q if q.size else None)
        rows = self.closed_loop.reference_parametric.numel_out(0)
        out = np.empty((rows, N))
        _check_status(lib.fzh_reference_grid(N, 0.0, self.dt, _ptr(q) if q.size else None, _ptr(out)),
                      "reference grid")
        return out

    def evaluate_signals(self, t, states, p, parameters=None) -> dict:
        """The closed loop's :attr:`~fuzzyhinf.closedloop.ClosedLoop.signals` along a trajectory.

        Parameters
        ----------
        t : ndarray, shape (N,)
        states : ndarray, shape (N, state_size)
        p : ndarray, shape (N, input_size)
            ``(ν, arrival, held)`` per point (and the delayed actuator values
            with an input delay, case J: :attr:`Trajectory.inputs`).
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design).

        Returns
        -------
        dict of str to ndarray, shape (N,)
        """
        if not self._signal_names:
            raise ValueError("the closed loop has no signals function")
        q = self._parameters(parameters)
        t = np.ascontiguousarray(t, float).reshape(-1)
        states = np.ascontiguousarray(states, float).reshape(t.size, self.state_size)
        p = np.ascontiguousarray(p, float).reshape(t.size, self.input_size)
        if self.backend == "compiled":
            out = np.empty((len(self._signal_names), t.size))  # one contiguous row per signal
            status = self._lib.fzh_stage_points(t.size, _ptr(t), _ptr(states), _ptr(p),
                                                _ptr(q) if q.size else None, None, None, _ptr(out))
            _check_status(status, "signals")
            return dict(zip(self._signal_names, out))
        outs = self._chunked(self._vm_signals, [t.reshape(1, -1), states.T, p.T],
                             [1] * len(self._signal_names), constants=(q,) if q.size else ())
        return {k: o.reshape(-1) for k, o in zip(self._signal_names, outs)}

    def run(self, s0, t0: float, steps: int, noise, arrival, held0: float,
            bound: float = 1e6, parameters=None, signals: bool = False, metrics: bool = False) -> Trajectory:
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
        bound : float
            Divergence bound on ``|state|``.
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design;
            see :meth:`fuzzyhinf.closedloop.ClosedLoop.parameter_values`).
        signals : bool, default False
            Also return the closed loop's signals on the grid
            (:attr:`Trajectory.signals`).
        metrics : bool, default False
            With ``signals``, also the run's §9 metrics
            (:attr:`Trajectory.metrics`; compiled, computed in C at the end
            of the run, :meth:`grid_metrics` bit for bit).

        Raises
        ------
        SimulationDiverged
        """
        N = int(steps)
        ns = self.state_size
        need = N + 1 if signals else N
        noise = np.asarray(noise, float).reshape(-1)
        arrival = np.asarray(arrival, float).reshape(-1)
        for name, arr in (("noise", noise), ("arrival", arrival)):
            if arr.size < need:
                raise ValueError(f"{name} has {arr.size} entries, expected at least {need} for {N} steps")
        if signals and not self._signal_names:
            raise ValueError("signals=True, but the closed loop has no signals function")
        s0 = np.asarray(s0, float).reshape(-1)
        if s0.size != ns:
            raise ValueError(f"s0 has {s0.size} entries, expected the state size {ns}")
        _check_initial(s0, self.closed_loop.state_names, bound, t0)
        q = self._parameters(parameters)
        if metrics and not signals:
            raise ValueError("metrics=True needs signals=True (the metrics are computed from the signals)")
        if metrics:
            self._batch_signal_names(GRID_SIGNALS)  # a closed loop without them has no metrics
        if self.backend == "compiled":
            traj = self._run_compiled(s0, float(t0), N, noise, arrival, float(held0), float(bound), q, signals,
                                      metrics)
        else:
            traj = self._run_vm(s0, float(t0), N, noise, arrival, float(held0), float(bound), q)
            if signals:
                t = t0 + self.dt * np.arange(N + 1)
                traj.signals = self.evaluate_signals(t, traj.states, traj.inputs, parameters=q)
            if metrics:
                traj.metrics = self.grid_metrics(traj.signals)
        return traj

    def run_batch(self, s0, t0: float, steps: int, noise, arrival, held0, *, bound: float, parameters=None,
                  signals=("y",), threads=None, metrics: bool = False, lanes: bool = True,
                  draws=None) -> BatchTrajectory:
        """R independent runs of ``steps`` RK4 steps from ``t0``, in one call.

        Run r computes what ``run(s0[r], t0, steps, noise[r], arrival[r],
        held0[r], bound, parameters[r], signals=True)`` computes, to the
        last bit, but keeps only the requested signals and the final state
        (no state trajectory), and a run that diverges is recorded in the
        result instead of raising; the other runs go on.  Compiled: one call
        of ``fzh_rk4_batch`` in ``rk4_driver.c`` with POSIX threads over the
        runs (each thread its own work memory, runs handed out one at a
        time); virtual machine: a Python loop over the runs.

        Parameters
        ----------
        s0 : array_like, shape (R, state_size)
            Initial states, one row per run.
        t0 : float
            Initial time, s.
        steps : int
            N, the same for every run.
        noise, arrival : array_like, shape (R, ≥ N+1), or (≥ N+1,) for all runs
            ν_k and arrival flags per step; the entries N are read for the
            signals at ``t_N`` (with ``signals=()`` N entries suffice).
        held0 : float or array_like, shape (R,)
        bound : float
            Divergence bound on ``|state|``.
        parameters : array_like, shape (R, parameter_size) or (parameter_size,), optional
            Parameter columns ``q`` (default: the closed loop's own design).
        signals : sequence of str, default ("y",)
            Names among the closed loop's signals to keep (``()``: none).
        threads : int, optional
            Threads of the compiled backend (:func:`batch_threads`: None or
            ≤ 0 means ``$FUZZYHINF_THREADS``, else ``os.cpu_count()``);
            the virtual machine runs on one.
        metrics : bool, default False
            Also compute every run's §9 metrics (:attr:`BatchTrajectory.metrics`);
            compiled, each thread computes them in C right after its run, from
            the run's own signals, which are then not kept unless requested.
        lanes : bool, default True
            Let a thread advance blocks of :attr:`lanes` runs at once in SIMD
            lanes (:mod:`fuzzyhinf.lanes`; the same numbers to the last bit)
            when the library has lane functions (:attr:`lanes` > 0: compiled,
            no sampling and no input delay); False runs one run at a time.
        draws : tuple, optional
            ``(bit_generators, sigma, probability)``: R NumPy bit generators
            (``numpy.random.default_rng(seed).bit_generator``, not used for
            anything else meanwhile) and per run σ of the noise and the arrival
            probability (NaN: no noise / no data loss).  Each run then draws
            its own ν and arrival flags in its thread, the numbers
            :meth:`fuzzyhinf.scenarios.Scenario.sample` draws from that
            generator, with NumPy's own C functions; ``noise`` and ``arrival``
            are then not read (pass None).  Needs :attr:`batch_draws`.

        Returns
        -------
        BatchTrajectory

        Raises
        ------
        ValueError
            A shape, an unknown signal, ``threads`` or ``$FUZZYHINF_THREADS``.
        RuntimeError, MemoryError
            A generated function failed, or no work memory.
        """
        N, bound = int(steps), float(bound)
        names = self._batch_signal_names(signals)
        drawn = self._batch_draws(draws, np.shape(s0)[0] if np.ndim(s0) == 2 else -1)
        if drawn is not None:  # not read: each run draws its own
            noise, arrival = np.zeros(N + 1), np.ones(N + 1)
        if metrics:
            self._batch_signal_names(GRID_SIGNALS)  # a closed loop without them has no metrics
        s0, nu, ar, held, q = self._batch_arrays(s0, N, noise, arrival, held0, parameters,
                                                 bool(names) or metrics)
        R = s0.shape[0]
        nthreads = batch_threads(threads)
        block = np.empty((len(names), R, N + 1))  # one contiguous (R, N+1) block per signal
        out = _empty_batch(block, names, self.state_size, bound)
        if metrics:
            out.metrics = np.full((R, len(GRID_METRICS)), np.nan)
        skip = _out_of_bounds(s0, bound).any(axis=1)
        for r in np.flatnonzero(skip):
            out.record(r, _initial_divergence(s0[r], self.closed_loop.state_names, bound, float(t0)))
        if self.backend == "compiled":
            self._batch_compiled(out, block, s0, float(t0), N, nu, ar, held, bound, q, names, skip, nthreads,
                                 bool(lanes) and self.lanes > 0, drawn)
        else:
            self._batch_vm(out, block, s0, float(t0), N, nu, ar, held, bound, q, names, skip)
        return out

    def _batch_arrays(self, s0, N, noise, arrival, held0, parameters, with_signals) -> tuple:
        """``(s0, noise, arrival, held0, q)`` of a batch as C-contiguous (R, ...) arrays (checked)."""
        s0 = np.asarray(s0, float)
        if s0.ndim != 2 or s0.shape[1] != self.state_size:
            raise ValueError(f"s0 has shape {s0.shape}, expected (runs, {self.state_size}): one initial "
                             "state per row")
        R = s0.shape[0]
        need = N + 1 if with_signals else N
        nu, ar = _batch_rows("noise", noise, R, need, N + 1), _batch_rows("arrival", arrival, R, need, N + 1)
        if nu.shape[0] != ar.shape[0]:  # one of them per run: both per run
            nu, ar = (np.ascontiguousarray(np.broadcast_to(a, (R, N + 1))) for a in (nu, ar))
        return (np.ascontiguousarray(s0), nu, ar, _batch_column("held0", held0, R), self._batch_parameters(parameters, R))

    def _batch_signal_names(self, signals) -> tuple:
        names = (signals,) if isinstance(signals, str) else tuple(signals)
        unknown = [n for n in names if n not in self._signal_names]
        if unknown:
            raise ValueError(f"signals: unknown {', '.join(map(repr, unknown))}; expected names among "
                             f"{', '.join(self._signal_names) or '(none: the closed loop has no signals)'}")
        return names

    def _batch_parameters(self, parameters, runs: int) -> np.ndarray:
        nq = self.parameter_size
        if not nq:
            return np.zeros((runs, 0))
        q = self._default_parameters if parameters is None else np.asarray(parameters, float)
        if q.ndim == 1:
            q = np.broadcast_to(q, (runs, q.size))
        if q.shape != (runs, nq):
            raise ValueError(f"parameters has shape {np.shape(parameters)}, expected ({runs}, {nq}) or ({nq},) "
                             f"({', '.join(getattr(self.closed_loop, 'parameter_names', ()))})")
        return np.ascontiguousarray(q)

    def _batch_draws(self, draws, runs: int):
        """``(addresses, sigma, probability)`` arrays of ``run_batch``'s ``draws`` (checked), or None."""
        if draws is None:
            return None
        if not self.batch_draws:
            raise ValueError("draws: this integrator cannot draw in its batch threads (compiled without NumPy's "
                             "random library; pass noise and arrival instead)")
        generators, sigma, prob = draws
        sigma, prob = (np.ascontiguousarray(np.asarray(a, float).reshape(-1)) for a in (sigma, prob))
        if not (len(generators) == sigma.size == prob.size == runs):
            raise ValueError(f"draws: expected {runs} bit generators, sigmas and probabilities, got "
                             f"{len(generators)}, {sigma.size}, {prob.size}")
        addresses = np.array([g.ctypes.bit_generator.value for g in generators], np.int64)
        return addresses, sigma, prob, list(generators)  # the generators stay alive during the call

    def _batch_compiled(self, out, block, s0, t0, N, nu, ar, held, bound, q, names, skip, nthreads, lanes,
                        drawn=None):
        """One ``fzh_rk4_batch`` call; fills ``out`` (and ``block``, its signals)."""
        R = s0.shape[0]
        last_guard = np.empty(R)
        status = skip.astype(np.intc)  # nonzero: not run (initial state out of bounds)
        stop = np.full(R, -1, np.int64)
        index = np.array([self._signal_names.index(n) for n in names], np.int64)
        with_metrics = out.metrics is not None
        metric_index = self._metric_index
        stride = N + 1 if nu.shape[0] > 1 else 0  # 0: one row of step inputs for every run
        rc = self._lib.fzh_rk4_batch(R, N, t0, self.dt, _ptr(s0), _ptr(held), _ptr(nu), _ptr(ar), stride,
                                     _ptr(q) if q.size else None, bound,
                                     index.ctypes.data_as(_I64) if names else None, len(names),
                                     _ptr(block) if names else None,
                                     metric_index.ctypes.data_as(_I64) if with_metrics else None,
                                     _ptr(out.metrics) if with_metrics else None,
                                     _ptr(out.final_states), _ptr(last_guard),
                                     status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                                     stop.ctypes.data_as(_I64), nthreads, int(lanes),
                                     drawn[0].ctypes.data_as(_I64) if drawn else None,
                                     _ptr(drawn[1]) if drawn else None, _ptr(drawn[2]) if drawn else None)
        _check_status(rc, "RK4 batch")
        failed = np.flatnonzero(status < 0)
        if failed.size:
            raise RuntimeError(f"RK4 batch: a generated closed-loop function reported an error in run "
                               f"{failed[0]}")
        for r in np.flatnonzero((status == 1) & ~skip):
            col = out.final_states[r].reshape(-1, 1)  # the state at the end of the offending step
            g = last_guard[r:r + 1]
            out.record(r, self._divergence(col, _out_of_bounds(col, bound), g, ~(g > 0), int(stop[r]), t0, bound))

    def _batch_vm(self, out, block, s0, t0, N, nu, ar, held, bound, q, names, skip):
        """The virtual machine's batch: :meth:`run`'s steps run by run; fills ``out`` and ``block``."""
        t = t0 + self.dt * np.arange(N + 1)
        for r in range(s0.shape[0]):
            if skip[r]:
                out.final_states[r] = s0[r]
                block[:, r] = np.nan
                continue
            i = r if nu.shape[0] > 1 else 0  # a row per run, or one for all
            traj, diverged = self._vm_steps(s0[r], t0, N, nu[i], ar[i], held[r], bound, q[r])
            end = N + 1 if diverged is None else diverged.step + 1  # grid points with signals
            out.final_states[r] = traj.states[N if diverged is None else end]
            if diverged is not None:
                out.record(r, diverged)
            if names or out.metrics is not None:
                values = self.evaluate_signals(t[:end], traj.states[:end], traj.inputs[:end], parameters=q[r])
                for j, name in enumerate(names):
                    block[j, r, :end] = values[name]
                block[:, r, end:] = np.nan
                if out.metrics is not None and diverged is None:
                    out.metrics[r] = self.grid_metrics(values)

    def grid_metrics(self, signals) -> np.ndarray:
        """The §9 metrics of one run from its signals on the grid (``run(..., signals=True)``).

        Parameters
        ----------
        signals : mapping of str to ndarray, shape (N+1,)
            At least :data:`fuzzyhinf.metrics.GRID_SIGNALS`.

        Returns
        -------
        ndarray, shape (8,)
            :data:`fuzzyhinf.metrics.GRID_METRICS` (Ts NaN when not settled),
            :func:`fuzzyhinf.metrics.grid_metrics` bit for bit; compiled, one
            call of ``fzh_grid_metrics`` (the kernel the batch threads use).
        """
        arrays = [np.ascontiguousarray(signals[name], dtype=float) for name in GRID_SIGNALS]
        n = arrays[0].size
        if any(a.shape != (n,) for a in arrays):
            raise ValueError(f"grid_metrics: expected the signals {', '.join(GRID_SIGNALS)} as arrays of one "
                             f"shape (N+1,), got {[a.shape for a in arrays]}")
        if self.backend != "compiled" or n == 0:
            values = metrics_module.grid_metrics(self.dt * np.arange(n),
                                                  {k: a[np.newaxis] for k, a in zip(GRID_SIGNALS, arrays)},
                                                  self.dt)
            return np.array([values[k][0] if n else np.nan for k in GRID_METRICS])
        out = np.empty(len(GRID_METRICS))
        self._lib.fzh_grid_metrics(1, n, self.dt, *(_ptr(a) for a in arrays), _ptr(out))
        return out

    def _run_compiled(self, s0, t0, N, noise, arrival, held0, bound, q, signals, metrics=False) -> Trajectory:
        ns = self.state_size
        states = np.empty((N + 1, ns))
        held = np.empty(N + 1)
        guard = np.empty(N)
        sig = np.empty((len(self._signal_names), N + 1)) if signals else None  # a row per signal
        # entry N is read only for the signals and a sample at t_N (ν = 0, arrived when not given)
        nu = np.ascontiguousarray(noise[:N + 1] if noise.size > N else np.append(noise[:N], 0.0))
        ar = np.ascontiguousarray(arrival[:N + 1] if arrival.size > N else np.append(arrival[:N], 1.0))
        stop = ctypes.c_longlong(-1)
        values = np.full(len(GRID_METRICS), np.nan) if metrics else None
        status = self._lib.fzh_rk4_run(N, t0, self.dt, _ptr(np.ascontiguousarray(s0)), held0, _ptr(nu), _ptr(ar),
                                       _ptr(q) if q.size else None, bound, _ptr(states), _ptr(held),
                                       _ptr(guard), _ptr(sig), ctypes.byref(stop),
                                       self._metric_index.ctypes.data_as(_I64) if metrics else None,
                                       _ptr(values) if metrics else None)
        _check_status(status, "RK4 run")
        if status == 1:
            k = int(stop.value)
            block = states[k + 1:k + 2, :]
            bad = _out_of_bounds(block, bound)
            raise self._divergence(block.T, bad.T, guard[k:k + 1], ~(guard[k:k + 1] > 0), k, t0, bound)
        traj = Trajectory(states, held, guard, metrics=values)
        if signals:
            traj.signals = dict(zip(self._signal_names, sig))
        return traj

    def _run_vm(self, s0, t0, N, noise, arrival, held0, bound, q) -> Trajectory:
        traj, diverged = self._vm_steps(s0, t0, N, noise, arrival, held0, bound, q)
        if diverged is not None:
            raise diverged
        return traj

    def _vm_steps(self, s0, t0, N, noise, arrival, held0, bound, q) -> tuple:
        """``(trajectory, None)``, or at a divergence ``(trajectory up to its chunk, SimulationDiverged)``.

        The trajectory carries :attr:`Trajectory.inputs`, the p of each grid point's signals.
        """
        ns = self.state_size
        L = self.chunk
        total = -(-N // L) * L
        tgrid = t0 + self.dt * np.arange(total)
        nu = np.zeros(total)
        nu[:N] = noise[:N]
        ar = np.ones(total)
        ar[:N] = arrival[:N]
        states = np.empty((N + 1, ns))
        held = np.empty(N + 1)
        guard = np.empty(N)
        inputs = np.zeros((N + 1, self.input_size))
        inputs[:, 0] = noise[:N + 1] if len(noise) > N else np.append(noise[:N], 0.0)
        inputs[:, 1] = arrival[:N + 1] if len(arrival) > N else np.append(arrival[:N], 1.0)
        acc = np.empty(ns + 1 + self._ring_size)
        acc[:ns] = s0
        acc[ns] = held0
        acc[ns + 1:] = self._initial_ring(s0, q)
        states[0] = acc[:ns]
        held[0] = acc[ns]
        # buf must outlive every evaluate() call (it owns the argument and result pointers)
        buf, evaluate, (t_in, nu_in, ar_in, *flag_in), (out, gd, *point) = self._vm_buffers(acc, q)
        for c in range(total // L):
            lo = c * L
            valid = min(L, N - lo)
            t_in[:] = tgrid[lo:lo + L]
            nu_in[:] = nu[lo:lo + L]
            ar_in[:] = ar[lo:lo + L]
            if flag_in:
                flag_in[0][:] = (np.arange(lo, lo + L) % self.sample_steps) == 0
            evaluate()
            block = out[:valid, :ns]
            bad = _out_of_bounds(block, bound)
            gbad = ~(gd[:valid] > 0)
            states[lo + 1:lo + 1 + valid] = block
            held[lo + 1:lo + 1 + valid] = out[:valid, ns]
            if point:  # the state and inputs each step starts from (after its sample)
                states[lo:lo + valid] = point[0][:valid, :ns]
                held[lo:lo + valid] = point[0][:valid, ns]
                inputs[lo:lo + valid, 3:] = point[0][:valid, ns + 1:]
            guard[lo:lo + valid] = gd[:valid]
            if bad.any() or gbad.any():
                end = lo + 1 + valid
                inputs[:end, 2] = held[:end]
                return (Trajectory(states[:end], held[:end], guard[:end - 1], inputs=inputs[:end]),
                        self._divergence(block.T, bad.T, gd[:valid], gbad, lo, t0, bound))
            acc[:] = out[valid - 1]
        self._last_point(acc, states, held, inputs, t0, N, q)
        inputs[:, 2] = held
        return Trajectory(states, held, guard, inputs=inputs), None

    def _vm_buffers(self, acc, q) -> tuple:
        """``(buffer, evaluate, inputs, outputs)`` of the chunk Function on arrays it reads and writes in place.

        Zero-copy: a column-major (rows × L) result is the row-major (L, rows) array.  Inputs
        ``(t, ν, arrival[, sample flag])`` of shape (L,), outputs ``(acc (L, len(acc)), guard (L,)
        [, point (L, ns + 1 + delayed)])``; ``acc`` and ``q`` are read as given.  Keep ``buffer``
        alive while calling ``evaluate``.
        """
        L, ns = self.chunk, self.state_size
        ins = [np.empty(L) for _ in range(4 if self.sample_steps else 3)]
        outs = [np.empty((L, acc.size)), np.empty(L)]
        if self._points:
            outs.append(np.empty((L, ns + 1 + self.input_size - 3)))
        buf, evaluate = self.chunk_function.buffer()
        for i, arr in enumerate([acc, *ins] + ([q] if q.size else [])):
            buf.set_arg(i, memoryview(arr))
        for i, arr in enumerate(outs):
            buf.set_res(i, memoryview(arr))
        return buf, evaluate, ins, outs

    def _last_point(self, acc, states, held, inputs, t0, N, q) -> None:
        """The sample at t_N (when N is a sample step) and the delayed actuator values of its signals."""
        ns = self.state_size
        delayed = acc[ns + 1:ns + 1 + self.actuator_size] if self.delay_steps else np.zeros(0)
        inputs[N, 3:] = delayed
        if self.sample_steps and N % self.sample_steps == 0:
            p = np.concatenate([inputs[N, :2], [held[N]], delayed])
            s_new, h_new = self.sample_function(t0 + self.dt * N, states[N], p, q)
            states[N] = np.asarray(s_new, float).reshape(-1)
            held[N] = float(h_new)

    def _divergence(self, block, bad, gd, gbad, lo, t0, bound) -> SimulationDiverged:
        """The :class:`SimulationDiverged` of the first offending step of ``block`` (columns = steps from ``lo``)."""
        cols_bad = np.flatnonzero(bad.any(axis=0))
        k_state = int(cols_bad[0]) if cols_bad.size else None
        g_nonpos = np.flatnonzero(gd <= 0)  # ĝ ≤ 0 met inside a step (NaN is not ≤ 0)
        k_guard = int(g_nonpos[0]) if g_nonpos.size else None
        names = self.closed_loop.state_names
        if k_guard is not None and (k_state is None or k_guard <= k_state):
            k = lo + k_guard
            return SimulationDiverged(t0 + k * self.dt, "ghat", gd[k_guard], k, bound,
                                      "ĝ ≤ 0 at an RK4 stage; v = (...)/ĝ is undefined")
        if k_state is None:  # a NaN guard without a bad state cannot happen; be safe
            k_state = int(np.flatnonzero(gbad)[0])
            return SimulationDiverged(t0 + (lo + k_state) * self.dt, "ghat", gd[k_state], lo + k_state, bound,
                                      "non-finite ĝ")
        row = int(np.flatnonzero(bad[:, k_state])[0])
        value = block[row, k_state]
        k = lo + k_state
        reason = "non-finite" if not np.isfinite(value) else f"|value| > divergence bound {bound:g}"
        return SimulationDiverged(t0 + (k + 1) * self.dt, names[row], value, k, bound, reason)


def _out_of_bounds(values: np.ndarray, bound: float) -> np.ndarray:
    """Where a state is non-finite or beyond the divergence bound (same rule as rk4_driver.c)."""
    return ~np.isfinite(values) | (np.abs(values) > bound)


def _initial_divergence(s0, names, bound, t0) -> SimulationDiverged | None:
    """The :class:`SimulationDiverged` of an initial state out of bounds, or None."""
    bad = _out_of_bounds(s0, bound)
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return SimulationDiverged(t0, names[i], s0[i], 0, bound, "initial state out of bounds")


def _check_initial(s0, names, bound, t0):
    diverged = _initial_divergence(s0, names, bound, t0)
    if diverged is not None:
        raise diverged
