"""The human-readable report of the spec §7 design checks.

:func:`format_report` renders a :class:`fuzzyhinf.checks.DesignCheck` as the
text that ``fuzzyhinf check-spr`` prints and that the design report
(:func:`fuzzyhinf.report.write_report`) embeds.
"""
from __future__ import annotations

import numpy as np

from .formatting import eigenvalues_text, flag_text, number_text, value_text

__all__ = ["format_report"]


def _gain_lines(check) -> list:
    """Design name, sizes, K and K0 (as written and realisable)."""
    d = check.design
    lines = [f"Design '{d.name}'" + (f" ({d.source})" if d.source else ""),
             f"  n = {d.n}, m = {d.m}, observer form '{d.observer_form}', alpha = {number_text(d.alpha)}, "
             f"lambda = {number_text(d.lam)}",
             f"  K  = {value_text(tuple(d.K))}  (k_n, ..., k_1)"]
    if check.convention == "paper":
        lines.append(f"  K0 = {value_text(tuple(check.K0_written))} as written, paper convention (A2 = A1 - K0 C^T)")
        lines.append(f"     -> realisable observer gain K0' = {value_text(tuple(check.K0_realizable))} "
                     f"(A2 = A0 - K0' C^T, same H(s))")
    else:
        lines.append(f"  K0 = {value_text(tuple(check.K0_realizable))} realisable convention (A2 = A0 - K0 C^T)")
    return lines


def _hurwitz_lines(check) -> list:
    """A1 and A2 (and the printed A1 - K0 C^T of a paper-convention K0): Hurwitz and eigenvalues."""
    lines = [f"A1 = A0 - B K^T    Hurwitz: {flag_text(check.A1_hurwitz, 'NO')}   eigenvalues: "
             f"{eigenvalues_text(check.A1_eigenvalues)}",
             f"A2 = A0 - K0 C^T   Hurwitz: {flag_text(check.A2_hurwitz, 'NO')}   eigenvalues: "
             f"{eigenvalues_text(check.A2_eigenvalues)}"]
    if check.paper_A2_eigenvalues is not None:
        lines.append(f"printed A1 - K0 C^T Hurwitz: {flag_text(check.paper_A2_hurwitz, 'NO')}   eigenvalues: "
                     f"{eigenvalues_text(check.paper_A2_eigenvalues)}")
    return lines


def _spr_lines(check) -> list:
    """The exact SPR proof of H(s)L(s), its witnesses and reasons, the numeric sweep."""
    from .spr import exact_text, re_numerator_text

    pr, sw = check.proof, check.sweep
    p_text = re_numerator_text(pr)
    lines = ["H(s)L(s) = L(s) / det(sI - A2)",
             f"  numerator coefficients (descending s):   {' '.join(number_text(c) for c in pr.numerator)}",
             f"  denominator coefficients (descending s): {' '.join(number_text(c) for c in pr.denominator)}",
             f"  Re G(jw) numerator, w = omega^2:  p(w) = {p_text}",
             f"  p(0) = {number_text(pr.value_at_zero)}   lim omega^2 Re G(j omega) = "
             f"{number_text(pr.high_frequency_limit)}"]
    if pr.witnesses:
        ws = ", ".join(f"w = {exact_text(w)} (omega = {o:.6g} rad/s)" for w, o in zip(pr.witnesses, pr.witness_omegas))
        lines.append(f"  non-negative real roots of p (witnesses): {ws}")
    else:
        lines.append("  non-negative real roots of p: none")
    lines.append(f"  exact verdict: {'SPR' if check.spr else 'NOT SPR'}")
    lines += [f"    - {r}" for r in pr.reasons]
    agree = {True: "agrees", False: "DISAGREES", None: "inconclusive"}[check.sweep_agrees]
    lines.append(f"  numeric sweep ({np.size(sw.omega)} points): min Re G = {sw.min_re_g:.6g} "
                 f"at omega = {sw.omega_at_min:.6g} rad/s ({agree})")
    return lines


def _kyp_lines(check) -> list:
    """The KYP certificate P (spec §7), or why there is none."""
    k = check.kyp
    if k is None:
        return ["  KYP certificate: not computed or not found numerically"] if check.spr else []
    matrix = np.array2string(np.asarray(k.P), precision=6, separator=", ").replace("\n", "\n        ")
    return [f"  KYP certificate: P > 0 (min eig {k.min_eig_P:.3g}), A2^T P + P A2 < 0 "
            f"(max eig {k.max_eig_lyap:.3g}), |P B_c - C| = {k.residual:.2g}",
            "    P = " + matrix]


def _error_loop_lines(check) -> list:
    """Stability and eigenvalues of the linearised error loop, each observer form."""
    lines = []
    for form, eigs in check.error_loop_eigenvalues.items():
        mark = " (the design's form)" if form == check.error_loop_form else ""
        stable = bool(np.all(np.real(eigs) < 0))
        lines.append(f"Linearised error loop, {form} form{mark}: {'stable' if stable else 'UNSTABLE'}")
        lines.append(f"  eigenvalues: {eigenvalues_text(eigs)}")
    return lines


def format_report(check) -> str:
    """The human-readable report of :func:`fuzzyhinf.checks.check_design`.

    Parameters
    ----------
    check : fuzzyhinf.checks.DesignCheck

    Returns
    -------
    str
        Several lines (no trailing newline): the gains, A1/A2 Hurwitz with
        their eigenvalues (1/s), the SPR proof of H(s)L(s), the KYP
        certificate, the linearised error loop and the verdict.
    """
    lines = _gain_lines(check) + [""] + _hurwitz_lines(check) + [""] + _spr_lines(check) + _kyp_lines(check)
    lines += [""] + _error_loop_lines(check) + [""]
    if check.passed:
        lines.append("Verdict: PASS (SPR, A1 and A2 Hurwitz, error loop stable)")
    else:
        lines.append("Verdict: FAIL")
        lines += [f"  - {f}" for f in check.failures()]
    return "\n".join(lines)
