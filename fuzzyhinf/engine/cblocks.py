"""The order of a generated C function's instructions, with branches that skip an inactive arm.

CasADi's SX has no branch: ``if_else(c, a, b)`` is ``if_else_zero(c, a) +
if_else_zero(!c, b)``, and the virtual machine computes both arms.  A group of
``if_else_zero`` with the same condition ``c``, together with the instructions
only they use (their *exclusive* arm), can be printed as one C block::

    if (c) { <the arm>; m1 = x1; m2 = x2; ... } else { m1 = 0; m2 = 0; ... }

which gives every member the value ``c ? x : 0`` the virtual machine gives it,
bit for bit (the arm's values are used by nothing else), and skips the arm's
arithmetic when ``c`` is false (in the lane code: when it is false in every
lane).  The step projection's θ_g ball (its root of a quadratic, half of the
projection's instructions) and the norm rule's sphere term (27 products per
bank and stage) are such arms: inactive at almost every step.

:func:`schedule` orders the instructions of one part of a function (its
mandatory or its optional outputs) with such blocks: a topological order that
keeps the instructions' own order where it can.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

__all__ = ["Block", "CallLoop", "branch_blocks", "call_loops", "schedule", "MIN_ARM", "MIN_LOOP"]

#: A block is printed only when its arm has at least this many instructions, and at least
#: :data:`ARM_PER_MEMBER` per member: a branch costs a few instructions, and moving many cheap
#: instructions out of the straight line costs gcc's scheduling more than skipping them saves
#: (measured: ``benchmarks/bench_engine.py``, part 7; docs/performance.md).
MIN_ARM = 16
ARM_PER_MEMBER = 2

#: Calls of one Function are printed as a loop only when there are at least this many; fewer are printed
#: call by call, which gcc inlines into straight-line code (a loop over the 3 sets of the trolley's first
#: fuzzy input was slower than the 3 calls inlined, measured while writing it).
MIN_LOOP = 4


@dataclass(frozen=True, eq=False)  # hashed by identity: a unit is a key of the scheduler's dicts
class Block:
    """``if_else_zero`` members of one condition and their exclusive arm (value ids, in instruction order)."""

    cond: int
    members: tuple
    arm: tuple

    def owned(self) -> tuple:
        return self.arm + self.members


@dataclass(frozen=True, eq=False)
class CallLoop:
    """The calls of one Function in one part of a function (``OP_CALL`` value ids, in order) and their
    used output entries (``OP_CALLOUT`` ids): printed as one ``for`` loop."""

    calls: tuple
    outs: tuple

    def owned(self) -> tuple:
        return self.calls + self.outs


def call_loops(code: list, part: set) -> list:
    """The :class:`CallLoop` s of the calls in the instructions ``part`` of ``code``.

    A call's *level* is the number of calls of the same Function on its
    longest path of dependencies: calls of one Function and one level do
    not depend on each other, and are one *map* loop (a ``map`` of a
    Function over the rules is one level; a map of its outputs the next).  A
    run of levels with one call each, each call reading outputs of the call
    before it (whole outputs as whole inputs) and depending on the run
    through them only, is one *chain* loop (a ``mapaccum``'s carry).  A loop
    of fewer than :data:`MIN_LOOP` calls is printed call by call.
    """
    outs: dict = {}
    for r in code:
        if r[0] == "OP_CALLOUT" and r[2] in part:
            outs.setdefault(r[1][0], []).append(r[2])
    levels: dict = {}  # value id -> {Function key: the highest level of its calls the value depends on}
    groups: dict = {}  # (Function key, level) -> OP_CALL records
    empty: dict = {}
    for op, args, k, info in code:
        if op == "OP_OUTPUT":
            continue
        below = empty
        for a in (() if op in ("OP_INPUT", "OP_CONST") else args):
            d = levels.get(a, empty)
            if d is not below and d:
                below = d if not below else {key: max(below.get(key, -1), d.get(key, -1)) for key in below.keys() | d}
        if op == "OP_CALL" and k in part:
            level = below.get(info.key, -1) + 1
            groups.setdefault((info.key, level), []).append((op, args, k, info))
            below = {**below, info.key: level}
            for v in info.outs:
                levels[v] = below
        levels[k] = below
    loops, by_key = [], {}
    for (key, level), calls in groups.items():
        by_key.setdefault(key, {})[level] = calls
    for key, per_level in by_key.items():
        chain: list = []
        for level in sorted(per_level):
            calls = per_level[level]
            if len(calls) == 1 and chain and _carries(chain, calls[0], levels, key):
                chain.append(calls[0])
                continue
            if chain:
                loops.append(chain)
            chain = list(calls) if len(calls) == 1 else []
            if len(calls) > 1:
                loops.append(list(calls))
        if chain:
            loops.append(chain)
    return [CallLoop(tuple(c[2] for c in calls), tuple(v for c in calls for v in outs.get(c[2], ())))
            for calls in loops if len(calls) >= MIN_LOOP]


def _carries(chain: list, record, levels: dict, key) -> bool:
    """Whether the call ``record`` continues ``chain`` (calls of one Function, one per level) as a carry.

    It reads whole outputs of the chain's last call as whole inputs, the same
    ones as the chain's other links, and its other inputs do not depend on
    the chain's calls.
    """
    last = chain[-1][3]
    n_in, n_out = last.sizes()
    pieces, prev = _pieces(record[1], n_in), _pieces(last.outs, n_out)
    pairs = {(j, jo) for j in range(len(n_in)) for jo in range(len(n_out)) if n_in[j] and pieces[j] == prev[jo]}
    if len(chain) > 1:
        first = _pieces(chain[1][1], n_in)
        before = _pieces(chain[0][3].outs, n_out)
        pairs &= {(j, jo) for j in range(len(n_in)) for jo in range(len(n_out)) if n_in[j] and first[j] == before[jo]}
    if not pairs:
        return False
    start = levels[chain[0][2]][key]  # the chain's first level
    carried = {j for j, _ in pairs}
    return all(levels.get(a, {}).get(key, -1) < start for j, piece in enumerate(pieces) if j not in carried
               for a in piece)


def _pieces(values: tuple, sizes: tuple) -> list:
    out, at = [], 0
    for n in sizes:
        out.append(tuple(values[at:at + n]))
        at += n
    return out


def _deps(record) -> tuple:
    op, args, _, _ = record
    return () if op in ("OP_INPUT", "OP_CONST") else args


def _ancestors(value: int, deps: dict) -> set:
    seen, todo = set(), [value]
    while todo:
        k = todo.pop()
        if k not in seen:
            seen.add(k)
            todo.extend(deps.get(k, ()))
    return seen


def branch_blocks(code: list, part: set) -> list:
    """The :class:`Block` s of the instructions ``part`` (value ids) of ``code`` (``csource._instructions``).

    A value is in a block's arm when every use of it (anywhere in ``code``)
    is a member of the block or in its arm, and the condition does not need it.
    Blocks do not overlap (the larger arm first); one whose arm has fewer than
    :data:`MIN_ARM` instructions is not made.
    """
    deps = {k: _deps(r) for r in code if r[0] != "OP_OUTPUT" for k in (r[2],)}
    kinds = {r[2]: r[0] for r in code if r[0] != "OP_OUTPUT"}
    uses: dict = {}
    for r in code:
        for a in _deps(r) if r[0] != "OP_OUTPUT" else r[1]:
            uses.setdefault(a, []).append(r[2] if r[0] != "OP_OUTPUT" else None)
    groups: dict = {}
    for r in code:
        if r[0] == "OP_IF_ELSE_ZERO" and r[2] in part:
            groups.setdefault(r[1][0], []).append(r[2])
    def arm_of(members, barred) -> set:
        inside, arm, todo = set(members), set(), [deps[m][1] for m in members]
        while todo:
            j = todo.pop()
            if (j in arm or j in inside or j in barred or j not in part
                    or kinds[j] in ("OP_INPUT", "OP_CONST", "OP_CALL", "OP_CALLOUT")):
                continue
            if all(u is not None and (u in arm or u in inside) for u in uses.get(j, ())):
                arm.add(j)
                todo.extend(deps[j])
        return arm

    found = []
    for cond, members in groups.items():
        arm = arm_of(members, ())
        if len(arm) >= MIN_ARM:  # what the condition needs cannot wait for it (rare: then the arm again)
            barred = _ancestors(cond, deps)
            if barred & arm:
                arm = arm_of(members, barred)
        found.append(Block(cond, tuple(sorted(members)), tuple(sorted(arm))))
    blocks, claimed = [], set()
    for b in sorted(found, key=lambda b: -len(b.arm)):
        if len(b.arm) < max(MIN_ARM, ARM_PER_MEMBER * len(b.members)) or claimed & (set(b.arm) | set(b.members)):
            continue
        blocks.append(b)
        claimed |= set(b.arm) | set(b.members)
    return blocks


def schedule(records: list, units: list) -> list:
    """``records`` (one part of a function, in instruction order) as a list of records and units.

    ``units`` are :class:`CallLoop` s and :class:`Block` s, most important
    first.  A topological order (a unit after everything it reads, before
    everything that reads what it holds), each unit where its last
    instruction was, the records in their order where they can; a unit
    that cannot be placed (it would have to come both before and after
    another instruction) is left out (the least important first), its
    instructions then printed one by one.
    """
    while True:
        order = _topological(records, units)
        if order is not None:
            return order
        units = units[:-1]


def _topological(records: list, units: list):
    owner = {}
    for u in units:
        for k in u.owned():
            owner[k] = u
    nodes, key, position = [], {}, {}
    for pos, r in enumerate(records):
        value = r[2] if r[0] != "OP_OUTPUT" else ("out", pos)
        position[value] = pos
        node = owner.get(value, value)
        if node not in key:
            nodes.append(node)
        key[node] = pos  # a unit where its last instruction was: its values live no longer than they did

    def reads(node) -> set:
        if isinstance(node, (Block, CallLoop)):
            values = set(node.owned())
            return {a for k in values for a in _reads(records[position[k]])} - values
        return set(_reads(records[position[node]]))

    deps = {n: {owner.get(a, a) for a in reads(n) if a in position} - {n} for n in nodes}
    waiting = {n: len(d) for n, d in deps.items()}
    users: dict = {}
    for n, d in deps.items():
        for m in d:
            users.setdefault(m, []).append(n)
    index = {n: i for i, n in enumerate(nodes)}
    heap = [(key[n], index[n], n) for n in nodes if waiting[n] == 0]
    heapq.heapify(heap)
    order = []
    while heap:
        _, _, n = heapq.heappop(heap)
        order.append(n if isinstance(n, (Block, CallLoop)) else records[position[n]])
        for u in users.get(n, ()):
            waiting[u] -= 1
            if waiting[u] == 0:
                heapq.heappush(heap, (key[u], index[u], u))
    return order if len(order) == len(nodes) else None


def _reads(record) -> tuple:
    op, args, _, _ = record
    return args if op == "OP_OUTPUT" else _deps(record)
