"""``fuzzyhinf check-spr DESIGN.json [--convention paper|realizable] [--json]``."""
from __future__ import annotations

import argparse
import json

import numpy as np

from ..design import load_design


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "check-spr", help="prove (or refute) that H(s)L(s) is SPR and that A1, A2 are Hurwitz",
        description="Spec §7 design checks: A1 and A2 Hurwitz, exact SPR proof of H(s)L(s) with sympy, "
                    "numeric sweep, KYP certificate, linearised error loop. "
                    "Exit 0 when every check passes, 1 when one fails, 2 on bad input.")
    p.add_argument("design", help="design file (JSON, format fuzzyhinf.design/1)")
    p.add_argument("--convention", choices=["paper", "realizable"], default=None,
                   help="read the written K0 in this convention (default: the design's own)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    p.add_argument("--no-kyp", action="store_true", help="skip the KYP certificate (LMI)")
    p.set_defaults(func=handler)


def _fmt_eigs(values) -> str:
    return ", ".join(_fmt_c(z) for z in sorted(values, key=lambda z: (z.real, z.imag)))


def _fmt_c(z) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"


def _vec(values) -> str:
    return "(" + ", ".join(str(v) for v in values) + ")"


def format_report(check) -> str:
    """The human-readable report of :func:`fuzzyhinf.checks.check_design`."""
    d, pr = check.design, check.proof
    ok = lambda b: "yes" if b else "NO"  # noqa: E731
    lines = [f"Design '{d.name}'" + (f" ({d.source})" if d.source else ""),
             f"  n = {d.n}, m = {d.m}, observer form '{d.observer_form}', alpha = {d.alpha}, lambda = {d.lam}",
             f"  K  = {_vec(d.K)}  (k_n, ..., k_1)"]
    if check.convention == "paper":
        lines.append(f"  K0 = {_vec(check.K0_written)} as written, paper convention (A2 = A1 - K0 C^T)")
        lines.append(f"     -> realisable observer gain K0' = {_vec(check.K0_realizable)} (A2 = A0 - K0' C^T, same H(s))")
    else:
        lines.append(f"  K0 = {_vec(check.K0_realizable)} realisable convention (A2 = A0 - K0 C^T)")
    lines += ["",
              f"A1 = A0 - B K^T    Hurwitz: {ok(check.A1_hurwitz)}   eigenvalues: {_fmt_eigs(check.A1_eigenvalues)}",
              f"A2 = A0 - K0 C^T   Hurwitz: {ok(check.A2_hurwitz)}   eigenvalues: {_fmt_eigs(check.A2_eigenvalues)}"]
    if check.paper_A2_eigenvalues is not None:
        lines.append(f"printed A1 - K0 C^T Hurwitz: {ok(check.paper_A2_hurwitz)}   eigenvalues: "
                     f"{_fmt_eigs(check.paper_A2_eigenvalues)}")
    num = " ".join(str(c) for c in pr.numerator)
    den = " ".join(str(c) for c in pr.denominator)
    lines += ["",
              "H(s)L(s) = L(s) / det(sI - A2)",
              f"  numerator coefficients (descending s):   {num}",
              f"  denominator coefficients (descending s): {den}",
              f"  Re G(jw) numerator, w = omega^2:  p(w) = {pr.re_numerator_expr}",
              f"  p(0) = {pr.value_at_zero}   lim omega^2 Re G(j omega) = {pr.high_frequency_limit}"]
    if pr.witnesses:
        ws = ", ".join(f"w = {w} (omega = {o:.6g} rad/s)" for w, o in zip(pr.witnesses, pr.witness_omegas))
        lines.append(f"  non-negative real roots of p (witnesses): {ws}")
    else:
        lines.append("  non-negative real roots of p: none")
    lines.append(f"  exact verdict: {'SPR' if check.spr else 'NOT SPR'}")
    for r in pr.reasons:
        lines.append(f"    - {r}")
    sw = check.sweep
    agree = {True: "agrees", False: "DISAGREES", None: "inconclusive"}[check.sweep_agrees]
    lines.append(f"  numeric sweep ({np.size(sw.omega)} points): min Re G = {sw.min_re_g:.6g} "
                 f"at omega = {sw.omega_at_min:.6g} rad/s ({agree})")
    if check.kyp is not None:
        k = check.kyp
        lines.append(f"  KYP certificate: P > 0 (min eig {k.min_eig_P:.3g}), A2^T P + P A2 < 0 "
                     f"(max eig {k.max_eig_lyap:.3g}), |P B_c - C| = {k.residual:.2g}")
        lines.append("    P = " + np.array2string(np.asarray(k.P), precision=6, separator=", ").replace("\n", "\n        "))
    elif check.spr:
        lines.append("  KYP certificate: not computed or not found numerically")
    lines.append("")
    for form, eigs in check.error_loop_eigenvalues.items():
        mark = " (the design's form)" if form == check.error_loop_form else ""
        stable = bool(np.all(np.real(eigs) < 0))
        lines.append(f"Linearised error loop, {form} form{mark}: {'stable' if stable else 'UNSTABLE'}")
        lines.append(f"  eigenvalues: {_fmt_eigs(eigs)}")
    lines.append("")
    if check.passed:
        lines.append("Verdict: PASS (SPR, A1 and A2 Hurwitz, error loop stable)")
    else:
        lines.append("Verdict: FAIL")
        lines += [f"  - {f}" for f in check.failures()]
    return "\n".join(lines)


def handler(args: argparse.Namespace) -> int:
    from ..checks import check_design

    design = load_design(args.design)
    check = check_design(design, convention=args.convention, kyp=not args.no_kyp)
    if args.json:
        print(json.dumps(check.to_dict(), indent=2))
    else:
        print(format_report(check))
    return 0 if check.passed else 1
