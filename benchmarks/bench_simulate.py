"""Benchmark: one 10 000-step trolley case-A run (T = 1 s, dt = 1e-4 s).

Compares, in one process,

1. fuzzyhinf (closed loop in CasADi SX, generated C with the C RK4 driver),
2. a plain NumPy RK4 loop of the same equations written out below (the
   baseline; the only NumPy copy of the closed loop in the project), and
3. python-control: ``control.nlsys`` + ``control.input_output_response`` on
   the same right-hand side (the CasADi ``rhs`` Function wrapped in a Python
   callback), with SciPy's RK45 on the same output grid -- adaptive, at a
   ladder of tolerances, and once held to the step dt
   (``first_step = max_step = dt``, the same 10 000 steps as fuzzyhinf).

Accuracy is measured for every run against a reference solution (fuzzyhinf's
RK4 at dt/4, whose error is 4^4 = 256 times smaller), so that the
python-control tolerance at which it is as accurate as fuzzyhinf can be read
off (work-precision comparison); the ratio at equal accuracy is interpolated
log-log between the two neighbouring tolerances of the ladder.

Prints the median wall time of repeated runs after a warm-up, the ratios,
the build + compile time (cold cache), the peak memory, and the time of a
ten-point sweep over lambda (which shares one compiled loop).

Run from the repository root::

    python benchmarks/bench_simulate.py [--repeat 5]
"""
from __future__ import annotations

import argparse
import cProfile
import math
import pstats
import resource
import tempfile
import time
import tracemalloc

import control
import numpy as np
from timing import median_time  # benchmarks/timing.py (scripts run from the repository root)

from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine.integrator import RK4Integrator
from fuzzyhinf.linear import compensation_matrix, state_feedback_matrix
from fuzzyhinf.simulation import clear_build_cache, simulate

DESIGN = "design/trolley.json"




# --- baseline: the trolley closed loop (error-form observer, case A) in NumPy -----------
# spec v2 defaults: θ_g regressor φ_g = L⁻¹(s)(ξ v) (its own filter bank), step projection
def numpy_rhs_factory(design):
    K = design.K_array
    K0 = design.observer_gain_array
    lam = float(design.lam)
    g1, g2 = float(design.gamma[0]), float(design.gamma[1])
    Mf, Mg, eps = design.M_f, design.M_g, design.epsilon
    PK = compensation_matrix(state_feedback_matrix(design.K), design.Q0) @ K0
    centres = [np.linspace(fi.lo, fi.hi, fi.sets) for fi in design.fuzzy_inputs]
    widths = [fi.width for fi in design.fuzzy_inputs]
    fil = control.tf2ss(control.tf([1.0], [1.0, float(design.alpha)]))
    Af, Bf, Cf = float(fil.A[0, 0]), float(fil.B[0, 0]), float(fil.C[0, 0])
    kp, km, fr = 10.0, 1.0, 200.0  # trolley k, m, f
    yd = float(design.reference.get("value", 1.0))
    M = 27

    def rhs(t, s):
        x, xh, u = s[0:2], s[2:4], s[4]
        thf, thg, zf, zg = s[5:5 + M], s[5 + M:5 + 2 * M], s[5 + 2 * M:5 + 3 * M], s[5 + 3 * M:5 + 4 * M]
        et1 = xh[0] - x[0]
        ehat = np.array([yd, 0.0]) - xh
        z = (xh[0], xh[1], u)
        w = []
        for j in range(3):
            a = -((z[j] - centres[j]) / widths[j]) ** 2
            e = np.exp(a - a.max())
            w.append(e / e.sum())
        xi = np.einsum("i,j,k->ijk", w[0], w[1], w[2]).ravel()
        fhat, ghat = thf @ xi, thg @ xi
        uh = -et1 / lam
        us = -PK @ ehat
        Ke = K @ ehat
        v = (-fhat + 0.0 + Ke - uh - us) / ghat
        dx = [x[1], -(kp / km) * x[0] - (fr / km) * x[1] + (kp / km) * u + (fr / km) * v]
        dxh = [xh[1] - K0[0] * et1, 0.0 + Ke - K0[1] * et1]
        xif = Cf * zf
        dz = Af * zf + Bf * xi
        phig = Cf * zg
        dzg = Af * zg + Bf * xi * v
        dthf = -g1 * et1 * xif
        if thf @ thf >= Mf ** 2 * (1 - 1e-12) and et1 * (thf @ xif) < 0:
            dthf = dthf + g1 * et1 * thf * (thf @ xif) / (thf @ thf)
        dthg = -g2 * et1 * phig
        if thg @ thg >= Mg ** 2 * (1 - 1e-12) and et1 * (thg @ phig) < 0:
            dthg = dthg + g2 * et1 * thg * (thg @ phig) / (thg @ thg)
        dthg = np.where((thg <= eps) & (dthg < 0), 0.0, dthg)
        return np.concatenate([dx, dxh, [v], dthf, dthg, dz, dzg])

    def project(s):
        """The step projection of spec v2 §6 on θ_f and θ_g."""
        thf, thg = s[5:5 + M], s[5 + M:5 + 2 * M]
        if np.linalg.norm(thf) > Mf:
            s[5:5 + M] = thf * (Mf / np.linalg.norm(thf))
        thg = np.maximum(thg, eps)
        if thg @ thg > Mg ** 2:
            b = np.full(M, eps)
            w = thg - b
            a, beta, c = w @ w, b @ w, b @ b - Mg ** 2
            root = np.sqrt(beta ** 2 - a * c)
            thg = b + (-c / (beta + root) if beta >= 0 else (root - beta) / a) * w
        s[5 + M:5 + 2 * M] = thg
        return s

    rhs.project = project

    return rhs


def numpy_rk4(rhs, s0, dt, N):
    out = np.empty((N + 1, s0.size))
    s = s0.copy()
    out[0] = s
    for k in range(N):
        t = k * dt
        k1 = rhs(t, s)
        k2 = rhs(t + dt / 2, s + dt / 2 * k1)
        k3 = rhs(t + dt / 2, s + dt / 2 * k2)
        k4 = rhs(t + dt, s + dt * k3)
        s = rhs.project(s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
        out[k + 1] = s
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions of the fuzzyhinf run (median)")
    ap.add_argument("--repeat-slow", type=int, default=3, help="timed repetitions of the baselines")
    args = ap.parse_args()

    design = load_design(DESIGN)
    N, dt = design.steps, design.dt

    # build + compile, cold cache
    with tempfile.TemporaryDirectory() as cache:
        t0 = t0_build = time.perf_counter()
        cl = ClosedLoop(design)
        t1 = time.perf_counter()
        RK4Integrator(cl, dt, chunk=1000, compile=True, cache=cache)
        t2 = time.perf_counter()
        t3 = time.perf_counter()
        RK4Integrator(cl, dt, chunk=1000, compile=True, cache=cache)  # warm cache: codegen + load only
        t4 = time.perf_counter()
    print(f"build SX closed loop: {t1 - t0:.3f} s; codegen + gcc + load (cold cache): {t2 - t1:.3f} s; "
          f"total {t2 - t0:.3f} s; warm-cache rebuild {t4 - t3:.3f} s")

    clear_build_cache()
    simulate(design, "A")  # warm-up (fills the process and disk caches)
    t_fz, res = median_time(lambda: simulate(design, "A"), args.repeat)
    tracemalloc.start()  # separately: tracemalloc slows Python down, so not during the timed runs
    simulate(design, "A")
    _, py_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss_fz = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    s0 = ClosedLoop(design).initial_state()
    integ_c = RK4Integrator(cl, dt, compile=True)
    t_int, _ = median_time(lambda: integ_c.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), design.x0[0]),
                           args.repeat)
    print(f"fuzzyhinf simulate ({res.backend}, flags {' '.join(integ_c.compile_flags or ())}): median {t_fz * 1e3:.1f} ms "
          f"(integrator alone {t_int * 1e3:.1f} ms, {t_int / N * 1e6:.2f} us/step)")
    print(f"  peak memory: process RSS {rss_fz:.0f} MB (ru_maxrss after the fuzzyhinf runs); "
          f"Python allocations (tracemalloc) {py_peak / 2 ** 20:.1f} MB")

    simulate(design, "A", compile=False)  # warm-up of the virtual-machine build
    t_vm, _ = median_time(lambda: simulate(design, "A", compile=False), args.repeat_slow, warmup=0)
    print(f"fuzzyhinf simulate in CasADi's virtual machine (compile=False): median {t_vm:.3f} s "
          f"({t_vm / t_fz:.1f}x the compiled call)")

    rhs = numpy_rhs_factory(design)
    t_np, traj_np = median_time(lambda: numpy_rk4(rhs, s0, dt, N), args.repeat_slow, warmup=0)
    states_c = integ_c.run(s0, 0.0, N, np.zeros(N + 1), np.ones(N + 1), design.x0[0]).states
    ref = np.column_stack([res.x, res.xhat, res.u, res.theta_f, res.theta_g, cl.block(states_c, "zf"),
                           cl.block(states_c, "zg")])
    print(f"NumPy RK4 loop: median {t_np:.3f} s; max |difference| to fuzzyhinf over the trajectory "
          f"{np.abs(traj_np - ref).max():.3e}")

    # reference solution: the same RK4 at dt/4 (error 256 times smaller than at dt)
    fine = simulate(design, "A", dt=dt / 4)
    y_ref = fine.y[::4]
    s_ref = np.column_stack([fine.x, fine.xhat, fine.u, fine.theta_f, fine.theta_g])[::4]
    s_fz = np.column_stack([res.x, res.xhat, res.u, res.theta_f, res.theta_g])
    err_fz = np.abs(res.y - y_ref).max()
    print(f"accuracy of fuzzyhinf (RK4, dt = {dt:g}) against RK4 at dt/4: max |y error| {err_fz:.2e}, "
          f"max |state error| {np.abs(s_fz - s_ref).max():.2e}")

    rhs_cas = cl.rhs
    p_meas = np.array([0.0, 1.0, 0.0])
    counter = {"n": 0}

    def updfcn(t, x, u, params):
        counter["n"] += 1
        return np.asarray(rhs_cas(t, x, p_meas)).ravel()

    sys = control.nlsys(updfcn, None, states=cl.state_size, inputs=0, outputs=cl.state_size, name="trolley")
    t_grid = dt * np.arange(N + 1)
    n_sref = s_ref.shape[1]

    def run_ct(**kwargs):
        counter["n"] = 0
        return control.input_output_response(sys, t_grid, 0, s0, solve_ivp_method="RK45", solve_ivp_kwargs=kwargs)

    ladder = [(1e-3, 1e-6), (1e-6, 1e-8), (1e-8, 1e-10), (1e-10, 1e-12), (1e-11, 1e-13), (1e-12, 1e-14)]
    rows = []
    print("python-control nlsys + input_output_response, adaptive RK45 (first row: SciPy's default tolerances):")
    for rtol, atol in ladder:
        t_ct, resp = median_time(lambda: run_ct(rtol=rtol, atol=atol), args.repeat_slow, warmup=0)
        states_ct = np.asarray(resp.states).T
        e_y = np.abs(states_ct[:, 0] - y_ref).max()
        e_s = np.abs(states_ct[:, :n_sref] - s_ref).max()
        rows.append((rtol, atol, counter["n"], t_ct, e_y, e_s))
        print(f"  rtol {rtol:5.0e} atol {atol:5.0e}: {counter['n']:5d} RHS calls, median {t_ct:.3f} s, "
              f"max |y error| {e_y:.2e}, max |state error| {e_s:.2e}; fuzzyhinf is {t_ct / t_fz:5.1f}x faster "
              f"(integrator alone {t_ct / t_int:5.1f}x)")
    # equal accuracy: interpolate log(time) against log(y error) between the neighbouring tolerances
    t_equal = None
    for (_, _, _, t_a, e_a, _), (_, _, _, t_b, e_b, _) in zip(rows, rows[1:]):
        if e_b <= err_fz <= e_a and e_a > e_b:
            w = (math.log(e_a) - math.log(err_fz)) / (math.log(e_a) - math.log(e_b))
            t_equal = math.exp((1 - w) * math.log(t_a) + w * math.log(t_b))
    if t_equal is not None:
        print(f"  at fuzzyhinf's accuracy (max |y error| {err_fz:.2e}, interpolated): {t_equal:.3f} s")
    calls_ct, t_ct = rows[2][2], rows[2][3]  # rtol 1e-8, for the per-call cost

    # where python-control's time goes (one profiled run at rtol 1e-8)
    prof = cProfile.Profile()
    prof.runcall(lambda: run_ct(rtol=1e-8, atol=1e-10))
    stats = pstats.Stats(prof).stats
    total = sum(v[2] for v in stats.values())  # tottime over all functions

    def cumulative(name):
        hits = [(v[1], v[3]) for k, v in stats.items() if k[2] == name]
        return (sum(h[0] for h in hits), sum(h[1] for h in hits)) if hits else (0, 0.0)

    n_u, t_u = cumulative("ufun")
    n_r, t_r = cumulative("updfcn")
    print(f"  profile of one run at rtol 1e-8 (cProfile, {total:.3f} s in all): python-control's input "
          f"interpolation ufun {t_u:.3f} s ({n_u} calls), the RHS callback {t_r:.3f} s ({n_r} calls), "
          f"the rest {total - t_u - t_r:.3f} s")

    # Same discretisation as fuzzyhinf: RK45 held to the step dt (first_step = max_step = dt),
    # so both integrate with 10 000 steps; timed once (it takes seconds).
    t_ctf, resp_f = median_time(lambda: run_ct(first_step=dt, max_step=dt, rtol=1e-8, atol=1e-10), 1, warmup=0)
    calls_ctf = counter["n"]
    y_ctf = np.asarray(resp_f.states)[0]
    print(f"python-control, RK45 held to the step dt ({calls_ctf} RHS calls): "
          f"{t_ctf:.3f} s; max |y error| {np.abs(y_ctf - y_ref).max():.2e}")

    # a sweep: ten values of λ share one build (λ is an input of the compiled loop, not a constant)
    lambdas = [0.005 * (k + 1) for k in range(10)]
    clear_build_cache()
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        for lam in lambdas:
            simulate(design.with_changes({"controller": {"lambda": lam}}), "A", cache=cache)
        t_sweep = time.perf_counter() - t0
    clear_build_cache()
    print(f"sweep over {len(lambdas)} values of lambda (cold disk cache, one build + compile shared): "
          f"{t_sweep:.2f} s in all; {len(lambdas)} separate cold builds alone would take "
          f"{len(lambdas) * (t2 - t0_build):.2f} s")

    print(f"per right-hand-side evaluation: fuzzyhinf {t_int / (4 * N) * 1e6:.2f} us "
          f"({cl.stage_signals_parametric.n_instructions()} SX instructions); python-control "
          f"{t_ct / calls_ct * 1e6:.0f} us (adaptive, rtol 1e-8), {t_ctf / calls_ctf * 1e6:.0f} us (held to dt)")

    print()
    print("speed-up of fuzzyhinf.simulate (whole call; integrator alone in brackets):")
    print(f"  vs NumPy RK4 loop:                          {t_np / t_fz:7.1f}x  ({t_np / t_int:.1f}x)")
    if t_equal is not None:
        print(f"  vs python-control at equal accuracy:        {t_equal / t_fz:7.1f}x  ({t_equal / t_int:.1f}x)")
    for rtol, _atol, _, t_c, e_y, _ in rows:
        print(f"  vs python-control, RK45 rtol {rtol:5.0e}:        {t_c / t_fz:7.1f}x  ({t_c / t_int:.1f}x)"
              f"  [y error {e_y:.1e} vs {err_fz:.1e}]")
    print(f"  vs python-control, RK45 held to dt:         {t_ctf / t_fz:7.1f}x  ({t_ctf / t_int:.1f}x)"
          "  [same step count]")
    print(f"peak RSS of the whole benchmark process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    assert math.isfinite(t_fz)


if __name__ == "__main__":
    main()
