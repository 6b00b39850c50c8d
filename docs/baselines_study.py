"""The study of docs/reproduction.md, "Against the baselines" (issue 28, item 4).

For each plant (``--plants``; default the four shipped examples) one ``fuzzyhinf benchmark`` command with
the benchmark's full defaults — the five controllers (``ohinf``, ``oiaftsfc``, ``pid``, ``smc``, ``fl``),
cases A–G, 200 trials each, seed 0, the objective ``MSE + 0.1*J2`` — and a robustness run over every
plant parameter drawn uniformly within ±20 % of its value (``--vary 'plant.params.X=uniform(0.8X,1.2X)'``
for each X, ``--runs`` plain Monte Carlo draws per case and controller, the same draws for all five)
against the requirement ``Ts<=T/2`` (settled into the ±2 % band within half the horizon; a run that does
not settle, or diverges, violates it)::

    fuzzyhinf benchmark DESIGN --vary ... --runs 200 --require 'Ts<=T/2' -o OUT/NAME

The third-order design leaves its plant parameters to the plant's defaults; ``--vary`` needs a path in
the file, so the script runs it on ``OUT/third_order_params.json``, the same design with
``plant.params`` written out (the same numbers).  A folder that holds the command's plan already is
continued with ``--resume`` (an interrupted study picks up where it stopped).

It then prints Markdown: per plant the command, the tunings (the objective of each controller's start and
of its best trial, normalised by the design as given: one function for all), the winner of each metric in every
case, the metrics of every controller in the cases of ``--show-cases`` (default A, D, F; the others are in
``OUT/NAME/benchmark.json``), the robustness runs, and the facts behind the reading (what each tuned
controller feeds back: the placed and the effective tracking poles of the fuzzy controllers, how far their
θ move in case A, the PID's gains, the sliding-mode controller's surface, the fl bound's poles).
Progress goes to stderr.  From the repository root::

    PYTHONPATH=. .venv/bin/python docs/baselines_study.py > baselines_study.md

The defaults are what docs/reproduction.md shows (about 40 minutes on the project's shared 2-core
machine; the tunings of the two fuzzy controllers take most of it).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

import fuzzyhinf as fh
from fuzzyhinf.benchmark_parts import BenchmarkStore
from fuzzyhinf.benchmark_report import case_table, table_text, tuning_table
from fuzzyhinf.benchmark_study import WINNER_METRICS
from fuzzyhinf.checks import effective_poles
from fuzzyhinf.cli import main as cli
from fuzzyhinf.design import design_text
from fuzzyhinf.plants import plant_defaults

PLANTS = ("trolley", "third_order", "rate_actuator", "pendulum")
_START = time.time()


def note(text: str) -> None:
    print(f"[{time.time() - _START:7.0f} s] {text}", file=sys.stderr, flush=True)


def design_with_parameters(name: str, out: Path) -> str:
    """``design/NAME.json``, or a copy in ``out`` with every plant parameter written (same numbers)."""
    design = fh.load_design(f"design/{name}.json")
    full = {**plant_defaults(design.plant_model), **design.plant_params}
    if full == design.plant_params:
        return f"design/{name}.json"
    path = out / f"{name}_params.json"
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(design_text(design.with_changes({"plant": {"params": full}})), encoding="utf-8")
    return str(path)


def uncertainty(path: str, spread: float = 0.2) -> tuple:
    """``(vary mapping, requirement)``: every plant parameter within ±spread, and ``Ts <= T/2``."""
    design = fh.load_design(path)
    vary = {}
    for key, value in design.plant_params.items():
        if value:
            lo, hi = sorted((float(value) * (1 - spread), float(value) * (1 + spread)))
            vary[f"plant.params.{key}"] = f"uniform({lo:.6g},{hi:.6g})"
    return vary, f"Ts<={float(design.T) / 2:g}"


def run_benchmark(path: str, vary: dict, runs: int, require: str, out: Path) -> list:
    """Run (or continue) the command; returns its argv."""
    argv = ["benchmark", path, *[a for k, v in vary.items() for a in ("--vary", f"{k}={v}")], "--runs", str(runs),
            "--require", require, "-o", str(out)]
    resume = ["--resume"] if (out / "plan.json").is_file() else []
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli([*argv, *resume])
    if code not in (0, 1):
        raise SystemExit(f"fuzzyhinf {shlex.join(argv)} exited {code} (a folder of other inputs? remove {out})")
    return argv


def read_back(path: str, vary: dict, runs: int, require: str, out: Path):
    """The :class:`fuzzyhinf.Benchmark` of the command's folder (every stage read back), checked against its
    benchmark.json."""
    bench = fh.benchmark(path, vary=vary, runs=runs, require=require, store=BenchmarkStore(out))
    written = json.loads((out / "benchmark.json").read_text(encoding="utf-8"))
    if json.loads(json.dumps(bench.to_json())) != written:
        raise SystemExit(f"{out}/benchmark.json differs from its stages read back")
    return bench


def winners_table(bench) -> str:
    labels = {k: r.facts.label for k, r in bench.controllers.items()}
    rows = [[case, *(labels.get(bench.winners[case][m], "—") for m in WINNER_METRICS)] for case in bench.cases]
    return table_text(["case", "MSE", "J1", "J2", "Ts", "max|u|"], rows, markdown=True)


def robustness_pivot(bench) -> str:
    """Per controller and case: ``k/N (p_upper)``."""
    rows = []
    for run in bench.controllers.values():
        res = run.robustness_results() or {}
        rows.append([run.facts.label, *(f"{res[c]['violations']}/{res[c]['runs']} ({res[c]['p_upper']:.3g})"
                                        for c in bench.cases)])
    return table_text(["controller", *(f"case {c}" for c in bench.cases)], rows, markdown=True)


def _poles(values) -> str:
    values = sorted(np.asarray(values, complex), key=lambda z: (abs(z), z.imag))
    out = []
    for z in values:
        if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
            out.append(f"{z.real:.4g}")
        elif z.imag > 0:
            out.append(f"{z.real:.4g} ± {z.imag:.4g}j")
    return ", ".join(out)


def _theta_motion(design) -> str:
    r = fh.simulate(design, "A")
    return (f"case A: max |θ_f − θ_f(0)| = {np.max(np.abs(r.theta_f - r.theta_f[0])):.2g}, "
            f"max |θ_g − θ_g(0)| = {np.max(np.abs(r.theta_g - r.theta_g[0])):.2g}; "
            f"max |f̂| = {np.max(np.abs(r.fhat)):.2g} against max |f| = {np.max(np.abs(r.f)):.2g}")


def facts_table(bench) -> str:
    """What each tuned controller feeds back (see the module docstring)."""
    rows = []
    for kind, run in bench.controllers.items():
        d = run.design
        if kind in ("ohinf", "oiaftsfc"):
            placed = _poles(np.roots([1.0, *d.K_array[::-1]]))
            _, eff = effective_poles(d)
            text = f"placed (A1): {placed}" + ("" if eff is None else f"; effective, with u_s: {_poles(eff)}")
            text += f"; γ = ({', '.join(f'{float(g):.3g}' for g in d.gamma)}); {_theta_motion(d)}"
        elif kind == "pid":
            p = d.pid
            text = ", ".join(f"{k} = {float(getattr(p, k)):.4g}" for k in ("kp", "ki", "kd", "tf", "tr")
                             if getattr(p, k, None) is not None)
        elif kind == "smc":
            s = d.smc
            c = [float(v) for v in s.coefficients]
            sliding = _poles(np.roots([1.0, *c[::-1]])) if c else "none (n = 1)"
            text = (f"sliding poles {sliding}; reaching k_l + k_s/φ = "
                    f"{float(s.k_linear) + float(s.k_switch) / float(s.boundary):.4g} 1/s; observer poles "
                    f"{_poles(np.roots([1.0, *d.observer_gain_array]))}")
        else:
            text = f"A1: {_poles(np.roots([1.0, *d.K_array[::-1]]))}"
        rows.append([run.facts.label, text])
    return table_text(["controller (tuned)", "what it feeds back"], rows, markdown=True)


def report(bench, argv: list, show_cases) -> None:
    print(f"\n### {bench.design.name}\n")
    print("```bash\nfuzzyhinf " + shlex.join(argv) + "\n```\n")
    print(f"Tunings ({bench.inputs['objective']} over cases {' '.join(bench.cases)}, each metric normalised by "
          f"{bench.inputs['normalisation']}: the design as given scores 7.7, lower is better):\n")
    print(table_text(*tuning_table(bench), markdown=True))
    print("\nWinners among the realisable controllers (lowest value; FL is the bound, never the winner):\n")
    print(winners_table(bench))
    for case in show_cases:
        if case in bench.cases:
            print(f"\nCase {case}:\n")
            print(table_text(*case_table(bench, case), markdown=True))
    print(f"\nRobustness: violations of {bench.inputs['require']} in {bench.inputs['runs']} runs per case over "
          f"±20 % of every plant parameter ({', '.join(bench.inputs['vary'])}), the same draws for all; in "
          f"brackets p_upper at {100 * bench.inputs['confidence']:g} %:\n")
    print(robustness_pivot(bench))
    print("\nWhat each tuned controller feeds back:\n")
    print(facts_table(bench))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="+", choices=PLANTS, default=list(PLANTS))
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--out", default="bench", help="the folders of the commands (default ./bench)")
    ap.add_argument("--show-cases", nargs="+", default=["A", "D", "F"])
    args = ap.parse_args()
    out = Path(args.out)
    print(f"Settings: plants {' '.join(args.plants)}; the benchmark's defaults (five controllers, cases A-G, 200 "
          f"trials, seed 0, MSE + 0.1*J2); {args.runs} robustness runs per case over ±20 % of every plant parameter.")
    for name in args.plants:
        path = design_with_parameters(name, out)
        vary, require = uncertainty(path)
        note(f"{name}: fuzzyhinf benchmark {path} ... -o {out / name}")
        argv = run_benchmark(path, vary, args.runs, require, out / name)
        report(read_back(path, vary, args.runs, require, out / name), argv, args.show_cases)
    note("done")


if __name__ == "__main__":
    main()
