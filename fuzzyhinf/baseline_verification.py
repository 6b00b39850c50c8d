"""The design checks that apply to the baselines of docs/equations.md §15 (docs/baselines.md, "Checks").

docs/equations.md §7's checks (H(s)L(s) SPR, the KYP certificate, the linearised error
loop of the adaptive law) belong to the fuzzy controllers; a baseline has its
own, exact (Routh–Hurwitz on the decimal text's rationals):

- ``pid``: none that uses the plant (it knows nothing of it); its gains'
  signs and time constants are the design loader's checks;
- ``smc``: A2 = A0 − K0 Cᵀ Hurwitz (its observer), the sliding polynomial
  ``z^(n−1) + c_(n−1) z^(n−2) + … + c_1`` Hurwitz (the motion on s = 0), and a
  reaching rate ``k_l + k_s/φ > 0`` (s is driven to 0); with the nominal plant
  the linearised loop is their separation: the poles of A2, the sliding poles
  and ``−(k_l + k_s/φ)`` inside the boundary layer;
- ``fl``: A1 = A0 − B Kᵀ Hurwitz (``e' = A1 e`` in case A).

:func:`baseline_checks` runs them (:class:`BaselineChecks`); the tuner's
screen (:func:`fuzzyhinf.tuning_study.screen`) and the report use it, and
``check-spr`` names them when it refuses a baseline (:data:`APPLICABLE_CHECKS`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .design import Design

__all__ = ["APPLICABLE_CHECKS", "BaselineChecks", "baseline_checks", "applicable_checks_text"]

#: The checks each baseline kind has (docs/equations.md §15), in the order :func:`baseline_checks` runs them.
APPLICABLE_CHECKS = {
    "pid": (),
    "smc": ("A2 = A0 − K0 Cᵀ Hurwitz (the observer)", "sliding polynomial Hurwitz (the motion on s = 0)",
            "reaching rate k_l + k_s/φ > 0"),
    "fl": ("A1 = A0 − B Kᵀ Hurwitz (e' = A1 e)",),
}


@dataclass
class BaselineChecks:
    """The outcome of :func:`baseline_checks`.

    Attributes
    ----------
    kind : str
    items : list of (str, bool, str)
        ``(check, passed, detail)`` in the order of :data:`APPLICABLE_CHECKS`.
    poles : dict of str to ndarray
        The poles behind the checks: ``"A2"`` and ``"sliding"`` (smc), ``"A1"`` (fl).
    """

    kind: str
    items: list = field(default_factory=list)
    poles: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Whether every check passed (a pid, with none, passes)."""
        return all(ok for _, ok, _ in self.items)

    def failures(self) -> list:
        """The checks that failed, as sentences."""
        return [f"{name} fails ({detail})" for name, ok, detail in self.items if not ok]

    def to_dict(self) -> dict:
        """The checks as JSON-ready data: ``kind``, ``passed``, ``checks`` (check, passed, detail), ``poles``."""
        def cplx(values):
            return [[float(np.real(v)), float(np.imag(v))] for v in values]
        return {"kind": self.kind, "passed": self.passed,
                "checks": [{"check": name, "passed": ok, "detail": detail} for name, ok, detail in self.items],
                "poles": {k: cplx(v) for k, v in self.poles.items()}}


def _roots(monic_tail) -> np.ndarray:
    """Roots of ``z^k + a_1 z^(k−1) + … + a_k`` (``monic_tail = (a_1, ..., a_k)``)."""
    return np.roots([1.0, *[float(a) for a in monic_tail]]) if len(monic_tail) else np.zeros(0, complex)


def baseline_checks(design: Design) -> BaselineChecks:
    """The checks of :data:`APPLICABLE_CHECKS` for a baseline design (see the module docstring).

    Parameters
    ----------
    design : Design
        A design of kind ``"pid"``, ``"smc"`` or ``"fl"`` (:ref:`§15 <eq-s15>`).

    Returns
    -------
    BaselineChecks
        Exact Routh–Hurwitz verdicts on the decimal text's rationals, with the poles behind them.
    """
    from .checks import hurwitz_exact

    out = BaselineChecks(design.kind)
    names = APPLICABLE_CHECKS[design.kind]
    if design.kind == "smc":
        K0 = tuple(design.observer_gain)
        tail = tuple(reversed(design.smc.coefficients))  # (c_(n−1), ..., c_1)
        out.poles = {"A2": _roots(K0), "sliding": _roots(tail)}
        reach = design.smc.k_linear + design.smc.k_switch / design.smc.boundary
        out.items = [(names[0], hurwitz_exact(K0), _poles_text(out.poles["A2"])),
                     (names[1], hurwitz_exact(tail) if tail else True,
                      _poles_text(out.poles["sliding"]) if tail else "n = 1: s = ê1, no sliding polynomial"),
                     (names[2], reach > 0, f"k_l + k_s/φ = {float(reach):.6g} 1/s")]
    elif design.kind == "fl":
        tail = tuple(reversed(design.K))  # (k_1, ..., k_n)
        out.poles = {"A1": _roots(tail)}
        out.items = [(names[0], hurwitz_exact(tail), _poles_text(out.poles["A1"]))]
    return out


def _poles_text(poles) -> str:
    from .formatting import eigenvalues_text
    return "poles " + eigenvalues_text(poles)


def applicable_checks_text(kind: str) -> str:
    """One sentence: which design checks apply to a baseline kind (for a verb that refuses one)."""
    checks = APPLICABLE_CHECKS[kind]
    if not checks:
        return (f"none of the checks of docs/equations.md §7 applies to controller.kind {kind!r}: the PID knows nothing of the plant and has "
                "no observer, no filter L(s) and no adaptive law (its gains' signs and time constants are checked "
                "when the design is loaded)")
    return (f"the checks of controller.kind {kind!r} are " + "; ".join(checks)
            + " (fuzzyhinf report shows them; docs/baselines.md)")
