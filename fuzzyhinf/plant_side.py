"""The plant side of the closed loop (spec §1, §8).

For now: the input chain of spec §1, ``ū' = (u', ..., u^(m−1), v)``, and the
plant's input u.
"""
from __future__ import annotations

import casadi as ca

__all__ = ["input_chain_rhs", "control_input"]


def input_chain_rhs(ubar, v):
    """Spec §1: the controller's integrator chain ``ū' = (u', ..., u^(m−1), v)``.

    Empty (an SX column of length 0) for m = 0: there is no chain, v = u.
    """
    m = ubar.numel()
    if m == 0:
        return ca.SX(0, 1)
    return ca.vertcat(*[ubar[k] for k in range(1, m)], v) if m > 1 else ca.vertcat(v)


def control_input(ubar, v):
    """The controller's input u: ``ū_1``, or v itself for m = 0 (spec v3 §1, no input chain)."""
    return ubar[0] if ubar.numel() else v
