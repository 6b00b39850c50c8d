"""``fuzzyhinf demo [--out DIR] [--designs FILE ...]``: the README's main job.

Runs ``check-spr`` and case A on the shipped examples ``trolley`` and
``third_order`` (package data: any install, any folder), prints the verdicts and metrics
and writes the run figures as PNG into a folder it names.
"""
from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from ..design import load_design
from ..examples import resolve_design
from ..files import OutputFolder
from . import options

__all__ = ["register", "handler", "file_stem"]

OUTPUT_NAMES = ("*_caseA_*.png",)
"""The files ``demo --out DIR`` writes into DIR (DESIGN_caseA_FIGURE.png)."""


def shipped_designs() -> list[Path]:
    """The shipped examples ``trolley`` and ``third_order`` (package data, :mod:`fuzzyhinf.examples`)."""
    from ..examples import example_path

    return [example_path("trolley"), example_path("third_order")]


def file_stem(name: str) -> str:
    """A design name as a file-name stem: letters, digits, ``.``, ``_`` and ``-`` kept, the rest ``_``.

    A name such as ``"../x"`` must not write outside the output folder.
    """
    stem = re.sub(r"[^\w.-]+", "_", name, flags=re.ASCII).strip(".")
    return stem or "design"


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="check and simulate the paper's two examples, write figures",
                              description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("--out", default="fuzzyhinf-demo", help="folder for the figures (default: ./fuzzyhinf-demo)")
    p.add_argument("--designs", nargs="+", default=None,
                   help="design files or shipped examples' names (default: trolley third_order)")
    p.add_argument("--json", action="store_true", help="print one JSON object with every verdict and metric")
    options.add_force(p, "existing figures in --out")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run ``demo``: 0 when every design passes its checks and case A runs, else 1."""
    out = Path(args.out)
    paths = [resolve_design(p) for p in args.designs] if args.designs else shipped_designs()
    designs = [load_design(p) for p in paths]
    folder = OutputFolder(out, "--out", OUTPUT_NAMES, inputs=paths, force=args.force)  # before any work
    with folder:
        summary, ok = _run_designs(designs, out, args.json)
    if args.json:
        print(json.dumps({"out": str(out), "designs": summary}, indent=2))
    else:
        print(f"figures written to {out.resolve()}/")
    return 0 if ok else 1


def _run_designs(designs, out: Path, quiet: bool) -> tuple:
    """check-spr and case A of each design, figures into ``out``; ``(summary entries, all passed)``."""
    from ..checks import check_design
    from ..plotting import RUN_FIGURE_OUTPUTS, run_figures, save_figure, signal_units
    from ..simulation import SimulationDiverged, simulate

    summary, ok = [], True
    for d in designs:
        check = check_design(d)
        entry = {"design": d.name, "file": str(d.source), "check_spr": {
            k: check.to_dict()[k] for k in ("passed", "spr", "A1_hurwitz", "A2_hurwitz", "error_loop_stable",
                                            "convention", "K0_realizable")}}
        if not quiet:
            v = entry["check_spr"]
            print(f"[{d.name}] check-spr: {'PASS' if check.passed else 'FAIL'} (SPR {v['spr']}, "
                  f"A1 Hurwitz {v['A1_hurwitz']}, A2 Hurwitz {v['A2_hurwitz']}, "
                  f"{d.observer_form}-form error loop stable {v['error_loop_stable']}; "
                  f"K0' = {v['K0_realizable']})")
        ok &= check.passed
        try:
            result = simulate(d, case="A", outputs=RUN_FIGURE_OUTPUTS)  # the figures' arrays, not θ
        except SimulationDiverged as exc:
            entry["case_A"] = {"diverged": True, "message": str(exc)}
            ok = False
            if not quiet:
                print(f"[{d.name}] case A: diverged: {exc}")
        else:
            s = result.summary()
            entry["case_A"] = {k: s.get(k) for k in ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts")}
            files = []
            for key, fig in run_figures(result, units=signal_units(d)).items():
                files.append(str(save_figure(fig, out / f"{file_stem(d.name)}_caseA_{key}.png")))
            entry["figures"] = files
            if not quiet:
                m = entry["case_A"]
                ts = "not settled" if m["Ts"] is None else f"{m['Ts']:.4g} s"
                print(f"[{d.name}] case A: MSE {m['MSE']:.4g}  MSEhat {m['MSEhat']:.4g}  "
                      f"J1 {m['J1']:.4g}  J2 {m['J2']:.4g}  Ts {ts}")
        summary.append(entry)
    return summary, ok
