"""Fixed-step RK4 of a :class:`~fuzzyhinf.closedloop.ClosedLoop`, compiled to C.

One RK4 step is written once in CasADi (an MX graph calling the SX stage
function of the closed loop four times),

    step(acc, t_k, ν_k, a_k) -> (acc', guard),   acc = (s, held),

with ``s`` the closed-loop state, ``held`` the last arrived measurement,
``ν_k``/``a_k`` the noise sample and arrival flag held over the step, and
``guard`` the smallest ĝ met at the four stages.  ``Function.mapaccum``
repeats it over a chunk of ``chunk`` steps; Python calls the chunk function
repeatedly, so the build cost and the memory do not grow with the horizon.

Compilation
-----------
With a C compiler available (``$CC`` or ``gcc``/``cc`` on ``PATH``) the chunk
function is written with ``casadi.CodeGenerator``, compiled with
``-O2 -ffp-contract=off`` (no fused multiply-add, so the numbers equal the
CasADi virtual machine's) into a shared library and loaded with
``casadi.external``.  Libraries are cached under
``$FUZZYHINF_CACHE`` (default ``$XDG_CACHE_HOME/fuzzyhinf`` or
``~/.cache/fuzzyhinf``), named by the SHA-256 of the generated C source and
the compiler command, so a design compiled once loads instantly next time.
Without a compiler, or with ``compile=False``, the same chunk function runs
in CasADi's virtual machine and gives the same numbers.

Divergence
----------
After each chunk the states are checked; a non-finite state, a state
beyond the divergence bound, or a ĝ ≤ 0 at a stage stops the run with
:class:`SimulationDiverged`, located at the first offending step.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["SimulationDiverged", "RK4Integrator", "rk4_step_sx", "find_compiler", "cache_dir",
           "Trajectory"]

#: Optimisation flags of the generated C (no FMA contraction: compiled == virtual machine).
DEFAULT_OPTIMIZATION_FLAGS = ("-O2", "-ffp-contract=off")
_DEFAULT_FLAGS = DEFAULT_OPTIMIZATION_FLAGS + ("-fPIC", "-shared")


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


def cache_dir() -> Path:
    """Folder of the compiled-library cache (see the module docstring)."""
    env = os.environ.get("FUZZYHINF_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fuzzyhinf"


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``gcc``, else ``cc``; None when there is none."""
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    for name in ("gcc", "cc"):
        path = shutil.which(name)
        if path:
            return path
    return None


def rk4_step_sx(stage: ca.Function, held_update: ca.Function, state_size: int, dt: float,
                parameter_size: int = 0):
    """Symbolic RK4 step of a closed loop.

    The step is an MX graph with four calls of the SX ``stage`` Function, so
    the generated C contains the right-hand side once (compile time stays
    small) and the stage arithmetic is the SX expression of the closed loop.

    Parameters
    ----------
    stage : casadi.Function
        ``(t, s, p) -> (ds, guard)``, or ``(t, s, p, q) -> (ds, guard)``
        when ``parameter_size > 0``.
    held_update : casadi.Function
        ``(s, p) -> held'``.
    state_size : int
    dt : float
        Step, s.
    parameter_size : int, default 0
        Length of the parameter column ``q`` passed through to ``stage``.

    Returns
    -------
    casadi.Function
        ``step(acc, t, nu, arrival[, q]) -> (acc_next, guard)`` with
        ``acc = (s, held)`` of length ``state_size + 1``.
    """
    acc = ca.MX.sym("acc", state_size + 1)
    t = ca.MX.sym("t")
    nu = ca.MX.sym("nu")
    arrival = ca.MX.sym("arrival")
    q = [ca.MX.sym("q", parameter_size)] if parameter_size else []
    s = acc[:state_size]
    held = acc[state_size]
    p = ca.vertcat(nu, arrival, held)
    h = float(dt)
    k1, g1 = stage(t, s, p, *q)
    k2, g2 = stage(t + h / 2, s + (h / 2) * k1, p, *q)
    k3, g3 = stage(t + h / 2, s + (h / 2) * k2, p, *q)
    k4, g4 = stage(t + h, s + h * k3, p, *q)
    s_next = s + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    guard = ca.fmin(ca.fmin(g1, g2), ca.fmin(g3, g4))
    held_next = held_update(s, p)
    return ca.Function("rk4_step", [acc, t, nu, arrival, *q], [ca.vertcat(s_next, held_next), guard],
                       ["acc", "t", "nu", "arrival"] + (["q"] if q else []), ["acc_next", "guard"])


_LOCK = threading.Lock()


def _compile(funs: list, compiler: str, flags=_DEFAULT_FLAGS, directory: Path | None = None) -> tuple:
    """Generate C for ``funs``, compile them into one (cached) library and load them.

    Returns ``(list of Function, path of the library)``.
    """
    directory = Path(directory) if directory is not None else cache_dir()
    name = "fzh_" + funs[0].name()
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-cg-") as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for fun in funs:
            cg.add(fun)
        cg.generate(tmp + os.sep)
        src = Path(tmp, f"{name}.c")
        source = src.read_bytes()
        digest = hashlib.sha256(source + b"\0" + " ".join((os.path.basename(compiler),) + tuple(flags)).encode())
        so_path = directory / f"{name}-{digest.hexdigest()[:24]}.so"
        if not so_path.exists():
            directory.mkdir(parents=True, exist_ok=True)
            fd, tmp_so = tempfile.mkstemp(prefix=f".{so_path.name}.", suffix=".tmp", dir=directory)
            os.close(fd)
            try:
                proc = subprocess.run([compiler, *flags, str(src), "-o", tmp_so, "-lm"],
                                      capture_output=True, text=True)
                if proc.returncode != 0:
                    raise RuntimeError(f"compiling the RK4 chunk failed ({compiler}): {proc.stderr[-2000:]}")
                os.replace(tmp_so, so_path)
            finally:
                if os.path.exists(tmp_so):
                    os.unlink(tmp_so)
    return [ca.external(f.name(), str(so_path)) for f in funs], so_path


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
    """

    states: np.ndarray
    held: np.ndarray
    guard: np.ndarray


class RK4Integrator:
    """Chunked fixed-step RK4 of a closed loop, compiled when possible.

    Parameters
    ----------
    closed_loop : ClosedLoop
    dt : float
        Step, s.
    chunk : int, default 1000
        Steps per call of the chunk function (the last call is padded and
        the extra steps discarded).
    compile : bool or None, default None
        ``True`` compile (error when no compiler), ``False`` CasADi virtual
        machine, ``None`` compile when a compiler is found.
    cache : path-like, optional
        Library cache folder (default :func:`cache_dir`).
    optimization_flags : sequence of str, default ("-O2", "-ffp-contract=off")
        Compiler flags before ``-fPIC -shared`` (for experiments; flags that
        reassociate floating point, such as ``-ffast-math``, break the
        equality of compiled and virtual-machine runs).

    Attributes
    ----------
    step : casadi.Function
        One RK4 step.
    chunk_function : casadi.Function
        ``(acc0, T, NU, A[, q]) -> (ACC, GUARD)`` over ``chunk`` steps.
    signals_function, reference_function : casadi.Function
        The closed loop's ``signals`` and ``reference`` mapped over ``chunk``
        points (compiled into the same library).
    parameter_size : int
        Length of the closed loop's parameter column ``q`` (0 when it has
        none): when the closed loop offers ``stage_parametric`` and
        ``signals_parametric``, those are compiled and ``q`` is an input of
        :meth:`run`, so one library serves every design of the same
        structure.
    backend : str
        ``"compiled"`` or ``"casadi-vm"``.
    library : pathlib.Path or None
        The shared library in use.
    """

    def __init__(self, closed_loop, dt: float, chunk: int = 1000, compile: bool | None = None,
                 cache=None, optimization_flags=DEFAULT_OPTIMIZATION_FLAGS):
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
        else:
            self.parameter_size = int(stage.size1_in(3))
            signals = closed_loop.signals_parametric
        self._default_parameters = (np.asarray(closed_loop.parameter_values(), float)
                                    if self.parameter_size else np.zeros(0))
        self.step = rk4_step_sx(stage, closed_loop.held_update, self.state_size, self.dt, self.parameter_size)
        base = self.step.mapaccum("rk4_fold", self.chunk)
        acc0 = ca.MX.sym("acc0", self.state_size + 1)
        T = ca.MX.sym("T", 1, self.chunk)
        NU = ca.MX.sym("NU", 1, self.chunk)
        A = ca.MX.sym("A", 1, self.chunk)
        Q = [ca.MX.sym("q", self.parameter_size)] if self.parameter_size else []
        ACC, GUARD = base(acc0, T, NU, A, *Q)  # q (one column) is repeated over the chunk
        vm = ca.Function("rk4_chunk", [acc0, T, NU, A, *Q], [ACC, GUARD],
                         ["acc0", "t", "nu", "arrival"] + (["q"] if Q else []), ["acc", "guard"])
        funs = [vm]
        for base_fun, name in ((signals, "signals_chunk"), (getattr(closed_loop, "reference", None),
                                                              "reference_chunk")):
            if base_fun is not None:
                mapped = base_fun.map(self.chunk)
                args = mapped.mx_in()
                names = list(base_fun.name_in())
                if name == "signals_chunk" and self.parameter_size:
                    args[3] = ca.MX.sym("q", self.parameter_size)  # one column, not one per point
                funs.append(ca.Function(name, args, mapped.call(args), names, base_fun.name_out()))
        self.library = None
        compiler = find_compiler()
        if compile is True and compiler is None:
            raise RuntimeError("compile=True but no C compiler was found (set $CC or install gcc)")
        if compile is None:
            compile = compiler is not None
        if compile:
            with _LOCK:
                funs, self.library = _compile(funs, compiler, tuple(optimization_flags) + ("-fPIC", "-shared"),
                                              directory=cache)
            self.backend = "compiled"
        else:
            self.backend = "casadi-vm"
        self.chunk_function = funs[0]
        self.signals_function = funs[1] if len(funs) > 1 else None
        self.reference_function = funs[2] if len(funs) > 2 else None

    def _parameters(self, parameters) -> np.ndarray:
        if not self.parameter_size:
            return np.zeros(0)
        q = self._default_parameters if parameters is None else np.ascontiguousarray(parameters, float).reshape(-1)
        if q.size != self.parameter_size:
            raise ValueError(f"parameters has {q.size} entries, expected {self.parameter_size} "
                             f"({', '.join(self.closed_loop.parameter_names)})")
        return q.copy()

    def _chunked(self, fun, inputs, n_out_rows, constants=()):
        """Evaluate a mapped Function chunk by chunk on (rows, N) inputs; returns list of (rows, N).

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

    def reference_grid(self, t) -> np.ndarray:
        """``(y_d, ..., y_d^(n))`` on a time grid, shape (n+1, N)."""
        t = np.asarray(t, float).reshape(1, -1)
        return self._chunked(self.reference_function, [t], [self.closed_loop.n + 1])[0]

    def evaluate_signals(self, t, states, p, parameters=None) -> dict:
        """The closed loop's :attr:`~fuzzyhinf.closedloop.ClosedLoop.signals` along a trajectory.

        Parameters
        ----------
        t : ndarray, shape (N,)
        states : ndarray, shape (N, state_size)
        p : ndarray, shape (N, 3)
            ``(ν, arrival, held)`` per point.
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design).

        Returns
        -------
        dict of str to ndarray, shape (N,)
        """
        from .closedloop import SIGNALS

        t = np.asarray(t, float).reshape(1, -1)
        q = self._parameters(parameters)
        outs = self._chunked(self.signals_function, [t, np.asarray(states, float).T, np.asarray(p, float).T],
                             [1] * len(SIGNALS), constants=(q,) if q.size else ())
        return {k: o.reshape(-1) for k, o in zip(SIGNALS, outs)}

    def run(self, s0, t0: float, steps: int, noise, arrival, held0: float,
            bound: float = 1e6, parameters=None) -> Trajectory:
        """Integrate ``steps`` RK4 steps from ``s0`` at ``t0``.

        Parameters
        ----------
        s0 : array_like, shape (state_size,)
        t0 : float
            Initial time, s; step k starts at ``t0 + k·dt``.
        steps : int
            N.
        noise, arrival : array_like, shape (≥ N,)
            ν_k and arrival flags (1.0/0.0) per step.
        held0 : float
            Held measurement before the first step.
        bound : float
            Divergence bound on ``|state|``.
        parameters : ndarray, shape (parameter_size,), optional
            The parameter column ``q`` (default: the closed loop's own design;
            see :meth:`fuzzyhinf.closedloop.ClosedLoop.parameter_values`).

        Raises
        ------
        SimulationDiverged
        """
        N = int(steps)
        ns = self.state_size
        L = self.chunk
        noise = np.asarray(noise, float)
        arrival = np.asarray(arrival, float)
        total = -(-N // L) * L
        tgrid = t0 + self.dt * np.arange(total)
        nu = np.zeros(total)
        nu[:N] = noise[:N]
        ar = np.ones(total)
        ar[:N] = arrival[:N]
        states = np.empty((N + 1, ns))
        held = np.empty(N + 1)
        guard = np.empty(N)
        acc = np.empty(ns + 1)
        acc[:ns] = np.asarray(s0, float).reshape(-1)
        acc[ns] = float(held0)
        states[0] = acc[:ns]
        held[0] = acc[ns]
        _check_initial(acc[:ns], self.closed_loop.state_names, bound, t0)
        # zero-copy evaluation: CasADi reads and writes these arrays in place
        # (column-major (ns+1) x L result == row-major (L, ns+1) array)
        t_in, nu_in, ar_in = np.empty(L), np.empty(L), np.empty(L)
        out = np.empty((L, ns + 1))
        gd = np.empty(L)
        q = self._parameters(parameters)
        buf, evaluate = self.chunk_function.buffer()
        for i, arr in enumerate((acc, t_in, nu_in, ar_in) + ((q,) if q.size else ())):
            buf.set_arg(i, memoryview(arr))
        buf.set_res(0, memoryview(out))
        buf.set_res(1, memoryview(gd))
        for c in range(total // L):
            lo = c * L
            valid = min(L, N - lo)
            t_in[:] = tgrid[lo:lo + L]
            nu_in[:] = nu[lo:lo + L]
            ar_in[:] = ar[lo:lo + L]
            evaluate()
            block = out[:valid, :ns]
            bad = ~np.isfinite(block) | (np.abs(block) > bound)
            gbad = ~(gd[:valid] > 0)
            if bad.any() or gbad.any():
                self._raise(block.T, bad.T, gd[:valid], gbad, lo, t0, bound)
            states[lo + 1:lo + 1 + valid] = block
            held[lo + 1:lo + 1 + valid] = out[:valid, ns]
            guard[lo:lo + valid] = gd[:valid]
            acc[:] = out[valid - 1]
        return Trajectory(states, held, guard)

    def _raise(self, block, bad, gd, gbad, lo, t0, bound):
        cols_bad = np.flatnonzero(bad.any(axis=0))
        k_state = int(cols_bad[0]) if cols_bad.size else None
        g_nonpos = np.flatnonzero(gd <= 0)  # ĝ ≤ 0 met inside a step (NaN is not ≤ 0)
        k_guard = int(g_nonpos[0]) if g_nonpos.size else None
        names = self.closed_loop.state_names
        if k_guard is not None and (k_state is None or k_guard <= k_state):
            k = lo + k_guard
            raise SimulationDiverged(t0 + k * self.dt, "ghat", gd[k_guard], k, bound,
                                     "ĝ ≤ 0 at an RK4 stage; v = (...)/ĝ is undefined")
        if k_state is None:  # a NaN guard without a bad state cannot happen; be safe
            k_state = int(np.flatnonzero(gbad)[0])
            raise SimulationDiverged(t0 + (lo + k_state) * self.dt, "ghat", gd[k_state], lo + k_state, bound,
                                     "non-finite ĝ")
        row = int(np.flatnonzero(bad[:, k_state])[0])
        value = block[row, k_state]
        k = lo + k_state
        reason = "non-finite" if not np.isfinite(value) else f"|value| > divergence bound {bound:g}"
        raise SimulationDiverged(t0 + (k + 1) * self.dt, names[row], value, k, bound, reason)


def _check_initial(s0, names, bound, t0):
    bad = ~np.isfinite(s0) | (np.abs(s0) > bound)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SimulationDiverged(t0, names[i], s0[i], 0, bound, "initial state out of bounds")
