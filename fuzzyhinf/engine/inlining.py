"""An SX Function with its calls of other Functions written out: what CasADi's virtual machine runs.

A per-rule Function applied to every rule (``never_inline``, docs/engine.md
"Loops over rules") is a row of call nodes, which the C generator prints as
a loop and CasADi's code generator as calls.  CasADi's virtual machine pays
for each call (about 0.4 µs: the called Function's memory and checks), which
makes a closed loop with per-rule Functions several times slower there.
:func:`written_out` gives the same Function with each call replaced by the
called Function's instructions applied to its arguments, so the virtual
machine runs straight-line instructions as before.

The instructions are re-applied with SX's own operations (``SX.binary``,
``SX.unary``): the expression is the one the same code written rule by rule
builds, and its numbers are the loops' (the per-rule Functions hold the
operations of the written-out form, in its order:
:mod:`fuzzyhinf.rule_loops`; ``tests/test_rule_loops.py`` compares the two
forms bit for bit, and every compiled-equals-VM test compares them again).
"""
from __future__ import annotations

from ..memo import LRU

__all__ = ["written_out", "has_calls", "written_out_model"]

_WRITTEN = LRU(64)
_PROGRAMS = LRU(256)


def has_calls(fn) -> bool:
    """Whether the SX Function ``fn`` calls another Function (holds a call node)."""
    import casadi as ca
    return fn.is_a("SXFunction") and any(fn.instruction_id(k) == ca.OP_CALL for k in range(fn.n_instructions()))


def written_out(fn):
    """``fn`` with every call node written out (``fn`` itself when it has none, or is not an SX Function).

    Parameters
    ----------
    fn : casadi.Function

    Returns
    -------
    casadi.Function
        The same inputs, outputs and names; no call nodes.
    """
    if not has_calls(fn):
        return fn

    def build():
        import casadi as ca
        ins = fn.sx_in()
        rows = _replay(fn, [[x[j] for j in range(x.nnz())] for x in ins])
        outs = [ca.reshape(ca.vertcat(*row) if row else ca.SX(0, 1), fn.size_out(j)) for j, row in enumerate(rows)]
        return fn, ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())

    return _WRITTEN.get(hash(fn), build)[1]  # the key is the Function's address: kept alive with its value


def _program(fn) -> list:
    """``fn``'s instructions as ``(op, inputs, outputs, payload)`` (payload: a constant or the called Function)."""
    def build():
        import casadi as ca
        nodes = None
        out = []
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            payload = None
            if op == ca.OP_CONST:
                payload = float(fn.instruction_constant(k))
            elif op == ca.OP_CALL:
                nodes = fn.instructions_sx() if nodes is None else nodes
                payload = nodes[k].which_function()
            out.append((op, tuple(fn.instruction_input(k)), tuple(fn.instruction_output(k)), payload))
        return fn, out

    return _PROGRAMS.get(hash(fn), build)[1]


def _replay(fn, entries: list) -> list:
    """``fn``'s output entries (SX scalars, per output) for the input entries ``entries``, calls written out."""
    import casadi as ca
    unary, binary = ca.SX.unary, ca.SX.binary
    OP_INPUT, OP_OUTPUT, OP_CONST, OP_CALL = ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST, ca.OP_CALL
    outputs = [[None] * fn.nnz_out(j) for j in range(fn.n_out())]
    work: dict = {}
    for op, i, o, payload in _program(fn):
        if op == OP_INPUT:
            work[o[0]] = entries[i[0]][i[1]]
        elif op == OP_OUTPUT:
            outputs[o[0]][o[1]] = work[i[0]]
        elif op == OP_CONST:
            work[o[0]] = ca.SX(payload)
        elif op == OP_CALL:
            callee, at, call_args = payload, 0, []
            for j in range(callee.n_in()):
                n = callee.nnz_in(j)
                call_args.append([work[w] for w in i[at:at + n]])
                at += n
            flat = [e for res in _replay(callee, call_args) for e in res]
            for w, value in zip(o, flat):
                if w >= 0:
                    work[w] = value
        elif len(i) == 1:
            work[o[0]] = unary(op, work[i[0]])
        else:
            work[o[0]] = binary(op, work[i[0]], work[i[1]])
    return outputs


def written_out_model(model):
    """A :class:`~fuzzyhinf.engine.step.StepModel` with each of its Functions :func:`written_out`."""
    from dataclasses import replace
    names = ("stage", "held", "project", "sample", "reference", "delay_initial")
    return replace(model, **{k: written_out(getattr(model, k)) for k in names if getattr(model, k) is not None})
