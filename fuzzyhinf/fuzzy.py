"""Zero-order and first-order TS fuzzy basis functions (docs/equations.md §3, §11).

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

Interval type-2 antecedents (docs/equations.md §3.1)
---------------------------------------
An input with a footprint of uncertainty (``fi.fou``, kind ``"width"`` or
``"mean"``) has per set a lower and an upper membership, ``μ̲ ≤ μ̄``; rule l
fires in ``[f̲_l, f̄_l]`` (products over the inputs).  The two type reducers
are written in one form,

    ξ_l = ξ̄_l + w · (ξ̲_l − ξ̄_l),   ξ̲_l = f̲_l / Σ_k f̲_k,   ξ̄_l = f̄_l / Σ_k f̄_k,

with ``w = η`` for BMM (``ξ_l = η ξ̲_l + (1 − η) ξ̄_l``) and
``w = Σf̲ / (Σf̲ + Σf̄)`` for Nie–Tan, since
``(f̲_l + f̄_l)/(Σf̲ + Σf̄) = w ξ̲_l + (1 − w) ξ̄_l`` exactly.  ξ̲ and ξ̄ are
each the safe type-1 quotient above (per input its own largest exponent
subtracted: "each normalisation its own"), and the Nie–Tan weight is
``w = ρ/(1 + ρ)`` with ``ρ = Σf̲/Σf̄ = Π_j (Σ_k w̲_{j,k} / Σ_k w̄_{j,k}) ·
exp(Σ_j (max_k a̲_{j,k} − max_k ā_{j,k}))`` (the sums factor over the full
grid; each quotient lies in [1/q_j, q_j] and the exponent is ≤ 0), so no
sum is ever formed from exponentials that can underflow together: ξ ≥ 0
(also in floating point: ``ξ̄ + w·(ξ̲ − ξ̄) ≥ ξ̄ − ξ̄ = 0`` for w ∈ [0, 1], by
monotone rounding) and Σξ = 1 to rounding, far outside the universes too.
The spec's guard for Nie–Tan (subtract the largest exponent over both
bounds) gives the same ξ mathematically; this form is chosen because a degenerate footprint (``δ_lo = δ_hi``, or
``Δ = 0``) then evaluates *the type-1 operations themselves*: ξ̲ = ξ̄ bit for
bit, ``ξ̲ − ξ̄ = 0`` and ξ = ξ̄, the type-1 ξ, bit for bit, for both reducers
(for any w, so BMM too, where the spec asks only for rounding).

The expressions are written once, as CasADi SX (:func:`basis_sx`,
:func:`first_order_regressor_sx`); :func:`basis_function` wraps them in a
``casadi.Function`` and :func:`evaluate_basis` evaluates that Function on
NumPy arrays (one point or a batch).  CasADi is imported by those functions
when first called, so this module (and ``import fuzzyhinf``) stays light.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only; loaded on first use
    import casadi as ca

__all__ = [
    "set_centres",
    "rule_centres",
    "rule_count",
    "basis_sx",
    "membership_bounds_sx",
    "membership_bounds",
    "set_parameters",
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


def basis_sx(z, inputs: Sequence, values: Sequence | None = None, type_reduction: str | None = None,
             bmm_weight=0.5) -> ca.SX:
    """Fuzzy basis functions ``ξ(z)`` as a CasADi SX column, shape (M, 1).

    Parameters
    ----------
    z : casadi.SX, shape (d, 1)
        Fuzzy inputs (``(x̂1..x̂n, u, ..., u^(m−1))`` in the paper).
    inputs : sequence of FuzzyInput, length d
        The partition: number of sets ``q_j`` of each input (structure), its
        universe ``[lo, hi]`` and Gaussian width ``δ_j`` (used when ``values``
        is not given) and, for an interval type-2 system, its footprint of
        uncertainty ``fou`` (its kind is structure; docs/equations.md §3.1).
    values : sequence, length d, optional
        Per input ``(centres, width)`` — its ``q_j`` set centres ``c_{j,k}``
        and its width ``δ_j`` — and for an interval type-2 system
        ``(centres, width, footprint)`` with ``footprint`` the values of
        ``fou.keys`` (``(δ_lo, δ_hi)`` or ``(Δ,)``), numbers or SX symbols
        (the run-time entries of the closed loop's parameter column,
        :func:`set_parameters`); default the numbers of ``inputs``.
    type_reduction : {None, "nie_tan", "bmm"}
        None for a type-1 system (no input may have a footprint); the type
        reducer of an interval type-2 one (every input has a footprint).
    bmm_weight : float or SX, default 0.5
        η ∈ [0, 1] of ``"bmm"`` (ignored otherwise).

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
    footprints = [getattr(fi, "fou", None) is not None for fi in inputs]
    if type_reduction is None and any(footprints):
        raise ValueError("the partition has footprints of uncertainty: give type_reduction 'nie_tan' or 'bmm'")
    if type_reduction is not None and not all(footprints):
        raise ValueError(f"type_reduction {type_reduction!r} needs a footprint of uncertainty on every input")
    if type_reduction not in (None, "nie_tan", "bmm"):
        raise ValueError(f"type_reduction {type_reduction!r}: expected 'nie_tan' or 'bmm'")
    values = set_parameters(inputs) if values is None else values
    if type_reduction is None:
        per_input = [_normalised([-((z[j] - ck) / width) ** 2 for ck in centres])[0]
                     for j, (centres, width) in enumerate(values)]
        return ca.vertcat(*_grid_products(per_input))
    return _interval_basis(z, inputs, values, type_reduction, bmm_weight)


def _normalised(a: list) -> tuple:
    """``(w_k / Σ w, Σ w, max a)`` with ``w_k = exp(a_k − max a)``: one input's safe type-1 weights."""
    import casadi as ca

    amax = a[0]
    for ak in a[1:]:
        amax = ca.fmax(amax, ak)
    w = [ca.exp(ak - amax) for ak in a]
    total = w[0]
    for wk in w[1:]:
        total = total + wk
    inv = 1.0 / total
    return [wk * inv for wk in w], total, amax


def _grid_products(per_input: list) -> list:
    """Products over the full grid, first input slowest (``itertools.product`` order).

    Rule ``(k_1, ..., k_d)`` is ``((w_1,k_1 · w_2,k_2) · w_3,k_3) ···``, formed
    input by input: the products over the first j inputs, each times every
    weight of input j + 1 (one per-rule map per input,
    :func:`fuzzyhinf.rule_loops.rule_map`: a loop over the grid's rows).
    """
    import casadi as ca

    from .rule_loops import rule_map

    prefixes = ca.vertcat(*per_input[0])
    for weights in per_input[1:]:
        prefixes = rule_map(_grid_row, prefixes.numel(), [prefixes], [ca.vertcat(*weights)])[0]
    return [prefixes[i] for i in range(prefixes.numel())]


def _grid_row(prefix, weights):
    """One product over the first inputs times each weight of the next input (a row of the grid)."""
    return [prefix * weights]


def membership_bounds_sx(zj, centres: Sequence, width, fou_kind: str, footprint: Sequence) -> tuple:
    """Exponents ``(a̲, ā)`` of one input's lower and upper memberships, ``μ = exp(a)`` (docs/equations.md §3.1).

    Parameters
    ----------
    zj : SX
        The input's value.
    centres : sequence of float or SX
        The set centres ``c_k``.
    width : float or SX
        The input's width δ (used by kind ``"mean"``).
    fou_kind : {"width", "mean"}
    footprint : sequence
        ``(δ_lo, δ_hi)`` (kind ``"width"``) or ``(Δ,)`` (kind ``"mean"``).

    Returns
    -------
    lower, upper : list of SX, one per set
        ``"width"``: ``−((z − c)/δ_lo)²`` and ``−((z − c)/δ_hi)²``;
        ``"mean"``: ``−((|z − c| + Δ)/δ)²`` and ``−(max(|z − c| − Δ, 0)/δ)²``
        (the upper membership is 1 within Δ of the centre).  With
        ``δ_lo = δ_hi = δ`` or ``Δ = 0`` both are the type-1 exponent
        ``−((z − c)/δ)²`` bit for bit.
    """
    import casadi as ca

    if fou_kind == "width":
        low, high = footprint
        return ([-((zj - c) / low) ** 2 for c in centres], [-((zj - c) / high) ** 2 for c in centres])
    if fou_kind != "mean":
        raise ValueError(f"fou kind {fou_kind!r}: expected 'width' or 'mean'")
    (spread,) = footprint
    distance = [ca.fabs(zj - c) for c in centres]
    return ([-((dk + spread) / width) ** 2 for dk in distance],
            [-(ca.fmax(dk - spread, 0.0) / width) ** 2 for dk in distance])


def _interval_basis(z, inputs: Sequence, values: Sequence, type_reduction: str, bmm_weight):
    """ξ of an interval type-2 partition: ``ξ̄ + w (ξ̲ − ξ̄)`` (see the module docstring)."""
    import casadi as ca

    from .rule_loops import rule_map

    lower, upper = [], []
    ratio, shift = 1.0, 0.0
    for j, (fi, (centres, width, footprint)) in enumerate(zip(inputs, values)):
        a_lo, a_hi = membership_bounds_sx(z[j], centres, width, fi.fou.kind, footprint)
        w_lo, total_lo, max_lo = _normalised(a_lo)
        w_hi, total_hi, max_hi = _normalised(a_hi)
        lower.append(w_lo)
        upper.append(w_hi)
        ratio = ratio * (total_lo / total_hi)  # each factor in [1/q_j, q_j]: no overflow
        shift = shift + (max_lo - max_hi)  # <= 0: μ̲ <= μ̄
    if type_reduction == "nie_tan":
        rho = ratio * ca.exp(shift)  # Σf̲ / Σf̄, factored over the grid; 0 when the lower sums underflow
        weight = rho / (1.0 + rho)  # Σf̲ / (Σf̲ + Σf̄)
    else:
        weight = bmm_weight
    xi_lo, xi_hi = ca.vertcat(*_grid_products(lower)), ca.vertcat(*_grid_products(upper))
    return rule_map(_interval_mix, xi_lo.numel(), [xi_lo, xi_hi], [weight])[0]


def _interval_mix(lo, hi, weight):
    """One rule's type-reduced ``ξ = ξ̄ + w (ξ̲ − ξ̄)``."""
    return [hi + weight * (lo - hi)]


def set_parameters(inputs: Sequence) -> list:
    """The run-time values of a partition as numbers: what :func:`basis_sx` evaluates.

    The run-time values of the fuzzy system (docs/equations.md §13: the universes, the
    widths and the footprints are not structure): per input ``(centres,
    width)``, its :func:`set_centres` (floats) and its width ``δ_j``, and
    for an input with a footprint of uncertainty ``(centres, width,
    footprint)`` with ``footprint = fi.fou.values`` (``(δ_lo, δ_hi)`` or
    ``(Δ,)``).
    """
    out = []
    for fi in inputs:
        entry = ([float(c) for c in set_centres(fi)], float(fi.width))
        fou = getattr(fi, "fou", None)
        out.append(entry if fou is None else entry + (fou.values,))
    return out


def membership_bounds(fuzzy_input, z) -> tuple:
    """Lower and upper memberships of one input's sets on NumPy data (for plots), from :func:`membership_bounds_sx`.

    Parameters
    ----------
    fuzzy_input : FuzzyInput
        A type-1 input (lower = upper = its Gaussians) or one with a footprint.
    z : array_like, shape (N,)

    Returns
    -------
    lower, upper : ndarray, shape (N, q_j)
    """
    import casadi as ca

    zj = ca.SX.sym("z")
    centres, width, *rest = set_parameters([fuzzy_input])[0]
    fou = getattr(fuzzy_input, "fou", None)
    kind, footprint = (fou.kind, rest[0]) if fou is not None else ("width", (width, width))
    a_lo, a_hi = membership_bounds_sx(zj, centres, width, kind, footprint)
    fun = ca.Function("memberships", [zj], [ca.exp(ca.vertcat(*a_lo)), ca.exp(ca.vertcat(*a_hi))])
    z = np.asarray(z, float).reshape(-1)
    if z.size == 0:
        return np.zeros((0, len(centres))), np.zeros((0, len(centres)))
    lo, hi = fun.map(z.size)(z.reshape(1, -1))
    return np.array(lo).T, np.array(hi).T


def basis_function(inputs: Sequence, name: str = "xi", type_reduction: str | None = None,
                   bmm_weight: float = 0.5) -> ca.Function:
    """``casadi.Function`` ``z (d) -> xi (M)`` built from :func:`basis_sx` (same arguments)."""
    import casadi as ca

    z = ca.SX.sym("z", len(inputs))
    xi = basis_sx(z, inputs, type_reduction=type_reduction, bmm_weight=bmm_weight)
    return ca.Function(name, [z], [xi], ["z"], ["xi"])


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


def evaluate_basis(inputs: Sequence, z, type_reduction: str | None = None, bmm_weight: float = 0.5) -> np.ndarray:
    """Evaluate ``ξ`` on NumPy data (for plots and tests).

    Parameters
    ----------
    inputs : sequence of FuzzyInput, length d
    z : array_like, shape (d,) or (N, d)
        One point or a batch of points (one per row).
    type_reduction : {None, "nie_tan", "bmm"}, optional
        The type reducer of an interval type-2 partition (see :func:`basis_sx`).
    bmm_weight : float, default 0.5
        η of ``"bmm"``.

    Returns
    -------
    ndarray, shape (M,) or (N, M)
    """
    return _evaluate(basis_function(inputs, type_reduction=type_reduction, bmm_weight=bmm_weight), z)


def first_order_regressor_sx(xhat, ubar, inputs: Sequence, values: Sequence | None = None) -> ca.SX:
    """Regressor of the first-order TS competitor (docs/equations.md §11), shape (3^n (n+m+1), 1).

    Antecedents over ``x̂`` only; each rule's consequent is affine in
    ``(1, x̂1..x̂n, ū)``, so the regressor is ``ξ_l(x̂) · (1, x̂, ū)`` stacked
    rule by rule: entry ``l·(n+m+1)`` is the constant term of rule ``l``,
    followed by its ``n + m`` affine entries.  For m = 0 (ū empty, docs/equations.md
    §1) the regressor is ``ξ_l(x̂)·(1, x̂)``, of size ``3^n (n+1)``.

    Parameters
    ----------
    xhat : casadi.SX, shape (n, 1)
    ubar : casadi.SX, shape (m, 1)
        ``(u, ..., u^(m−1))`` (shape (0, 1) for m = 0).
    inputs : sequence of FuzzyInput, length n
        Partition of the x̂ antecedents.
    values : sequence of (centres, width), optional
        Run-time centres and widths of the antecedents (see :func:`basis_sx`).
    """
    import casadi as ca

    xhat = ca.SX(xhat)
    ubar = ca.SX(ubar)
    xi = basis_sx(xhat, inputs, values)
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
