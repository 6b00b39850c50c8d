"""A float64 frequency sweep of ``Re H(jω)L(jω)``: numerical evidence beside the exact proof (docs/equations.md §7)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exact import exact_gain_vector, filter_alpha, filter_polynomial_coefficients

__all__ = ["SPRSweep", "spr_frequency_sweep"]

# ---------------------------------------------------------------------------
# Numerical frequency sweep
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SPRSweep:
    """Float64 frequency sweep of ``Re G(jω)``.

    Attributes
    ----------
    omega : ndarray, shape (N,)
        Frequencies, rad/s, ascending (includes ω = 0 for the default grid).
    re_g : ndarray, shape (N,)
        ``Re G(jω)`` at ``omega`` (inf/nan where ``D(jω) = 0``).
    min_re_g : float
        Minimum of ``re_g`` (for an SPR ``G`` this is the tiny positive value
        at the largest ω, since ``Re G → 0⁺``).
    omega_at_min : float
        Frequency (rad/s) of ``min_re_g``.
    high_frequency_product : float
        ``ω² Re G(jω)`` at the largest ω of the grid (≈ the limit of
        condition (iii)).
    high_frequency_settled : bool
        Whether ``ω² Re G`` at the largest ω agrees with its value a decade
        lower to 1 % (the limit is settled, not still decaying to 0).
    min_relative : float
        Minimum over the grid of the scale-free ratio
        ``r(ω) = p(ω²) / p̄(ω²) ∈ [-1, 1]``, where
        ``p = R_L R_D + w I_L I_D`` (``f(jω) = R_f(w) + jω I_f(w)``) and
        ``p̄`` is the same expression with every coefficient of ``R_L``,
        ``I_L``, ``R_D``, ``I_D`` replaced by its absolute value.
        ``r > 0 ⇔ Re G(jω) > 0``; ``r`` stays O(1) at high frequency.
    omega_at_min_relative : float
        Frequency (rad/s) of ``min_relative``.
    max_pole_real_ratio : float
        ``max Re(λ)/|λ|`` over the roots λ of ``D`` (``< 0`` for a stable ``D``).
    verdict : bool or None
        True: clearly stable poles, ``min_relative > rtol`` and a settled
        positive high-frequency product.  False: a clearly unstable pole, a
        clearly negative ``Re G`` somewhere (``min_relative < -rtol``), or a
        settled negative high-frequency product.  None: inconclusive (near
        the boundary at float64 precision).
    reasons : tuple of str
        Why the verdict is False or None.
    """

    omega: np.ndarray
    re_g: np.ndarray
    min_re_g: float
    omega_at_min: float
    high_frequency_product: float
    high_frequency_settled: bool
    min_relative: float
    omega_at_min_relative: float
    max_pole_real_ratio: float
    verdict: bool | None
    reasons: tuple


def _even_odd_float(desc: np.ndarray) -> tuple:
    """Float analogue of :func:`_even_odd`; returns descending arrays for ``np.polyval``."""
    asc = desc[::-1]
    re = np.array([c * (-1) ** (k // 2) for k, c in enumerate(asc) if k % 2 == 0] or [0.0])
    im = np.array([c * (-1) ** ((k - 1) // 2) for k, c in enumerate(asc) if k % 2 == 1] or [0.0])
    return re[::-1], im[::-1]


class _FloatG:
    def __init__(self, num: np.ndarray, den: np.ndarray):
        self.rl, self.il = _even_odd_float(num)
        self.rd, self.id = _even_odd_float(den)

    def parts(self, omega: np.ndarray):
        w = omega * omega
        pv = np.polyval
        # R(w), I(w) are polynomials in w whose coefficients already carry the
        # signs (-1)^k; evaluate them at +w.
        rl, il, rd, id_ = pv(self.rl, w), pv(self.il, w), pv(self.rd, w), pv(self.id, w)
        arl, ail = pv(np.abs(self.rl), w), pv(np.abs(self.il), w)
        ard, aid = pv(np.abs(self.rd), w), pv(np.abs(self.id), w)
        num = rl * rd + w * il * id_
        mag = arl * ard + w * ail * aid
        d2 = rd * rd + w * id_ * id_
        with np.errstate(divide="ignore", invalid="ignore"):
            re_g = num / d2
            rel = np.where(mag > 0, num / np.where(mag > 0, mag, 1.0), 0.0)
        return re_g, rel


def spr_frequency_sweep(observer_gain: Sequence, alpha: Any, omega: Any = None,
                        rtol: float = 1e-6) -> SPRSweep:
    """Numerical (float64) SPR check of ``G(s) = (s + α)^(n-1)/det(sI - A2)``.

    Parameters
    ----------
    observer_gain : sequence of n numbers
        ``K0`` (realisable convention); converted exactly, then to float64.
    alpha : number
        Filter parameter α > 0 (rad/s).
    omega : array_like, optional
        Frequencies in rad/s (finite, ``>= 0``).  By default ω = 0 plus
        20000 log-spaced points from ``1e-4·ω_lo`` to ``1e6·ω_hi``, where
        ``ω_lo``/``ω_hi`` are the smallest/largest of the non-zero pole
        magnitudes of ``D`` and α; around the smallest local minima of
        ``r(ω)`` (see :class:`SPRSweep`) the grid is refined.  A given grid is
        used as is.
    rtol : float, optional
        Relative tolerance of the verdict (on ``r`` and on the pole ratio).

    Returns
    -------
    SPRSweep

    Notes
    -----
    ``G(jω)`` is evaluated through the even/odd split
    ``f(jω) = R_f(ω²) + jω I_f(ω²)`` of numerator and denominator, with real
    Horner evaluations only, so ``Re G = (R_L R_D + ω² I_L I_D)/(R_D² + ω² I_D²)``
    keeps its relative accuracy up to very high ω.  This is evidence, not a
    proof; see :func:`spr_proof`.
    """
    k0 = exact_gain_vector(observer_gain)
    a = filter_alpha(alpha)
    n = len(k0)
    num = np.array([float(c) for c in filter_polynomial_coefficients(a, n)])
    den = np.array([1.0] + [float(c) for c in k0])
    g = _FloatG(num, den)
    poles = np.roots(den)
    max_ratio = _max_pole_real_ratio(poles)
    if omega is None:
        scales = [float(mag) for mag in np.abs(poles) if mag > 0] + ([float(a)] if n > 1 else [])
        grid, re_g, rel = _default_grid(g, scales)
    else:
        grid = np.sort(np.asarray(omega, dtype=float).ravel())
        if grid.size == 0 or not np.all(np.isfinite(grid)) or grid[0] < 0:
            raise ValueError("omega: expected a non-empty array of finite frequencies >= 0 (rad/s)")
        re_g, rel = g.parts(grid)

    min_re_g, omega_at_min = _finite_minimum(re_g, grid)
    j_min = int(np.argmin(rel))
    hf, settled = _high_frequency_product(g, grid, re_g, given_grid=omega is not None)
    verdict, reasons = _sweep_verdict(max_ratio, float(rel[j_min]), float(grid[j_min]), hf, settled,
                                      float(rel[-1]), float(grid[-1]), rtol)
    return SPRSweep(
        omega=grid, re_g=re_g, min_re_g=min_re_g, omega_at_min=omega_at_min,
        high_frequency_product=hf, high_frequency_settled=settled,
        min_relative=float(rel[j_min]), omega_at_min_relative=float(grid[j_min]),
        max_pole_real_ratio=max_ratio, verdict=verdict, reasons=reasons,
    )


def _finite_minimum(values: np.ndarray, grid: np.ndarray) -> tuple:
    """``(min, ω at the min)`` over the finite ``values`` (NaNs when none is finite)."""
    finite = np.isfinite(values)
    if not finite.any():
        return float("nan"), float("nan")
    i_min = int(np.argmin(np.where(finite, values, np.inf)))
    return float(values[i_min]), float(grid[i_min])


def _max_pole_real_ratio(poles: np.ndarray) -> float:
    """``max Re(λ)/|λ|`` over the roots λ of ``D`` (a root at 0 counts as 0; −1 when there is none)."""
    mags = np.abs(poles)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = np.where(mags > 0, poles.real / np.where(mags > 0, mags, 1.0), 0.0)
    return float(np.max(ratios)) if ratios.size else -1.0


def _default_grid(g: _FloatG, scales: list) -> tuple:
    """ω = 0 and 20000 log-spaced ω from 1e-4·min(scales) to 1e6·max(scales), refined at the minima.

    Returns ``(omega, re_g, rel)``, each of shape (N,).
    """
    lo = min(scales) if scales else 1.0
    hi = max(scales) if scales else 1.0
    grid = np.concatenate([[0.0], np.logspace(np.log10(lo) - 4, np.log10(hi) + 6, 20000)])
    re_g, rel = g.parts(grid)
    return _refine(g, grid, re_g, rel)


def _high_frequency_product(g: _FloatG, grid, re_g, given_grid: bool) -> tuple:
    """``(ω² Re G at the top ω, settled)``: settled when it matches its value a decade lower to 1 %."""
    w_top = grid[-1]
    hf = float(w_top**2 * re_g[-1])
    if not given_grid:
        w_prev = np.array([w_top / 10.0])
        re_prev, _ = g.parts(w_prev)
        hf_prev = float(w_prev[0] ** 2 * re_prev[0])
    else:
        below = np.nonzero(grid <= w_top / 10.0)[0]
        hf_prev = float(grid[below[-1]] ** 2 * re_g[below[-1]]) if below.size and grid[below[-1]] > 0 else float("nan")
    settled = bool(np.isfinite(hf) and np.isfinite(hf_prev) and abs(hf - hf_prev) <= 1e-2 * abs(hf))
    return hf, settled


def _sweep_verdict(max_ratio, min_rel, omega_at_min_rel, hf, settled, r_top, w_top, rtol) -> tuple:
    """``(verdict, reasons)`` of :class:`SPRSweep` from the sweep's extreme values."""
    false_reasons, none_reasons = [], []
    if max_ratio > rtol:
        false_reasons.append(f"D has a root with Re λ/|λ| = {max_ratio:.3g} > 0 (unstable)")
    elif max_ratio >= -rtol:
        none_reasons.append(f"D has a root with Re λ/|λ| = {max_ratio:.3g}, within rtol of the imaginary axis")
    if min_rel < -rtol:
        false_reasons.append(f"Re G(jω) < 0 at ω ≈ {omega_at_min_rel:.6g} rad/s (relative {min_rel:.3g})")
    elif min_rel <= rtol:
        none_reasons.append(f"Re G(jω) is within rtol of 0 at ω ≈ {omega_at_min_rel:.6g} rad/s (relative {min_rel:.3g})")
    if settled and hf < 0 and r_top < -rtol:
        false_reasons.append(f"ω² Re G(jω) → {hf:.6g} < 0 at high frequency")
    elif not (settled and hf > 0 and r_top > rtol):
        none_reasons.append(f"ω² Re G(jω) = {hf:.6g} at ω = {w_top:.3g} rad/s is not clearly settled positive")
    if false_reasons:
        return False, tuple(false_reasons)
    if none_reasons:
        return None, tuple(none_reasons)
    return True, ()


def _refine(g: _FloatG, grid, re_g, rel, count: int = 8, points: int = 64, levels: int = 3):
    """Zoom into the ``count`` smallest interior local minima of ``rel``."""
    extra_w, extra_re, extra_rel = [], [], []
    interior = np.nonzero((rel[1:-1] <= rel[:-2]) & (rel[1:-1] <= rel[2:]))[0] + 1
    if interior.size:
        picks = interior[np.argsort(rel[interior])[:count]]
        for i in picks:
            lo, hi = grid[i - 1], grid[i + 1]
            for _ in range(levels):
                sub = np.linspace(lo, hi, points)
                sre, srel = g.parts(sub)
                extra_w.append(sub)
                extra_re.append(sre)
                extra_rel.append(srel)
                k = int(np.argmin(srel))
                lo, hi = sub[max(k - 1, 0)], sub[min(k + 1, points - 1)]
    if not extra_w:
        return grid, re_g, rel
    allw = np.concatenate([grid] + extra_w)
    allre = np.concatenate([re_g] + extra_re)
    allrel = np.concatenate([rel] + extra_rel)
    order = np.argsort(allw, kind="stable")
    allw, allre, allrel = allw[order], allre[order], allrel[order]
    keep = np.concatenate([[True], np.diff(allw) > 0])
    return allw[keep], allre[keep], allrel[keep]
