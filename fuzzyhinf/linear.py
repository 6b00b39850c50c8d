"""Linear objects of the controller (docs/equations.md §1, §4, §5, §7).

Everything the stability argument of the paper rests on is linear: the
shift matrix ``A0``, the state-feedback matrix ``A1 = A0 - B Kᵀ``, the
observer matrix ``A2 = A0 - K0 Cᵀ``, the compensation matrix ``P0`` and the
linearised error loop.  This module builds them from the gains, both in
floating point (plain NumPy arrays and python-control objects) and, where a
proof needs it, exactly (rationals: :class:`fractions.Fraction` entries, a
sympy Matrix on request).

Conventions (the notation of docs/equations.md)
-----------------------------------------------
* ``n`` plant order; ``A0`` the n×n shift matrix (ones on the superdiagonal),
  ``B = e_n`` and ``C = e_1`` as (n, 1) columns.
* ``K = (k_n, ..., k_1)`` so that ``A1 = A0 - B Kᵀ`` has the characteristic
  polynomial ``s^n + k_1 s^(n-1) + ... + k_n`` (``K[0]`` multiplies ê1).
* ``K0`` (the *realisable* observer gain, paper symbol K0) gives
  ``A2 = A0 - K0 Cᵀ`` with ``det(sI - A2) = s^n + K0[0] s^(n-1) + ... + K0[n-1]``.
* A gain printed in the paper's convention (``A2 = A1 - K0 Cᵀ``) is converted
  by :func:`paper_to_realizable_gain`.

Each matrix is defined once, entry by entry on exact numbers
(:func:`state_feedback_matrix`, :func:`observer_matrix`,
:func:`paper_observer_matrix`); ``exact=True`` returns the sympy Matrix,
otherwise its float64 array.  python-control and SciPy are imported by the
functions that need them.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .exact import as_rational, filter_polynomial_coefficients

__all__ = [
    "shift_matrix",
    "input_vector",
    "output_vector",
    "state_feedback_matrix",
    "observer_matrix",
    "paper_observer_matrix",
    "paper_to_realizable_gain",
    "filter_vector",
    "compensation_matrix",
    "compensation_gain",
    "effective_feedback_matrix",
    "error_loop_matrix",
    "closed_loop_system",
    "observer_error_system",
    "is_hurwitz",
]


def shift_matrix(n: int) -> np.ndarray:
    """Shift matrix ``A0`` (n×n, ones on the superdiagonal)."""
    return np.eye(n, k=1)


def input_vector(n: int) -> np.ndarray:
    """Input column ``B = e_n``, shape (n, 1)."""
    b = np.zeros((n, 1))
    b[-1, 0] = 1.0
    return b


def output_vector(n: int) -> np.ndarray:
    """Output column ``C = e_1``, shape (n, 1) (the output is ``Cᵀ x = x1``)."""
    c = np.zeros((n, 1))
    c[0, 0] = 1.0
    return c


def _exact_vector(values: Sequence, name: str) -> list:
    """``values`` as exact Fractions (:func:`fuzzyhinf.exact.as_rational`), named ``name[i]`` in errors."""
    return [as_rational(x, f"{name}[{i}]") for i, x in enumerate(values)]


def _matrix(entries: list, exact: bool):
    """A square matrix from exact ``entries`` (list of rows): sympy Matrix or float64 array."""
    if exact:
        import sympy
        return sympy.Matrix([[sympy.Rational(x.numerator, x.denominator) if hasattr(x, "numerator") else x
                              for x in row] for row in entries])
    return np.array([[float(x) for x in row] for row in entries], dtype=float)


def state_feedback_matrix(K: Sequence, exact: bool = False):
    """State-feedback matrix ``A1 = A0 - B Kᵀ`` (paper eq. 3).

    Parameters
    ----------
    K : sequence of n numbers
        Feedback gain ``K = (k_n, ..., k_1)``.
    exact : bool, default False
        Return a sympy Matrix of its exact (rational) entries instead of float64.

    Returns
    -------
    ndarray or sympy.Matrix, shape (n, n)
        Ones on the superdiagonal, last row ``-Kᵀ``.
    """
    k = _exact_vector(K, "K")
    n = len(k)
    entries = [[(1 if j == i + 1 else 0) - (k[j] if i == n - 1 else 0) for j in range(n)] for i in range(n)]
    return _matrix(entries, exact)


def observer_matrix(K0: Sequence, exact: bool = False):
    """Observer-error matrix ``A2 = A0 - K0 Cᵀ`` for a realisable gain (docs/equations.md §5).

    The one definition of ``A2`` in the package (the SPR proof, the KYP
    certificate and the design checks all take it from here).

    Parameters
    ----------
    K0 : sequence of n numbers
        Realisable observer gain.
    exact : bool, default False
        Return a sympy Matrix of its exact (rational) entries instead of float64.

    Returns
    -------
    ndarray or sympy.Matrix, shape (n, n)
        Observer canonical form: first column ``-K0``, ones on the superdiagonal.
    """
    k0 = _exact_vector(K0, "K0")
    n = len(k0)
    entries = [[(1 if j == i + 1 else 0) - (k0[i] if j == 0 else 0) for j in range(n)] for i in range(n)]
    return _matrix(entries, exact)


def _paper_entries(K: Sequence, K0_printed: Sequence) -> list:
    """The exact entries of ``A1 - K0 Cᵀ`` (rows of Fractions)."""
    k, k0 = _exact_vector(K, "K"), _exact_vector(K0_printed, "K0")
    n = len(k)
    if len(k0) != n:
        raise ValueError(f"K0 has {len(k0)} entries, expected n = {n} like K")
    return [[(1 if j == i + 1 else 0) - (k[j] if i == n - 1 else 0) - (k0[i] if j == 0 else 0) for j in range(n)]
            for i in range(n)]


def paper_observer_matrix(K: Sequence, K0_printed: Sequence, exact: bool = False):
    """The matrix printed in the paper, ``A1 - K0 Cᵀ`` (not realisable, docs/equations.md §5), shape (n, n)."""
    return _matrix(_paper_entries(K, K0_printed), exact)


def characteristic_coefficients(entries: list) -> tuple:
    """``(c_1, ..., c_n)`` of ``det(sI - A) = s^n + c_1 s^(n-1) + ... + c_n``, exactly.

    Faddeev–LeVerrier on exact entries (Fractions): ``M_1 = I``,
    ``c_k = −tr(A M_k)/k``, ``M_{k+1} = A M_k + c_k I``.
    """
    n = len(entries)
    ident = [[1 if i == j else 0 for j in range(n)] for i in range(n)]
    M, out = ident, []
    for k in range(1, n + 1):
        AM = [[sum(entries[i][t] * M[t][j] for t in range(n)) for j in range(n)] for i in range(n)]
        c = -sum(AM[i][i] for i in range(n)) / k
        out.append(c)
        M = [[AM[i][j] + (c if i == j else 0) for j in range(n)] for i in range(n)]
    return tuple(out)


def paper_to_realizable_gain(K: Sequence, K0_printed: Sequence) -> tuple:
    """Convert a paper-convention observer gain to the realisable one (docs/equations.md §5).

    The paper prints ``A2 = A1 - K0 Cᵀ``.  Since ``H(s) = 1/det(sI - A2)``
    depends only on the characteristic polynomial, the realisable gain with
    the same ``H(s)`` is ``K0' = coefficients of det(sI - A1 + K0 Cᵀ)``
    (without the leading 1).  The conversion is exact.

    Parameters
    ----------
    K : sequence of n numbers or decimal strings
        Feedback gain ``(k_n, ..., k_1)``.
    K0_printed : sequence of n numbers or decimal strings
        Observer gain as printed in the paper's convention.

    Returns
    -------
    tuple of fuzzyhinf.exact.ExactNumber, length n
        ``K0'`` such that ``det(sI - (A0 - K0' Cᵀ)) = det(sI - (A1 - K0 Cᵀ))``:
        exact Fractions that print as decimals.

    Examples
    --------
    >>> paper_to_realizable_gain([1000, 60], [1, 2])
    (61, 1062)
    """
    from .exact import ExactNumber

    return tuple(ExactNumber(c) for c in characteristic_coefficients(_paper_entries(K, K0_printed)))


def filter_vector(alpha, n: int) -> np.ndarray:
    """``B_c`` of docs/equations.md §6 as float64, shape (n, 1).

    The coefficients of ``L(s) = (s + α)^(n-1)`` in descending powers, each
    the float64 nearest to the exact value of
    :func:`fuzzyhinf.exact.filter_polynomial_coefficients` (their one
    definition).
    """
    return np.array([float(c) for c in filter_polynomial_coefficients(alpha, n)]).reshape(n, 1)


def compensation_matrix(A1: np.ndarray, Q0: np.ndarray | None = None) -> np.ndarray:
    """``P0`` solving ``A1ᵀ P0 + P0 A1 = -Q0`` (paper eq. 4).

    Parameters
    ----------
    A1 : ndarray, shape (n, n)
        Hurwitz state-feedback matrix.
    Q0 : ndarray, shape (n, n), optional
        Symmetric positive definite weight; identity when omitted.

    Returns
    -------
    ndarray, shape (n, n), symmetric
    """
    import scipy.linalg

    A1 = np.asarray(A1, dtype=float)
    n = A1.shape[0]
    Q0 = np.eye(n) if Q0 is None else np.asarray(Q0, dtype=float)
    P0 = scipy.linalg.solve_continuous_lyapunov(A1.T, -Q0)
    return 0.5 * (P0 + P0.T)


def compensation_gain(K: Sequence, K0: Sequence, Q0: np.ndarray | None = None) -> np.ndarray:
    """The gain ``P0 K0`` of the compensation term ``u_s = −(P0 K0)ᵀ ê`` (docs/equations.md §4), shape (n,).

    Parameters
    ----------
    K : sequence of n numbers
        Feedback gain ``(k_n, ..., k_1)``; ``A1 = A0 − B Kᵀ`` must be Hurwitz.
    K0 : sequence of n numbers
        Realisable observer gain K0′.
    Q0 : ndarray, shape (n, n), optional
        Weight of ``A1ᵀP0 + P0A1 = −Q0`` (identity when omitted).

    Returns
    -------
    ndarray, shape (n,)
        ``P0 K0``, 1/s^(n−i) like K.  Trolley: ``(511.2, 8.889)``.
    """
    P0 = compensation_matrix(state_feedback_matrix(K), Q0)
    return P0 @ np.asarray([float(x) for x in K0])


def effective_feedback_matrix(K: Sequence, K0: Sequence, Q0: np.ndarray | None = None,
                              compensation: bool = True) -> np.ndarray:
    """``A0 − B (K + P0K0)ᵀ``: what the tracking error follows with compensation on (docs/equations.md §4).

    u_s is linear in ê, so the law feeds back ``(K + P0K0)ᵀ ê``; with
    ``compensation=False`` the matrix is ``A1``.

    Parameters
    ----------
    K, K0 : sequence of n numbers
        Feedback gain and realisable observer gain.
    Q0 : ndarray, shape (n, n), optional
        Weight of the Lyapunov equation for P0 (identity when omitted).
    compensation : bool, default True
        Whether u_s is applied.

    Returns
    -------
    ndarray, shape (n, n)
    """
    k = np.asarray([float(x) for x in K])
    if compensation:
        k = k + compensation_gain(K, K0, Q0)
    n = k.size
    return shift_matrix(n) - input_vector(n) @ k.reshape(1, n)


def error_loop_matrix(A1, A2, K0, P0, lam, form: str, compensation: bool = True) -> np.ndarray:
    """Linearised error loop of docs/equations.md §7 for the state ``(ê, ẽ)``, shape (2n, 2n).

    With exact fuzzy approximation and no disturbance (r = 0):

    * ``"error"`` form: ``[[A1, K0 Cᵀ], [-B (P0 K0)ᵀ, A2 - B Cᵀ/λ]]``
    * ``"model"`` form: ``[[A1 - B (P0 K0)ᵀ, K0 Cᵀ - B Cᵀ/λ], [0, A2]]``

    Parameters
    ----------
    A1, A2 : ndarray, shape (n, n)
    K0 : sequence of n floats
        Realisable observer gain.
    P0 : ndarray, shape (n, n)
    lam : float
        H∞ attenuation parameter λ > 0 (``math.inf``: no u_h term, as for the competitor).
    form : {"error", "model"}
        Observer form of the design.
    compensation : bool
        Whether the compensation term ``u_s`` is applied (off: P0 K0 → 0).
    """
    A1 = np.asarray(A1, float)
    A2 = np.asarray(A2, float)
    n = A1.shape[0]
    k0 = np.asarray([float(x) for x in K0]).reshape(n, 1)
    b, c = input_vector(n), output_vector(n)
    ks = (np.asarray(P0, float) @ k0) if compensation else np.zeros((n, 1))
    lam = float(lam)
    if form == "error":
        top = np.hstack([A1, k0 @ c.T])
        bottom = np.hstack([-b @ ks.T, A2 - b @ c.T / lam])
    elif form == "model":
        top = np.hstack([A1 - b @ ks.T, k0 @ c.T - b @ c.T / lam])
        bottom = np.hstack([np.zeros((n, n)), A2])
    else:
        raise ValueError(f"observer form {form!r}: expected 'error' or 'model'")
    return np.vstack([top, bottom])


def closed_loop_system(K: Sequence):
    """Ideal tracking-error dynamics ``e' = A1 e`` as a python-control system.

    Returns ``StateSpace(A1, B, Cᵀ, 0)``; its poles are the roots of
    ``s^n + k_1 s^(n-1) + ... + k_n``.
    """
    import control

    A1 = state_feedback_matrix(K)
    n = A1.shape[0]
    return control.ss(A1, input_vector(n), output_vector(n).T, 0)


def observer_error_system(K0: Sequence):
    """Observer-error dynamics ``ẽ' = A2 ẽ + B r`` as ``StateSpace(A2, B, Cᵀ, 0)``.

    Its transfer function is ``H(s) = Cᵀ (sI - A2)⁻¹ B = 1/det(sI - A2)``.
    """
    import control

    A2 = observer_matrix(K0)
    n = A2.shape[0]
    return control.ss(A2, input_vector(n), output_vector(n).T, 0)


def is_hurwitz(A: np.ndarray) -> bool:
    """True when every eigenvalue of ``A`` has a strictly negative real part."""
    return bool(np.all(np.linalg.eigvals(np.asarray(A, float)).real < 0))
