"""The type-1 against interval type-2 study of docs/reproduction.md, "Interval type-2" (issue 19, item 5).

For each plant (the trolley and the third-order system of spec §10, and the m = 0 pendulum of §10.4,
``--plants``) three variants of the same
design — type-1 (``design/NAME.json``), IT2 Nie–Tan (``design/NAME_it2.json``: every set's width
uncertain in [0.8 δ, 1.2 δ]) and IT2 BMM (the same footprint, η = 0.5) — are compared:

1. cases A–J with the shipped gains (the design's horizon and dt);
2. each variant tuned alike (``fuzzyhinf.tune``: the default objective MSE + 0.1·J2 and design space
   (the gains; the fuzzy sets fixed), the same cases ``--tune-cases``, ``--trials`` and seed), then the
   tuned designs over cases A–J;
3. an ensemble of plant uncertainty and measurement noise, an SNR sweep: ``--runs`` plant draws
   (every plant parameter uniform within ±20 % of its value, plain Monte Carlo, seed ``--seed``),
   each under case D at every SNR of ``--snr``, the same draws and noise seeds for every variant
   (common random numbers), for the shipped and the tuned designs;
4. the shipped gains with γ multiplied by ``--gamma-factor`` (100): an adaptation fast enough that f̂
   and ĝ move visibly (with the paper's γ they hardly move, so the antecedents hardly matter): cases
   A–J and the SNR sweep; skipped for the pendulum unless the option is given (its γ1 = 3·10⁵ is
   already an adaptation that moves f̂, :data:`GAMMA_FACTOR`);
5. a sweep of the footprint width (δ(1 ∓ s) on every input for s in ``--fractions``: case A, and
   the median over the plant draws of case D at 20 dB), beside the type-1 system with the wider
   width δ(1 + s) (the control experiment: a footprint against merely wider sets), and of η (BMM),
   for the shipped gains and for γ × 100.

It prints Markdown tables (progress on stderr).  From the repository root::

    PYTHONPATH=. .venv/bin/python docs/it2_study.py > it2_study.md
    PYTHONPATH=. .venv/bin/python docs/it2_study.py --plants pendulum > it2_study_pendulum.md

Case I is refused for the m = 0 pendulum (the backlash needs the input rate) and shown as such.

The defaults are what docs/reproduction.md shows (about 40 minutes on one core of the project's
machine, most of it compiling: every case and variant is a closed loop of its own structure).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fuzzyhinf import ensemble, simulate, tune
from fuzzyhinf.design import load_design
from fuzzyhinf.plants import plant_defaults
from fuzzyhinf.simulation import SimulationDiverged

CASES = tuple("ABCDEFGHIJ")
#: The plants with a type-1 design and its IT2 twin in design/.
PLANTS = ("trolley", "third_order", "pendulum")
#: Step 4's γ multiplier per plant when --gamma-factor is not given (None: step 4 skipped).  The trolley's
#: and the third-order design's γ are the paper's (f̂ and ĝ hardly move); the pendulum's γ1 = 3e5 was chosen
#: so that f̂ learns the gravity term (design/pendulum.json, notes), and 100 times it winds up (case H).
GAMMA_FACTOR = {"trolley": 100.0, "third_order": 100.0, "pendulum": None}
VARIANTS = ("type-1", "IT2 Nie–Tan", "IT2 BMM")
_START = time.time()


def note(text: str) -> None:
    print(f"[{time.time() - _START:7.0f} s] {text}", file=sys.stderr, flush=True)


def variants(name: str) -> dict:
    """``{label: Design}``: the type-1 design, its IT2 twin (Nie–Tan) and the twin with BMM, η = 0.5."""
    t1 = load_design(f"design/{name}.json")
    twin = load_design(f"design/{name}_it2.json")
    bmm = twin.with_changes({"fuzzy": {"type_reduction": "bmm", "bmm_weight": 0.5}})
    return dict(zip(VARIANTS, (t1, twin, bmm)))


def fmt(x, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def pct(a, b) -> str:
    """``100·(a − b)/b`` with enough digits for the small differences of this study."""
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return "—"
    return f"{100.0 * (a - b) / b:+.3g}"


def run_metrics(design, case: str, seed: int) -> dict | None:
    try:
        r = simulate(design, case, seed=seed)
    except SimulationDiverged:
        return None
    return {"MSE": r.MSE, "J2": r.J2, "Ts": r.Ts, "fhat_range": float(np.ptp(r.fhat)),
            "f_max": float(np.max(np.abs(r.f))), "ghat_range": float(np.ptp(r.ghat))}


def cases_table(designs: dict, seed: int, title: str) -> None:
    """MSE, J2 and Ts of every variant per case; the IT2 columns as % change against type-1."""
    print(f"\n{title}\n")
    print("| case | MSE type-1 | ΔMSE % Nie–Tan | ΔMSE % BMM | J2 type-1 | ΔJ2 % Nie–Tan | ΔJ2 % BMM "
          "| Ts type-1 (s) | Ts Nie–Tan | Ts BMM |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    motion = None
    for case in CASES:
        if case == "I" and designs["type-1"].m == 0:  # backlash needs the input rate u' (docs/simulation.md)
            print("| I | refused: m = 0 has no input rate u' | | | | | | | | |")
            continue
        m = {label: run_metrics(d, case, seed) for label, d in designs.items()}
        note(f"{title[:40]} case {case}")
        base = m["type-1"]
        if case == "A":
            motion = base
        if base is None:  # no % change to give: the IT2 variants' own values (or "diverged")
            cells = ["diverged"] + ["diverged" if m[v] is None else f"MSE {fmt(m[v]['MSE'])}" for v in VARIANTS[1:]]
            cells += ["diverged"] + ["diverged" if m[v] is None else f"J2 {fmt(m[v]['J2'])}" for v in VARIANTS[1:]]
            cells += ["—"] + ["—" if m[v] is None or m[v]["Ts"] is None else fmt(m[v]["Ts"]) for v in VARIANTS[1:]]
            print(f"| {case} | " + " | ".join(cells) + " |")
            continue
        cells = [fmt(base["MSE"])]
        cells += ["diverged" if m[v] is None else pct(m[v]["MSE"], base["MSE"]) for v in VARIANTS[1:]]
        cells += [fmt(base["J2"])]
        cells += ["diverged" if m[v] is None else pct(m[v]["J2"], base["J2"]) for v in VARIANTS[1:]]
        ts = [None if m[v] is None else m[v]["Ts"] for v in VARIANTS]
        cells += ["not settled" if t is None else fmt(t) for t in ts]
        print(f"| {case} | " + " | ".join(cells) + " |")
    if motion is not None:
        print(f"\nHow much the approximators move (type-1, case A): max f̂ − min f̂ = {fmt(motion['fhat_range'], 3)} "
              f"against max |f| = {fmt(motion['f_max'], 3)}; max ĝ − min ĝ = {fmt(motion['ghat_range'], 3)}.")


def tuned_variants(designs: dict, cases, trials: int, seed: int) -> dict:
    out = {}
    for label, d in designs.items():
        note(f"tuning {d.name} ({label}), {trials} trials over cases {' '.join(cases)}")
        result = tune(d, cases=cases, trials=trials, seed=seed, progress=False)
        if result.design is None:
            raise SystemExit(f"no feasible trial for {d.name} ({label})")
        out[label] = result.design.with_changes({"name": f"{d.name}_tuned"})
        print(f"| {label} | {fmt(result.start_value)} | {fmt(result.value)} | {result.counts.get('complete', 0)} "
              f"| {result.counts.get('infeasible', 0)} | {result.counts.get('pruned', 0)} |")
    return out


def uncertainty_rows(design, runs: int, seed: int, spread: float = 0.2) -> list:
    """``runs`` plant draws (every parameter uniform in ±spread of its value), plain Monte Carlo."""
    rng = np.random.default_rng(seed)
    params = {**plant_defaults(design.plant_model), **design.plant_params}
    rows = []
    for i in range(runs):
        row = {f"plant.params.{k}": float(v * (1 + spread * (2 * rng.random() - 1))) for k, v in params.items()}
        row["seed"] = seed + i
        rows.append(row)
    return rows


def snr_sweep(designs: dict, snrs, runs: int, seed: int, title: str) -> None:
    """Per SNR: median and 90 % quantile of MSE, runs that settle, and how often IT2 beats type-1."""
    print(f"\n{title}\n")
    print("| SNR (dB) | variant | median MSE | 90 % MSE | median ΔMSE % vs type-1 | IT2 lower in | settled | "
          "diverged |")
    print("|---|---|---|---|---|---|---|---|")
    base_design = designs["type-1"]
    full = {**plant_defaults(base_design.plant_model), **base_design.plant_params}
    rows = uncertainty_rows(base_design, runs, seed)
    for snr in snrs:
        tables = {}
        for label, d in designs.items():
            d = d.with_changes({"plant": {"params": full}})  # every parameter in the document (same numbers)
            snr_rows = [dict(r, **{"cases.noise.snr_db": float(snr)}) for r in rows]
            tables[label] = ensemble(d, snr_rows, case="D", progress=False).table
            note(f"{title[:30]} SNR {snr} dB {label}")
        base = tables["type-1"]["MSE"].to_numpy()
        for label in VARIANTS:
            t = tables[label]
            mse = t["MSE"].to_numpy()
            ok = np.isfinite(mse)
            med = float(np.median(mse[ok])) if ok.any() else None
            q90 = float(np.quantile(mse[ok], 0.9)) if ok.any() else None
            both = ok & np.isfinite(base)
            if label == "type-1":
                rel, wins = "", ""
            else:
                rel = f"{float(np.median(100 * (mse[both] - base[both]) / base[both])):+.3g}" if both.any() else "—"
                wins = f"{int(np.sum(mse[both] < base[both]))}/{int(both.sum())}"
            print(f"| {snr:g} | {label} | {fmt(med)} | {fmt(q90)} | {rel} | {wins} | {int(t['settled'].sum())}/{runs} "
                  f"| {int(t['diverged'].sum())} |")


def footprint_sweep(designs: dict, fractions, runs: int, seed: int, title: str) -> None:
    """Widths δ(1 ∓ s) on every input, Nie–Tan and BMM — beside the type-1 system with the upper width
    δ(1 + s), the control that tells a footprint from merely wider sets: case A (nominal plant) and the
    median MSE of case D at 20 dB over the plant draws of :func:`uncertainty_rows` (diverged runs left
    out of the median and counted); then η of BMM (s = 0.2) the same way."""
    print(f"\n{title}\n")
    print("| s | δ_lo/δ, δ_hi/δ | MSE A Nie–Tan | MSE A BMM | MSE A type-1 δ(1+s) | median MSE D Nie–Tan "
          "| median MSE D BMM | median MSE D type-1 δ(1+s) | D diverged (NT, BMM, type-1) |")
    print("|---|---|---|---|---|---|---|---|---|")
    twin = designs["IT2 Nie–Tan"]
    full = {**plant_defaults(twin.plant_model), **twin.plant_params}
    draws = uncertainty_rows(twin, runs, seed)
    widths = [fi.width for fi in twin.fuzzy_inputs]

    def footprint(s):
        return {key: w * f for j, w in enumerate(widths)
                for key, f in ((f"fuzzy.inputs[{j}].fou.lower", 1 - s), (f"fuzzy.inputs[{j}].fou.upper", 1 + s))}

    def wider(s):
        return {f"fuzzy.inputs[{j}].width": w * (1 + s) for j, w in enumerate(widths)}

    def medians(design, changes: list) -> tuple:
        """(MSE case A, median MSE case D at 20 dB, diverged runs of case D) per entry of ``changes``."""
        d = design.with_changes({"plant": {"params": full}})
        a = ensemble(d, [dict(c, seed=seed) for c in changes], case="A", progress=False).table["MSE"].to_numpy()
        rows = [dict(c, **r, **{"cases.noise.snr_db": 20.0}) for c in changes for r in draws]
        mse = ensemble(d, rows, case="D", progress=False).table["MSE"].to_numpy().reshape(len(changes), runs)
        med = [float(np.nanmedian(m)) if np.isfinite(m).any() else None for m in mse]
        return a, med, [int(np.sum(~np.isfinite(m))) for m in mse]

    out = {label: medians(designs[label], [footprint(s) for s in fractions]) for label in VARIANTS[1:]}
    out["type-1"] = medians(designs["type-1"], [wider(s) for s in fractions])
    note("footprint sweep")
    order = ("IT2 Nie–Tan", "IT2 BMM", "type-1")
    for i, s in enumerate(fractions):
        cells = [fmt(out[v][0][i], 7) for v in order] + [fmt(out[v][1][i], 7) for v in order]
        cells.append(", ".join(str(out[v][2][i]) for v in order))
        print(f"| {s:g} | {1 - s:g}, {1 + s:g} | " + " | ".join(cells) + " |")
    etas = (0.0, 0.25, 0.5, 0.75, 1.0)
    a, d, div = medians(designs["IT2 BMM"], [{"fuzzy.bmm_weight": e, **footprint(0.2)} for e in etas])
    note("η sweep")
    print("\n| BMM η (s = 0.2; η = 0: the upper sets alone, η = 1: the lower) | "
          + " | ".join(f"{e:g}" for e in etas) + " |")
    print("|---|" + "---|" * len(etas))
    print("| MSE case A | " + " | ".join(fmt(v, 7) for v in a) + " |")
    print("| median MSE case D (20 dB) | " + " | ".join(fmt(v, 7) for v in d) + " |")
    print(f"| case D diverged (of {runs}) | " + " | ".join(str(v) for v in div) + " |")


def scaled_gamma(designs: dict, factor: float) -> dict:
    """Every variant with γ multiplied by ``factor`` (an adaptation that moves f̂ and ĝ visibly)."""
    out = {}
    for label, d in designs.items():
        gamma = [float(g) * factor for g in d.gamma]
        out[label] = d.with_changes({"name": f"{d.name}_gamma{factor:g}", "controller": {"gamma": gamma}})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="+", choices=PLANTS, default=["trolley", "third_order"],
                    help="the designs design/NAME.json and design/NAME_it2.json to study (default: trolley "
                         "third_order, what docs/reproduction.md shows first; the pendulum's tables are a run of "
                         "its own, the command above them)")
    ap.add_argument("--trials", type=int, default=32)
    ap.add_argument("--tune-cases", nargs="+", default=["A", "D", "F"])
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--snr", nargs="+", type=float, default=[40, 30, 20, 10])
    ap.add_argument("--fractions", nargs="+", type=float, default=[0, 0.1, 0.2, 0.4, 0.6])
    ap.add_argument("--gamma-factor", type=float, default=None,
                    help="γ multiplier of step 4 (default: 100 for the trolley and the third-order design; the "
                         "pendulum's step 4 is skipped unless given, as its shipped γ1 = 3e5 already moves f̂)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"Settings: plants {' '.join(args.plants)}; tuning {args.trials} trials over cases "
          f"{' '.join(args.tune_cases)}, seed {args.seed}; ensembles {args.runs} plant draws (±20 %) per SNR "
          f"{', '.join(f'{s:g}' for s in args.snr)} dB; footprint fractions {', '.join(f'{f:g}' for f in args.fractions)}.")
    for name in args.plants:
        designs = variants(name)
        print(f"\n### {name}")
        cases_table(designs, args.seed, f"**{name}, shipped gains: cases A–J** (seed {args.seed})")
        print(f"\n**{name}, tuned alike** (normalised objective MSE + 0.1·J2 over cases "
              f"{' '.join(args.tune_cases)}; start = {len(args.tune_cases)}·1.1)\n")
        print("| variant | start | tuned | complete | infeasible | pruned |")
        print("|---|---|---|---|---|---|")
        tuned = tuned_variants(designs, args.tune_cases, args.trials, args.seed)
        cases_table(tuned, args.seed, f"**{name}, tuned designs: cases A–J** (seed {args.seed})")
        snr_sweep(designs, args.snr, args.runs, args.seed,
                  f"**{name}, shipped gains: plant uncertainty ±20 % and noise (case D)**")
        snr_sweep(tuned, args.snr, args.runs, args.seed,
                  f"**{name}, tuned designs: plant uncertainty ±20 % and noise (case D)**")
        families = [(designs, "shipped gains")]
        factor = GAMMA_FACTOR.get(name) if args.gamma_factor is None else args.gamma_factor
        if factor is not None:
            fast = scaled_gamma(designs, factor)
            g = f"γ × {factor:g}"
            cases_table(fast, args.seed, f"**{name}, shipped gains with {g}: cases A–J** (seed {args.seed})")
            snr_sweep(fast, args.snr, args.runs, args.seed,
                      f"**{name}, shipped gains with {g}: plant uncertainty ±20 % and noise (case D)**")
            families.append((fast, f"shipped gains with {g}"))
        for family, label in families:
            footprint_sweep(family, args.fractions, args.runs, args.seed,
                            f"**{name}, {label}: footprint width** (δ_lo = δ(1 − s), δ_hi = δ(1 + s) on every "
                            "input, s = 0 the type-1 system; case D at 20 dB, medians over the plant draws)")
    note("done")


if __name__ == "__main__":
    main()
