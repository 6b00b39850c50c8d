"""The closed loop's state column: its blocks, in order (the one definition of the layout).

Written apart from :mod:`fuzzyhinf.closedloop` so that the design loader can
count a design's states (and refuse one too large to compile) before anything
is built.

``x`` (n) plant state · ``xhat`` (n) observer · ``ubar`` (m) the controller's
input chain ``(u, ..., u^(m−1))`` · ``theta_f`` · ``theta_g`` · ``zf``
((n−1)·|θ_f|) the filter states of ``L⁻¹(s) ξ_f`` · ``zg`` ((n−1)·|θ_g|) only
when θ_g has a filter bank of its own (its own partition, or the v2 regressor
``L⁻¹(s)(ξ_g v)``) · ``sampled`` (n + 3: ``(y_m,k, v_k, y_d(t_k), ...,
y_d^(n)(t_k))``) only for a sampled-data controller · ``w`` (1) the play
operator's output, only with backlash (case I), last so that no other block moves.

The baselines of docs/equations.md §15 have their own controller blocks (:func:`baseline_blocks`):
``pid``: ``x_I`` (1) the integral, ``x_D`` (1) the derivative's filter state, ``ubar`` (m) the roll-off
chain; ``smc``: ``xhat`` (n) its observer, ``ubar`` (m); ``fl``: ``ubar`` (m) only.
"""
from __future__ import annotations

__all__ = ["controller_blocks", "baseline_blocks", "loop_blocks", "state_blocks", "state_count",
           "baseline_state_count"]


def controller_blocks(n: int, m: int, size_f: int, size_g: int, own_g_bank: bool) -> tuple:
    """``((name, size), ...)`` of the adaptive fuzzy controller's state (docs/equations.md §2–§6), in order:
    ``xhat``, ``ubar``, ``theta_f``, ``theta_g``, ``zf``, ``zg`` (see the module docstring)."""
    return (("xhat", n), ("ubar", m), ("theta_f", size_f), ("theta_g", size_g),
            ("zf", (n - 1) * size_f), ("zg", (n - 1) * size_g if own_g_bank else 0))


def baseline_blocks(kind: str, n: int, m: int) -> tuple:
    """``((name, size), ...)`` of a baseline controller's state (docs/equations.md §15), in order (module docstring)."""
    return {"pid": (("x_I", 1), ("x_D", 1), ("ubar", m)), "smc": (("xhat", n), ("ubar", m)),
            "fl": (("ubar", m),)}[kind]


def baseline_state_count(kind: str, n: int, m: int, sampled: bool, backlash: bool) -> int:
    """Length of the state column of a baseline's closed loop (:func:`baseline_blocks` in :func:`loop_blocks`)."""
    return sum(size for _, size in loop_blocks(n, baseline_blocks(kind, n, m), sampled, backlash))


def state_blocks(n: int, m: int, size_f: int, size_g: int, own_g_bank: bool, sampled: bool,
                 backlash: bool) -> tuple:
    """``((name, size), ...)`` of the state column, in order (see the module docstring).

    Parameters
    ----------
    n, m : int
        Plant order and order of the highest input derivative.
    size_f, size_g : int
        Lengths of θ_f and θ_g.
    own_g_bank : bool
        θ_g's regressor has a filter bank of its own.
    sampled : bool
        A sampled-data controller (docs/equations.md §14).
    backlash : bool
        Case I's play operator.
    """
    return loop_blocks(n, controller_blocks(n, m, size_f, size_g, own_g_bank), sampled, backlash)


def loop_blocks(n: int, controller: tuple, sampled: bool, backlash: bool) -> tuple:
    """The state column around a controller's blocks: ``x`` (n), the ``controller`` blocks, ``sampled``
    (n + 3 for a sampled-data controller, else 0), then ``w`` (1) with backlash (case I)."""
    blocks = (("x", n),) + tuple(controller) + (("sampled", n + 3 if sampled else 0),)
    return blocks + ((("w", 1),) if backlash else ())


def state_count(*args, **kwargs) -> int:
    """Length of the state column (the arguments of :func:`state_blocks`)."""
    return sum(size for _, size in state_blocks(*args, **kwargs))
