"""Design checks of docs/equations.md §7: Hurwitz, exact SPR proof, KYP certificate, error loop.

:func:`check_design` runs every check on a :class:`~fuzzyhinf.design.Design`
and returns a :class:`DesignCheck`.  The SPR verdict is an exact proof
(:func:`fuzzyhinf.spr.spr_proof`, sympy on the gains' decimal text); the
frequency sweep and the KYP certificate are numerical cross-checks reported
beside it.  The linear objects are python-control systems so that a user can
go on with python-control (``bode``, ``pzmap``, ``step_response`` ...).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import linear, spr
from .design import Design, to_json_number
from .errors import OptionError

if TYPE_CHECKING:  # annotations only; loaded on first use
    import control

__all__ = ["DesignCheck", "check_design", "Verdict", "verdict", "error_loops", "hurwitz_exact", "effective_poles",
           "refuse_baseline"]


def hurwitz_exact(coefficients) -> bool:
    """Exact Hurwitz test of a monic polynomial (Routh–Hurwitz on rationals).

    Parameters
    ----------
    coefficients : sequence
        ``(a_1, ..., a_n)`` of ``s^n + a_1 s^(n-1) + ... + a_n`` (exact values).

    Returns
    -------
    bool
        True when every root has a strictly negative real part.
    """
    return spr.is_hurwitz_exact([1, *coefficients])


@dataclass
class DesignCheck:
    """Result of :func:`check_design` (:ref:`§7 <eq-s7>`).

    Attributes
    ----------
    design : Design
        The design as checked (after any convention override).
    convention : {"paper", "realizable"}
        How the written K0 was read.
    K0_written, K0_realizable : tuple of Rational
        Observer gain as written and the realisable gain used for ``A2``.
    A1, A2 : control.StateSpace
        ``(A1, B, Cᵀ, 0)`` and ``(A2, B, Cᵀ, 0)`` with ``A1 = A0 - B Kᵀ``,
        ``A2 = A0 - K0 Cᵀ``.
    A1_eigenvalues, A2_eigenvalues : ndarray of complex, shape (n,)
    A1_hurwitz, A2_hurwitz : bool
        Exact (Routh–Hurwitz on the rational characteristic polynomials).
    paper_A2_eigenvalues : ndarray or None
        Eigenvalues of the printed ``A1 - K0 Cᵀ`` (paper convention only).
    paper_A2_hurwitz : bool or None
    HL : control.TransferFunction
        ``H(s)L(s) = L(s)/det(sI - A2)``.
    proof : spr.SPRProof
        Exact SPR proof (``proof.spr`` is the verdict).
    sweep : spr.SPRSweep
        Numeric frequency sweep of ``Re H(jω)L(jω)``.
    kyp : spr.KYPCertificate or None
        ``P > 0``, ``A2ᵀP + PA2 < 0``, ``P B_c = C``; None when not found.
    P0 : ndarray, shape (n, n)
        Solution of ``A1ᵀP0 + P0A1 = -Q0`` (None when A1 is not Hurwitz).
    error_loop_form : {"error", "model"}
    error_loop_eigenvalues : dict of str to ndarray
        Eigenvalues of the linearised error loop for both observer forms.
    error_loop_stable : bool
        For the design's own form.
    compensation_gain : ndarray, shape (n,), or None
        ``P0K0`` (K0 the realisable gain): u_s = −(P0K0)ᵀê.  None when u_s is
        off (``compensation: false``, the competitor) or A1 is not Hurwitz.
    effective_eigenvalues : ndarray of complex, shape (n,), or None
        Eigenvalues of ``A0 − B(K + P0K0)ᵀ``, the tracking poles the law
        really feeds back (:ref:`§4 <eq-s4>`); None when :attr:`compensation_gain` is.
        With u_s off the effective poles are A1's.
    sampled : fuzzyhinf.sampled_check.SampledCheck or None
        The sampled-data check (``check_design(..., sample_time=TS)``).
    """

    design: Design
    convention: str
    K0_written: tuple
    K0_realizable: tuple
    A1: control.StateSpace
    A2: control.StateSpace
    A1_eigenvalues: np.ndarray
    A2_eigenvalues: np.ndarray
    A1_hurwitz: bool
    A2_hurwitz: bool
    paper_A2_eigenvalues: np.ndarray | None
    paper_A2_hurwitz: bool | None
    HL: control.TransferFunction
    proof: Any
    sweep: Any
    kyp: Any
    P0: np.ndarray | None
    error_loop_form: str
    error_loop_eigenvalues: dict = field(default_factory=dict)
    error_loop_stable: bool = False
    compensation_gain: np.ndarray | None = None
    effective_eigenvalues: np.ndarray | None = None
    sampled: Any = None

    @property
    def spr(self) -> bool:
        """The exact SPR verdict for ``H(s)L(s)``."""
        return bool(self.proof.spr)

    @property
    def sweep_agrees(self) -> bool | None:
        """Whether the numeric sweep agrees with the proof (None: sweep inconclusive)."""
        if self.sweep.verdict is None:
            return None
        return bool(self.sweep.verdict) == self.spr

    @property
    def passed(self) -> bool:
        """True when SPR holds, A1 and A2 are Hurwitz, the error loop is stable (and, when a sample time
        was given, the sampled loop is stable)."""
        sampled_ok = self.sampled is None or self.sampled.stable
        return self.spr and self.A1_hurwitz and self.A2_hurwitz and self.error_loop_stable and sampled_ok

    def failures(self) -> list[str]:
        """Human-readable list of the checks that failed (empty when :attr:`passed`)."""
        out = _failures(self.A1_hurwitz, self.A2_hurwitz, self.proof, self.error_loop_stable, self.error_loop_form)
        if self.sampled is not None and not self.sampled.stable:
            out.append(f"the sampled-data loop at T_s = {self.sampled.sample_time:g} s is unstable "
                       f"(spectral radius {self.sampled.spectral_radius:.6g} >= 1)")
        return out

    @property
    def premises(self) -> list:
        """The premises of the theorem (:ref:`§16 <eq-s16>`) with their status.

        :func:`fuzzyhinf.premises.design_premises` of this check.
        """
        from .premises import design_premises
        cached = self.__dict__.get("_premises")
        if cached is None or cached[0] is not self.sampled:
            cached = (self.sampled, design_premises(self, self.sampled))
            self.__dict__["_premises"] = cached
        return cached[1]

    def warnings(self) -> list[str]:
        """The premises estimated to fail (:attr:`fuzzyhinf.premises.Premise.warning`): reported, not failures."""
        return [f"({p.key}) {p.detail}" for p in self.premises if p.warning]

    def to_dict(self) -> dict:
        """JSON-ready summary (keys of ``fuzzyhinf check-spr --json``)."""
        def cplx(values):
            return [[float(np.real(z)), float(np.imag(z))] for z in values]

        d = self.design
        proof = self.proof.to_dict()
        out = {
            "design": d.name,
            "convention": self.convention,
            "passed": self.passed,
            "spr": self.spr,
            "A1_hurwitz": self.A1_hurwitz,
            "A2_hurwitz": self.A2_hurwitz,
            "error_loop_stable": self.error_loop_stable,
            "observer_form": self.error_loop_form,
            "K": [to_json_number(k) for k in d.K],
            "K0_written": [to_json_number(k) for k in self.K0_written],
            "K0_realizable": [to_json_number(k) for k in self.K0_realizable],
            "alpha": to_json_number(d.alpha),
            "lambda": to_json_number(d.lam),
            "A1_eigenvalues": cplx(self.A1_eigenvalues),
            "A2_eigenvalues": cplx(self.A2_eigenvalues),
            "paper_A2_hurwitz": self.paper_A2_hurwitz,
            "paper_A2_eigenvalues": None if self.paper_A2_eigenvalues is None else cplx(self.paper_A2_eigenvalues),
            "HL_numerator": proof.get("numerator"),
            "HL_denominator": proof.get("denominator"),
            "re_numerator": proof.get("re_numerator"),
            "re_numerator_expr": proof.get("re_numerator_expr"),
            "re_numerator_variable": "w = omega^2",
            "value_at_zero": proof.get("value_at_zero"),
            "high_frequency_limit": proof.get("high_frequency_limit"),
            "witnesses": proof.get("witnesses"),
            "witness_omegas": proof.get("witness_omegas"),
            "reasons": list(self.proof.reasons),
            "sweep": {
                "verdict": self.sweep.verdict,
                "agrees": self.sweep_agrees,
                "min_re_g": float(self.sweep.min_re_g),
                "omega_at_min": float(self.sweep.omega_at_min),
                "points": int(np.size(self.sweep.omega)),
            },
            "kyp": None if self.kyp is None else {
                "P": np.asarray(self.kyp.P).tolist(),
                "min_eig_P": float(self.kyp.min_eig_P),
                "max_eig_lyap": float(self.kyp.max_eig_lyap),
                "residual": float(self.kyp.residual),
            },
            "P0": None if self.P0 is None else np.asarray(self.P0).tolist(),
            "error_loop_eigenvalues": {k: cplx(v) for k, v in self.error_loop_eigenvalues.items()},
            "placed_poles": cplx(self.A1_eigenvalues),
            "compensation_gain": None if self.compensation_gain is None else
            [float(x) for x in self.compensation_gain],
            "effective_poles": None if self.effective_eigenvalues is None else cplx(self.effective_eigenvalues),
            "premises": [p.to_dict() for p in self.premises],
            "warnings": self.warnings(),
            "sampled_data": None if self.sampled is None else self.sampled.to_dict(),
            "failures": self.failures(),
        }
        return out


def check_design(design: Design, convention: str | None = None, *, kyp: bool = True,
                 sample_time: float | None = None, substeps: int | None = None,
                 frozen_theta: str = "ideal") -> DesignCheck:
    """Run every design check of :ref:`§7 <eq-s7>` (and the sampled-data check when a sample time is given).

    Parameters
    ----------
    design : Design
    convention : {"paper", "realizable"}, optional
        Read the written K0 in this convention instead of the design's own
        (``"realizable"`` on the paper's trolley uses ``K0 = (1, 2)`` as the
        observer gain itself).
    kyp : bool, default True
        Search a KYP certificate with cvxpy when the proof says SPR.
    sample_time : float, optional
        ``T_s``, s: also check the sampled-data loop
        (:func:`fuzzyhinf.sampled_check.check_sampled_loop`); an unstable one fails the check.
    substeps : int, optional
        Controller RK4 substeps per period (default ``T_s/dt``).
    frozen_theta : {"ideal", "initial"}, default "ideal"
        Where the sampled-data check freezes θ: at θ* (f̂ = f, ĝ = g) or at θ(0).

    Returns
    -------
    DesignCheck

    Raises
    ------
    DesignError
        Field ``controller.kind`` for a baseline (:ref:`§15 <eq-s15>`), naming the
        checks that apply to it (:func:`fuzzyhinf.baseline_verification.baseline_checks`).
    """
    refuse_baseline(design, "the design checks of docs/equations.md §7 (H(s)L(s) SPR, the KYP certificate, the linearised "
                    "error loop of the adaptive law)")
    if convention is not None and convention not in ("paper", "realizable"):
        raise OptionError("convention", convention, "'paper' or 'realizable'")
    if convention is not None and convention != design.observer_convention:
        design = design.with_changes({"controller": {"observer_convention": convention}})
    K, K0 = design.K, design.observer_gain
    v = verdict(design)
    paper_eigs = paper_ok = None
    if design.observer_convention == "paper":
        paper_eigs = np.linalg.eigvals(linear.paper_observer_matrix(K, design.K0_written))
        paper_ok = v.A2_hurwitz  # same characteristic polynomial by construction (docs/equations.md §5)
    sweep = spr.spr_frequency_sweep(K0, design.alpha)
    cert = spr.kyp_certificate_for(K0, design.alpha) if (kyp and v.proof.spr) else None
    gain, effective = effective_poles(design)
    sampled = None
    if sample_time is not None:
        from .sampled_check import check_sampled_loop
        sampled = check_sampled_loop(design, sample_time, substeps, frozen_theta)
    return DesignCheck(
        design=design, convention=design.observer_convention, K0_written=design.K0_written,
        K0_realizable=tuple(K0), A1=linear.closed_loop_system(K), A2=linear.observer_error_system(K0),
        A1_eigenvalues=np.linalg.eigvals(linear.state_feedback_matrix(K)),
        A2_eigenvalues=np.linalg.eigvals(linear.observer_matrix(K0)), A1_hurwitz=v.A1_hurwitz,
        A2_hurwitz=v.A2_hurwitz, paper_A2_eigenvalues=paper_eigs, paper_A2_hurwitz=paper_ok,
        HL=spr.filtered_transfer_function(K0, design.alpha), proof=v.proof, sweep=sweep, kyp=cert, P0=v.P0,
        error_loop_form=design.observer_form, error_loop_eigenvalues=v.error_loop_eigenvalues,
        error_loop_stable=v.error_loop_stable, compensation_gain=gain, effective_eigenvalues=effective,
        sampled=sampled,
    )


def effective_poles(design: Design) -> tuple:
    """``(P0K0, eig(A0 − B(K + P0K0)ᵀ))`` of a design (docs/equations.md §4), or ``(None, None)`` without u_s.

    Parameters
    ----------
    design : Design

    Returns
    -------
    gain : ndarray, shape (n,), or None
        ``P0K0`` with the realisable K0.
    poles : ndarray of complex, shape (n,), or None
        The tracking poles with compensation on.
    """
    if design.kind != "ohinf" or not design.compensation:
        return None, None
    if not hurwitz_exact(_charpoly_feedback(design.K)):
        return None, None
    K, K0 = design.K, design.observer_gain
    matrix = linear.effective_feedback_matrix(K, K0, design.Q0)
    return linear.compensation_gain(K, K0, design.Q0), np.linalg.eigvals(matrix)


@dataclass(frozen=True)
class Verdict:
    """The pass/fail part of docs/equations.md §7 (what :func:`check_design` decides :attr:`DesignCheck.passed` by).

    Attributes
    ----------
    A1_hurwitz, A2_hurwitz : bool
        Exact Routh–Hurwitz on the rational characteristic polynomials.
    proof : spr.SPRProof
        The exact SPR proof of ``H(s)L(s)``.
    P0 : ndarray or None
        ``A1ᵀP0 + P0A1 = −Q0`` (None when A1 is not Hurwitz).
    error_loop_eigenvalues : dict of str to ndarray
        The linearised error loop's eigenvalues for both observer forms (empty without P0).
    error_loop_form : str
        The design's observer form.
    error_loop_stable : bool
        For the design's own form.
    """

    A1_hurwitz: bool
    A2_hurwitz: bool
    proof: Any
    P0: np.ndarray | None
    error_loop_eigenvalues: dict
    error_loop_form: str
    error_loop_stable: bool

    @property
    def passed(self) -> bool:
        return bool(self.proof.spr and self.A1_hurwitz and self.A2_hurwitz and self.error_loop_stable)

    def failures(self) -> list[str]:
        """The checks that failed, in the order of docs/equations.md §7 (empty when :attr:`passed`)."""
        return _failures(self.A1_hurwitz, self.A2_hurwitz, self.proof, self.error_loop_stable, self.error_loop_form)


def refuse_baseline(design: Design, what: str) -> None:
    """DesignError (field ``controller.kind``) for a baseline design: ``what`` applies to the fuzzy controllers
    only; the message names the checks that apply to the baseline (:mod:`fuzzyhinf.baseline_verification`)."""
    if design.is_baseline:
        from .baseline_verification import applicable_checks_text
        from .errors import DesignError
        raise DesignError("controller.kind", design.kind, f"a fuzzy controller (ohinf, oiaftsfc) for {what}; "
                          + applicable_checks_text(design.kind))


def verdict(design: Design) -> Verdict:
    """docs/equations.md §7's hard checks of a design: A1, A2 Hurwitz, H(s)L(s) SPR (exact), error loop stable.

    The one definition of the verdict: :func:`check_design` reports it with
    the numerical cross-checks, and the tuner screens its candidates with it.
    For the competitor (``kind = "oiaftsfc"``), which has neither u_h nor u_s,
    the loop is §7's with ``1/λ = 0`` and ``P0K0 = 0`` (docs/equations.md §11).
    """
    K, K0 = design.K, design.observer_gain
    A1_hurwitz = hurwitz_exact(_charpoly_feedback(K))
    proof = spr.spr_proof(K0, design.alpha)
    P0, loops, stable = error_loops(design, A1_hurwitz)
    return Verdict(A1_hurwitz, hurwitz_exact(K0), proof, P0, loops, design.observer_form, stable)


def _failures(A1_hurwitz, A2_hurwitz, proof, stable, form) -> list[str]:
    out = []
    if not A1_hurwitz:
        out.append("A1 = A0 - B K^T is not Hurwitz")
    if not A2_hurwitz:
        out.append("A2 = A0 - K0 C^T is not Hurwitz")
    if not proof.spr:
        out.append("H(s)L(s) is not SPR: " + "; ".join(proof.reasons))
    if not stable:
        out.append(f"the linearised {form}-form error loop is unstable")
    return out


def error_loops(design: Design, A1_hurwitz: bool | None = None) -> tuple:
    """The linearised error loop of docs/equations.md §7 for both observer forms.

    Parameters
    ----------
    design : Design
    A1_hurwitz : bool, optional
        Whether ``A1`` is Hurwitz, when the caller knows it (default: the exact Routh test).

    Returns
    -------
    P0 : ndarray, shape (n, n), or None
        Solution of ``A1ᵀP0 + P0A1 = -Q0``; None when A1 is not Hurwitz (then no loop is formed).
    eigenvalues : dict of str to ndarray of complex, shape (2n,)
        Per form, ``"error"`` and ``"model"`` (empty without P0).  The competitor's law
        (docs/equations.md §11) has neither u_h (1/λ → 0) nor u_s.
    stable : bool
        Whether the loop of the design's own observer form is stable.
    """
    K, K0 = design.K, design.observer_gain
    if A1_hurwitz is None:
        A1_hurwitz = hurwitz_exact(_charpoly_feedback(K))
    A1 = linear.state_feedback_matrix(K)
    A2 = linear.observer_matrix(K0)
    P0 = linear.compensation_matrix(A1, design.Q0) if A1_hurwitz else None
    competitor = design.kind == "oiaftsfc"
    lam = math.inf if competitor else float(design.lam)
    loops = {}
    if P0 is not None:
        for form in ("error", "model"):
            M = linear.error_loop_matrix(A1, A2, design.observer_gain_array, P0, lam, form,
                                         compensation=design.compensation and not competitor)
            loops[form] = np.linalg.eigvals(M)
    stable = bool(P0 is not None and np.all(loops[design.observer_form].real < 0))
    return P0, loops, stable


def _charpoly_feedback(K) -> tuple:
    """Coefficients ``(k_1, ..., k_n)`` of ``det(sI - A1)`` for ``K = (k_n, ..., k_1)``."""
    return tuple(K[::-1])
