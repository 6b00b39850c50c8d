"""fuzzyhinf: design, verification and simulation of the OH∞IAZTSFC.

The observer-based H∞ indirect adaptive zero-order Takagi–Sugeno fuzzy
controller of Hassani & Akbarzadeh-T (Int. J. Fuzzy Syst. 25, 1400–1413,
2023) for plants whose dynamics contain the m-th input derivative.

Main entry points
-----------------
load_design, save_design, parse_design
    Design files (JSON, format ``fuzzyhinf.design/1``); ``load_design("trolley")``
    reads a shipped example (``example_names`` lists them, ``copy_examples``
    copies them for editing).
DesignError, OptionError, MissingExtraError
    Bad input: the content of a design, or an option, argument or environment variable; a missing extra.
check_design
    Hurwitz, exact SPR proof, KYP certificate, linearised error loop (docs/equations.md §7).
feedback_gain, observer_gain, spr_observer_poles
    Pole placement with python-control.
simulate
    The closed loop in CasADi, integrated with fixed-step RK4 (docs/equations.md §8–§9).
to_iosystem
    The controller, the plant or the closed loop as a python-control system.
tune
    Constrained tuning of the gains with Optuna (docs/equations.md §12).
robustness
    Robustness certificates: probability of violation with a confidence bound, worst case, s*, Sobol
    (docs/equations.md §13.1).
studio
    The interactive design page in Jupyter (``fuzzyhinf studio`` serves it; needs ``fuzzyhinf[studio]``).
baseline_design, kind_facts
    The baselines of docs/equations.md §15 (pid, smc, fl) from any design, and what each controller kind knows.
compare, write_report, ensemble, export_c, export_fmu, register_plant, ...
    ``fuzzyhinf.__all__`` lists every public name; the API reference of the
    documentation site (``docs/api.md``) has an entry for each.
"""
from __future__ import annotations

from .design import Design, DesignError, load_design, parse_design, save_design
from .errors import MissingExtraError, OptionError


def _version() -> str:
    """The installed distribution's version (its metadata), else the source tree's ``pyproject.toml``.

    One version string, ``[project] version`` of ``pyproject.toml``: an
    installed fuzzyhinf (wheel or editable) reads it from its metadata; a
    checkout on ``sys.path`` without an install reads the file itself; and
    anything else (a copied package folder) is ``"0+unknown"``.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("fuzzyhinf")
    except PackageNotFoundError:
        pass
    import tomllib
    from pathlib import Path

    try:
        project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text("utf-8"))["project"]
        return str(project["version"]) if project.get("name") == "fuzzyhinf" else "0+unknown"
    except (OSError, ValueError, KeyError, TypeError):
        return "0+unknown"


__version__ = _version()

#: Where each lazily loaded public name lives: ``name -> module`` (relative to the package).
_LAZY = {
    "Plant": "plants", "register_plant": "plants", "get_plant": "plants", "plant_defaults": "plants",
    "check_design": "checks", "DesignCheck": "checks",
    "repair_design": "repair", "Repair": "repair",
    "feedback_gain": "placement", "observer_gain": "placement", "spr_observer_poles": "placement",
    "simulate": "simulation", "Result": "simulation", "SimulationDiverged": "simulation",
    "compare": "comparison", "Comparison": "comparison", "competitor_of": "comparison",
    "format_table": "comparison",
    "write_report": "report",
    "sample": "sampling", "apply_run": "sampling",
    "ensemble": "ensembles", "Ensemble": "ensembles",
    "tune": "tuning", "Tuning": "tuning",
    "benchmark": "benchmark_study", "Benchmark": "benchmark_study",
    "to_iosystem": "iosystem", "initial_state": "iosystem",
    "ControllerPart": "controller_part",
    "export_c": "export", "export_fmu": "export",
    "robustness": "certificates", "Robustness": "certificates",
    "studio": "studio_app",
    "example_names": "examples", "example_path": "examples", "copy_examples": "examples",
    "baseline_design": "baseline_start", "baseline_checks": "baseline_verification", "BaselineChecks": "baseline_verification",
    "kind_facts": "kinds", "KindFacts": "kinds",
}

__all__ = ["Design", "DesignError", "OptionError", "MissingExtraError", "load_design", "parse_design", "save_design",
           *_LAZY]


def __getattr__(name):
    # Lazy imports keep `import fuzzyhinf` cheap (sympy/cvxpy/casadi load on use).
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'fuzzyhinf' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(f".{module}", __name__), name)


def __dir__():
    return sorted(set(globals()) | set(__all__))
