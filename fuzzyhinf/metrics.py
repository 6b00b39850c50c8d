"""Performance metrics of spec §9 (the paper's Tables 1–2).

All metrics run over the N + 1 grid points ``t_i = i·dt, i = 0..N``, each
signal taken at the start of its step.
"""
from __future__ import annotations

import numpy as np

__all__ = ["mean_squared_error", "mean_square", "control_energy", "settling_time"]


def mean_squared_error(reference, signal) -> float:
    """Mean squared difference over the grid, ``mean((reference − signal)²)``.

    Parameters
    ----------
    reference, signal : array_like, shape (N+1,)
        For the paper's MSE: ``y_d`` and the true output ``y``; for MSÊ:
        ``y_d`` and ``x̂1``; for MSẼ: ``x̂1`` and ``y``.

    Returns
    -------
    float
        In the squared unit of the signals.
    """
    a = np.asarray(reference, float)
    b = np.asarray(signal, float)
    if a.shape != b.shape:
        raise ValueError(f"shapes differ: {a.shape} and {b.shape}")
    return float(np.mean((a - b) ** 2))


def mean_square(difference) -> float:
    """Mean of the squares over the grid, ``mean(w²)``, for a difference already formed.

    ``mean_square(y_d − y)`` equals ``mean_squared_error(y_d, y)`` bit for
    bit when the difference is formed the same way (one IEEE subtraction).

    Parameters
    ----------
    difference : array_like, shape (N+1,)
        For MSÊ the signal ``ehat1`` (``y_d − x̂1``), for MSẼ ``etilde1_true``
        (``x̂1 − y``).

    Returns
    -------
    float
    """
    w = np.asarray(difference, float)
    return float(np.mean(w ** 2))


def control_energy(signal, dt: float) -> float:
    """Rectangle-rule energy ``J = ∫ w² dt ≈ dt · Σ_{i=0..N} w_i²``.

    Parameters
    ----------
    signal : array_like, shape (N+1,)
        ``u`` for the paper's J1, ``u^(m)`` (the control ``v``) for J2.
    dt : float
        Grid step, s.

    Returns
    -------
    float
        In (unit of w)²·s.
    """
    w = np.asarray(signal, float)
    return float(dt * np.sum(w ** 2))


def settling_time(t, y, yd, band: float = 0.02):
    """Settling time into the ±band relative band around the reference.

    The first grid time after which ``|y_d − y| ≤ band·|y_d|`` holds at every
    remaining grid point up to the end of the run.

    Parameters
    ----------
    t : array_like, shape (N+1,)
        Time grid, s.
    y : array_like, shape (N+1,)
        True output.
    yd : array_like, shape (N+1,) or scalar
        Reference.
    band : float, default 0.02
        Relative half-width of the band (2 %).

    Returns
    -------
    float or None
        ``Ts`` in s; ``None`` when the output is not inside the band at the
        end of the run (not settled), never a number in that case.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    yd = np.broadcast_to(np.asarray(yd, float), y.shape)
    inside = np.abs(yd - y) <= band * np.abs(yd)
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    if outside.size == 0:
        return float(t[0])
    return float(t[outside[-1] + 1])
