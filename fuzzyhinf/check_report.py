"""The human-readable report of the docs/equations.md §7 design checks.

:func:`format_report` renders a :class:`fuzzyhinf.checks.DesignCheck` as the
text that ``fuzzyhinf check-spr`` prints and that the design report
(:func:`fuzzyhinf.report.write_report`) embeds.
"""
from __future__ import annotations

import numpy as np

from .formatting import eigenvalues_text, flag_text, number_text, value_text

__all__ = ["format_report", "format_markdown", "tracking_pole_lines"]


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


def tracking_pole_lines(check) -> list:
    """The tracking poles: placed (A1) and effective (``A0 − B(K + P0K0)ᵀ``, docs/equations.md §4), and P0K0."""
    placed = f"  placed (A1 = A0 - B K^T):             {eigenvalues_text(check.A1_eigenvalues)}"
    if check.effective_eigenvalues is None:
        why = ("no compensation term (compensation: false)" if check.design.compensation else
               "no compensation term (the competitor)") if check.A1_hurwitz else "A1 is not Hurwitz"
        return ["Tracking poles (1/s): what the law feeds back", placed,
                f"  effective: the placed ones ({why})"]
    return ["Tracking poles (1/s): u_s = -(P0 K0)^T ehat is linear in ehat, so the law feeds back (K + P0 K0)^T ehat",
            placed,
            f"  effective (A0 - B (K + P0 K0)^T):     {eigenvalues_text(check.effective_eigenvalues)}",
            f"  P0 K0 = {_six(check.compensation_gain)}  (realisable K0, A1^T P0 + P0 A1 = -Q0)"]


def _six(values) -> str:
    return value_text(tuple(values), 6)


def premise_lines(check) -> list:
    """The premises of the theorem (docs/equations.md §16) with their status: one line each, the detail below."""
    lines = ["Premises of the theorem (docs/guarantees.md):"]
    for p in check.premises:
        mark = {True: "holds", False: "WARNING" if p.warning else "NO", None: "unknown"}[p.holds]
        lines.append(f"  ({p.key}) {p.premise}: {p.status}, {mark}")
        lines.append(f"      {p.detail}")
    return lines


def sampled_lines(check) -> list:
    """The sampled-data check (docs/equations.md §7 with the §14 hold), when one was run."""
    s = check.sampled
    if s is None:
        return []
    point = s.point
    steps = f"{s.substeps} controller RK4 substep{'s' if s.substeps != 1 else ''} of {s.sample_time / s.substeps:g} s"
    return [f"Sampled-data loop at T_s = {s.sample_time:g} s ({steps}): {'stable' if s.stable else 'UNSTABLE'}",
            f"  spectral radius of the period map: {s.spectral_radius:.6g} (its mode's rate ln(rho)/T_s = "
            f"{s.slowest_rate:.6g} 1/s)",
            f"  linear plant: the nominal plant at the reference's equilibrium x* = {_six(point.x)}"
            + (f", u* = {_six(point.ubar)}" if point.ubar.size else f", u* = {point.v:.6g}")
            + f", g* = {point.g:.6g}; held y_m, reference and v over the period",
            "  theta frozen at " + ("the ideal theta* (f-hat = f, g-hat = g at the sample)" if s.frozen_theta == "ideal"
                                    else "theta(0) (f-hat, g-hat constant: the plant's dynamics uncancelled)")]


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
    """The KYP certificate P (docs/equations.md §7), or why there is none."""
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
        their eigenvalues (1/s), the placed and the effective tracking poles,
        the SPR proof of H(s)L(s), the KYP certificate, the linearised error
        loop, the sampled-data loop (when checked), the premises with their
        status, the warnings and the verdict (the last line of a PASS).
    """
    lines = _gain_lines(check) + [""] + _hurwitz_lines(check) + [""] + tracking_pole_lines(check)
    lines += [""] + _spr_lines(check) + _kyp_lines(check)
    lines += [""] + _error_loop_lines(check) + [""]
    if check.sampled is not None:
        lines += sampled_lines(check) + [""]
    lines += premise_lines(check) + [""] + _verdict_lines(check)
    return "\n".join(lines)


def _verdict_lines(check) -> list:
    """The premise warnings, what a PASS proves, and the verdict (its last line for a PASS)."""
    warnings = check.warnings()
    lines = ["Warnings (premise estimates, not failures):"] + [f"  - {w}" for w in warnings] if warnings else []
    if check.passed:
        sampled = "" if check.sampled is None else f", sampled loop stable at T_s = {check.sampled.sample_time:g} s"
        return lines + ["A PASS proves premises (a) and (b) and checks the frozen-theta linearised loop; it does not "
                        "prove the design (the other premises above)",
                        f"Verdict: PASS (SPR, A1 and A2 Hurwitz, error loop stable{sampled})"]
    return lines + ["Verdict: FAIL"] + [f"  - {f}" for f in check.failures()]


def format_markdown(check) -> str:
    """:func:`format_report` as Markdown (``check-spr --markdown``): tables of the checks, the poles and the premises.

    Parameters
    ----------
    check : fuzzyhinf.checks.DesignCheck

    Returns
    -------
    str
        Markdown (no trailing newline).
    """
    d = check.design
    eff = "—" if check.effective_eigenvalues is None else eigenvalues_text(check.effective_eigenvalues)
    rows = [("H(s)L(s) SPR (exact proof)", flag_text(check.spr, "NO")), ("A1 Hurwitz", flag_text(check.A1_hurwitz, "NO")),
            ("A2 Hurwitz", flag_text(check.A2_hurwitz, "NO")),
            (f"linearised error loop ({check.error_loop_form} form) stable", flag_text(check.error_loop_stable, "NO"))]
    if check.sampled is not None:
        rows.append((f"sampled-data loop at T_s = {check.sampled.sample_time:g} s stable "
                     f"(spectral radius {check.sampled.spectral_radius:.6g})", flag_text(check.sampled.stable, "NO")))
    out = [f"## Checks of design `{d.name}`", "", "| check | result |", "|---|---|"]
    out += [f"| {a} | {b} |" for a, b in rows]
    out += ["", "| tracking poles (1/s) | |", "|---|---|",
            f"| placed, A1 = A0 − B Kᵀ | {eigenvalues_text(check.A1_eigenvalues)} |",
            f"| effective, A0 − B(K + P0K0)ᵀ | {eff} |",
            f"| P0K0 | {'—' if check.compensation_gain is None else _six(check.compensation_gain)} |",
            "", "| premise (docs/guarantees.md) | status | holds | detail |", "|---|---|---|---|"]
    for p in check.premises:
        holds = {True: "yes", False: "**warning**" if p.warning else "no", None: "unknown"}[p.holds]
        out.append(f"| ({p.key}) {p.premise} | {p.status} | {holds} | {p.detail.replace('|', '/')} |")
    verdict = "PASS" if check.passed else "FAIL: " + "; ".join(check.failures())
    return "\n".join(out + ["", f"**Verdict: {verdict}**"])
