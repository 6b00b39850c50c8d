"""The projection sets of docs/equations.md §6: the rules a design's bounds and initial parameters must keep.

:func:`projection_set_violation` is the one definition of the rules (the
design loader checks a design with it, an ensemble every row of its runs
table); :func:`check_projection_sets` applies it to a design as written.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction

import numpy as np

from .design_fields import exact_value
from .errors import DesignError

__all__ = ["projection_set_violation", "check_projection_sets"]


def projection_set_violation(epsilon, M_f, M_g, theta_f0, theta_g0, eps_indices) -> tuple | None:
    """The first rule of the projection sets of docs/equations.md §6 that the values break, or None.

    The one definition of the rules (the design loader checks a design with
    it, an ensemble every row of its runs table):

    1. ``|b| = ε·sqrt(count) < M_g``, ``b`` holding ε on the ``count``
       components the ε rule applies to — the set has an interior and the
       step projection is defined; compared exactly, as ``ε²·count < M_g²``
       on the numbers as given (a float is the rational it holds);
    2. ``|θ_f(0)| ≤ M_f`` and 3. ``|θ_g(0)| ≤ M_g`` — the projection keeps the
       parameters in their balls only when they start there;
    4. ``θ_g,i(0) ≥ ε`` on those components — ĝ(0) above the lower bound.

    Parameters
    ----------
    epsilon, M_f, M_g : number (float, Fraction or sympy Rational)
    theta_f0, theta_g0 : ndarray
        θ_f(0) and θ_g(0).
    eps_indices : ndarray of int
        The components of θ_g the ε rule applies to (:meth:`Design.epsilon_indices`).

    Returns
    -------
    (field, expected) or None
        The design field at fault (``"adaptation.theta_f0"``,
        ``"adaptation.theta_g0"``, ``"adaptation.epsilon"``) and what it should be.
    """
    count = int(np.size(eps_indices))
    e, m = Fraction(epsilon), Fraction(M_g)
    if not e * e * count < m * m:
        return ("adaptation.epsilon", f"ε·sqrt({count}) < adaptation.M_g = {float(M_g):g}: the vector b holding ε "
                f"on the {count} components of θ_g the ε rule applies to has |b| = "
                f"{float(epsilon) * math.sqrt(count):.6g}, which must lie strictly inside the M_g ball "
                "(docs/design-files.md); "
                "lower epsilon or raise M_g")
    nf, ng = float(np.linalg.norm(theta_f0)), float(np.linalg.norm(theta_g0))
    if nf > float(M_f):
        return ("adaptation.theta_f0", f"θ_f(0) inside the projection ball |θ_f| ≤ M_f = {float(M_f):g} "
                f"(|θ_f(0)| = {nf:.6g} over {np.size(theta_f0)} components); lower theta_f0 or raise M_f")
    if ng > float(M_g):
        return ("adaptation.theta_g0", f"θ_g(0) inside the projection ball |θ_g| ≤ M_g = {float(M_g):g} "
                f"(|θ_g(0)| = {ng:.6g} over {np.size(theta_g0)} components); lower theta_g0 or raise M_g")
    low = np.asarray(theta_g0)[np.asarray(eps_indices, int)]
    if low.size and low.min() < float(epsilon):
        return ("adaptation.theta_g0", f"every θ_g,i(0) ≥ ε = {float(epsilon):g} (smallest is {low.min():g}): "
                "ĝ(0) must start positive, above the projection's lower bound")
    return None


def check_projection_sets(design, ad: Mapping) -> None:
    """:func:`projection_set_violation` of a design (ε and M_g exactly as written)."""
    found = projection_set_violation(exact_value(ad["epsilon"], "adaptation.epsilon"), design.M_f,
                                     exact_value(ad["M_g"], "adaptation.M_g"), design.initial_theta_f(),
                                     design.initial_theta_g(), design.epsilon_indices())
    if found is not None:
        field, expected = found
        raise DesignError(field, ad[field.split(".")[1]], expected)
