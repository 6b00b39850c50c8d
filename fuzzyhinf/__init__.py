"""fuzzyhinf: design, verification and simulation of the OH∞IAZTSFC.

The observer-based H∞ indirect adaptive zero-order Takagi–Sugeno fuzzy
controller of Hassani & Akbarzadeh-T (Int. J. Fuzzy Syst. 25, 1400–1413,
2023) for plants whose dynamics contain the m-th input derivative.

Main entry points
-----------------
load_design, save_design, parse_design
    Design files (JSON, format ``fuzzyhinf.design/1``).
check_design
    Hurwitz, exact SPR proof, KYP certificate, linearised error loop (spec §7).
feedback_gain, observer_gain, spr_observer_poles
    Pole placement with python-control.
simulate
    The closed loop in CasADi, integrated with fixed-step RK4 (spec §8–§9).
to_iosystem
    The controller, the plant or the closed loop as a python-control system.
tune
    Constrained tuning of the gains with Optuna (spec §12).
studio
    The interactive design page in Jupyter (``fuzzyhinf studio`` serves it; needs ``fuzzyhinf[studio]``).
"""
from __future__ import annotations

__version__ = "0.1.0"

from .design import Design, DesignError, load_design, parse_design, save_design  # noqa: E402

__all__ = ["Design", "DesignError", "load_design", "parse_design", "save_design",
           "check_design", "feedback_gain", "observer_gain", "spr_observer_poles", "simulate",
           "ensemble", "Ensemble", "sample", "to_iosystem", "tune", "Tuning", "studio"]


def __getattr__(name):
    # Lazy imports keep `import fuzzyhinf` cheap (sympy/cvxpy/casadi load on use).
    if name == "check_design":
        from .checks import check_design
        return check_design
    if name in ("feedback_gain", "observer_gain", "spr_observer_poles"):
        from . import placement
        return getattr(placement, name)
    if name == "simulate":
        from .simulation import simulate
        return simulate
    if name in ("ensemble", "Ensemble"):
        from . import ensembles
        return getattr(ensembles, name)
    if name == "sample":
        from .sampling import sample
        return sample
    if name in ("tune", "Tuning"):
        from . import tuning
        return getattr(tuning, name)
    if name == "studio":
        from .studio_app import studio
        return studio
    if name == "to_iosystem":
        from .iosystem import to_iosystem
        return to_iosystem
    raise AttributeError(f"module 'fuzzyhinf' has no attribute {name!r}")
