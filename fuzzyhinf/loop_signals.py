"""What enters and leaves the closed loop: the reference (docs/equations.md §2), the measurement (§8 D–E), the signals.

:func:`reference_sx` is ``(y_d, ..., y_d^(n))`` as SX expressions of t,
:func:`measured_output` what the controller sees of ``y = x1`` (noise, data
loss), and :data:`SIGNALS` the outputs every run records.
"""
from __future__ import annotations

import math

import casadi as ca

from .errors import DesignError

__all__ = ["SIGNALS", "reference_sx", "measured_output"]

#: Output signals of :attr:`ClosedLoop.signals`, in order.
SIGNALS = (
    "y",        # true output x1
    "ym",       # measurement the controller sees
    "yd",       # reference y_d
    "yd_n",     # y_d^(n)
    "ehat1",    # ê1 = y_d − x̂1
    "etilde1",  # measured ẽ1 = x̂1 − y_m (what the laws use)
    "etilde1_true",  # true ẽ1 = x̂1 − y
    "u",        # controller's u (first component of ū)
    "v",        # u^(m), the control law
    "fhat",
    "ghat",
    "f",        # true f(x, ū) as the plant sees it (after the dead-zone)
    "g",        # true g(x, ū) as the plant sees it
    "u_plant",  # D(u): the actuator output
    "v_plant",  # D'(u) v
    "uh",       # H∞ term u_h = −ẽ1/λ (0 for the competitor)
    "us",       # compensation term u_s = −(P0 K0)ᵀ ê (0 when off)
    "d",        # disturbance d(t)
)


def reference_sx(reference: dict, t, n: int, values: dict | None = None) -> list:
    """``(y_d, y_d', ..., y_d^(n))`` of the design's reference as SX expressions of t.

    ``{"kind": "step", "value": a}``: ``y_d = a``, derivatives 0 (for t ≥ 0).
    ``{"kind": "sine", "amplitude": a, "omega": ω, "offset": c}``:
    ``y_d = a sin(ω t) + c`` with ``ω`` in rad/s, so
    ``y_d^(k) = a ω^k sin(ω t + kπ/2)``.  ``values`` may give ``a``, ``ω``
    and ``c`` as SX symbols (:data:`REFERENCE_VALUES`); the numbers of
    ``reference`` are used otherwise.
    """
    values = values or {}
    kind = reference["kind"]
    if kind == "step":
        return [ca.SX(values.get("value", float(reference.get("value", 1.0))))] + [ca.SX(0.0)] * n
    if kind == "sine":
        a = values.get("amplitude", float(reference["amplitude"]))
        w = values.get("omega", float(reference["omega"]))
        c = values.get("offset", float(reference.get("offset", 0.0)))
        out = [a * ca.sin(w * t) + c]
        for k in range(1, n + 1):
            out.append(a * w ** k * ca.sin(w * t + k * math.pi / 2))
        return out
    raise DesignError("simulation.reference.kind", kind, "'step' or 'sine'")


# ---------------------------------------------------------------------------
# One function per section of docs/equations.md; ClosedLoop._build wires them together.


def measured_output(x1, p, on_loss: str):
    """What the controller sees (docs/equations.md §1, §8 D–E) and the held value after the step.

    Parameters
    ----------
    x1 : SX
        True output ``y = x1``.
    p : SX, shape (3,)
        ``(ν, arrival, held)`` of the step.
    on_loss : {"hold", "zero"}

    Returns
    -------
    ym, held_next : SX
        ``y_m = x1 + ν`` on arrival, else ``held`` (or 0); the held value is
        updated to ``x1 + ν`` when the sample arrives.
    """
    nu, arrival, held = p[0], p[1], p[2]
    lost_value = held if on_loss == "hold" else ca.SX(0.0)
    ym = ca.if_else(arrival > 0.5, x1 + nu, lost_value)
    held_next = ca.if_else(arrival > 0.5, x1 + nu, held)
    return ym, held_next
