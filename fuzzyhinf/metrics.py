"""Performance metrics of docs/equations.md §9 (the paper's Tables 1–2).

All metrics run over the N + 1 grid points ``t_i = i·dt, i = 0..N``, each
signal taken at the start of its step.
"""
from __future__ import annotations

import numpy as np

__all__ = ["mean_squared_error", "mean_square", "control_energy", "settling_time", "settling_times",
           "grid_metrics", "GRID_SIGNALS", "GRID_METRICS"]

#: The signals :func:`grid_metrics` reads, in the order of the compiled kernel's arguments.
GRID_SIGNALS = ("y", "yd", "ehat1", "etilde1_true", "u", "v")

#: What :func:`grid_metrics` returns, in the order of the compiled kernel's outputs
#: (``fzh_metrics`` in ``engine/driver.c``).
GRID_METRICS = ("MSE", "MSEhat", "MSEtilde", "J1", "J2", "Ts", "max_u", "max_v")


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
    return _scalar(np.mean((a - b) ** 2, axis=-1))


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
    return _scalar(np.mean(w ** 2, axis=-1))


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
    return _scalar(dt * np.sum(w ** 2, axis=-1))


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
    value = settling_times(t, np.asarray(y, float)[np.newaxis], yd, band)[0]
    return None if np.isnan(value) else float(value)


def settling_times(t, y, yd, band: float = 0.02) -> np.ndarray:
    """:func:`settling_time` of many runs at once, NaN for a run that is not settled.

    Parameters
    ----------
    t : array_like, shape (N+1,)
        Time grid, s.
    y : array_like, shape (R, N+1)
        True outputs, one run per row.
    yd : array_like, shape (R, N+1), (N+1,) or scalar
        References.
    band : float, default 0.02

    Returns
    -------
    ndarray, shape (R,)
        ``Ts`` per run, s; NaN when the run ends outside the band.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    yd = np.broadcast_to(np.asarray(yd, float), y.shape)
    inside = np.abs(yd - y) <= band * np.abs(yd)
    out = np.full(y.shape[0], np.nan)
    if y.shape[-1] == 0:
        return out
    # the last grid point outside the band, counted from the end (N+1 when always inside)
    from_end = np.argmin(inside[:, ::-1], axis=1)
    always = inside.all(axis=1)
    settled = inside[:, -1]
    last_out = y.shape[1] - 1 - from_end
    out[settled] = np.where(always[settled], t[0], t[np.minimum(last_out[settled] + 1, t.size - 1)])
    return out


def grid_metrics(t, signals, dt: float) -> dict:
    """The §9 metrics of many runs from their signals on the grid.

    Parameters
    ----------
    t : array_like, shape (N+1,)
        Time grid, s.
    signals : mapping of str to array_like, shape (R, N+1)
        ``y``, ``yd``, ``ehat1`` (``y_d − x̂1``), ``etilde1_true``
        (``x̂1 − y``), ``u``, ``v``, one run per row.
    dt : float
        Grid step, s.

    Returns
    -------
    dict of str to ndarray, shape (R,)
        ``MSE``, ``MSEhat``, ``MSEtilde``, ``J1``, ``J2``, ``Ts`` (NaN when
        not settled), each equal, bit for bit, to the single-run function
        applied to that row, and ``max_u``, ``max_v``, the largest ``|u|``
        and ``|v|`` on the grid (the limits of docs/equations.md §12).

    Notes
    -----
    This is the definition; the compiled engine computes the same numbers
    in C while a batch runs (``fzh_metrics`` in ``engine/driver.c``:
    NumPy's pairwise summation, addition for addition), and the tests
    check the two against each other bit for bit.
    """
    y, yd = np.asarray(signals["y"], float), np.asarray(signals["yd"], float)
    u, v = np.asarray(signals["u"], float), np.asarray(signals["v"], float)
    return {"MSE": np.atleast_1d(mean_squared_error(yd, y)),
            "MSEhat": np.atleast_1d(mean_square(signals["ehat1"])),
            "MSEtilde": np.atleast_1d(mean_square(signals["etilde1_true"])),
            "J1": np.atleast_1d(control_energy(u, dt)),
            "J2": np.atleast_1d(control_energy(v, dt)),
            "Ts": settling_times(t, y, yd),
            "max_u": np.atleast_1d(np.max(np.abs(u), axis=-1)),
            "max_v": np.atleast_1d(np.max(np.abs(v), axis=-1))}


def _scalar(value):
    """A float for a 0-d result (one run), the array otherwise (many runs)."""
    return float(value) if np.ndim(value) == 0 else value
