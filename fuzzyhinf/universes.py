"""How far a run's fuzzy inputs leave their universes (docs/equations.md §16 (c)).

The theorem needs ``z = (x̂1..x̂n, u, …, u^(m−1))`` (``z = x̂`` for m = 0)
inside the universes ``[lo_j, hi_j]``, where the approximation error is
bounded.  No check can tell before a run; :func:`universe_excursions` tells
after one, from the run's arrays on the grid ``t_i = i·dt, i = 0..N``:

* **fraction outside**: the share of the N + 1 grid points at which
  ``z_j(t_i) < lo_j`` or ``z_j(t_i) > hi_j`` (the universe is closed);
* **largest excursion**: ``max_i dist(z_j(t_i), [lo_j, hi_j]) =
  max_i max(lo_j − z_j(t_i), z_j(t_i) − hi_j, 0)``, in the unit of z_j (0
  when the input never leaves), with the value ``z_j`` reached there.
"""
from __future__ import annotations

import numpy as np

__all__ = ["universe_excursions", "fuzzy_input_excursions"]


def universe_excursions(z, lo, hi, names) -> dict:
    """Fraction of the run outside each universe and the largest excursion.

    Parameters
    ----------
    z : array_like, shape (N+1, p)
        The fuzzy inputs on the grid, one column per input.
    lo, hi : sequence of p floats
        The universes ``[lo_j, hi_j]``.
    names : sequence of p str
        The inputs' names (the keys of the result).

    Returns
    -------
    dict of str to dict
        Per input: ``range`` ``[lo, hi]``, ``fraction_outside`` (0..1),
        ``largest_excursion`` (≥ 0, unit of the input) and ``value`` (z_j
        where the excursion is largest; None when never outside).
    """
    z = np.asarray(z, float)
    out = {}
    for j, name in enumerate(names):
        col = z[:, j]
        below, above = lo[j] - col, col - hi[j]
        distance = np.maximum(np.maximum(below, above), 0.0)
        outside = distance > 0
        k = int(np.argmax(distance)) if col.size else 0
        out[name] = {"range": [float(lo[j]), float(hi[j])],
                     "fraction_outside": float(np.mean(outside)) if col.size else 0.0,
                     "largest_excursion": float(distance[k]) if col.size else 0.0,
                     "value": float(col[k]) if col.size and outside[k] else None}
    return out


def fuzzy_input_excursions(design, xhat, ubar) -> dict:
    """:func:`universe_excursions` of a run of ``design``: its f̂ partition (and a separate ĝ one, keys ``g.NAME``).

    Parameters
    ----------
    design : fuzzyhinf.design.Design
    xhat : ndarray, shape (N+1, n)
        Observer states.
    ubar : ndarray, shape (N+1, m)
        The input chain ``(u, …, u^(m−1))`` (shape (N+1, 0) for m = 0).

    Returns
    -------
    dict of str to dict
    """
    z = np.hstack([np.asarray(xhat, float), np.asarray(ubar, float).reshape(len(xhat), -1)])
    out = {}
    for prefix, inputs in (("", design.fuzzy_inputs), ("g.", design.g_inputs or ())):
        if not inputs:
            continue
        out.update(universe_excursions(z[:, :len(inputs)], [fi.lo for fi in inputs], [fi.hi for fi in inputs],
                                       [prefix + fi.name for fi in inputs]))
    return out
