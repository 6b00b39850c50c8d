"""Ablation of the proposed control law: what each term of §4 and §6 contributes.

The law of docs/equations.md §4 is ``v = (−f̂ + y_d^(n) + Kᵀê − u_h − u_s) / ĝ`` with the
H∞ term ``u_h = −ẽ1/λ``, the compensation term ``u_s = −(P0K0)ᵀê`` and the
fuzzy systems ``f̂ = θ_fᵀξ_f``, ``ĝ = θ_gᵀξ_g`` adapted by the laws of §6
(rates proportional to γ1, γ2).  The variants (:data:`VARIANTS`) take one
piece away, each as a run-time value or an existing switch, so the design's
own numbers are untouched:

``no_uh``
    λ = ∞ in the parameter column ``q`` of the run: ``−ẽ1/∞`` is exactly 0 in
    IEEE arithmetic for every finite ẽ1, so u_h is identically 0 and nothing
    else changes (λ enters the closed loop only through u_h).
``no_us``
    ``controller.compensation = false`` (:func:`fuzzyhinf.simulate`'s
    ``compensation`` switch): u_s is identically 0.
``no_adaptation``
    γ1 = γ2 = 0 in ``q``: every rate of §6 is a product with γ, so θ' = 0
    and θ(t) = θ(0) on the whole grid (the step projection does not move a
    θ(0) inside the constraint sets, which the design loader ensures).
    This *is* the loop "with the fuzzy systems frozen at θ(0)": the two
    ablations of the issue are one loop, and one row.

The filters of the regressors still run in ``no_adaptation`` (their states
are part of the loop), but nothing reads them.
"""
from __future__ import annotations

import math

from .design import Design
from .errors import OptionError

__all__ = ["VARIANTS", "VARIANT_LABELS", "simulate_variant", "run_variant"]

#: The ablation variants, in table order.
VARIANTS = ("no_uh", "no_us", "no_adaptation")
#: Table labels of the variants.
VARIANT_LABELS = {
    "no_uh": "without u_h (λ→∞)",
    "no_us": "without u_s",
    "no_adaptation": "γ=0 ≡ θ frozen at θ(0)",
}
#: Entries of the parameter column ``q`` each run-time variant replaces.
_OVERRIDES = {"no_uh": {"lambda": math.inf}, "no_adaptation": {"gamma[0]": 0.0, "gamma[1]": 0.0}}


def simulate_variant(design: Design, variant: str, case="A", seed: int = 0, **options):
    """:func:`fuzzyhinf.simulate` of the proposed controller with one term of the law taken away.

    Parameters
    ----------
    design : Design
        A proposed-controller (``"ohinf"``) design.
    variant : {"no_uh", "no_us", "no_adaptation"}
        See the module docstring.
    case, seed, **options
        As :func:`fuzzyhinf.simulate` (``T``, ``dt``, ``compile`` ...).

    Returns
    -------
    fuzzyhinf.simulation.Result
        Its ``signals["uh"]`` / ``signals["us"]`` are identically 0 for
        ``no_uh`` / ``no_us``; ``theta_f`` and ``theta_g`` are constant for
        ``no_adaptation``.

    Raises
    ------
    OptionError
        An unknown variant.
    ValueError
        A competitor design; as :func:`fuzzyhinf.simulate` otherwise.
    """
    from .simulation import simulate

    if variant not in VARIANTS:
        raise OptionError("variant", variant, "one of " + ", ".join(VARIANTS))
    if design.kind != "ohinf":
        raise ValueError(f"design {design.name!r}: the ablation is of the proposed controller (kind 'ohinf'), "
                         f"got kind {design.kind!r}")
    if variant == "no_us":
        return simulate(design, case=case, seed=seed, compensation=False, **options)
    return simulate(design, case=case, seed=seed, parameters=_OVERRIDES[variant], **options)


def run_variant(design: Design, variant: str, case="A", seed: int = 0, **options) -> dict:
    """:func:`simulate_variant`'s metrics, or how it diverged.

    Returns
    -------
    dict
        ``metrics`` (MSE, MSEhat, MSEtilde, J1, J2, Ts; empty when diverged),
        ``diverged`` (bool), ``message`` (the divergence, else "").
    """
    from .simulation import SimulationDiverged

    try:
        r = simulate_variant(design, variant, case=case, seed=seed, **{"outputs": (), **options})  # metrics alone
    except SimulationDiverged as exc:
        return {"metrics": {}, "diverged": True, "message": str(exc)}
    return {"metrics": {k: getattr(r, k) for k in ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts")},
            "diverged": False, "message": ""}
