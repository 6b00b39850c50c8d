"""Pole placement for K and K0 with python-control (docs/equations.md §4, §5).

``K`` places the eigenvalues of ``A1 = A0 - B Kᵀ`` (the ideal tracking-error
dynamics), ``K0`` those of the observer-error matrix ``A2 = A0 - K0 Cᵀ``.
Both are computed with :func:`control.acker` and then checked: the
characteristic polynomial of the placed matrix must match the requested
one.  Both problems have a single input, so the gain is unique; in the
companion form of ``A0`` Ackermann's formula gives exactly the coefficients
of ``prod(s - p_i)``, for distinct, repeated and nearly repeated poles
alike.  (:func:`control.place`, the Tits–Yang algorithm, is made for the
freedom of several inputs; for a single input it rejects repeated poles
and loses digits for close ones: poles ``-1, -1.0000000001`` came out at
``-1, -1.0000047``.)  Poles whose gains do not fit in double precision are
refused with :class:`PlacementError`, a ``ValueError``.

:func:`spr_observer_poles` gives observer poles that make ``H(s)L(s)``
strictly positive real by construction.

:func:`effective_feedback_gain` solves the nonlinear problem of placing the
*effective* tracking poles, those of ``A0 − B(K + P0(K)K0)ᵀ`` (docs/equations.md §4).

:func:`place_design` builds the whole placed design (the document that
``fuzzyhinf design place`` writes and the studio's "Save design" downloads).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np

from .design import Design, to_json_number
from .errors import OptionError
from .formatting import shown
from .linear import input_vector, observer_matrix, output_vector, shift_matrix, state_feedback_matrix

__all__ = ["feedback_gain", "observer_gain", "effective_feedback_gain", "spr_observer_poles", "parse_poles",
           "place_design", "PlacementError"]


class PlacementError(ValueError, ArithmeticError):
    """Requested poles that cannot be placed in double precision (the message says what to change)."""


def parse_poles(values: Sequence, name: str = "poles") -> np.ndarray:
    """Poles from numbers or strings such as ``"-3"``, ``"-2+4j"`` (complex pairs must be conjugate).

    Raises
    ------
    ValueError
        Naming ``name`` and the offending value.
    """
    out = []
    for v in values:
        try:
            p = complex(str(v).replace(" ", "")) if isinstance(v, str) else complex(v)
        except ValueError:
            raise ValueError(f"{name}: {shown(v)} is not a number (expected e.g. -5 or -2+3j)") from None
        if not np.isfinite(p.real) or not np.isfinite(p.imag):
            raise ValueError(f"{name}: {shown(v)} is not finite")
        out.append(p)
    poles = np.array(out, dtype=complex)
    if poles.size == 0:
        raise ValueError(f"{name}: at least one pole is needed")
    if not np.allclose(np.sort_complex(poles), np.sort_complex(poles.conj()), rtol=1e-12, atol=1e-12):
        raise ValueError(f"{name}: complex poles must come in conjugate pairs, got {list(values)}")
    if np.any(poles.real >= 0):
        raise ValueError(f"{name}: every pole needs a negative real part (Hurwitz), got {list(values)}")
    return poles if np.any(poles.imag != 0) else poles.real


def _place(A: np.ndarray, B: np.ndarray, poles: np.ndarray, what: str) -> np.ndarray:
    """Single-input gain placing the eigenvalues of ``A - B gain`` at ``poles`` (Ackermann)."""
    with np.errstate(all="ignore"):
        gain = np.real_if_close(np.asarray(control.acker(A, B, poles), dtype=complex)).ravel()
    if np.iscomplexobj(gain) or not np.all(np.isfinite(gain)):
        raise PlacementError(f"{what}: the gains for poles {_show(poles)} do not fit in double precision "
                             f"(got {_show(gain)}); use poles of smaller magnitude")
    return gain.astype(float)


def _show(values) -> str:
    """``(-1, -2+3j)``: numbers as a user types them."""
    text = [f"{np.real(v):g}" if np.imag(v) == 0 else f"{complex(v):g}".strip("()") for v in values]
    return "(" + ", ".join(text) + ")"


def _clean(gain: np.ndarray, digits: int | None) -> np.ndarray:
    if digits is None:
        return gain
    out = np.array([float(f"{g:.{digits}g}") for g in gain])
    return out


def _verify(A: np.ndarray, poles: np.ndarray, what: str) -> None:
    """Raise :class:`PlacementError` unless the eigenvalues of ``A`` are ``poles`` (as a polynomial)."""
    want = np.sort_complex(np.asarray(poles, dtype=complex))
    with np.errstate(all="ignore"):
        try:
            got = np.sort_complex(np.linalg.eigvals(A))
        except np.linalg.LinAlgError:
            got = np.full(want.shape, np.nan)
        # repeated poles are sensitive (an m-fold pole moves like eps^(1/m)): compare polynomials, each
        # coefficient against the bound of its size, the same coefficient of prod(s + |p_i|)
        bound = np.real(np.poly(-np.abs(want)))
        same = bool(np.all(np.abs(np.poly(got) - np.poly(want)) <= 1e-8 * bound))
    if not same:
        raise PlacementError(f"{what}: the placed eigenvalues {_show(got)} do not match the requested "
                             f"{_show(want)} in double "
                             f"precision; spread the poles or use poles of smaller magnitude")


def feedback_gain(poles: Sequence, digits: int | None = 12) -> np.ndarray:
    """State-feedback gain ``K = (k_n, ..., k_1)`` placing the eigenvalues of ``A1 = A0 - B Kᵀ``.

    Parameters
    ----------
    poles : sequence of n numbers (complex in conjugate pairs)
        Desired eigenvalues of A1 (roots of ``s^n + k_1 s^(n-1) + ... + k_n``), 1/s.
    digits : int or None, default 12
        Significant digits kept (``None``: the raw floats); rounding removes
        the last-bit noise of the placement so that e.g. poles (-20, -50)
        give exactly ``K = (1000, 70)``.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        Poles that are not numbers, not finite, not in conjugate pairs or not
        in the open left half-plane; :class:`PlacementError` when the gains do
        not fit in double precision.
    """
    p = parse_poles(poles, "poles")
    n = p.size
    K = _clean(_place(shift_matrix(n), input_vector(n), p, "feedback gain K"), digits)
    _verify(state_feedback_matrix(K), p, "feedback gain K")
    return K


def observer_gain(poles: Sequence, digits: int | None = 12) -> np.ndarray:
    """Realisable observer gain ``K0`` placing the eigenvalues of ``A2 = A0 - K0 Cᵀ``.

    Placed by duality on ``(A0ᵀ, C)``.  The result is in the *realisable*
    convention (:ref:`§5 <eq-s5>`): ``det(sI - A2) = s^n + K0[0] s^(n-1) + ... + K0[n-1]``.

    Parameters
    ----------
    poles : sequence of n numbers (complex in conjugate pairs)
        Desired observer-error eigenvalues, 1/s.
    digits : int or None, default 12
        Significant digits kept, as in :func:`feedback_gain`.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        As :func:`feedback_gain`.
    """
    p = parse_poles(poles, "observer poles")
    n = p.size
    K0 = _clean(_place(shift_matrix(n).T, output_vector(n), p, "observer gain K0"), digits)
    _verify(observer_matrix(K0), p, "observer gain K0")
    return K0


#: Starts of :func:`effective_feedback_gain`'s root search: multiples of the gain that places the targets in A1.
EFFECTIVE_STARTS = (1.0, 0.5, 2.0, 0.2, 5.0, 0.05, 20.0)


def _log_pole_distance(a, b) -> float:
    """Log-pole distance of two pole sets (principal log of −p, sorted pairing)."""
    za = np.sort_complex(np.log(-np.asarray(a, dtype=complex)))
    zb = np.sort_complex(np.log(-np.asarray(b, dtype=complex)))
    return float(np.sqrt(np.sum(np.abs(za - zb) ** 2)))


def _effective_roots(target_gain: np.ndarray, K0: np.ndarray, Q0) -> list:
    """Roots K (A1 Hurwitz) of ``K + P0(K)K0 = target_gain`` from :data:`EFFECTIVE_STARTS` (SciPy's hybrid Powell)."""
    import scipy.optimize

    from .linear import compensation_matrix

    scale = np.maximum(np.abs(target_gain), 1.0)

    def residual(K):
        A1 = state_feedback_matrix(K)
        if not np.all(np.isfinite(K)) or not np.all(np.linalg.eigvals(A1).real < 0):
            return np.full(K.size, 1e6)
        return (K + compensation_matrix(A1, Q0) @ K0 - target_gain) / scale

    roots = []
    for s in EFFECTIVE_STARTS:
        with np.errstate(all="ignore"):
            sol = scipy.optimize.root(residual, s * target_gain, method="hybr", options={"xtol": 1e-14})
        if np.max(np.abs(residual(sol.x))) < 1e-10 and not any(np.allclose(sol.x, r, rtol=1e-9) for r in roots):
            roots.append(sol.x)
    return roots


def effective_feedback_gain(poles: Sequence, K0: Sequence, Q0: np.ndarray | None = None,
                            digits: int | None = 12) -> np.ndarray:
    """K whose *effective* tracking poles, ``eig(A0 − B(K + P0K0)ᵀ)`` (docs/equations.md §4), are ``poles``.

    With compensation on the law feeds back ``(K + P0K0)ᵀê``, ``A1ᵀP0 + P0A1 = −Q0``
    and ``A1 = A0 − BKᵀ``: P0 depends on K, so this is a nonlinear problem
    ``K + P0(K) K0 = k_t`` (``k_t`` the gain that places ``poles`` in
    ``A0 − B k_tᵀ``).  It is **not solvable for every target**: the
    compensation gain grows as the placed poles slow down, so slow effective
    poles are out of reach (n = 1: ``k + q0 K0/(2k) ≥ sqrt(2 q0 K0)``; n = 2
    with Q0 = I: the effective poles' sum is below ``−sqrt(2 K0[1])``), and
    a reachable target may have several solutions (the trolley's
    −34.44 ± 18.02j: K = (1000, 60) and K = (339.7, 8.889)).

    Solved by SciPy's hybrid Powell method on the scaled residual from the
    starts ``s·k_t`` (:data:`EFFECTIVE_STARTS`), keeping roots with A1
    Hurwitz; of several, the one whose placed poles are nearest the targets
    in log-pole distance (the compensation changes the poles least).

    Parameters
    ----------
    poles : sequence of n numbers (complex in conjugate pairs)
        The wanted effective tracking poles, 1/s.
    K0 : sequence of n numbers
        Realisable observer gain K0′.
    Q0 : ndarray, shape (n, n), optional
        Weight of the Lyapunov equation (identity when omitted).
    digits : int or None, default 12
        Significant digits kept, as in :func:`feedback_gain`.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    PlacementError
        When no K is found (the message gives the n = 1, 2 bound when it applies).
    ValueError
        Poles that :func:`parse_poles` refuses.
    """
    p = parse_poles(poles, "poles")
    K0 = np.asarray([float(k) for k in K0])
    target = feedback_gain(p, digits=None)
    roots = _effective_roots(target, K0, Q0)
    if not roots:
        raise PlacementError(_unreachable(p, K0, Q0))
    best = min(roots, key=lambda K: _log_pole_distance(np.linalg.eigvals(state_feedback_matrix(K)), p))
    K = _clean(best, digits)
    from .linear import effective_feedback_matrix
    _verify(effective_feedback_matrix(K, K0, Q0), p, "effective feedback gain K")
    return K


def _unreachable(poles: np.ndarray, K0: np.ndarray, Q0) -> str:
    """Why no K places these effective poles (with the analytic bound for n ≤ 2, Q0 = I)."""
    n = poles.size
    text = (f"poles: no feedback gain K found whose effective tracking poles, the eigenvalues of "
            f"A0 - B (K + P0 K0)^T, are {_show(poles)}: the compensation gain P0 K0 grows as the placed poles "
            f"slow down, so slow effective poles cannot be reached")
    identity = Q0 is None or np.allclose(np.asarray(Q0, float), np.eye(n))
    if identity and n == 1 and K0[0] > 0:
        text += f" (n = 1: the pole must be at or left of -sqrt(2 K0) = {-np.sqrt(2 * K0[0]):.6g})"
    elif identity and n == 2 and K0[1] > 0:
        text += (f" (n = 2, Q0 = I: the sum of the effective poles must be below -sqrt(2 K0[1]) = "
                 f"{-np.sqrt(2 * K0[1]):.6g}; it is {float(np.sum(poles).real):.6g})")
    return text + "; place faster poles, or place the poles of A1 instead"


def spr_observer_poles(alpha: float, n: int, fast: float) -> np.ndarray:
    """Observer poles that make ``H(s)L(s)`` SPR by construction.

    With ``n - 1`` poles at ``-α`` and one real pole at ``-fast``,
    ``det(sI - A2) = (s + α)^(n-1) (s + fast)``, so
    ``H(s)L(s) = (s + α)^(n-1) / det(sI - A2) = 1/(s + fast)``, which is SPR
    for every ``fast > 0``.

    Parameters
    ----------
    alpha : float
        ``α > 0`` of ``L(s) = (s + α)^(n-1)``, 1/s.
    n : int
        Plant order.
    fast : float
        The remaining pole is placed at ``-fast`` (``fast > 0``), 1/s.

    Returns
    -------
    ndarray, shape (n,)
    """
    alpha, fast = float(alpha), float(fast)
    if not alpha > 0 or not fast > 0:
        raise ValueError(f"alpha and fast must be > 0, got alpha={alpha}, fast={fast}")
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    return np.array([-alpha] * (n - 1) + [-fast])


def _positive_exact(value: Any, field: str):
    """An exact number > 0 (sympy Rational) read by :func:`fuzzyhinf.exact.as_rational` (OptionError naming ``field``)."""
    from .exact import as_rational

    try:
        exact = as_rational(value, field)
    except ValueError:
        raise OptionError(field, value, "a number > 0") from None
    if exact <= 0:
        raise OptionError(field, value, "a number > 0")
    return exact


def _placed_gains(base: Design, poles: list, observer_poles: list | None, spr_observer, alpha, source,
                  effective: bool = False) -> tuple:
    """``(K, K0)`` for :func:`place_design`; OptionError naming ``poles`` or ``observer_poles``."""
    n = base.n
    if len(poles) != n:
        raise OptionError("poles", poles, f"{n} poles (the plant order n of {source})")
    if observer_poles is None:
        K0 = observer_gain(spr_observer_poles(float(alpha), n, spr_observer))
    elif len(observer_poles) != n:
        raise OptionError("observer_poles", observer_poles, f"{n} poles (the plant order n)")
    else:
        try:
            K0 = observer_gain(observer_poles)
        except ValueError as exc:
            raise OptionError("observer_poles", observer_poles, str(exc)) from None
    try:
        if effective and base.compensation and base.kind == "ohinf":
            return effective_feedback_gain(poles, K0, base.Q0), K0
        return feedback_gain(poles), K0
    except ValueError as exc:
        raise OptionError("poles", poles, str(exc)) from None


def place_design(base: Design, poles: Sequence, observer_poles: Sequence | None = None, *,
                 spr_observer: float | None = None, alpha: Any = None, lam: Any = None,
                 gamma: Sequence | None = None, name: str | None = None, source: str | None = None,
                 effective: bool = False) -> Design:
    """The design ``fuzzyhinf design place`` writes: K and K0 placed from poles, the rest from ``base``.

    Parameters
    ----------
    base : Design
        Every field other than K, K0 (and α, λ, γ when given) comes from it.
    poles : sequence of n numbers or strings
        Eigenvalues of ``A1 = A0 - B Kᵀ``, 1/s (``"-20"``, ``"-3+4j"``; complex in conjugate pairs).
    observer_poles : sequence of n numbers or strings, optional
        Eigenvalues of ``A2 = A0 - K0 Cᵀ``, 1/s.  Exactly one of ``observer_poles`` and
        ``spr_observer`` is given.
    spr_observer : float, optional
        ``FAST > 0``: observer poles n-1 at ``-α`` and one at ``-FAST`` (:func:`spr_observer_poles`).
    alpha, lam : exact number, optional
        α of ``L(s) = (s + α)^(n-1)`` (1/s) and the H∞ parameter λ, each > 0 (default: the base's).
    gamma : sequence of 2 exact numbers, optional
        Adaptation gains ``(γ1, γ2)``, each > 0 (default: the base's).
    name : str, optional
        Design name (default: the base's name + ``"-placed"``).
    source : str, optional
        How the base is named in the description (default: ``base.source``, else its name).
    effective : bool, default False
        ``poles`` are the *effective* tracking poles, those of ``A0 − B(K + P0K0)ᵀ``
        (:func:`effective_feedback_gain`); with the base's compensation off (or a
        competitor base) they are A1's, as without this flag.

    Returns
    -------
    Design
        K and K0 (realisable convention) as JSON numbers of the placed gains (12 significant
        digits, :func:`feedback_gain`), ``controller.alpha`` always written, ``lambda`` and
        ``gamma`` written only when given, and a description that records the poles.

    Raises
    ------
    OptionError
        Naming ``poles``, ``observer_poles``, ``alpha``, ``lambda`` or ``gamma``: a wrong count,
        a pole that is not a number, not in the open left half-plane or not in a conjugate pair,
        gains that do not fit in double precision, a value that is not a number > 0.
    DesignError
        A placed design the validation refuses (naming its field).
    """
    if (observer_poles is None) == (spr_observer is None):
        raise OptionError("observer_poles", observer_poles, "exactly one of observer_poles and spr_observer")
    source = source if source is not None else (base.source or base.name)
    poles = list(poles)
    observer_poles = None if observer_poles is None else list(observer_poles)
    alpha = base.alpha if alpha is None else _positive_exact(alpha, "alpha")
    K, K0 = _placed_gains(base, poles, observer_poles, spr_observer, alpha, source, effective)
    controller = {"K": [to_json_number(k) for k in K], "K0": [to_json_number(k) for k in K0],
                  "observer_convention": "realizable", "alpha": to_json_number(alpha)}
    if lam is not None:
        controller["lambda"] = to_json_number(_positive_exact(lam, "lambda"))
    if gamma is not None:
        gamma = list(gamma)
        if len(gamma) != 2:
            raise OptionError("gamma", gamma, "two adaptation gains (gamma1, gamma2), each a number > 0")
        controller["gamma"] = [to_json_number(_positive_exact(g, "gamma")) for g in gamma]
    obs = (" ".join(str(p) for p in observer_poles) if observer_poles is not None
           else f"n-1 at -alpha, one at -{spr_observer:g}")
    which = ("effective tracking poles (A0 - B(K + P0K0)^T)" if effective and base.compensation
             and base.kind == "ohinf" else "poles of A1")
    return base.with_changes({
        "name": name or f"{base.name}-placed",
        "description": f"Placed by 'fuzzyhinf design place' from {source}: {which} "
                       f"{' '.join(str(p) for p in poles)}; observer poles {obs}.",
        "controller": controller,
    })
