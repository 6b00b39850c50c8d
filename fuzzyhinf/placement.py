"""Pole placement for K and K0 with python-control (spec §4, §5).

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

:func:`place_design` builds the whole placed design (the document that
``fuzzyhinf design place`` writes and the studio's "Save design" downloads).
"""
from __future__ import annotations

from typing import Any, Sequence

import control
import numpy as np

from .design import Design, to_json_number
from .errors import OptionError
from .formatting import shown
from .linear import input_vector, observer_matrix, output_vector, shift_matrix, state_feedback_matrix

__all__ = ["feedback_gain", "observer_gain", "spr_observer_poles", "parse_poles", "place_design", "PlacementError"]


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
    convention (spec §5): ``det(sI - A2) = s^n + K0[0] s^(n-1) + ... + K0[n-1]``.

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


def _placed_gains(base: Design, poles: list, observer_poles: list | None, spr_observer, alpha, source) -> tuple:
    """``(K, K0)`` for :func:`place_design`; OptionError naming ``poles`` or ``observer_poles``."""
    n = base.n
    if len(poles) != n:
        raise OptionError("poles", poles, f"{n} poles (the plant order n of {source})")
    try:
        K = feedback_gain(poles)
    except ValueError as exc:
        raise OptionError("poles", poles, str(exc)) from None
    if observer_poles is None:
        return K, observer_gain(spr_observer_poles(float(alpha), n, spr_observer))
    if len(observer_poles) != n:
        raise OptionError("observer_poles", observer_poles, f"{n} poles (the plant order n)")
    try:
        return K, observer_gain(observer_poles)
    except ValueError as exc:
        raise OptionError("observer_poles", observer_poles, str(exc)) from None


def place_design(base: Design, poles: Sequence, observer_poles: Sequence | None = None, *,
                 spr_observer: float | None = None, alpha: Any = None, lam: Any = None,
                 gamma: Sequence | None = None, name: str | None = None, source: str | None = None) -> Design:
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
    K, K0 = _placed_gains(base, poles, observer_poles, spr_observer, alpha, source)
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
    return base.with_changes({
        "name": name or f"{base.name}-placed",
        "description": f"Placed by 'fuzzyhinf design place' from {source}: poles of A1 "
                       f"{' '.join(str(p) for p in poles)}; observer poles {obs}.",
        "controller": controller,
    })
