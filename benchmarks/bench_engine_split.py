"""Benchmark: where a single trolley run goes, against a constant-folded Numba kernel (issue #30, item 4).

The Numba kernels of ``bench_ensemble.py`` take the design's values as run-time
arguments; :func:`folded_kernel` compiles the same loop with the design's values
(gains, bounds, plant, fuzzy sets, filter, dt, divergence bound) as compile-time
constants — closure constants, which Numba freezes and LLVM folds — what a user
writes for one design.  Numba's loop vectoriser is on (its default, as users run
it).  Its y equals ``fuzzyhinf.simulate(design, "A").y`` bit for bit (checked).

Probes, at T = 0.1, 1 and 5 s (1 000, 10 000 and 50 000 RK4 steps; v2 defaults,
case A), each the median of ``--repeat`` interleaved rounds of the calling
thread's CPU time (``time.thread_time``: another process on the machine slows
neither side alone):

``folded``, ``numba``
    the constant-folded and the run-time Numba kernels (y on the grid);
``stage``
    ``run_batch`` of one run keeping nothing (the RK4 steps alone, the driver loop included);
``run``
    ``RK4Integrator.run(..., signals=True, metrics=True)``: what ``simulate`` asks
    of the engine (the trajectory, 18 signals, the §9 metrics, fresh arrays);
``simulate``
    the whole ``fuzzyhinf.simulate(design_T, "A")`` call, T in the design;
``keyword``
    ``fuzzyhinf.simulate(design, "A", T=T)``, T as a keyword;
``percall``
    ``RK4Integrator.run`` of one step (the fixed cost of a call: arguments, the job, the arrays),
    interleaved with the others (cold caches), and 300 calls back to back (warm, ``per call, warm``);
``few``, ``reuse`` (revisions that have them)
    ``simulate(..., outputs=("y", "yd", "u", "v"))``, and ``RK4Integrator.run(..., out=previous)``;
``kw T new``, ``kw alpha new``, ``kw lam new``, ``kw gamma new``
    the keyword with a new value every call (:func:`keyword_probes`).

``--keywords`` runs the keyword probes alone (no Numba needed; issue #30
item 3: ``simulate(d, 'A', T=…)`` ≤ 1.05× the run with T in the file, for a
new value each call), at T = 0.01, 0.1 and 1 s, each keyword against the same run
with the value in the file, interleaved in every round; it prints per probe
the median ms, the median over rounds of the ratio to the file's run within
the round (the probes in a shuffled order in every round, each after a
``gc.collect()``: none pays for the garbage of the one before), the ratio of
the fastest rounds and the extra ms.  A revision
without the keywords ``alpha``, ``lam``, ``gamma`` is probed the way a
caller had to do it there: ``simulate(design.with_changes(...), "A")``
(marked ``design`` in the output).

The split printed: stage = ``stage``; storage = ``run − stage``; Python =
``simulate − run``; keyword = ``keyword − simulate``; per call = ``percall``;
from the median rounds and from the fastest rounds (on a shared machine the
other tenants can only add CPU time: the fastest round is the least disturbed).
And the 100-run λ sweep, ``fuzzyhinf.ensemble`` on 2 threads against the
Numba ``prange`` kernel on 2 threads (process CPU time, medians of rounds).

``--before REV [--after REV]`` runs the probes of each revision (exported with
``git archive``; the probe imports that revision's fuzzyhinf, this checkout's
kernels) in ``--processes`` fresh processes per revision, the revisions
alternating, and prints per revision the median over its processes of each
ratio (each ratio measured within one process).  Needs numba (``pip install
-e .[bench]``, or a venv of its own).  Run from the repository root::

    python benchmarks/bench_engine_split.py [--repeat 9]
    python benchmarks/bench_engine_split.py --before 3afa7c0 --after HEAD [--processes 3]
    python benchmarks/bench_engine_split.py --keywords --before 3f8dea9 --after HEAD [--processes 3]
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
HORIZONS = (0.1, 1.0, 5.0)


def folded_kernel(design, v1: bool = False):
    """The trolley loop of ``bench_ensemble`` with ``design``'s values as compile-time constants.

    Returns ``run(s0, N, y, final)``: N RK4 steps from s0, y on the grid (NaN after a divergence).
    """
    import bench_ensemble as be
    import numba

    s0, pars, _, dt, bound, centres, widths, af, bf, cf = be.numba_inputs(design, [float(design.lam)])
    PAR = tuple(float(x) for x in pars[0])  # a tuple and arrays in the closure: frozen, folded by LLVM
    CEN, WID = centres.copy(), widths.copy()
    AF, BF, CF, DT, BOUND, M = float(af), float(bf), float(cf), float(dt), float(bound), be.M_RULES
    project = be.nb_project

    @numba.njit(cache=False, inline="always")
    def stage_v1(s, par, cen, wid, af, bf, cf, ds, xi, xif, phig, mu):  # the v2 stage's arguments
        return be.nb_stage_v1(s, par, cen, wid, af, bf, cf, ds, xi, xif, mu)

    stage = stage_v1 if v1 else be.nb_stage

    @numba.njit(cache=False)
    def run(s0, N, y, final):
        n = s0.size
        cur = s0.copy()
        k1, k2, k3, k4 = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        tmp, acc = np.empty(n), np.empty(n)
        xi, xif, phig, mu = np.empty(M), np.empty(M), np.empty(M), np.empty(9)
        h2, h6 = DT / 2, DT / 6
        diverged = False
        for k in range(N):
            y[k] = cur[0]
            g = stage(cur, PAR, CEN, WID, AF, BF, CF, k1, xi, xif, phig, mu)
            for i in range(n):
                tmp[i] = cur[i] + h2 * k1[i]
            g = min(g, stage(tmp, PAR, CEN, WID, AF, BF, CF, k2, xi, xif, phig, mu))
            for i in range(n):
                acc[i] = k1[i] + 2.0 * k2[i]
                tmp[i] = cur[i] + h2 * k2[i]
            g = min(g, stage(tmp, PAR, CEN, WID, AF, BF, CF, k3, xi, xif, phig, mu))
            for i in range(n):
                acc[i] = acc[i] + 2.0 * k3[i]
                tmp[i] = cur[i] + DT * k3[i]
            g = min(g, stage(tmp, PAR, CEN, WID, AF, BF, CF, k4, xi, xif, phig, mu))
            bad = not (g > 0)
            for i in range(n):
                cur[i] = cur[i] + h6 * (acc[i] + k4[i])
            if not v1:
                project(cur, PAR)
            for i in range(n):
                bad = bad or not (abs(cur[i]) <= BOUND)
            if bad:
                y[k + 1:] = np.nan
                diverged = True
                break
        if not diverged:
            y[N] = cur[0]
        final[:] = cur

    return run, (s0[:5 + 3 * M] if v1 else s0)


def interleaved(funs: dict, repeat: int, clock=time.thread_time, stat=statistics.median) -> dict:
    """``stat`` (the median) of the seconds of each function over ``repeat`` rounds, the functions
    interleaved in every round."""
    for f in funs.values():
        f()
    samples: dict = {k: [] for k in funs}
    for _ in range(repeat):
        for k, f in funs.items():
            t = clock()
            f()
            samples[k].append(clock() - t)
    return {k: stat(v) for k, v in samples.items()}


def back_to_back(fun, calls: int = 300) -> float:
    """Median thread CPU seconds of ``calls`` calls of ``fun`` one after the other (warm caches)."""
    fun()
    samples = []
    for _ in range(calls):
        t = time.thread_time()
        fun()
        samples.append(time.thread_time() - t)
    return statistics.median(samples)


def keyword_probes(design, T: float) -> dict:
    """``simulate`` at horizon T with values in the file (``file``, and ``file D`` for case D) and with each
    run-time keyword given a new value every call (``kw ... new``; ``kw T same`` repeats one value).

    Each new value keeps the number of steps (a relative change below 1e-7).  Without a keyword ``alpha``,
    ``lam`` or ``gamma`` (an older revision) its probe makes the design of the value instead, as a caller
    had to (``simulate(design.with_changes(...), "A")``).
    """
    import inspect
    import itertools

    import fuzzyhinf

    simulate = fuzzyhinf.simulate
    dT = design.with_changes({"simulation": {"T": T}})
    count = itertools.count(1)

    def tiny() -> float:
        return 1 + (next(count) % 100_000) * 1e-12

    keywords = inspect.signature(simulate).parameters

    def controller(name, path, value):
        if name in keywords:
            return lambda: simulate(dT, "A", **{name: value()})
        return lambda: simulate(dT.with_changes({"controller": {path: value()}}), "A")

    alpha, lam, gamma = float(dT.alpha), float(dT.lam), [float(g) for g in dT.gamma]
    return {
        "file": lambda: simulate(dT, "A"),
        "kw T same": lambda: simulate(design, "A", T=T),
        "kw T new": lambda: simulate(design, "A", T=T * tiny()),
        "kw dt new": lambda: simulate(dT, "A", dt=dT.dt * tiny()),
        "kw bound new": lambda: simulate(dT, "A", divergence_bound=dT.divergence_bound * tiny()),
        "kw alpha new": controller("alpha", "alpha", lambda: alpha * tiny()),
        "kw lam new": controller("lam", "lambda", lambda: lam * tiny()),
        "kw gamma new": controller("gamma", "gamma", lambda: [gamma[0] * tiny(), gamma[1]]),
        "kw seed new": lambda: simulate(dT, "A", seed=next(count)),
        "file D": lambda: simulate(dT, "D", seed=1),
        "kw seed new D": lambda: simulate(dT, "D", seed=next(count)),
        "kw T new D": lambda: simulate(design, "D", seed=1, T=T * tiny()),
    }


def keyword_rounds(design, T: float, repeat: int) -> dict:
    """The keyword probes at horizon T over ``repeat`` interleaved rounds: per probe the median seconds, the
    median of its ratio to the file's run in the same round, the ratio of the fastest rounds, and whether its
    keyword exists in this revision (else it made a design per value)."""
    import inspect
    import random

    import fuzzyhinf

    funs = keyword_probes(design, T)
    for f in funs.values():
        f()
    samples: dict = {k: [] for k in funs}
    order, shuffle = list(funs), random.Random(0).shuffle
    for _ in range(repeat):
        shuffle(order)  # no probe always first (or after the same one) in its round
        for k in order:
            gc.collect()  # no probe pays for the garbage of the one before it
            t = time.thread_time()
            funs[k]()
            samples[k].append(time.thread_time() - t)
    keywords = inspect.signature(fuzzyhinf.simulate).parameters
    out = {}
    for k, v in samples.items():
        base = samples["file D" if k.endswith(" D") else "file"]
        out[k] = {"median": statistics.median(v), "ratio": statistics.median(a / b for a, b in zip(v, base)),
                  "fastest": min(v) / min(base), "extra": statistics.median(v) - statistics.median(base),
                  "keyword": not k.startswith("kw ") or k.split()[1] not in ("alpha", "lam", "gamma")
                  or k.split()[1] in keywords}
    return out


def keyword_probe(repeat: int) -> dict:
    """The keyword probes of this process's fuzzyhinf at T = 0.01, 0.1 and 1 s (100, 1 000 and 10 000 steps;
    at 0.01 s the fixed cost of a call dominates): ``{"T=0.01": {...}, "T=0.1": {...}, "T=1": {...}}``."""
    from fuzzyhinf.design import load_design

    design = load_design("design/trolley.json")
    rounds = {0.01: 30, 0.1: 10, 1.0: 2}
    return {f"T={T:g}": keyword_rounds(design, T, repeat * rounds[T]) for T in rounds}


def keyword_report(label: str, runs: list) -> None:
    """Print per horizon and probe the medians over processes of the keyword probes of one revision."""
    print(f"== {label} ({len(runs)} processes; medians over them; ratio = keyword / the value in the file, "
          f"paired per round)")
    for key in runs[0]:
        print(f"   {key}:")
        for probe, first in runs[0][key].items():
            med = {m: statistics.median(r[key][probe][m] for r in runs) for m in ("median", "ratio", "fastest",
                                                                                   "extra")}
            how = "" if first["keyword"] else "  (no keyword here: a design per value, with_changes)"
            print(f"      {probe:14s} {med['median'] * 1e3:7.3f} ms  ratio {med['ratio']:.3f}  fastest "
                  f"{med['fastest']:.3f}  extra {med['extra'] * 1e3:+.3f} ms{how}")


def _single_run_probes(design, T: float) -> tuple:
    """The probe functions at horizon T, and whether the folded kernel's y equals simulate's y bit for bit."""
    import inspect

    import bench_ensemble as be

    import fuzzyhinf
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.engine import RK4Integrator
    from fuzzyhinf.scenarios import build_scenario

    dT = design.with_changes({"simulation": {"T": T}})
    N = dT.steps
    cl = ClosedLoop(dT, build_scenario(dT, "A"))
    integ = RK4Integrator(cl, dT.dt, compile=True)
    q, s0 = cl.parameter_values(), cl.initial_state()
    nu, ar, held0, bound = np.zeros(N + 1), np.ones(N + 1), float(dT.x0[0]), dT.divergence_bound
    kernel, ks0 = folded_kernel(dT)
    y, final = np.empty(N + 1), np.empty(ks0.size)
    kernel(ks0, N, y, final)
    same = bool(np.array_equal(y, fuzzyhinf.simulate(dT, "A").y))
    args = be.numba_inputs(dT, [float(dT.lam)])
    yr, fr = np.empty(N + 1), np.empty(args[0].size)
    probes = {
        "folded": lambda: kernel(ks0, N, y, final),
        "numba": lambda: be.nb_run(args[0], args[1][0], N, args[3], args[4], *args[5:], yr, fr),
        "stage": lambda: integ.run_batch(s0[np.newaxis], 0.0, N, nu, ar, held0, bound=bound, parameters=q,
                                         signals=(), threads=1, lanes=False),
        "run": lambda: integ.run(s0, 0.0, N, nu, ar, held0, bound=bound, parameters=q, signals=True,
                                 metrics=True),
        "simulate": lambda: fuzzyhinf.simulate(dT, "A"),
        "keyword": lambda: fuzzyhinf.simulate(design, "A", T=T),
        "percall": lambda: integ.run(s0, 0.0, 1, nu[:2], ar[:2], held0, bound=bound, parameters=q, signals=True,
                                     metrics=True),
    }
    probes.update({k: f for k, f in keyword_probes(design, T).items()
                   if k in ("kw T new", "kw alpha new", "kw lam new", "kw gamma new")})
    if "outputs" in inspect.signature(fuzzyhinf.simulate).parameters:
        previous = [integ.run(s0, 0.0, N, nu, ar, held0, bound=bound, parameters=q, signals=True, metrics=True)]
        probes["few"] = lambda: fuzzyhinf.simulate(dT, "A", outputs=("y", "yd", "u", "v"))
        probes["reuse"] = lambda: integ.run(s0, 0.0, N, nu, ar, held0, bound=bound, parameters=q, signals=True,
                                            metrics=True, out=previous[0])
    return probes, same


def probe(repeat: int) -> dict:
    """Every probe of this process's fuzzyhinf: ``{"T=0.1": {...}, ..., "ensemble": {...}}`` (seconds)."""
    import bench_ensemble as be

    from fuzzyhinf.design import load_design

    design = load_design("design/trolley.json")
    out: dict = {}
    for T in HORIZONS:
        probes, same = _single_run_probes(design, T)
        rounds = repeat if T < 5 else max(3, repeat // 2)
        times = interleaved(probes, rounds)
        fastest = interleaved(probes, rounds, stat=min)  # contention only adds CPU time: the fastest round
        out[f"T={T:g}"] = dict(times, steps=design.with_changes({"simulation": {"T": T}}).steps, bitwise=same,
                               fastest=fastest, percall_hot=back_to_back(probes["percall"]))
    lambdas = np.linspace(0.005, 0.02, 100)
    inputs = be.numba_inputs(design, lambdas)
    be.numba_sweep(inputs)
    out["ensemble"] = interleaved({"ensemble": lambda: be.ensemble_sweep(design, lambdas),
                                   "prange": lambda: be.numba_sweep(inputs)}, max(3, repeat // 2),
                                  clock=time.process_time)
    return out


def split(r: dict) -> dict:
    """The split of one horizon's probes: ms per call and ratios (see the module docstring)."""
    hot = r.get("percall_hot", r["percall"])
    s = {"stage": r["stage"], "storage": r["run"] - r["stage"], "Python": r["simulate"] - r["run"],
         "keyword": r["keyword"] - r["simulate"], "per call": r["percall"], "per call, warm": hot,
         "simulate": r["simulate"],
         "folded": r["folded"], "simulate/folded": r["simulate"] / r["folded"],
         "stage/folded": r["stage"] / r["folded"], "keyword/simulate": r["keyword"] / r["simulate"],
         "numba/folded": r["numba"] / r["folded"]}
    if "few" in r:
        s.update({"few/folded": r["few"] / r["folded"], "reuse/run": r["reuse"] / r["run"]})
    s.update({f"{k[3:]}/simulate": r[k] / r["simulate"] for k in r if k.startswith("kw ")})
    return s


def report(label: str, runs: list) -> None:
    """Print the medians over processes of the split and the ratios of one revision (of the median
    rounds, and of the fastest rounds)."""
    print(f"== {label} ({len(runs)} processes; medians over them)")
    for T in HORIZONS:
        key = f"T={T:g}"
        steps = runs[0][key]["steps"]
        print(f"   {key} ({steps} steps; folded y == simulate y bit for bit: {all(r[key]['bitwise'] for r in runs)})")
        for kind, rows in (("median rounds", [split(r[key]) for r in runs]),
                           ("fastest rounds", [split(dict(r[key]["fastest"], percall_hot=r[key]["percall_hot"]))
                                               for r in runs])):
            med = {k: statistics.median(row[k] for row in rows) for k in rows[0]}
            ms = ", ".join(f"{k} {med[k] * 1e3:.3f}" for k in ("stage", "storage", "Python", "keyword", "per call",
                                                                 "per call, warm", "simulate", "folded"))
            ratios = ", ".join(f"{k} {med[k]:.2f}" for k in med if "/" in k)
            print(f"      {kind}: ms {ms}")
            print(f"         ratios: {ratios}")
    ens = [r["ensemble"] for r in runs]
    e, p = (statistics.median(x[k] for x in ens) for k in ("ensemble", "prange"))
    ratio = statistics.median(x["ensemble"] / x["prange"] for x in ens)
    print(f"   100-run ensemble, 2 threads: {e * 1e3:.1f} ms CPU, Numba prange {p * 1e3:.1f} ms CPU: ratio {ratio:.2f}")


def _export(rev: str, where: Path) -> Path:
    target = where / rev.replace("/", "_")
    target.mkdir()
    archive = subprocess.run(["git", "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(target)], input=archive, check=True)
    return target


def compare(revisions: list, processes: int, repeat: int, keywords: bool = False) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        trees = {rev: _export(rev, Path(tmp)) for rev in revisions}
        runs: dict = {rev: [] for rev in revisions}
        for _ in range(processes):
            for rev, tree in trees.items():
                path = os.pathsep.join([str(tree)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))
                env = dict(os.environ, PYTHONPATH=path, FUZZYHINF_CACHE=str(Path(tmp) / f"cache-{tree.name}"))
                done = subprocess.run([sys.executable, str(HERE / "bench_engine_split.py"), "--probe", "--repeat",
                                       str(repeat)] + (["--keywords"] if keywords else []),
                                      check=True, capture_output=True, text=True, env=env, cwd=tree)
                runs[rev].append(json.loads(done.stdout.strip().splitlines()[-1]))
        for rev in revisions:
            (keyword_report if keywords else report)(rev, runs[rev])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--before")
    ap.add_argument("--after", default="HEAD")
    ap.add_argument("--processes", type=int, default=3)
    ap.add_argument("--probe", action="store_true", help="print this process's probes as JSON (used by --before)")
    ap.add_argument("--keywords", action="store_true",
                    help="the keyword probes alone (T, dt, bound, α, λ, γ, seed: a new value each call; no Numba)")
    args = ap.parse_args()
    if args.probe:
        print(json.dumps(keyword_probe(args.repeat) if args.keywords else probe(args.repeat)))
        return
    if args.keywords:
        print(f"numpy {np.__version__}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; "
              "thread CPU time")
    else:
        import numba

        print(f"numpy {np.__version__}, numba {numba.__version__}, {os.cpu_count()} cores, load average "
              f"{os.getloadavg()[0]:.2f}; thread CPU time (process CPU time for the 2-thread ensemble)")
    if args.before:
        compare([args.before, args.after], args.processes, args.repeat, args.keywords)
    else:
        (keyword_report if args.keywords else report)("this checkout", [keyword_probe(args.repeat) if args.keywords
                                                                        else probe(args.repeat)])


if __name__ == "__main__":
    main()
