"""Per-rule CasADi Functions: what a fuzzy system and its adaptive laws do for every rule, written once.

Much of the closed loop does the same arithmetic for every rule of a fuzzy
system (docs/equations.md §3, §6): the products of the rule-weight grid, the filter
states' derivatives, the adaptive laws, the ε rule, the sums θᵀξ.  Written
out, the stage holds 27 (81) copies of each.  Here such a piece is one
*per-rule Function* (a CasADi ``Function`` of one rule with
``never_inline``), applied to every rule with ``map``: the stage then holds a row of CasADi call nodes, which the engine's
C generator prints as one ``for`` loop over the rules (docs/engine.md,
"Loops over rules"), CasADi's code generator (the exported controller, the
firmware) emits as calls of one C function, and the engine's virtual-machine
backend writes out again (:func:`fuzzyhinf.engine.inlining.written_out`: a
call costs CasADi's virtual machine about 0.4 µs).

Bit for bit
-----------
A per-rule Function holds the operations the written-out expression holds
for that rule, in its order, so every number is the same:

* its body is the written-out code itself (a Python function of SX
  values), applied to symbols standing for one rule's arguments.  SX
  simplifies an operation by the kind of its operands (``(−a)·z`` becomes
  ``−(a·z)``; a product with an ``if_else`` becomes the ``if_else`` of the
  product, so that ``0·NaN`` is 0; ``x + (−y)`` becomes ``x − y``), which a
  symbol does not show.  So the arguments are the values the written-out
  code started from, before the body's first operation on them (``α``, not
  ``−α``; an ``if_else``'s condition and value, not the ``if_else``), and an
  argument is never a value SX would see through in the body's operations;
* a shared argument that is a number is put into the body as that number
  (SX folds it as it does written out: ``0·x`` is 0, ``x·1`` is x), a
  Function per value;
* a rule one of whose arguments is a number is written out (the body applied
  to its arguments themselves), so nothing SX would fold is left to run time;
* a sum starts from its first term (:func:`rule_sums`: SX writes ``0 + x`` as
  ``x``, and a fold from 0 would turn a first term −0 into +0).

The additions of a sum stay written out (:func:`rule_sums`); the products
that feed them are a map.

``tests/test_rule_loops.py`` checks the closed loops of the shipped designs
against the same code written rule by rule (:func:`rules_written_out`), bit
for bit on ordinary and special values (NaN, ±0, ±∞).
"""
from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Sequence

__all__ = ["rule_map", "rule_sums", "rule_dots", "rules_written_out", "is_written_out"]

_WRITTEN_OUT = contextvars.ContextVar("fuzzyhinf_rule_loops_written_out", default=False)


@contextlib.contextmanager
def rules_written_out():
    """Within the block, the helpers write every rule's arithmetic out (no call nodes).

    The expressions are then those of the same code applied rule by rule
    (what the closed loop held before its per-rule Functions); the tests
    compare the two forms bit for bit.
    """
    token = _WRITTEN_OUT.set(True)
    try:
        yield
    finally:
        _WRITTEN_OUT.reset(token)


def is_written_out() -> bool:
    """Whether the helpers currently write the rules out (:func:`rules_written_out`)."""
    return _WRITTEN_OUT.get()


def _constant(x):
    """``x`` as a tuple of floats when all its entries are numbers (a Python number or a constant SX), else None."""
    import casadi as ca

    if isinstance(x, (int, float)):
        return (float(x),)
    x = x if isinstance(x, ca.SX) else ca.SX(x)
    if x.nnz() != x.numel() or not x.is_constant():
        return None
    return tuple(float(e) for e in x.nonzeros())


def _has_constant(x) -> bool:
    """Whether some entry of the SX ``x`` is a number."""
    return any(e.is_constant() for e in x.nonzeros())


def _function(body: Callable, sizes: tuple, shared: tuple):
    """A never_inline Function of ``body`` for per-rule argument ``sizes`` and the ``shared`` arguments.

    ``shared`` holds per shared argument its size (int, a symbol) or its
    numbers (tuple of floats, put into the body as they are).  A new
    Function each time: one per application, so that the C generator prints
    each application as its own loop (its inputs read in place) rather than
    gathering the calls of several applications into one.
    """
    import casadi as ca

    name = "rule_" + body.__name__.strip("_").replace("__", "_")
    ins = [ca.SX.sym(f"a{j}", k) for j, k in enumerate(sizes)]
    syms = [ca.SX.sym(f"s{j}", s) for j, s in enumerate(shared) if isinstance(s, int)]
    it = iter(syms)
    args = list(ins) + [next(it) if isinstance(s, int) else ca.SX(ca.DM(list(s))) for s in shared]
    outs = [ca.SX(o) for o in body(*args)]
    return ca.Function(name, ins + syms, outs, {"never_inline": True})


def rule_map(body: Callable, rules: int, per_rule: Sequence, shared: Sequence = ()) -> list:
    """``body`` applied to every rule: a ``map`` of its per-rule Function over the rules.

    Parameters
    ----------
    body : callable
        ``body(*per_rule_values, *shared_values) -> sequence of SX``: one
        rule's arithmetic, written as the code would write it out (a
        module-level function: it names the per-rule Function).
    rules : int
        M, the number of rules.
    per_rule : sequence of SX
        Arguments that differ per rule: argument j has ``k_j·M`` entries,
        rule r's are ``r·k_j .. r·k_j + k_j − 1``.
    shared : sequence of SX or float
        Arguments every rule reads alike (a number is put into the body).

    Returns
    -------
    list of SX
        One column per output of ``body``: rule r's ``k`` entries at
        ``r·k .. r·k + k − 1``, as ``per_rule`` is laid out.
    """
    import casadi as ca

    per_rule = [a if isinstance(a, ca.SX) else ca.SX(a) for a in per_rule]
    sizes = tuple(a.numel() // rules for a in per_rule)
    for a, k in zip(per_rule, sizes):
        if a.numel() != k * rules:
            raise ValueError(f"a per-rule argument of {body.__name__} has {a.numel()} entries, not a multiple of "
                             f"{rules} rules")
    constants = [_constant(s) for s in shared]
    symbolic = [s if isinstance(s, ca.SX) else ca.SX(s) for s, c in zip(shared, constants) if c is None]
    signature = tuple(c if c is not None else ca.SX(s).numel() for s, c in zip(shared, constants))
    if not is_written_out() and not any(_has_constant(a) for a in per_rule):
        columns = [ca.reshape(a, k, rules) for a, k in zip(per_rule, sizes)]
        return [ca.vec(o) for o in _function(body, sizes, signature).map(rules).call(columns + symbolic)]
    rows, fn = [], None  # rule by rule: a rule with a number among its arguments is written out
    for r in range(rules):
        args = [a[r * k:(r + 1) * k] for a, k in zip(per_rule, sizes)]
        if is_written_out() or any(_has_constant(a) for a in args):
            rows.append([ca.SX(o) for o in body(*args, *shared)])
        else:
            fn = fn or _function(body, sizes, signature)
            rows.append(fn.call(args + symbolic))
    return [ca.vertcat(*(row[j] for row in rows)) for j in range(len(rows[0]))] if rows else []


def rule_sums(terms, count: int = 1):
    """``Σ_r t_r`` of each of ``count`` sums, in rule order, starting from the first term.

    The additions are written out: a sum is a chain of dependent additions
    that gcc cannot vectorise, and as a loop (a ``mapaccum``, its carry
    through memory) they made the trolley's run slower than written out,
    where the processor overlaps the chains with the loops around them
    (measured while writing it, docs/engine.md).  The products of
    :func:`rule_dots` are a loop.

    Parameters
    ----------
    terms : SX, shape (count·M,)
        Rule r's terms at ``r·count .. r·count + count − 1`` (the layout
        :func:`rule_map` returns).
    count : int, default 1
        The number of sums formed side by side.

    Returns
    -------
    SX, shape (count,)
        ``((t_0 + t_1) + t_2) + ...`` per sum: the sequential sum the
        written-out ``casadi.dot`` forms (SX writes its ``0 + t_0`` as
        ``t_0``; a fold from 0 would turn a first term −0 into +0).
    """
    import casadi as ca

    terms = terms if isinstance(terms, ca.SX) else ca.SX(terms)
    acc = terms[0:count]
    for r in range(1, terms.numel() // count):
        acc = acc + terms[r * count:(r + 1) * count]
    return acc


def _products(*pairs):
    import casadi as ca

    half = len(pairs) // 2
    return [ca.vertcat(*(a * b for a, b in zip(pairs[:half], pairs[half:])))]


def rule_dots(pairs: Sequence) -> list:
    """``[aᵀb for (a, b) in pairs]``: per pair the sequential sum of ``a_r·b_r`` over the rules (``casadi.dot``'s).

    Parameters
    ----------
    pairs : sequence of (SX, SX)
        Columns of the same length M.

    Returns
    -------
    list of SX
        One scalar per pair.  The products are one per-rule map (independent
        rules: what gcc vectorises), the sums written out, all pairs side by
        side (:func:`rule_sums`).
    """
    import casadi as ca

    rules = ca.SX(pairs[0][0]).numel()
    products = rule_map(_products, rules, [a for a, _ in pairs] + [b for _, b in pairs])[0]
    sums = rule_sums(products, len(pairs))
    return [sums[j] for j in range(len(pairs))]
