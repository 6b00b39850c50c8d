"""The premises of the paper's theorem (docs/equations.md §16 (a)–(h)) and what a design check can say of each.

The theorem (bounded signals and the H∞ tracking bound of docs/equations.md §16) holds
for the continuous-time closed loop of §4–§6 **under premises**.
:func:`design_premises` lists them for a checked design, each with how it is
established and whether it holds:

========================  ====================================================
status                    meaning
========================  ====================================================
``proved``                exact (sympy on the design's rationals)
``checked numerically``   floating point (KYP LMI, eigenvalues)
``estimated``             from the nominal plant (θ* at the rule centres)
``not checkable before``  only a run can tell (``simulate`` reports the
``a run``                 universes)
``not covered``           the theorem does not cover this design or case
========================  ====================================================

``holds`` is True, False, or None (unknown).  A premise that is estimated to
fail is a warning, never a failed check: the verdict of ``check-spr`` is
docs/equations.md §7's (and the sampled-data check's when a sample time is given).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .design import Design

__all__ = ["Premise", "design_premises", "ideal_consequents", "STATUSES"]

#: The ways a premise is established, strongest first.
STATUSES = ("proved", "checked numerically", "estimated", "not checkable before a run", "not covered")


@dataclass(frozen=True)
class Premise:
    """One premise of the theorem for one design.

    Attributes
    ----------
    key : str
        ``"a"`` … ``"h"`` (docs/equations.md §16), ``"a-kyp"`` for (a)'s numeric KYP
        certificate, ``"loop"`` for §7's frozen-θ linearised loop (a
        necessary condition, not a premise of the theorem).
    premise : str
        What it says.
    status : str
        One of :data:`STATUSES`.
    holds : bool or None
        Whether it holds (None: unknown).
    detail : str
        The numbers behind the status.
    """

    key: str
    premise: str
    status: str
    holds: bool | None
    detail: str

    @property
    def warning(self) -> bool:
        """True for an estimate that fails: reported, not a failure of the checks."""
        return self.status == "estimated" and self.holds is False

    def to_dict(self) -> dict:
        return {"key": self.key, "premise": self.premise, "status": self.status, "holds": self.holds,
                "detail": self.detail}


def _rule_centres(inputs) -> np.ndarray:
    """Rule centres of a partition, shape (M, len(inputs)), first input slowest (docs/equations.md §3)."""
    return np.array(list(itertools.product(*[fi.centres for fi in inputs])), dtype=float)


def ideal_consequents(design: Design) -> tuple:
    """Estimates of θ*_f and θ*_g: the nominal plant's f and g at the rule centres.

    For sets that are narrow against their spacing the fuzzy system
    interpolates its consequents, so the best constant of rule l is close to
    f (g) at the rule's centre ``c_l = (x̂-centres, ū-centres)``; that is the
    estimate (docs/equations.md §16 (d)), not the ideal parameters themselves.

    Parameters
    ----------
    design : Design
        A design of the proposed controller (zero-order consequents).

    Returns
    -------
    theta_f, theta_g : ndarray, shape (M,), (M_g,)
        ``f(c_l)`` over the rules of ``fuzzy.inputs`` and ``g(c_l)`` over
        those of ``fuzzy.g_inputs`` (the same rules when there is none).
    """
    from .plants import get_plant

    f, g = get_plant(design.plant_model, design.plant_params).functions()
    n = design.n

    def values(fun, inputs):
        centres = _rule_centres(inputs)
        out = fun.map(centres.shape[0])(centres[:, :n].T, centres[:, n:].T)
        return np.asarray(out, float).ravel()

    return values(f, design.fuzzy_inputs), values(g, design.g_inputs or design.fuzzy_inputs)


def _theta_star_premise(design: Design) -> Premise:
    """(d): |θ*_f| < M_f, |θ*_g| < M_g and min θ*_g > ε, estimated at the rule centres."""
    text = "θ*_f, θ*_g inside the projection sets (|θ*_f| < M_f, |θ*_g| < M_g, min θ*_g > ε)"
    if design.kind != "ohinf":
        return Premise("d", text, "not covered", None, "the competitor's first-order consequents are not estimated")
    tf, tg = ideal_consequents(design)
    nf, ng, gmin = float(np.linalg.norm(tf)), float(np.linalg.norm(tg)), float(tg.min())
    problems = []
    if not nf < design.M_f:
        problems.append(f"|θ*_f| ≈ {nf:.4g} exceeds M_f = {design.M_f:g}")
    if not ng < design.M_g:
        problems.append(f"|θ*_g| ≈ {ng:.4g} exceeds M_g = {design.M_g:g}")
    if not gmin > design.epsilon:
        problems.append(f"min θ*_g ≈ {gmin:.4g} is not above ε = {design.epsilon:g}")
    numbers = (f"|θ*_f| ≈ {nf:.4g} (M_f = {design.M_f:g}), |θ*_g| ≈ {ng:.4g} (M_g = {design.M_g:g}), "
               f"min θ*_g ≈ {gmin:.4g} (ε = {design.epsilon:g}); f and g of the nominal plant at the "
               f"{tf.size} rule centres")
    detail = ("; ".join(problems) + f" (estimates: {numbers})") if problems else numbers
    return Premise("d", text, "estimated", not problems, detail)


def _linear_premises(check) -> list:
    """(a), its KYP certificate, (b) and §7's loop, from a DesignCheck."""
    k = check.kyp
    kyp = (Premise("a-kyp", "KYP certificate P > 0, A2ᵀP + PA2 < 0, P B_c = C", "checked numerically", True,
                   f"found: min eig P = {k.min_eig_P:.3g}, max eig(A2ᵀP + PA2) = {k.max_eig_lyap:.3g}, "
                   f"|P B_c − C| = {k.residual:.2g}") if k is not None else
           Premise("a-kyp", "KYP certificate P > 0, A2ᵀP + PA2 < 0, P B_c = C", "checked numerically", None,
                   "not computed (--no-kyp) or not found numerically" if check.spr else "no certificate: not SPR"))
    form = check.error_loop_form
    return [
        Premise("a", "H(s)L(s) strictly positive real", "proved", check.spr,
                "exact proof (sympy): " + ("SPR" if check.spr else "NOT SPR: " + "; ".join(check.proof.reasons))),
        kyp,
        Premise("b", "A1 = A0 − B Kᵀ and A2 = A0 − K0 Cᵀ Hurwitz", "proved",
                bool(check.A1_hurwitz and check.A2_hurwitz),
                f"exact Routh–Hurwitz: A1 {'yes' if check.A1_hurwitz else 'NO'}, "
                f"A2 {'yes' if check.A2_hurwitz else 'NO'}"),
        Premise("loop", "frozen-θ linearised error loop stable (docs/checks.md; necessary, not sufficient)",
                "checked numerically", check.error_loop_stable,
                f"{form} form: every eigenvalue in the open left half-plane; a stable loop proves nothing about "
                f"the adaptive nonlinear loop" if check.error_loop_stable else
                f"{form} form: an eigenvalue in the closed right half-plane; the design cannot work"),
    ]


def _run_premises(design: Design) -> list:
    """(c) and (e): only a run can tell."""
    names = ", ".join(f"{fi.name} ∈ [{fi.lo:g}, {fi.hi:g}]" for fi in design.fuzzy_inputs)
    gamma = ", ".join(f"{float(g):g}" for g in design.gamma)
    return [
        Premise("c", f"z = {'(x̂, ū)' if design.m else 'x̂'} stays inside the universes (bounded approximation error)",
                "not checkable before a run", None,
                f"{names}; 'fuzzyhinf simulate' reports the fraction of the run outside each universe"),
        Premise("e", "slowly varying θ̃ (the filtered-regressor identity holds for constant θ̃)",
                "not checkable before a run", None,
                f"γ = ({gamma}); the neglected term grows with γ"),
    ]


def _structure_premises(design: Design, sampled=None) -> list:
    """(f), (g), (h): what the theorem covers of the realisation, the observer form and the cases."""
    n = design.n
    if design.kind != "ohinf":
        f = Premise("f", "the L⁻¹-filtered robust terms", "not covered", None,
                    "the competitor has no u_h and no u_s; the theorem is the proposed controller's")
    elif n == 1:
        f = Premise("f", "the L⁻¹-filtered robust terms", "proved", True, "n = 1: L(s) = 1, direct = filtered")
    else:
        f = Premise("f", "the L⁻¹-filtered robust terms", "not covered", False,
                    f"n = {n}: u_h and u_s are applied directly (the filtered u_h would need ẽ1′, not measured); "
                    f"'H∞ term' is the paper's name for u_h, not a proven attenuation level")
    g = (Premise("g", "the error observer form", "proved", True, "observer form 'error'")
         if design.observer_form == "error" else
         Premise("g", "the error observer form", "not covered", False,
                 "observer form 'model': the SPR/Lyapunov argument covers ẽ alone; the loop's linear stability "
                 "is a separation argument (A2 and A1 − B(P0K0)ᵀ Hurwitz), not the theorem"))
    if sampled is None:
        period = design.sample_period
        text = ("continuous control as designed; not covered: case F (dead zone), H (saturation), I (backlash), "
                "J (delay) and sampled data (check it with --sample-time TS)") if period is None else (
                f"the design samples every {period:g} s (emulation, not covered; check it with --sample-time); "
                "not covered either: cases F, H, I, J")
        h = Premise("h", "no saturation, dead zone, delay or sampling", "not covered", None, text)
    else:
        h = Premise("h", "no saturation, dead zone, delay or sampling", "not covered", None,
                    f"sampled every {sampled.sample_time:g} s: emulation; its linear check (exact discretisation "
                    f"of the linearised loop with the held y_m and v) has spectral radius {sampled.spectral_radius:.6g} "
                    f"({'stable' if sampled.stable else 'UNSTABLE'}); cases F, H, I, J not covered")
    return [f, g, h]


def design_premises(check, sampled=None) -> list:
    """Every premise of docs/equations.md §16 for a checked design, in the order (a), KYP, (b), §7's loop, (c)–(h).

    Parameters
    ----------
    check : fuzzyhinf.checks.DesignCheck
    sampled : fuzzyhinf.sampled_check.SampledCheck, optional
        The sampled-data check, when one was run.

    Returns
    -------
    list of Premise
    """
    d = check.design
    universes, adaptation = _run_premises(d)
    return [*_linear_premises(check), universes, _theta_star_premise(d), adaptation,
            *_structure_premises(d, sampled)]
