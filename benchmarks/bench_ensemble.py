"""Benchmark: ensembles (issue #8) — fuzzyhinf.ensemble against sequential runs and a Numba kernel.

One process, every ratio measured in this one run:

1. The 100-run trolley case-A λ sweep (λ = linspace(0.005, 0.02, 100),
   ``design/trolley.json``, T = 1 s, dt = 1e-4 s: 10 000 RK4 steps a run),
   computed

   a. with ``fuzzyhinf.ensemble(design, runs, "A", signals=("y",), threads=2)``
      (when ``fuzzyhinf.ensemble`` exists), and with the engine it wraps
      alone: the parameter rows ``ClosedLoop.parameter_values(
      design.with_changes(...))`` and one ``RK4Integrator.run_batch`` call
      on 2 threads (timed with and without building the rows);
   b. with 100 sequential ``fuzzyhinf.simulate`` calls (one shared build);
   c. with a hand-written Numba kernel of the same closed loop —
      ``@numba.njit(parallel=True)``, ``prange`` over the runs on 2 threads,
      no fastmath — what a user would otherwise write.  It is the NumPy
      baseline of ``bench_simulate.py`` (the v2 law: θ_g regressor
      L⁻¹(ξ v) with its own filter bank, the step projection) ported to
      scalar loops in the operation order of the package's CasADi
      expressions (with CasADi's simplifications: ``x/δ`` becomes
      ``(1/δ)·x``, ``w·(1/Σ)`` becomes ``w/Σ``; plain sequential sums where
      NumPy's ``@`` sums pairwise, and libm's ``exp`` where NumPy has its
      own SIMD one), so that its y can be compared bit for bit with
      fuzzyhinf's.

   Prints each time (median of ``--repeat`` rounds after a warm-up, the
   methods interleaved within a round so that a load change on a shared
   machine touches them alike; Numba's compile time separately), the ratios ensemble / Numba (target ≤ 1.0) and
   sequential / ensemble (target ≥ 4), and the largest |difference| between
   the Numba y and fuzzyhinf's y (and whether the two are bitwise equal;
   ``exp`` of libm, of Numba and of NumPy are compared on the arguments the
   fuzzy basis meets).
2. 10 000 runs of the same sweep with T = 0.1 s (1000 steps a run, to keep
   the row affordable): ``ensemble`` in-process (threads=2) and on a
   2-worker Dask LocalCluster (``ensemble(..., workers=2)``, cluster start
   included); runs/s and the Dask overhead (ratio of the two times).  Skipped
   with a note while ``fuzzyhinf.ensemble`` / ``fuzzyhinf.scaleout`` are not
   there.

Needs numba (``pip install -e .[bench]``).  Run from the repository root::

    python benchmarks/bench_ensemble.py [--quick] [--repeat 3] [--runs 100] [--scale-runs 10000]

``--quick``: 20 runs, one timed repetition, 1000 runs in part 2.
"""
from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import importlib
import importlib.util
import math
import os
import statistics
import time

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - a message instead of a traceback
    raise SystemExit("bench_ensemble.py needs numba: pip install -e .[bench]  (or: pip install numba)") from None

from timing import median_time  # benchmarks/timing.py (scripts run from the repository root)

import fuzzyhinf
from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine import RK4Integrator
from fuzzyhinf.fuzzy import set_centres
from fuzzyhinf.linear import compensation_matrix, state_feedback_matrix
from fuzzyhinf.scenarios import build_scenario
from fuzzyhinf.simulation import simulate

DESIGN = "design/trolley.json"
THREADS = 2
SPHERE_TOLERANCE = 1e-12  # the package's band |θ|² ≥ M²(1 − tol) of the norm rule (closedloop.SPHERE_TOLERANCE)




def has_module(name: str) -> bool:
    return importlib.util.find_spec(name) is not None


# --- (c) the hand-written Numba kernel ---------------------------------------------------------
# Parameter row of one run (the kernel's own layout):
#   K1 K2 | K0_1 K0_2 | (P0K0)_1 (P0K0)_2 | λ γ1 γ2 M_f M_g ε | m k f | y_d
# State (113): x(2) x̂(2) u(1) θ_f(27) θ_g(27) z_f(27) z_g(27).
M_RULES = 27
STATE = 5 + 4 * M_RULES


@numba.njit(cache=False, inline="always")
def nb_memberships(z, centres, inv_width, mu, j):
    """Input j's normalised memberships into mu[3j:3j+3]: softmax of −((z−c)/δ)² (max subtracted)."""
    d0 = inv_width * (z - centres[j, 0])
    d1 = inv_width * (z - centres[j, 1])
    d2 = inv_width * (z - centres[j, 2])
    a0, a1, a2 = -(d0 * d0), -(d1 * d1), -(d2 * d2)
    amax = max(max(a0, a1), a2)
    e0, e1, e2 = math.exp(a0 - amax), math.exp(a1 - amax), math.exp(a2 - amax)
    total = (e0 + e1) + e2
    mu[3 * j], mu[3 * j + 1], mu[3 * j + 2] = e0 / total, e1 / total, e2 / total


@numba.njit(cache=False, inline="always")
def nb_basis(z0, z1, z2, centres, widths, xi, mu):
    """ξ(z): the memberships of the three inputs, then their grid product (first input slowest).

    In the order of the package's SX expressions after CasADi's simplifications: a division by the
    constant δ becomes a product with 1/δ, and ``w · (1/Σ)`` becomes ``w / Σ``.
    """
    nb_memberships(z0, centres, 1.0 / widths[0], mu, 0)
    nb_memberships(z1, centres, 1.0 / widths[1], mu, 1)
    nb_memberships(z2, centres, 1.0 / widths[2], mu, 2)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                xi[9 * i + 3 * j + k] = (mu[i] * mu[3 + j]) * mu[6 + k]


@numba.njit(cache=False, inline="always")
def nb_norm_rule(theta, off, rate, reg, bound, out, out_off, tol):
    """Wang's norm rule: ``(−rate)·reg + coef·θ``, coef ≠ 0 only on the sphere (|θ|² ≥ M²(1 − tol)) with
    the law outward."""
    norm2 = theta[off] * theta[off]
    along = theta[off] * reg[0]
    for i in range(1, M_RULES):
        norm2 += theta[off + i] * theta[off + i]
        along += theta[off + i] * reg[i]
    coef = 0.0
    ra = rate * along
    if norm2 >= (bound * bound) * (1.0 - tol) and ra < 0:
        coef = ra / max(norm2, 1e-300)
    for i in range(M_RULES):
        out[out_off + i] = (-rate) * reg[i] + coef * theta[off + i]


@numba.njit(cache=False, inline="always")
def nb_stage(s, par, centres, widths, af, bf, cf, ds, xi, xif, phig, mu):
    """ds = the closed loop's right-hand side at s (case A, error-form observer, v2 law); returns ĝ."""
    M = M_RULES
    x0, x1, xh0, xh1, u = s[0], s[1], s[2], s[3], s[4]
    lam, g1, g2, Mf, Mg, eps = par[6], par[7], par[8], par[9], par[10], par[11]
    pm, pk, pf, yd = par[12], par[13], par[14], par[15]
    nb_basis(xh0, xh1, u, centres, widths, xi, mu)
    fhat = s[5] * xi[0]
    ghat = s[5 + M] * xi[0]
    for i in range(1, M):
        fhat += s[5 + i] * xi[i]
        ghat += s[5 + M + i] * xi[i]
    et1 = xh0 - x0  # y_m = x1 + ν, ν = 0
    e0, e1 = yd - xh0, -xh1
    kte = par[0] * e0 + par[1] * e1
    uh = (-et1) / lam
    us = -(par[4] * e0 + par[5] * e1)
    v = (((-fhat + kte) - uh) - us) / ghat if ghat > 0 else np.nan
    ds[0] = x1
    ds[1] = (((-(pk / pm)) * x0 - (pf / pm) * x1) + (pk / pm) * u) + (pf / pm) * v
    ds[2] = xh1 - par[2] * et1
    ds[3] = kte - par[3] * et1
    ds[4] = v
    for i in range(M):
        zf, zg = s[5 + 2 * M + i], s[5 + 3 * M + i]
        xif[i] = cf * zf
        phig[i] = cf * zg
        ds[5 + 2 * M + i] = af * zf + bf * xi[i]
        ds[5 + 3 * M + i] = af * zg + bf * (xi[i] * v)
    nb_norm_rule(s, 5, g1 * et1, xif, Mf, ds, 5, SPHERE_TOLERANCE)
    nb_norm_rule(s, 5 + M, g2 * et1, phig, Mg, ds, 5 + M, SPHERE_TOLERANCE)
    for i in range(M):  # ε rule on every θ_g entry
        j = 5 + M + i
        if not (s[j] > eps or ds[j] >= 0):
            ds[j] = 0.0
    return ghat


@numba.njit(cache=False, inline="always")
def nb_project(s, par):
    """The step projection of spec v2 §6: θ_f onto |θ_f| ≤ M_f; θ_g floored at ε, then onto |θ_g| ≤ M_g."""
    M = M_RULES
    Mf, Mg, eps = par[9], par[10], par[11]
    n2 = s[5] * s[5]
    for i in range(1, M):
        n2 += s[5 + i] * s[5 + i]
    nf = math.sqrt(n2)
    if nf > Mf:
        scale = Mf / nf
        for i in range(M):
            s[5 + i] = s[5 + i] * scale
    a = beta = bb = ff = 0.0
    for i in range(M):
        fl = max(s[5 + M + i], eps)
        s[5 + M + i] = fl
        w = fl - eps
        if i == 0:
            a, beta, bb, ff = w * w, eps * w, eps * eps, fl * fl
        else:
            a, beta, bb, ff = a + w * w, beta + eps * w, bb + eps * eps, ff + fl * fl
    if ff > Mg * Mg:
        c = bb - Mg * Mg
        root = math.sqrt(beta * beta - a * c)
        r = -c / (beta + root) if beta >= 0 else (root - beta) / max(a, 1e-300)
        for i in range(M):
            s[5 + M + i] = eps + r * (s[5 + M + i] - eps)


@numba.njit(cache=False)
def nb_run(s0, par, N, dt, bound, centres, widths, af, bf, cf, y, final):
    """One run: N RK4 steps (the driver's order of operations), y on the grid, NaN after a divergence."""
    n = s0.size
    cur = s0.copy()
    # this thread's own copies: arrays shared between threads would have their reference counts
    # updated (atomically) at every call of the stage, from both threads
    par, centres, widths = par.copy(), centres.copy(), widths.copy()
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tmp, acc = np.empty(n), np.empty(n)
    xi, xif, phig, mu = np.empty(M_RULES), np.empty(M_RULES), np.empty(M_RULES), np.empty(9)
    h2, h6 = dt / 2, dt / 6
    diverged = False
    for k in range(N):
        y[k] = cur[0]
        g = nb_stage(cur, par, centres, widths, af, bf, cf, k1, xi, xif, phig, mu)
        for i in range(n):
            tmp[i] = cur[i] + h2 * k1[i]
        g = min(g, nb_stage(tmp, par, centres, widths, af, bf, cf, k2, xi, xif, phig, mu))
        for i in range(n):
            acc[i] = k1[i] + 2.0 * k2[i]
            tmp[i] = cur[i] + h2 * k2[i]
        g = min(g, nb_stage(tmp, par, centres, widths, af, bf, cf, k3, xi, xif, phig, mu))
        for i in range(n):
            acc[i] = acc[i] + 2.0 * k3[i]
            tmp[i] = cur[i] + dt * k3[i]
        g = min(g, nb_stage(tmp, par, centres, widths, af, bf, cf, k4, xi, xif, phig, mu))
        bad = not (g > 0)
        for i in range(n):
            cur[i] = cur[i] + h6 * (acc[i] + k4[i])
        nb_project(cur, par)
        for i in range(n):
            bad = bad or not (abs(cur[i]) <= bound)
        if bad:
            y[k + 1:] = np.nan
            diverged = True
            break
    if not diverged:
        y[N] = cur[0]
    final[:] = cur


@numba.njit(cache=False, inline="always")
def nb_stage_v1(s, par, centres, widths, af, bf, cf, ds, xi, xif, mu):
    """:func:`nb_stage` with the v1 θ_g law (``adaptation.g_regressor = "spec"``): one shared filter bank,
    θ_g' = −γ2 ẽ1 v ξ_f' (state (x, x̂, u, θ_f, θ_g, z_f), 86 entries); returns ĝ."""
    M = M_RULES
    x0, x1, xh0, xh1, u = s[0], s[1], s[2], s[3], s[4]
    lam, g1, g2, Mf, Mg, eps = par[6], par[7], par[8], par[9], par[10], par[11]
    pm, pk, pf, yd = par[12], par[13], par[14], par[15]
    nb_basis(xh0, xh1, u, centres, widths, xi, mu)
    fhat = s[5] * xi[0]
    ghat = s[5 + M] * xi[0]
    for i in range(1, M):
        fhat += s[5 + i] * xi[i]
        ghat += s[5 + M + i] * xi[i]
    et1 = xh0 - x0
    e0, e1 = yd - xh0, -xh1
    kte = par[0] * e0 + par[1] * e1
    uh = (-et1) / lam
    us = -(par[4] * e0 + par[5] * e1)
    v = (((-fhat + kte) - uh) - us) / ghat if ghat > 0 else np.nan
    ds[0] = x1
    ds[1] = (((-(pk / pm)) * x0 - (pf / pm) * x1) + (pk / pm) * u) + (pf / pm) * v
    ds[2] = xh1 - par[2] * et1
    ds[3] = kte - par[3] * et1
    ds[4] = v
    for i in range(M):
        zf = s[5 + 2 * M + i]
        xif[i] = cf * zf
        ds[5 + 2 * M + i] = af * zf + bf * xi[i]
    nb_norm_rule(s, 5, g1 * et1, xif, Mf, ds, 5, 0.0)  # v1: the literal rule, |θ|² ≥ M²
    nb_norm_rule(s, 5 + M, (g2 * et1) * v, xif, Mg, ds, 5 + M, 0.0)
    for i in range(M):
        j = 5 + M + i
        if not (s[j] > eps or ds[j] >= 0):
            ds[j] = 0.0
    return ghat


@numba.njit(cache=False)
def nb_run_v1(s0, par, N, dt, bound, centres, widths, af, bf, cf, y, final):
    """:func:`nb_run` with the v1 laws: the v1 θ_g regressor (:func:`nb_stage_v1`), no step projection."""
    n = s0.size
    cur = s0.copy()
    par, centres, widths = par.copy(), centres.copy(), widths.copy()
    k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    tmp, acc = np.empty(n), np.empty(n)
    xi, xif, mu = np.empty(M_RULES), np.empty(M_RULES), np.empty(9)
    h2, h6 = dt / 2, dt / 6
    diverged = False
    for k in range(N):
        y[k] = cur[0]
        g = nb_stage_v1(cur, par, centres, widths, af, bf, cf, k1, xi, xif, mu)
        for i in range(n):
            tmp[i] = cur[i] + h2 * k1[i]
        g = min(g, nb_stage_v1(tmp, par, centres, widths, af, bf, cf, k2, xi, xif, mu))
        for i in range(n):
            acc[i] = k1[i] + 2.0 * k2[i]
            tmp[i] = cur[i] + h2 * k2[i]
        g = min(g, nb_stage_v1(tmp, par, centres, widths, af, bf, cf, k3, xi, xif, mu))
        for i in range(n):
            acc[i] = acc[i] + 2.0 * k3[i]
            tmp[i] = cur[i] + dt * k3[i]
        g = min(g, nb_stage_v1(tmp, par, centres, widths, af, bf, cf, k4, xi, xif, mu))
        bad = not (g > 0)
        for i in range(n):
            cur[i] = cur[i] + h6 * (acc[i] + k4[i])
            bad = bad or not (abs(cur[i]) <= bound)
        if bad:
            y[k + 1:] = np.nan
            diverged = True
            break
    if not diverged:
        y[N] = cur[0]
    final[:] = cur


@numba.njit(parallel=True, cache=False)
def nb_ensemble(s0, pars, N, dt, bound, centres, widths, af, bf, cf):
    """R runs (one per row of ``pars``) over ``prange``; returns y (R, N+1) and the final states (R, 113)."""
    R = pars.shape[0]
    y = np.empty((R, N + 1))
    final = np.empty((R, s0.size))
    for r in numba.prange(R):
        nb_run(s0, pars[r], N, dt, bound, centres, widths, af, bf, cf, y[r], final[r])
    return y, final


def numba_inputs(design, lambdas):
    """The kernel's arguments for a λ sweep of ``design``: its own parameter rows, written from the design."""
    pk = compensation_matrix(state_feedback_matrix(design.K), design.Q0) @ design.observer_gain_array
    plant = {"m": 1.0, "k": 10.0, "f": 200.0, **design.plant_params}
    row = np.concatenate([design.K_array, design.observer_gain_array, pk,
                          [0.0, design.gamma[0], design.gamma[1], design.M_f, design.M_g, design.epsilon,
                           plant["m"], plant["k"], plant["f"], design.reference.get("value", 1.0)]]).astype(float)
    pars = np.tile(row, (len(lambdas), 1))
    pars[:, 6] = lambdas
    centres = np.array([set_centres(fi) for fi in design.fuzzy_inputs])
    widths = np.array([float(fi.width) for fi in design.fuzzy_inputs])
    af, bf, cf = -float(design.alpha), 1.0, 1.0  # 1/(s + α): z' = −α z + ξ, output z
    s0 = np.concatenate([design.x0, design.xhat0, design.u0, np.full(M_RULES, float(design.theta_f0)),
                         np.full(M_RULES, float(design.theta_g0)), np.zeros(2 * M_RULES)]).astype(float)
    return (s0, pars, design.steps, design.dt, float(design.divergence_bound), centres, widths,
            af, bf, cf)


def numba_sweep(inputs):
    """Run the Numba kernel on ``THREADS`` threads; y (R, N+1) and final states."""
    numba.set_num_threads(THREADS)
    return nb_ensemble(*inputs)


def numba_compile_time(inputs) -> float:
    """Seconds of the first call (type inference + LLVM of the whole kernel), on a 2-run, 1-step input."""
    s0, pars, _, *rest = inputs
    t0 = time.perf_counter()
    numba_sweep((s0, pars[:2], 1, *rest))
    return time.perf_counter() - t0


# --- (a) fuzzyhinf: ensemble() and the engine it wraps -----------------------------------------
def lambda_runs(lambdas) -> list:
    return [{"controller.lambda": float(lam)} for lam in lambdas]


def engine_setup(design):
    """The case-A closed loop of ``design`` and its compiled integrator (built once, outside the timings)."""
    scenario = build_scenario(design, "A")
    run_design = scenario.apply_to_design(design)
    cl = ClosedLoop(run_design, scenario)
    return cl, RK4Integrator(cl, run_design.dt, compile=True, lanes=True), run_design  # as ensemble builds it


def engine_rows(cl, design, lambdas) -> np.ndarray:
    """Parameter rows q (R, nq): ``parameter_values(design.with_changes(...))`` per λ."""
    return np.stack([cl.parameter_values(design.with_changes({"controller": {"lambda": float(lam)}}))
                     for lam in lambdas])


def engine_batch(cl, integ, design, q):
    """One ``run_batch`` call over the rows q on ``THREADS`` threads (case A: no noise, every sample arrives)."""
    N, R = design.steps, q.shape[0]
    s0 = np.tile(cl.initial_state(design), (R, 1))
    return integ.run_batch(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), float(design.x0[0]),
                           bound=design.divergence_bound, parameters=q, signals=("y",), threads=THREADS)


def ensemble_function():
    """``fuzzyhinf.ensemble`` (None in a checkout that does not have it)."""
    return getattr(fuzzyhinf, "ensemble", None)


def ensemble_sweep(design, lambdas, threads=THREADS, **options):
    return ensemble_function()(design, lambda_runs(lambdas), "A", signals=("y",), threads=threads,
                               progress=False, **options)


def sequential_sweep(design, lambdas) -> list:
    """(b) ``simulate`` once per λ (the process memo shares one build)."""
    return [simulate(design.with_changes({"controller": {"lambda": float(lam)}}), "A") for lam in lambdas]


# --- the exp check -------------------------------------------------------------------------------
@numba.njit(cache=False)
def nb_exp(a):
    out = np.empty_like(a)
    for i in range(a.size):
        out[i] = math.exp(a[i])
    return out


def exp_differences(count: int = 1_000_000) -> dict:
    """How often Numba's and NumPy's exp differ from the C library's on arguments in [−40, 0] (the basis)."""
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.exp.restype, libm.exp.argtypes = ctypes.c_double, [ctypes.c_double]
    a = -40.0 * np.random.default_rng(0).random(count)
    sub = a[:20_000]  # ctypes is slow: a subset for libm
    ref = np.array([libm.exp(x) for x in sub])
    return {"numba_vs_libm": int(np.count_nonzero(nb_exp(sub) != ref)), "numpy_vs_libm":
            int(np.count_nonzero(np.exp(sub) != ref)), "checked": sub.size,
            "numba_vs_numpy": int(np.count_nonzero(nb_exp(a) != np.exp(a))), "checked_numpy": a.size}


# --- report --------------------------------------------------------------------------------------
def compare(name: str, y, y_ref) -> None:
    diff = np.abs(np.asarray(y) - np.asarray(y_ref))
    print(f"  {name}: max |Δy| = {np.nanmax(diff):.3e}, bitwise equal: {np.array_equal(y, y_ref)}")


def row(label: str, seconds: float, runs: int, extra: str = "") -> None:
    print(f"  {label:<44s} {seconds:8.3f} s  ({seconds / runs * 1e3:6.2f} ms/run, {runs / seconds:8.0f} runs/s)"
          f"{extra}")


def timed_rounds(funs: dict, repeat: int) -> tuple[dict, dict]:
    """Median seconds of each function and its last result: one warm-up each, then ``repeat`` rounds
    that call every function once in turn (interleaved, so a load change on the shared machine
    touches every row alike)."""
    out = {name: fun() for name, fun in funs.items()}
    times = {name: [] for name in funs}
    for _ in range(repeat):
        for name, fun in funs.items():
            t0 = time.perf_counter()
            out[name] = fun()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(t) for name, t in times.items()}, out


def part1(design, runs: int, repeat: int) -> None:
    """The λ sweep three ways (see the module docstring), times, ratios and the bitwise check."""
    lambdas = np.linspace(0.005, 0.02, runs)
    print(f"1. trolley case A, λ sweep, {runs} runs, T = {design.T:g} s, dt = {design.dt:g} s "
          f"({design.steps} steps a run); {THREADS} threads; median of {repeat} interleaved rounds "
          "after a warm-up")
    cl, integ, run_design = engine_setup(design)
    inputs = numba_inputs(design, lambdas)
    t_compile = numba_compile_time(inputs)
    q = engine_rows(cl, run_design, lambdas)
    funs = {"q rows": lambda: engine_rows(cl, run_design, lambdas),
            "run_batch": lambda: engine_batch(cl, integ, run_design, q),
            "sequential": lambda: sequential_sweep(design, lambdas),
            "numba": lambda: numba_sweep(inputs)}
    if ensemble_function() is not None:
        funs["ensemble"] = lambda: ensemble_sweep(design, lambdas)
    times, out = timed_rounds(funs, repeat)
    times["engine"] = times["q rows"] + times["run_batch"]
    if "ensemble" in times:
        row("fuzzyhinf.ensemble(threads=2)", times["ensemble"], runs)
    else:
        print("  fuzzyhinf.ensemble: not there yet (fuzzyhinf/ensemble.py) -- the engine row stands in for it")
    row("engine alone: q rows + run_batch(threads=2)", times["engine"], runs,
        f"  [q rows {times['q rows'] * 1e3:.1f} ms, run_batch {times['run_batch'] * 1e3:.1f} ms]")
    row("sequential simulate() x R", times["sequential"], runs)
    row(f"Numba prange kernel ({numba.get_num_threads()} threads)", times["numba"], runs,
        f"  [compile, first call: {t_compile:.2f} s]")
    print_agreement(out)
    print_ratios(times, runs)


def print_agreement(out: dict) -> None:
    """Every y against the sequential ``simulate`` runs; Numba's final states against run_batch's; exp."""
    y_ref = np.stack([res.y for res in out["sequential"]])
    y_nb, final_nb = out["numba"]
    print("  agreement with the sequential simulate() runs (y, all runs, whole grid):")
    if "ensemble" in out:
        compare("ensemble.signal('y')", out["ensemble"].signal("y"), y_ref)
    compare("run_batch y", out["run_batch"].signals["y"], y_ref)
    compare("Numba y", y_nb, y_ref)
    compare("Numba final states (113) vs run_batch's", final_nb, out["run_batch"].final_states)
    ex = exp_differences()
    print(f"  exp: Numba vs libm differ on {ex['numba_vs_libm']} of {ex['checked']} arguments in [-40, 0], "
          f"NumPy vs libm on {ex['numpy_vs_libm']}; Numba vs NumPy on {ex['numba_vs_numpy']} of "
          f"{ex['checked_numpy']}")


def print_ratios(times: dict, runs: int) -> None:
    fast = "ensemble" if "ensemble" in times else "engine"
    label = "ensemble" if "ensemble" in times else "engine (stand-in for ensemble)"
    print(f"  ratio {label} / Numba:      {times[fast] / times['numba']:6.2f}   (target <= 1.0)")
    print(f"  ratio sequential / {label}: {times['sequential'] / times[fast]:6.2f}   (target >= 4)")
    if "ensemble" in times:
        print(f"  ratio ensemble / engine alone: {times['ensemble'] / times['engine']:6.2f}; ensemble / a bare "
              f"run_batch(signals=('y',)) of the same rows: {times['ensemble'] / times['run_batch']:6.2f} (the "
              "ensemble adds its rows, draws and table, and the §9 metrics its batch threads compute; its Python "
              "part alone: benchmarks/bench_overhead.py)")
    print(f"  ratio engine / Numba: {times['engine'] / times['numba']:6.2f};  run_batch alone / Numba: "
          f"{times['run_batch'] / times['numba']:6.2f}")


def part2(design, runs: int, repeat: int) -> None:
    """``runs`` runs with T = 0.1 s in-process and on a 2-worker LocalCluster: runs/s, Dask overhead."""
    short = design.with_changes({"simulation": {"T": 0.1}})
    lambdas = np.linspace(0.005, 0.02, runs)
    print(f"2. {runs} runs, T = 0.1 s ({short.steps} steps a run, shortened to keep the row affordable); "
          f"median of {repeat}")
    inputs = numba_inputs(short, lambdas)
    numba_sweep(numba_inputs(short, lambdas[:10]))  # warm-ups on 10 runs (the builds are shared)
    t_nb, _ = median_time(lambda: numba_sweep(inputs), repeat, warmup=0)
    row(f"Numba prange kernel ({THREADS} threads)", t_nb, runs)
    if ensemble_function() is None:
        cl, integ, run_design = engine_setup(short)
        t_eng, _ = median_time(lambda: engine_batch(cl, integ, run_design, engine_rows(cl, run_design, lambdas)),
                               repeat)
        row("engine alone: q rows + run_batch(threads=2)", t_eng, runs)
        print("  fuzzyhinf.ensemble not there yet: in-process ensemble and Dask rows skipped")
        return
    ensemble_sweep(short, lambdas[:10])
    t_in, local = median_time(lambda: ensemble_sweep(short, lambdas), repeat, warmup=0)
    row("ensemble, in-process (threads=2)", t_in, runs)
    if not has_module("fuzzyhinf.scaleout"):
        print("  Dask row skipped: fuzzyhinf/scaleout.py is not there yet")
        return
    # each call starts and closes its LocalCluster; 2 workers x 1 thread each = the 2 cores
    try:
        t_dask, remote = median_time(lambda: ensemble_sweep(short, lambdas, threads=1, workers=2), repeat,
                                     warmup=0)
    except Exception as exc:  # a benchmark row, not a test: say what failed and go on
        print(f"  Dask row failed: {type(exc).__name__}: {exc}")
        return
    row("ensemble, LocalCluster 2 workers x 1 thread", t_dask, runs, "  [cluster start included]")
    print(f"  Dask overhead: LocalCluster / in-process = {t_dask / t_in:.2f}  ({t_dask - t_in:.2f} s more); "
          f"y equal to the in-process ensemble's: {np.array_equal(remote.signal('y'), local.signal('y'))}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="20 runs, 1 repetition, 1000 runs in part 2")
    ap.add_argument("--repeat", type=int, default=None, help="timed repetitions (median; default 3, quick 1)")
    ap.add_argument("--runs", type=int, default=None, help="runs of the λ sweep (default 100, quick 20)")
    ap.add_argument("--scale-runs", type=int, default=None, help="runs of part 2 (default 10000, quick 1000)")
    args = ap.parse_args()
    repeat = args.repeat or (1 if args.quick else 3)
    runs = args.runs or (20 if args.quick else 100)
    scale = args.scale_runs or (1000 if args.quick else 10_000)
    design = load_design(DESIGN)
    print(f"bench_ensemble{' --quick' if args.quick else ''}: os.cpu_count() = {os.cpu_count()}, "
          f"numba {numba.__version__}, numpy {np.__version__}, load average {os.getloadavg()[0]:.2f}")
    part1(design, runs, repeat)
    print(f"  (Numba threading layer: {numba.threading_layer()})")
    part2(design, scale, repeat)
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (1 min)")


if __name__ == "__main__":
    main()
