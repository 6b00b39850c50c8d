"""How large a design's adaptive parameters and closed loop are, from its fields alone.

The one definition of the size rules, written as functions of the fields
(the controller kind, n, m, the partitions, the θ_g regressor) so that the
design loader can apply them before a :class:`~fuzzyhinf.design.Design`
exists, and the design's own properties are these functions of its fields:

- :func:`entries_per_rule`: 1 for the zero-order consequents of the proposed
  controller, ``n + m + 1`` for the competitor's affine ones (docs/equations.md §11);
- :func:`theta_sizes`: the lengths of θ_f and θ_g, rules × entries per rule
  (θ_g over ``fuzzy.g_inputs`` when given);
- :func:`own_g_bank`: whether θ_g's regressor has a filter bank of its own;
- :func:`constant_entries`: the constant-term entries of a θ (where a scalar
  initial value goes, and where the ε rule applies);
- :func:`check_rule_count`: the largest partition and closed loop the toolbox
  compiles (:data:`MAX_RULES`, :data:`MAX_STATES`).
"""
from __future__ import annotations

import numpy as np

from .errors import DesignError
from .fuzzy import first_order_constant_indices, rule_count
from .kinds import BASELINE_KINDS
from .layout import state_count

__all__ = ["MAX_RULES", "MAX_STATES", "entries_per_rule", "theta_sizes", "own_g_bank", "constant_entries",
           "check_rule_count"]

#: Largest number of rules ``M = Π q_j`` a partition (of f̂ or of ĝ) may have, and largest
#: closed-loop state count (:attr:`Design.state_count`).  The closed loop is one CasADi
#: expression compiled to C whose size grows with both: 2187 rules (13 129 states) take about
#: 2 min and 1.5 GB to compile on 2 cores (docs/design-files.md).  Larger designs are refused
#: before anything is built.
MAX_RULES = 2187
MAX_STATES = 15_000


def entries_per_rule(kind: str, n: int, m: int) -> int:
    """Entries of θ per rule: 1 for the proposed controller; ``n + m + 1`` for the competitor's affine
    consequents (``controller.kind = "oiaftsfc"``, docs/equations.md §11)."""
    return (n + m + 1) if kind == "oiaftsfc" else 1


def theta_sizes(kind: str, n: int, m: int, fuzzy_inputs, g_inputs=None) -> tuple[int, int]:
    """``(|θ_f|, |θ_g|)``: the rules of each partition times :func:`entries_per_rule`.

    Parameters
    ----------
    kind : {"ohinf", "oiaftsfc", "pid", "smc", "fl"}
        (0, 0) for a baseline (docs/equations.md §15).
    n, m : int
    fuzzy_inputs : sequence of FuzzyInput
        f̂'s partition (and ĝ's when ``g_inputs`` is None).
    g_inputs : sequence of FuzzyInput, optional
        ĝ's own partition.
    """
    if kind in BASELINE_KINDS:  # docs/equations.md §15: no fuzzy systems, no θ
        return 0, 0
    per_rule = entries_per_rule(kind, n, m)
    rules_f = rule_count(fuzzy_inputs)
    rules_g = rule_count(g_inputs) if g_inputs is not None else rules_f
    return rules_f * per_rule, rules_g * per_rule


def own_g_bank(g_inputs, g_regressor: str) -> bool:
    """Whether θ_g's regressor has a filter bank of its own: a separate ``fuzzy.g_inputs``, or
    ``g_regressor = "filtered_product"`` (its regressor ``L⁻¹(s)(ξ_g v)``, docs/equations.md §6)."""
    return g_inputs is not None or g_regressor == "filtered_product"


def constant_entries(kind: str, n: int, m: int, size: int) -> np.ndarray:
    """Indices of the constant-term entries of a θ of length ``size``: every entry for the proposed
    controller, one per rule for the competitor (docs/equations.md §11)."""
    per_rule = entries_per_rule(kind, n, m)
    return first_order_constant_indices(size // per_rule, n, m) if per_rule > 1 else np.arange(size)


def check_rule_count(doc: dict, kind: str, fuzzy_inputs: tuple, g_inputs: tuple | None,
                     g_regressor: str) -> None:
    """Refuse a partition of more than :data:`MAX_RULES` rules, or a closed loop of more than
    :data:`MAX_STATES` states (with case I's play state), before anything is allocated.

    Raises
    ------
    DesignError
        Field ``fuzzy.inputs`` or ``fuzzy.g_inputs`` (the larger grid), naming its sets.
    """
    n, m = int(doc["n"]), int(doc["m"])
    size_f, size_g = theta_sizes(kind, n, m, fuzzy_inputs, g_inputs)
    rules_f = rule_count(fuzzy_inputs)
    rules_g = rule_count(g_inputs) if g_inputs is not None else rules_f
    sampled = "sampling" in doc.get("simulation", {})
    states = state_count(n, m, size_f, size_g, own_g_bank(g_inputs, g_regressor), sampled, backlash=True)
    if max(rules_f, rules_g) <= MAX_RULES and states <= MAX_STATES:
        return
    key = "g_inputs" if g_inputs is not None and rules_g >= rules_f else "inputs"
    inputs = g_inputs if key == "g_inputs" else fuzzy_inputs
    sets = [fi.sets for fi in inputs]
    raise DesignError(f"fuzzy.{key}", {"sets": sets},
                      f"at most MAX_RULES = {MAX_RULES} rules and MAX_STATES = {MAX_STATES} closed-loop "
                      f"states (this grid has {' × '.join(map(str, sets))} = {rule_count(inputs)} rules, "
                      f"a closed loop of {states} states, too large to compile); use fewer sets or fewer inputs")
