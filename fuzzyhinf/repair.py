"""Design repair (docs/equations.md §12 "Repair"): the nearest design that passes the checks of §7.

For a design that fails :func:`fuzzyhinf.checks.check_design`,
:func:`repair_design` looks for the passing design nearest to it that
changes only the observer poles (the eigenvalues of ``A2 = A0 - K0 Cᵀ``);
only when no such design is found does it also change α of
``L(s) = (s + α)^(n-1)``.  K, λ, γ and everything else stay as they are: a
design whose ``A1`` is not Hurwitz is not repairable this way.

Distance
--------
With ``z = log(-p)`` (principal complex logarithm, so ``-p = r e^{iφ}`` gives
``z = log r + iφ``) the *log-pole distance* between two pole sets is

    d(P, P0) = sqrt( min over pairings  Σ_i |z_i − z0_π(i)|²  +  (log α − log α0)² )

(the pairing by :func:`scipy.optimize.linear_sum_assignment`; the α term only
when α changes).  A relative change of a pole's magnitude and a rotation of
it count alike, and the distance does not depend on the time unit.

Search
------
The candidate poles are ``p = -exp(a ± ib)`` (``0 ≤ b < π/2``: Hurwitz by
construction), for each number of complex pairs ``0..n//2``.  For each such
structure the search walks the straight line (in these coordinates) from the
design's poles towards poles that are SPR by construction
(:func:`fuzzyhinf.placement.spr_observer_poles`: n−1 poles at −α, one at
−fast, for a few values of fast), takes the first point of the line that
passes (a grid of 32 points, then bisection), and from there minimises the
distance with SLSQP subject to the checks, written as two margins that must
be ≥ ``margin``:

* SPR: with ``p(w)`` the exact numerator of ``Re G(jω)`` in ``w = ω²``
  (:func:`fuzzyhinf.spr.hurwitz_and_re_numerator`, as in :func:`fuzzyhinf.spr.spr_proof`),
  ``min_{u∈[0,1]} (1−u)^(n−1) p(u/(1−u))`` divided by ``Σ|p_k|`` (positive exactly when ``p(w) > 0`` on ``[0, ∞)`` and
  its leading coefficient is positive);
* error loop: ``−max Re λ / max |λ|`` over the eigenvalues of the linearised
  error loop of the design's observer form (:func:`fuzzyhinf.linear.error_loop_matrix`).

The nearest point found is placed (:func:`fuzzyhinf.placement.observer_gain`,
``digits`` significant digits) and the design is accepted only when the
exact checks of :func:`~fuzzyhinf.checks.check_design` pass on the written
gains.  The result is a local optimum of a few-dimensional problem: the
nearest design the search finds, not a global guarantee.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .design import Design, parse_design, to_json_number
from .formatting import eigenvalues_text, value_text

__all__ = ["Repair", "repair_design", "observer_poles", "log_pole_distance", "MARGIN", "DIGITS"]

#: Smallest relative SPR and error-loop margin the search accepts (see the module docstring).
MARGIN = 1e-4
#: Significant digits of the written repaired K0.
DIGITS = 6
#: ``fast / α`` of the SPR-by-construction targets the continuation walks towards.
FAST_RATIOS = (1.0, 2.0, 5.0, 20.0)
_B_MAX = math.pi / 2 - 1e-3  # |arg(-p)| < π/2: Hurwitz with a margin


@dataclass
class Repair:
    """Result of :func:`repair_design`.

    Attributes
    ----------
    status : {"passing", "repaired", "not repairable"}
    design : Design
        The design as checked (after any convention override).
    check : DesignCheck
        Its checks (:ref:`§7 <eq-s7>`).
    fixed : Design or None
        The repaired design (realisable K0), None unless ``status == "repaired"``.
    fixed_check : DesignCheck or None
        The exact checks of ``fixed`` (all pass).
    poles_before, poles_after : ndarray of complex, shape (n,)
        Observer poles (eigenvalues of A2), 1/s; ``poles_after`` None unless repaired.
    alpha_before, alpha_after : float
        α of L(s), 1/s.
    distance : float or None
        Log-pole distance from ``design`` to ``fixed`` (dimensionless).
    varied : tuple of str
        What the search changed: ``("observer poles",)`` or ``("observer poles", "alpha")``.
    reason : str
        Why a design is passing or not repairable.
    evaluations : int
        Candidate evaluations of the search.
    """

    status: str
    design: Design
    check: Any
    fixed: Design | None = None
    fixed_check: Any = None
    poles_before: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poles_after: np.ndarray | None = None
    alpha_before: float = math.nan
    alpha_after: float = math.nan
    distance: float | None = None
    varied: tuple = ()
    reason: str = ""
    evaluations: int = 0

    @property
    def repaired(self) -> bool:
        """Whether a passing design was found (``status == "repaired"``)."""
        return self.status == "repaired"

    def changes(self) -> list[str]:
        """What changed, as lines a user reads (empty unless repaired)."""
        if not self.repaired:
            return []
        c0, c1 = self.check, self.fixed_check
        out = [f"observer poles ({eigenvalues_text(self.poles_before)}) -> ({eigenvalues_text(self.poles_after)})",
               f"K0 (realisable) {value_text(tuple(c0.K0_realizable))} -> {value_text(tuple(c1.K0_realizable))}"]
        if self.alpha_after != self.alpha_before:
            out.append(f"alpha {self.alpha_before:g} -> {self.alpha_after:g}")
        out.append(f"log-pole distance {self.distance:.6g}")
        return out

    def to_dict(self) -> dict:
        """JSON-ready summary (``check-spr --repair --json``)."""
        def cplx(values):
            return None if values is None else [[float(np.real(z)), float(np.imag(z))] for z in values]

        return {"status": self.status, "design": self.design.name, "reason": self.reason,
                "failures": self.check.failures(), "varied": list(self.varied),
                "poles_before": cplx(self.poles_before), "poles_after": cplx(self.poles_after),
                "alpha_before": self.alpha_before, "alpha_after": self.alpha_after,
                "distance": self.distance, "evaluations": self.evaluations,
                "K0_before": [to_json_number(k) for k in self.check.K0_realizable],
                "K0_after": None if self.fixed is None else [to_json_number(k) for k in self.fixed.K0_written],
                "fixed_check": None if self.fixed_check is None else self.fixed_check.to_dict()}


def observer_poles(K0) -> np.ndarray:
    """Eigenvalues of ``A2 = A0 - K0 Cᵀ``: the roots of ``s^n + K0[0] s^(n-1) + ... + K0[n-1]``, 1/s."""
    return np.roots(np.concatenate([[1.0], [float(k) for k in K0]])).astype(complex)


def _log_poles(poles) -> np.ndarray:
    p = np.asarray(poles, dtype=complex)
    with np.errstate(divide="ignore"):
        return np.log(-p)


def log_pole_distance(poles, reference, alpha=None, alpha_reference=None) -> float:
    """Log-pole distance ``d(P, P0)`` of the module docstring (dimensionless).

    Parameters
    ----------
    poles, reference : sequence of complex, shape (n,)
        Two pole sets (each closed under conjugation), 1/s.
    alpha, alpha_reference : float, optional
        α of the two designs; the term ``(log α − log α0)²`` is added when both are given.

    Returns
    -------
    float
        ``inf`` when a pole is 0.
    """
    from scipy.optimize import linear_sum_assignment

    z, z0 = _log_poles(poles), _log_poles(reference)
    if not (np.all(np.isfinite(z)) and np.all(np.isfinite(z0))):
        return math.inf
    cost = np.abs(z[:, None] - z0[None, :]) ** 2
    rows, cols = linear_sum_assignment(cost)
    total = float(cost[rows, cols].sum())
    if alpha is not None and alpha_reference is not None:
        total += math.log(float(alpha) / float(alpha_reference)) ** 2
    return math.sqrt(total)


# ---------------------------------------------------------------------------
# coordinates: c complex pairs (a, b) and n - 2c real poles a, p = -exp(a ± ib)
# ---------------------------------------------------------------------------

def _poles_of(x: np.ndarray, n: int, pairs: int) -> np.ndarray:
    out = []
    for k in range(pairs):
        a, b = x[2 * k], x[2 * k + 1]
        out += [-np.exp(a + 1j * b), -np.exp(a - 1j * b)]
    out += [-np.exp(complex(a)) for a in x[2 * pairs:n]]
    return np.array(out, dtype=complex)


def _coordinates(poles: np.ndarray, pairs: int) -> np.ndarray:
    """Coordinates of a pole set in the structure with ``pairs`` complex pairs (nearest such set)."""
    z = _log_poles(poles)
    z = np.where(np.isfinite(z), z, -30.0 + 0j)
    # a real pole in the right half-plane (arg(-p) = π) counts as real in these coordinates
    real = np.abs(z.imag) <= 1e-12
    real |= np.abs(z.imag) >= math.pi - 1e-9
    upper = sorted((w for w, r in zip(z, real) if not r and w.imag > 0), key=lambda w: -abs(w.imag))
    reals = sorted(w.real for w, r in zip(z, real) if r)
    pair_list = [(w.real, min(abs(w.imag), _B_MAX)) for w in upper]
    while len(pair_list) > pairs:  # split the least complex pair into two real poles
        a, _ = pair_list.pop()
        reals += [a, a]
    reals.sort()
    while len(pair_list) < pairs:  # merge the two closest real poles into a double pole
        i = int(np.argmin(np.diff(reals)))
        a = 0.5 * (reals[i] + reals[i + 1])
        del reals[i:i + 2]
        pair_list.append((a, 0.0))
    return np.array([v for ab in pair_list for v in ab] + list(reals), dtype=float)


def _bounds(n: int, pairs: int, vary_alpha: bool) -> list:
    a = (math.log(1e-6), math.log(1e8))
    out = [a, (0.0, _B_MAX)] * pairs + [a] * (n - 2 * pairs)
    return out + ([a] if vary_alpha else [])


class _Problem:
    """The checks of §7 that depend on the observer poles (and α), as margins (see the module docstring)."""

    def __init__(self, design: Design, poles0: np.ndarray, pairs: int, vary_alpha: bool):
        from . import linear

        self.design, self.n, self.pairs, self.vary_alpha = design, design.n, pairs, vary_alpha
        self.z0 = _log_poles(poles0)
        self.poles0 = poles0
        self.alpha0 = float(design.alpha)
        self.A1 = linear.state_feedback_matrix(design.K)
        self.P0 = linear.compensation_matrix(self.A1, design.Q0)
        self.memo: dict = {}

    def split(self, x) -> tuple:
        x = np.asarray(x, float)
        alpha = math.exp(x[self.n]) if self.vary_alpha else self.alpha0
        return _poles_of(x, self.n, self.pairs), alpha

    def distance2(self, x) -> float:
        poles, alpha = self.split(x)
        d = log_pole_distance(poles, self.poles0, alpha if self.vary_alpha else None, self.alpha0)
        return d * d

    def margins(self, x) -> tuple:
        key = tuple(np.round(np.asarray(x, float), 15))
        if key not in self.memo:
            self.memo[key] = self._margins(*self.split(x))
        return self.memo[key]

    def _margins(self, poles, alpha) -> tuple:
        from . import linear, spr
        from .placement import observer_gain

        try:
            K0 = observer_gain(poles, digits=None)
        except ValueError:
            return -1.0, -1.0
        hurwitz, re_numerator = spr.hurwitz_and_re_numerator([float(k) for k in K0], repr(float(alpha)))
        return _spr_margin(hurwitz, re_numerator), _loop_margin(linear, self.design, self.A1, self.P0, K0)

    def feasible(self, x, margin: float) -> bool:
        return min(self.margins(x)) >= margin


def _spr_margin(hurwitz: bool, re_numerator) -> float:
    """``min_{u∈[0,1]} (1−u)^(n−1) p(u/(1−u)) / Σ|p_k|`` (−1 when D is not Hurwitz).

    ``hurwitz`` and ``re_numerator`` (``p``, ascending in ``w``) as
    :func:`fuzzyhinf.spr.hurwitz_and_re_numerator` gives them.
    """
    if not hurwitz:
        return -1.0
    c = np.array([float(v) for v in re_numerator])  # ascending in w
    n1 = c.size - 1
    P = np.polynomial.Polynomial([0.0])
    for k, ck in enumerate(c):  # Σ c_k u^k (1-u)^(n-1-k)
        P = P + ck * np.polynomial.Polynomial([0, 1]) ** k * np.polynomial.Polynomial([1, -1]) ** (n1 - k)
    u = [0.0, 1.0] + [r.real for r in P.deriv().roots() if abs(r.imag) < 1e-9 and 0 < r.real < 1]
    scale = float(np.abs(c).sum())
    return float(min(P(np.array(u)))) / scale if scale > 0 else -1.0


def _loop_margin(linear, design: Design, A1, P0, K0) -> float:
    """``−max Re λ / max |λ|`` of the linearised error loop of the design's form."""
    A2 = linear.observer_matrix(K0)
    M = linear.error_loop_matrix(A1, A2, K0, P0, float(design.lam), design.observer_form,
                                 compensation=design.compensation)
    ev = np.linalg.eigvals(M)
    top = float(np.max(np.abs(ev)))
    return float(-np.max(ev.real) / top) if top > 0 else -1.0


def _targets(design: Design, pairs: int) -> list:
    """SPR-by-construction pole sets representable with ``pairs`` (double) pairs."""
    from .placement import spr_observer_poles

    n, alpha = design.n, float(design.alpha)
    ratios = FAST_RATIOS if n - 2 * pairs >= 1 else (1.0,)
    return [spr_observer_poles(alpha, n, alpha * r).astype(complex) for r in ratios]


def _first_feasible_on_line(prob: _Problem, xs, xt, margin: float, grid: int = 32, halvings: int = 30):
    """The point of ``xs + t (xt - xs)`` with the smallest passing t (None when xt fails)."""
    if not prob.feasible(xt, margin):
        return None
    if prob.feasible(xs, margin):
        return xs
    lo = 0.0
    hi = 1.0
    for t in np.linspace(0, 1, grid + 1)[1:]:
        if prob.feasible(xs + t * (xt - xs), margin):
            hi = t
            break
        lo = t
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        if prob.feasible(xs + mid * (xt - xs), margin):
            hi = mid
        else:
            lo = mid
    return xs + hi * (xt - xs)


_SLSQP_SLACK = 1e-9


def _polish(prob: _Problem, x1, margin: float):
    """SLSQP from a passing point: minimise the squared distance subject to both margins ≥ ``margin``."""
    from scipy.optimize import minimize

    # SLSQP meets an active constraint only to about 1e-10: ask for a hair more than ``margin``
    target = margin + _SLSQP_SLACK
    cons = [{"type": "ineq", "fun": lambda x, i=i: prob.margins(x)[i] - target} for i in (0, 1)]
    bounds = _bounds(prob.n, prob.pairs, prob.vary_alpha)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # finite differences across the boundary
            res = minimize(prob.distance2, x1, method="SLSQP", bounds=bounds, constraints=cons,
                           options={"maxiter": 200, "ftol": 1e-12})
    except (ValueError, ArithmeticError):
        return x1
    x = np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds])
    if not prob.feasible(x, margin):
        # still short of it (a solver that stopped early): step back towards x1 until it holds
        x = _first_feasible_on_line(prob, x, x1, margin)
    if x is not None and prob.distance2(x) < prob.distance2(x1):
        return x
    return x1


def _search(design: Design, poles0: np.ndarray, vary_alpha: bool, margin: float) -> tuple:
    """``(poles, alpha, evaluations)`` of the nearest passing candidate found, or ``(None, None, evaluations)``."""
    best, best_d, evaluations = None, math.inf, 0
    alpha0 = float(design.alpha)
    for pairs in range(design.n // 2 + 1):
        prob = _Problem(design, poles0, pairs, vary_alpha)
        xs = _coordinates(poles0, pairs)
        if vary_alpha:
            xs = np.append(xs, math.log(alpha0))
        for target in _targets(design, pairs):
            xt = _coordinates(target, pairs)
            if vary_alpha:
                xt = np.append(xt, math.log(alpha0))
            x1 = _first_feasible_on_line(prob, xs, xt, margin)
            if x1 is None:
                continue
            x = _polish(prob, x1, margin)
            d = prob.distance2(x)
            if d < best_d:
                best, best_d = prob.split(x), d
        evaluations += len(prob.memo)
    if best is None:
        return None, None, evaluations
    return best[0], best[1], evaluations


def _fixed_design(design: Design, poles, alpha: float, digits: int, varied: tuple) -> Design:
    from .placement import observer_gain

    K0 = [float(f"{k:.{digits}g}") for k in observer_gain(poles, digits=None)]
    changed = " and ".join(varied)
    changes = {"name": f"{design.name}-repaired",
               "description": (f"{design.document.get('description', '')} Repaired by 'fuzzyhinf check-spr "
                               f"--repair' (nearest passing design in log-pole distance, {changed} changed)."
                               ).strip(),
               "controller": {"K0": [to_json_number(float(k)) for k in K0], "observer_convention": "realizable"}}
    if "alpha" in varied:
        changes["controller"]["alpha"] = to_json_number(float(f"{alpha:.{digits}g}"))
    return parse_design(design.with_changes(changes).document)  # a new design: no source file yet


def _refusal(check, poles0) -> str:
    """Why a failing design cannot be repaired by changing the observer poles and α ("" when it may be)."""
    if not check.A1_hurwitz:
        return ("A1 = A0 - B K^T is not Hurwitz: the observer poles and alpha cannot fix that "
                "(place K first, 'fuzzyhinf design place')")
    if np.any(poles0 == 0):
        return ("an observer pole is at s = 0 (K0[n-1] = 0): the log-pole distance from it is infinite; "
                "place the observer poles instead ('fuzzyhinf design place')")
    return ""


def repair_design(design: Design, *, convention: str | None = None, alpha: bool | None = None,
                  margin: float = MARGIN, digits: int = DIGITS, kyp: bool = True) -> Repair:
    """The nearest design that passes the checks of :ref:`§7 <eq-s7>` (:ref:`§12 <eq-s12>` "Repair").

    Parameters
    ----------
    design : Design
    convention : {"paper", "realizable"}, optional
        Read the written K0 in this convention (default: the design's own).
    alpha : bool or None, default None
        None: change the observer poles only, and α as well only when that
        finds nothing; False: never change α; True: change both at once.
    margin : float, default :data:`MARGIN`
        Smallest relative SPR and error-loop margin of a candidate.
    digits : int, default :data:`DIGITS`
        Significant digits of the written K0 (and α); more are tried, up to
        15, when the rounded gains fail the exact check.
    kyp : bool, default True
        Attach the KYP certificate to the checks.

    Returns
    -------
    Repair
        ``status == "passing"`` (nothing to repair), ``"repaired"`` (with the
        repaired design and its exact checks) or ``"not repairable"`` (with
        the reason).
    """
    from .checks import check_design

    check = check_design(design, convention=convention, kyp=kyp)
    design = check.design
    poles0 = observer_poles(check.K0_realizable)
    base = dict(design=design, check=check, poles_before=poles0, alpha_before=float(design.alpha))
    if check.passed:
        return Repair("passing", reason="the design passes every check of docs/checks.md; nothing to repair", **base)
    refusal = _refusal(check, poles0)
    if refusal:
        return Repair("not repairable", reason=refusal, **base)
    stages = {None: (False, True), False: (False,), True: (True,)}[alpha]
    evaluations = 0
    for vary_alpha in stages:
        poles, a, count = _search(design, poles0, vary_alpha, margin)
        evaluations += count
        if poles is None:
            continue
        varied = ("observer poles", "alpha") if vary_alpha else ("observer poles",)
        for dig in sorted({digits, min(digits + 3, 15), 15}):
            fixed = _fixed_design(design, poles, a, dig, varied)
            fixed_check = check_design(fixed, kyp=kyp)
            if fixed_check.passed:
                after = observer_poles(fixed_check.K0_realizable)
                dist = log_pole_distance(after, poles0, float(fixed.alpha) if vary_alpha else None,
                                         float(design.alpha))
                return Repair("repaired", fixed=fixed, fixed_check=fixed_check, poles_after=after,
                              alpha_after=float(fixed.alpha), distance=dist, varied=varied,
                              evaluations=evaluations, reason="; ".join(check.failures()), **base)
    return Repair("not repairable", evaluations=evaluations,
                  reason="the search found no observer poles" + (" and alpha" if True in stages else "")
                         + " that pass every check of docs/checks.md (it changes neither K nor lambda nor the observer "
                         + "form, on which the error loop also depends): " + "; ".join(check.failures()), **base)
