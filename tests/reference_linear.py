"""Linear objects written from the spec with NumPy alone, for tests of fuzzyhinf.linear and its users.

Independent of the package: the Lyapunov equation by its Kronecker form (not SciPy's solver, not
fuzzyhinf.linear), the companion matrix of spec §4 and the conversion of a printed K0 of spec §5 by
``numpy.poly``.
"""
import numpy as np


def lyapunov(A, Q):
    """P with AᵀP + PA = −Q, by the Kronecker form (I⊗Aᵀ + Aᵀ⊗I) vec(P) = −vec(Q)."""
    n = A.shape[0]
    M = np.kron(np.eye(n), A.T) + np.kron(A.T, np.eye(n))
    return np.linalg.solve(M, -Q.reshape(-1, order="F")).reshape(n, n, order="F")


def companion(k):
    """A0 − B kᵀ for k = (k_n, ..., k_1) (spec §4 notation)."""
    n = len(k)
    A = np.eye(n, k=1)
    A[-1, :] -= np.asarray(k, float)
    return A


def realisable(K, K0_printed):
    """K0′ = coefficients of det(sI − A1 + K0 Cᵀ) (spec §5)."""
    A = companion(K)
    A[:, 0] -= np.asarray(K0_printed, float)
    return np.poly(A)[1:]
