"""A numerical Kalman–Yakubovich–Popov certificate of ``G(s) = H(s)L(s)`` (docs/equations.md §7), verified exactly.

``P = Pᵀ > 0`` with ``A2ᵀP + P A2 < 0`` and ``P B_c = C`` (cvxpy + Clarabel),
checked after the solve in exact rational arithmetic.
"""
from __future__ import annotations

import fractions
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exact import as_rational
from ..formatting import number_text
from .proof import filtered_realisation

__all__ = ["KYPCertificate", "kyp_certificate", "kyp_certificate_for"]

# ---------------------------------------------------------------------------
# KYP certificate
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class KYPCertificate:
    """Numerical Kalman–Yakubovich–Popov certificate for ``(A2, B_c, C)``.

    ``P = Pᵀ > 0`` with ``A2ᵀ P + P A2 < 0`` and ``P B_c = C``.  By the KYP
    (Meyer–Kalman–Yakubovich) lemma its existence for a minimal realisation
    is equivalent to ``G`` being SPR; this object is floating-point evidence,
    :func:`spr_proof` is the exact proof.

    Attributes
    ----------
    P : ndarray, shape (n, n)
        The symmetric matrix in the original coordinates.
    min_eig_P : float
        Smallest eigenvalue of ``P`` (> 0).
    max_eig_lyap : float
        Largest eigenvalue of ``A2ᵀ P + P A2`` (< 0).
    residual : float
        ``‖P B_c − C‖₂``.
    status : str
        cvxpy/Clarabel status of the accepted solve (``"optimal"`` or
        ``"optimal_inaccurate"``).
    margin : float
        Optimal ``t`` of the normalised problem (``P̂ ⪰ tI``,
        ``ÂᵀP̂ + P̂Â ⪯ −tI``), a scale-free measure of how strictly the
        inequalities hold.
    scaling : ndarray, shape (n,)
        Diagonal ``T`` of the state scaling ``x = diag(T) x̂`` used for the solve.
    frequency_scale : float
        ``ω0`` (rad/s) by which ``A`` was divided for the solve.
    exactly_verified : bool
        True: the float64 entries of ``P`` (read as exact binary rationals)
        were checked to satisfy ``P > 0`` and ``A2ᵀP + PA2 < 0`` exactly
        (rational ``LDLᵀ`` pivots), in addition to the float64 checks.
    """

    P: np.ndarray
    min_eig_P: float
    max_eig_lyap: float
    residual: float
    status: str
    margin: float
    scaling: np.ndarray
    frequency_scale: float
    exactly_verified: bool

    def to_dict(self) -> dict:
        """JSON-ready summary (floats and nested lists)."""
        return {
            "P": self.P.tolist(),
            "min_eig_P": float(self.min_eig_P),
            "max_eig_lyap": float(self.max_eig_lyap),
            "residual": float(self.residual),
            "status": self.status,
            "margin": float(self.margin),
            "scaling": self.scaling.tolist(),
            "frequency_scale": float(self.frequency_scale),
            "exactly_verified": bool(self.exactly_verified),
        }


def _to_float_and_exact(x: Any, name: str, shape: tuple | None = None):
    """Float64 array and an exact Fraction nested list of the same data."""
    if hasattr(x, "tolist") and type(x).__module__.startswith("sympy"):  # a sympy Matrix
        x = x.tolist()
    arr = np.asarray(x, dtype=object)
    if shape is not None:
        if arr.size != int(np.prod(shape)):
            raise ValueError(f"{name}: expected {shape[0]} entries (shape {shape}), got shape {arr.shape}")
        arr = arr.reshape(shape)
    exact = np.empty(arr.shape, dtype=object)
    flt = np.empty(arr.shape, dtype=float)
    for idx, v in np.ndenumerate(arr):
        if isinstance(v, (float, np.floating)) and not isinstance(v, bool):
            if not math.isfinite(float(v)):
                raise ValueError(f"{name}{list(idx)}: got {number_text(v)}; expected a finite number")
            exact[idx] = fractions.Fraction(float(v))
        else:
            exact[idx] = as_rational(v, f"{name}{list(idx)}")
        flt[idx] = float(exact[idx])
    return flt, exact


def _exact_positive_definite(M) -> bool:
    """Exact test that a symmetric matrix of Fractions is positive definite (LDLᵀ pivots > 0)."""
    A = [list(row) for row in M]
    n = len(A)
    for k in range(n):
        piv = A[k][k]
        if piv <= 0:
            return False
        for i in range(k + 1, n):
            f = A[i][k] / piv
            if f:
                for j in range(k + 1, n):
                    A[i][j] -= f * A[k][j]
    return True


def _equilibrated_extreme_eig(M: np.ndarray, sign: int) -> float:
    """Extreme eigenvalue of ``D M D`` with ``D = diag(|M_ii|^-1/2)`` (Sylvester congruence)."""
    d = np.abs(np.diag(M))
    if np.any(d <= 0) or np.any(np.sign(np.diag(M)) != sign):
        return -np.inf if sign > 0 else np.inf
    s = 1.0 / np.sqrt(d)
    E = (M * s[:, None]) * s[None, :]
    ev = np.linalg.eigvalsh(0.5 * (E + E.T))
    return float(ev.min()) if sign > 0 else float(ev.max())


def _accurate_eigs(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of the float64 symmetric matrix ``M`` computed in 50-digit arithmetic."""
    import mpmath

    with mpmath.workdps(50):
        ev = mpmath.eigsy(mpmath.matrix(M.tolist()), eigvals_only=True)
        return np.array(sorted(float(e) for e in ev))


def _balancings(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    import scipy.linalg

    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B
    aug[n, :n] = C
    seen = []
    for M in (aug, A):
        try:
            _, (scale, _perm) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
            t = np.asarray(scale[:n], dtype=float)
        except Exception:  # pragma: no cover - defensive
            continue
        if np.all(np.isfinite(t)) and np.all(t > 0) and not any(np.array_equal(t, u) for u in seen):
            seen.append(t)
    ident = np.ones(n)
    if not any(np.array_equal(ident, u) for u in seen):
        seen.append(ident)
    return seen


def _solve_scaled(Ah: np.ndarray, bh: np.ndarray, ch: np.ndarray):
    import cvxpy as cp

    n = Ah.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    I = np.eye(n)
    lyap = Ah.T @ P + P @ Ah
    cons = [
        P >> t * I,
        0.5 * (lyap + lyap.T) << -t * I,
        P @ bh == ch,
        t <= 1,
    ]
    prob = cp.Problem(cp.Maximize(t), cons)
    try:
        with warnings.catch_warnings():
            # "Solution may be inaccurate": every solution is verified afterwards.
            warnings.simplefilter("ignore", UserWarning)
            prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return None, "solver_error", float("nan")
    if P.value is None or t.value is None:
        return None, str(prob.status), float("nan")
    return np.array(P.value, dtype=float), str(prob.status), float(t.value)


def kyp_certificate(A2: Any, B_c: Any, C: Any, margin: float | None = None) -> KYPCertificate | None:
    """Numerical KYP certificate ``P`` for ``G(s) = Cᵀ (sI − A2)⁻¹ B_c``.

    Solves, with cvxpy and Clarabel, the semidefinite programme

        maximise t  s.t.  P̂ ⪰ t I,  ÂᵀP̂ + P̂Â ⪯ −t I,  P̂ b̂ = ĉ,  t ≤ 1

    in scaled coordinates: a diagonal state scaling ``x = diag(T) x̂``
    (LAPACK balancing of ``[[A2, B_c], [Cᵀ, 0]]``, then of ``A2``, then none),
    a frequency normalisation ``Â = T⁻¹ A2 T / ω0`` with ``ω0`` the spectral
    radius, and unit-norm ``b̂ ∝ T⁻¹B_c``, ``ĉ ∝ T C``.  The solution is
    mapped back, ``P = T⁻¹ P_b T⁻¹``, and then **verified**: in float64
    (eigenvalues of the Jacobi-equilibrated ``P`` and ``A2ᵀP + PA2`` — by
    Sylvester's law of inertia these have the signs of the originals — and
    the residual ``‖P B_c − C‖`` relative to ``‖P‖‖B_c‖ + ‖C‖``), and exactly
    on the float64 entries (rational ``LDLᵀ``).  The first scaling whose
    solution passes is returned.

    Parameters
    ----------
    A2 : array_like, shape (n, n)
        State matrix (Hurwitz for a certificate to exist).  Exact entries
        (Rationals, Fractions, strings) are used exactly in the verification.
    B_c : array_like, shape (n,) or (n, 1)
        Input vector.
    C : array_like, shape (n,) or (n, 1)
        Output vector (``y = Cᵀ x``).
    margin : float, optional
        Minimum accepted optimal ``t`` of the normalised problem (default:
        any ``t > 0``).

    Returns
    -------
    KYPCertificate or None
        None when the programme has no strictly feasible solution (``G`` not
        SPR), the solver fails, or no solution passes the verification.

    Notes
    -----
    This is a numerical certificate: near the SPR boundary it may be None
    even though ``G`` is SPR.  :func:`spr_proof` is the exact decision.
    """
    A, A_ex = _to_float_and_exact(A2, "A2")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A2: expected a square matrix, got shape {A.shape}")
    n = A.shape[0]
    B, B_ex = _to_float_and_exact(B_c, "B_c", (n,))
    Cv, C_ex = _to_float_and_exact(C, "C", (n,))
    if not np.any(B) or not np.any(Cv):
        return None
    floor = 0.0 if margin is None else float(margin)

    for T in _balancings(A, B, Cv):
        P, status, t, w0 = _solve_in_scaling(A, B, Cv, T)
        if P is None or not status.startswith("optimal") or not (t > floor):
            continue
        cert = _verify(A, B, Cv, A_ex, P, status, t, T, w0)
        if cert is not None:
            return cert
    return None


def _solve_in_scaling(A: np.ndarray, B: np.ndarray, Cv: np.ndarray, T: np.ndarray) -> tuple:
    """Solve the KYP programme in the coordinates ``x = diag(T) x̂``, frequency-normalised.

    Returns ``(P, status, t, ω0)``: ``P`` mapped back to the original
    coordinates (None when the solver gives nothing), the solver status, the
    optimal margin ``t`` and the frequency scale ``ω0`` (rad/s).
    """
    Ab = A * T[None, :] / T[:, None]
    w0 = float(np.max(np.abs(np.linalg.eigvals(Ab))))
    if not np.isfinite(w0) or w0 <= 0:
        w0 = float(np.linalg.norm(Ab, 2)) or 1.0
    b, c = B / T, Cv * T
    beta, gamma = np.linalg.norm(b), np.linalg.norm(c)
    bh, ch = b / beta, c / gamma
    Ph, status, t = _solve_scaled(Ab / w0, bh, ch)
    if Ph is None:
        return None, status, t, w0
    Ph = 0.5 * (Ph + Ph.T)
    r = ch - Ph @ bh  # make P̂ b̂ = ĉ hold to rounding
    Ph = Ph + np.outer(r, bh) + np.outer(bh, r) - float(bh @ r) * np.outer(bh, bh)
    P = (Ph * (gamma / beta)) / T[:, None] / T[None, :]
    return 0.5 * (P + P.T), status, t, w0


def _verify(A, B, Cv, A_ex, P, status, t, T, w0) -> KYPCertificate | None:
    if not np.all(np.isfinite(P)):
        return None
    M = A.T @ P + P @ A
    M = 0.5 * (M + M.T)
    tol = 1e-10
    if _equilibrated_extreme_eig(P, +1) <= tol:
        return None
    if _equilibrated_extreme_eig(M, -1) >= -tol:
        return None
    residual = float(np.linalg.norm(P @ B - Cv))
    if residual > 1e-8 * (np.linalg.norm(P, 2) * np.linalg.norm(B) + np.linalg.norm(Cv)):
        return None
    n = P.shape[0]
    P_ex = [[fractions.Fraction(float(P[i, j])) for j in range(n)] for i in range(n)]
    M_ex = [[-sum(A_ex[k, i] * P_ex[k][j] + P_ex[i][k] * A_ex[k, j] for k in range(n))
             for j in range(n)] for i in range(n)]
    if not (_exact_positive_definite(P_ex) and _exact_positive_definite(M_ex)):
        return None
    eig_P = _accurate_eigs(P)
    eig_M = _accurate_eigs(M)
    if not (eig_P[0] > 0 and eig_M[-1] < 0):
        return None
    return KYPCertificate(
        P=P,
        min_eig_P=float(eig_P[0]),
        max_eig_lyap=float(eig_M[-1]),
        residual=residual,
        status=status,
        margin=float(t),
        scaling=np.asarray(T, dtype=float).copy(),
        frequency_scale=float(w0),
        exactly_verified=True,
    )


def kyp_certificate_for(observer_gain: Sequence, alpha: Any, margin: float | None = None) -> KYPCertificate | None:
    """:func:`kyp_certificate` for ``A2 = A0 − K0 Cᵀ``, ``B_c`` of ``(s + α)^(n-1)``, ``C = e_1``.

    Parameters
    ----------
    observer_gain : sequence of n exact numbers
        ``K0`` (realisable convention).
    alpha : exact number
        Filter parameter α > 0 (rad/s).
    margin : float, optional
        See :func:`kyp_certificate`.

    Returns
    -------
    KYPCertificate or None
    """
    A, Bm, Cm = filtered_realisation(observer_gain, alpha, exact=True)
    return kyp_certificate(A, Bm, Cm, margin=margin)
