"""Zero-order and first-order TS fuzzy basis functions (spec §3, §11).

The zero-order TS system of the paper has Gaussian sets on each input,
centres equally spaced on the input's universe (both endpoints included),
and the full rule grid.  Its fuzzy basis functions are

    μ_l(z) = Π_j exp(−((z_j − c_{l,j}) / δ_j)²),   ξ_l(z) = μ_l(z) / Σ_k μ_k(z).

The rules are numbered like ``itertools.product`` over the inputs' centre
lists (the first input varies slowest), so θ vectors are comparable between
implementations.

Safe evaluation
---------------
Far outside the universes every μ_l underflows to 0 and the naive quotient
is 0/0.  Because the rule base is the full grid, both the exponent and the
normalising sum factor over the inputs:

    ξ_l(z) = Π_j w_{j,k_l(j)}(z_j) / Σ_k w_{j,k}(z_j),
    w_{j,k} = exp(a_{j,k} − max_k a_{j,k}),  a_{j,k} = −((z_j − c_{j,k}) / δ_j)²,

i.e. the largest exponent is subtracted before ``exp`` (per input, which
subtracts the largest rule exponent ``max_l Σ_j a_{j,k_l(j)} = Σ_j max_k
a_{j,k}`` from every rule).  Each per-input sum is then ≥ 1, so ξ is always
finite, non-negative and sums to 1.  This is mathematically identical to
the formula above and costs ``Σ q_j`` exponentials instead of ``M``.

The expressions are written once, as CasADi SX (:func:`basis_sx`,
:func:`first_order_regressor_sx`); :func:`basis_function` wraps them in a
``casadi.Function`` and :func:`evaluate_basis` evaluates that Function on
NumPy arrays (one point or a batch).  CasADi is imported by those functions
when first called, so this module (and ``import fuzzyhinf``) stays light.
"""
from __future__ import annotations

import itertools
import math
from typing import Sequence

import numpy as np

__all__ = [
    "set_centres",
    "rule_centres",
    "rule_count",
    "basis_sx",
    "basis_function",
    "evaluate_basis",
    "first_order_regressor_sx",
    "first_order_regressor_function",
    "first_order_constant_indices",
]


def set_centres(fuzzy_input) -> np.ndarray:
    """Centres ``c_j`` of one input's Gaussian sets, shape (q_j,).

    Equally spaced on ``[lo, hi]`` with both endpoints included (the
    midpoint when the input has a single set).

    Parameters
    ----------
    fuzzy_input : fuzzyhinf.design.FuzzyInput
        Any object with ``lo``, ``hi`` and ``sets``.
    """
    q = int(fuzzy_input.sets)
    if q == 1:
        return np.array([0.5 * (float(fuzzy_input.lo) + float(fuzzy_input.hi))])
    return np.linspace(float(fuzzy_input.lo), float(fuzzy_input.hi), q)


def rule_count(inputs: Sequence) -> int:
    """Number of rules ``M = Π q_j`` of the full grid.

    The one rule-count function of the package.  The product is an exact
    Python integer, so it cannot overflow (18 inputs of 50 sets give
    ``50**18``, which an int64 product would wrap).

    Parameters
    ----------
    inputs : sequence of FuzzyInput
        Any objects with an integer ``sets``.

    Returns
    -------
    int
        ``Π_j q_j`` (1 for an empty partition).
    """
    return math.prod(int(fi.sets) for fi in inputs)


def rule_centres(inputs: Sequence) -> np.ndarray:
    """Centres of all rules, shape (M, d), in ``itertools.product`` order.

    Row ``l`` is ``(c_{l,1}, ..., c_{l,d})``; the first input varies slowest.
    """
    lists = [set_centres(fi) for fi in inputs]
    return np.array(list(itertools.product(*lists)), dtype=float).reshape(-1, len(inputs))


def basis_sx(z, inputs: Sequence) -> ca.SX:
    """Fuzzy basis functions ``ξ(z)`` as a CasADi SX column, shape (M, 1).

    Parameters
    ----------
    z : casadi.SX, shape (d, 1)
        Fuzzy inputs (``(x̂1..x̂n, u, ..., u^(m−1))`` in the paper).
    inputs : sequence of FuzzyInput, length d
        The partition: universe ``[lo, hi]``, number of sets ``q_j`` and
        Gaussian width ``δ_j`` of each input.

    Returns
    -------
    casadi.SX, shape (M, 1)
        ``ξ_l(z) ≥ 0`` with ``Σ_l ξ_l = 1``, computed without 0/0 anywhere
        (see the module docstring).
    """
    import casadi as ca

    z = ca.SX(z)
    if z.numel() != len(inputs):
        raise ValueError(f"z has {z.numel()} entries, the partition has {len(inputs)} inputs")
    per_input = []
    for j, fi in enumerate(inputs):
        c = set_centres(fi)
        width = float(fi.width)
        a = [-((z[j] - ck) / width) ** 2 for ck in c]
        amax = a[0]
        for ak in a[1:]:
            amax = ca.fmax(amax, ak)
        w = [ca.exp(ak - amax) for ak in a]
        total = w[0]
        for wk in w[1:]:
            total = total + wk
        inv = 1.0 / total
        per_input.append([wk * inv for wk in w])
    # product over the grid, first input slowest (itertools.product order)
    xi = []
    for combo in itertools.product(*per_input):
        term = combo[0]
        for factor in combo[1:]:
            term = term * factor
        xi.append(term)
    return ca.vertcat(*xi)


def basis_function(inputs: Sequence, name: str = "xi") -> ca.Function:
    """``casadi.Function`` ``z (d) -> xi (M)`` built from :func:`basis_sx`."""
    import casadi as ca

    z = ca.SX.sym("z", len(inputs))
    return ca.Function(name, [z], [basis_sx(z, inputs)], ["z"], ["xi"])


def _evaluate(fun: ca.Function, z) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    d = fun.size1_in(0)
    if z.ndim == 1:
        if z.size != d:
            raise ValueError(f"z has {z.size} entries, expected {d}")
        return np.array(fun(z)).reshape(-1)
    if z.ndim != 2 or z.shape[1] != d:
        raise ValueError(f"z has shape {z.shape}, expected (d,) or (N, d) with d = {d}")
    if z.shape[0] == 0:
        return np.zeros((0, fun.size1_out(0)))
    out = fun.map(z.shape[0])(z.T)
    return np.array(out).T


def evaluate_basis(inputs: Sequence, z) -> np.ndarray:
    """Evaluate ``ξ`` on NumPy data (for plots and tests).

    Parameters
    ----------
    inputs : sequence of FuzzyInput, length d
    z : array_like, shape (d,) or (N, d)
        One point or a batch of points (one per row).

    Returns
    -------
    ndarray, shape (M,) or (N, M)
    """
    return _evaluate(basis_function(inputs), z)


def first_order_regressor_sx(xhat, ubar, inputs: Sequence) -> ca.SX:
    """Regressor of the first-order TS competitor (spec §11), shape (3^n (n+m+1), 1).

    Antecedents over ``x̂`` only; each rule's consequent is affine in
    ``(1, x̂1..x̂n, ū)``, so the regressor is ``ξ_l(x̂) · (1, x̂, ū)`` stacked
    rule by rule: entry ``l·(n+m+1)`` is the constant term of rule ``l``,
    followed by its ``n + m`` affine entries.  For m = 0 (ū empty, spec v3
    §1) the regressor is ``ξ_l(x̂)·(1, x̂)``, of size ``3^n (n+1)``.

    Parameters
    ----------
    xhat : casadi.SX, shape (n, 1)
    ubar : casadi.SX, shape (m, 1)
        ``(u, ..., u^(m−1))`` (shape (0, 1) for m = 0).
    inputs : sequence of FuzzyInput, length n
        Partition of the x̂ antecedents.
    """
    import casadi as ca

    xhat = ca.SX(xhat)
    ubar = ca.SX(ubar)
    xi = basis_sx(xhat, inputs)
    affine = ca.vertcat(ca.SX(1.0), xhat, ubar)
    blocks = [xi[l] * affine for l in range(xi.numel())]
    return ca.vertcat(*blocks)


def first_order_regressor_function(inputs: Sequence, m: int, name: str = "phi") -> ca.Function:
    """``casadi.Function`` ``(xhat (n), ubar (m)) -> phi (3^n (n+m+1))``."""
    import casadi as ca

    n = len(inputs)
    xhat = ca.SX.sym("xhat", n)
    ubar = ca.SX.sym("ubar", m)
    return ca.Function(name, [xhat, ubar], [first_order_regressor_sx(xhat, ubar, inputs)],
                       ["xhat", "ubar"], ["phi"])


def first_order_constant_indices(rules: int, n: int, m: int) -> np.ndarray:
    """Indices of the constant-term entries of the first-order regressor, shape (rules,)."""
    return np.arange(rules) * (n + m + 1)
