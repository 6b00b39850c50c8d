"""C source of CasADi SX Functions, one generator for the scalar and the SIMD-lane code.

:func:`sx_function` turns an SX Function into a C function over an element
type ``R``: ``double`` for one run at a time, or :data:`LANES` runs at once
(``R`` a GCC vector of :data:`LANES` doubles, one lane per run, so that gcc
emits SIMD instructions for the arithmetic).  Both variants are printed from
the same instruction list with the same operation table (:data:`OPERATIONS`),
so they cannot drift apart.

Each operation is the very IEEE operation CasADi's virtual machine and its
own code generator perform (``casadi/core/calculus.hpp``), in the same order
(the code is compiled without FMA contraction), so the numbers equal the
virtual machine's to the last bit:

* a comparison or a logical operation gives 1.0 or 0.0 (NaN counts as true
  in ``&&``, ``||``, ``!`` and ``if_else_zero``); the generated code keeps such
  a truth value as an ``int`` (a lane mask) and turns it into 1.0/0.0 only
  where it is used as a number;
* ``2·x`` is written ``x + x`` (the same double: doubling is exact);
* ``if_else_zero(c, x)`` is ``c ? x : 0`` (+0.0 where c is 0);
* ``sign(x)`` is ``x < 0 ? -1 : x > 0 ? 1 : x``;
* ``fmax``/``fmin`` are the virtual machine's (:data:`SCALAR_PRELUDE`: the
  first operand on a tie, where glibc's would give the second);
* the other functions of ``math.h`` (``exp``, ``pow``, ``atan2`` ...) are called
  as they are (lane by lane in the vector code: the same libm calls).

A Function with an operation outside :data:`OPERATIONS` raises
:class:`UnsupportedOperation`; the engine then runs in CasADi's virtual machine.

Layout of the generated function::

    static void NAME(const R* restrict i0, ..., R* restrict o0, ...)

``i<k>[j]`` is entry j of input k (one value, or one vector of lanes: ``R``
is ``double`` or ``fzh_vu``, a lane vector at any double's alignment),
``o<k>[j]`` entry j of output k.  Outputs listed as optional may be passed
as NULL: the instructions only they need are printed in an ``if (o<k>)``
block after the others (every value has its own variable, so the order of
the instructions can change without changing any value).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import cblocks
from .abi import LANES

__all__ = ["sx_function", "literal", "UnsupportedOperation", "OPERATIONS", "LANES", "LANE_PRELUDE",
           "SCALAR_PRELUDE", "element_type"]


class UnsupportedOperation(ValueError):
    """An SX Function holds an operation :func:`sx_function` does not print."""


#: Operations whose result is a truth value: kept as an ``int`` (scalar code) or a lane mask
#: (``fzh_iv``, -1/0) and turned into 1.0/0.0 only where a number is needed.
LOGICAL = {"OP_LT": "<", "OP_LE": "<=", "OP_EQ": "==", "OP_NE": "!=", "OP_AND": "&", "OP_OR": "|", "OP_NOT": "!"}

#: Arithmetic -> C expression (the same text for both element types); ``{0}``, ``{1}`` are the operands.
ARITHMETIC = {"OP_ADD": "({0}+{1})", "OP_SUB": "({0}-{1})", "OP_MUL": "({0}*{1})", "OP_DIV": "({0}/{1})",
              "OP_NEG": "(-{0})", "OP_SQ": "({0}*{0})", "OP_TWICE": "({0}+{0})", "OP_INV": "(1./{0})"}

#: Operations that call a libm function (lane by lane in the vector code).
CALLS = {"OP_EXP": "exp", "OP_LOG": "log", "OP_SQRT": "sqrt", "OP_SIN": "sin", "OP_COS": "cos", "OP_TAN": "tan",
         "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_ATAN": "atan", "OP_SINH": "sinh", "OP_COSH": "cosh",
         "OP_TANH": "tanh", "OP_ASINH": "asinh", "OP_ACOSH": "acosh", "OP_ATANH": "atanh", "OP_FABS": "fabs",
         "OP_FLOOR": "floor", "OP_CEIL": "ceil", "OP_ERF": "erf", "OP_LOG1P": "log1p", "OP_EXPM1": "expm1",
         "OP_FMAX": "fzh_fmax", "OP_FMIN": "fzh_fmin", "OP_POW": "pow", "OP_CONSTPOW": "pow", "OP_ATAN2": "atan2",
         "OP_FMOD": "fmod", "OP_REMAINDER": "remainder", "OP_COPYSIGN": "copysign", "OP_HYPOT": "hypot",
         "OP_SIGN": "fzh_sign"}

#: Every operation a Function may hold (besides inputs, outputs and constants).
OPERATIONS = frozenset(LOGICAL) | frozenset(ARITHMETIC) | frozenset(CALLS) | {"OP_IF_ELSE_ZERO"}

#: Helpers of the scalar code (before the generated functions).  ``fzh_fmax``/``fzh_fmin`` are the
#: virtual machine's fmax and fmin (std::fmax, std::fmin as CasADi's library evaluates them): the other
#: operand when one is NaN, else the larger (smaller), the *first* operand on a tie (fmax(+0, −0) is
#: +0; glibc's fmax would give −0).
SCALAR_PRELUDE = """
#include <math.h>
static inline double fzh_sign(double x) { return x < 0 ? -1. : (x > 0 ? 1. : x); }
static inline double fzh_fmax(double x, double y) { return x != x ? y : (x < y ? y : x); }
static inline double fzh_fmin(double x, double y) { return x != x ? y : (y < x ? y : x); }
"""

#: The vector type and helpers of the lane code (after :data:`SCALAR_PRELUDE`, before the generated functions).
LANE_PRELUDE = f"""
#include <math.h>
#define FZH_L {LANES}
typedef double fzh_v __attribute__((vector_size(8 * FZH_L)));
typedef long long fzh_iv __attribute__((vector_size(8 * FZH_L)));
/* the same vector at any double's alignment: the type of the generated functions' arrays */
typedef double fzh_vu __attribute__((vector_size(8 * FZH_L), aligned(8)));
static inline fzh_v fzh_splat(double x) {{
  fzh_v v;
  int l;
  for (l = 0; l < FZH_L; ++l) v[l] = x;
  return v;
}}
/* a comparison's -1/0 lanes as 1.0/0.0 (C's value of a comparison) */
static inline fzh_v fzh_bool(fzh_iv m) {{ return __builtin_convertvector(-m, fzh_v); }}
/* whether the mask is set in some lane */
static inline int fzh_any(fzh_iv m) {{
  int l, any = 0;
  for (l = 0; l < FZH_L; ++l) any |= m[l] != 0;
  return any;
}}
/* c ? x : 0 lane by lane: x where the mask is set, +0.0 elsewhere */
static inline fzh_v fzh_mask(fzh_iv m, fzh_v x) {{ return (fzh_v)((fzh_iv)x & m); }}

"""


#: Loops of at most this many calls are unrolled (``#pragma GCC unroll``, after gcc's vectoriser): in
#: the lane code the runs, not the rules, are the vector width, and the trolley's batches ran faster
#: with its loops over 27 rules unrolled (measured while writing it); the scalar code's loops stay vectors.
UNROLL = 32


def element_type(lanes: bool) -> str:
    """``"double"`` or ``"fzh_v"``: the C type of one value of the generated code."""
    return "fzh_v" if lanes else "double"


def literal(x: float, lanes: bool = False) -> str:
    """A C literal of exactly the double ``x`` (a lane vector of it with ``lanes``)."""
    if math.isnan(x):
        text = "NAN"
    elif math.isinf(x):
        text = "INFINITY" if x > 0 else "-INFINITY"
    else:
        text = float(x).hex()
    return f"fzh_splat({text})" if lanes else text


def _op_names() -> dict:
    import casadi as ca
    return {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


@dataclass(frozen=True)
class Call:
    """What an ``OP_CALL`` record holds: the Function called (``fn``, ``key`` its identity) and the value
    ids of its outputs (one per output entry, all outputs flattened)."""

    fn: object
    key: int
    outs: tuple

    def sizes(self) -> tuple:
        """``(input sizes, output sizes)`` of the called Function (entries)."""
        fn = self.fn
        return tuple(fn.nnz_in(j) for j in range(fn.n_in())), tuple(fn.nnz_out(j) for j in range(fn.n_out()))


def _instructions(fun) -> list:
    """``[(op, inputs, outputs, constant), ...]`` of an SX Function, operands as SSA value ids.

    CasADi reuses work slots; here every instruction's result is value id k
    (its index), and an operand is the id the slot held when it was read.  A
    call of another Function (``OP_CALL``, a CasADi call node: a ``map`` or
    ``mapaccum`` of a Function with ``never_inline``) is a record with a
    :class:`Call`, and each output entry it has that is used a record
    ``("OP_CALLOUT", (k,), id, (k, entry))`` with a fresh id (beyond the
    instruction indices).
    """
    ops = _op_names()
    slot, out = {}, []
    fresh = fun.n_instructions()
    nodes = None
    for k in range(fun.n_instructions()):
        op = ops.get(fun.instruction_id(k), "?")
        i, o = fun.instruction_input(k), fun.instruction_output(k)
        if op == "OP_INPUT":
            out.append((op, tuple(i), k, None))
            slot[o[0]] = k
        elif op == "OP_OUTPUT":
            out.append((op, (slot[i[0]],), tuple(o), None))
        elif op == "OP_CONST":
            out.append((op, (), k, float(fun.instruction_constant(k))))
            slot[o[0]] = k
        elif op == "OP_CALL":
            nodes = fun.instructions_sx() if nodes is None else nodes
            fn = nodes[k].which_function()
            if not fn.is_a("SXFunction"):
                raise UnsupportedOperation(f"{fun.name()!r} calls {fn.name()!r}, which is not an SX Function")
            ids = tuple(range(fresh, fresh + len(o)))
            fresh += len(o)
            out.append((op, tuple(slot[j] for j in i), k, Call(fn, hash(fn), ids)))
            for entry, (w, value) in enumerate(zip(o, ids)):
                if w >= 0:
                    out.append(("OP_CALLOUT", (k,), value, (k, entry)))
                    slot[w] = value
        else:
            if op not in OPERATIONS:
                raise UnsupportedOperation(f"operation {op} of {fun.name()!r} has no C form in fuzzyhinf.engine")
            out.append((op, tuple(slot[j] for j in i), k, None))
            slot[o[0]] = k
    return out


def _split(values: tuple, sizes: tuple) -> list:
    """``values`` cut into consecutive pieces of ``sizes``."""
    out, at = [], 0
    for n in sizes:
        out.append(tuple(values[at:at + n]))
        at += n
    return out


def _needed(instructions: list, outputs) -> set:
    """Value ids the OP_OUTPUT instructions of ``outputs`` (output indices) depend on."""
    deps = {k: (() if op in ("OP_INPUT", "OP_CONST") else args)
            for op, args, k, _ in instructions if op != "OP_OUTPUT"}
    todo = [args[0] for op, args, o, _ in instructions if op == "OP_OUTPUT" and o[0] in outputs]
    seen = set()
    while todo:
        k = todo.pop()
        if k not in seen:
            seen.add(k)
            todo.extend(deps[k])
    return seen


class _Printer:
    """C text of instructions, with the kind of each value: a number or a truth value."""

    def __init__(self, lanes: bool, functions: dict | None = None):
        self.lanes = lanes
        self.truth: set = set()  # value ids holding a truth value (int or lane mask)
        self.names: dict = {}  # value id -> C expression, for the outputs of calls (entries of arrays)
        self.functions = functions or {}  # Call.key -> C name of the called Function
        self.places: dict = {}  # value id -> (array, index) of an output of a call
        self.targets: dict = {}  # value id -> (output, entry) it is written to (a loop may write it there)
        self.written: set = set()  # (output, entry) a loop wrote
        self.count = 0

    def var(self, k) -> str:
        return self.names.get(k) or f"v{k}"

    def real(self, k: int) -> str:
        """Value k as a number (a truth value as 1.0/0.0)."""
        if k not in self.truth:
            return self.var(k)
        return f"fzh_bool(v{k})" if self.lanes else f"((double)v{k})"

    def cond(self, k: int) -> str:
        """Value k as a truth value (a number is true unless it is 0; NaN is true, as in C)."""
        if k in self.truth:
            return f"v{k}"
        return f"({self.var(k)} != fzh_splat(0.))" if self.lanes else f"({self.var(k)} != 0)"

    def calls(self, calls: list, records: dict) -> list:
        """C lines of calls of one Function (``OP_CALL`` records, in order): one call, or a ``for`` loop
        over them when there are several (``map``: independent calls; ``mapaccum``: an input of call r
        is an output of call r − 1, carried in the output array).  Inputs that are entries of the
        function's own inputs at a stride, or the same for every call, are read where they are;
        others are gathered into an array first.  Each output entry becomes an array entry: of the
        caller's output when the loop's entries are consecutive entries of it (:attr:`targets`),
        else of an array of the loop."""
        R, P = ("fzh_v", "fzh_vu") if self.lanes else ("double", "double")
        info = calls[0][3]
        n_in, n_out = info.sizes()
        M, tag = len(calls), f"g{calls[0][2]}"
        args = [_split(c[1], n_in) for c in calls]
        outs = [_split(c[3].outs, n_out) for c in calls]
        carried = {j: jo for j in range(len(n_in)) for jo in range(len(n_out))
                   if M > 1 and n_out[jo] == n_in[j] and all(args[r][j] == outs[r - 1][jo] for r in range(1, M))}
        shift = {jo: 1 if jo in carried.values() else 0 for jo in range(len(n_out))}
        arrays = {jo: self._target(outs, jo, m) if not shift[jo] else None for jo, m in enumerate(n_out)}
        arrays = {jo: a or (f"{tag}_o{jo}", 0) for jo, a in arrays.items()}
        lines = [f"  {R} {tag}_o{jo}[{(M + shift[jo]) * m}];" for jo, m in enumerate(n_out)
                 if m and arrays[jo][0] == f"{tag}_o{jo}"]
        pointers = []
        for j, n in enumerate(n_in):
            if j in carried:
                jo = carried[j]
                lines += [f"  {tag}_o{jo}[{e}] = {self.real(a)};" for e, a in enumerate(args[0][j])]
                pointers.append(f"(const {P}*)({tag}_o{jo} + r * {n})")
            else:
                pointers.append(self._operand(args, j, n, records, f"{tag}_i{j}", lines))
        pointers += [f"({P}*)({arrays[jo][0]} + {arrays[jo][1]} + (r + {shift[jo]}) * {m})" if m else "0"
                     for jo, m in enumerate(n_out)]
        name = self.functions[info.key]
        loop = f"for (r = 0; r < {M}; ++r) " if M > 1 else "r = 0; "
        if 1 < M <= UNROLL:  # a short loop unrolled (after gcc's vectoriser: the scalar code's loops stay vectors)
            loop = f'_Pragma("GCC unroll {UNROLL}") ' + loop
        lines.append(f"  {{ int r; {loop}{name}({', '.join(pointers)}); }}")
        for r in range(M):
            for jo, m in enumerate(n_out):
                array, base = arrays[jo]
                for e, value in enumerate(outs[r][jo]):
                    self.names[value] = f"{array}[{base + (r + shift[jo]) * m + e}]"
                    self.places[value] = (array, base + (r + shift[jo]) * m + e)
                    if array != f"{tag}_o{jo}":
                        self.written.add(self.targets[value])
        return lines

    def _target(self, outs: list, jo: int, m: int):
        """``("o<k>", base)`` when output jo of every call goes to consecutive entries of output k, else None."""
        values = [v for row in outs for v in row[jo]]
        if not m or any(v not in self.targets for v in values):
            return None
        k, base = self.targets[values[0]]
        if any(self.targets[v] != (k, base + i) for i, v in enumerate(values)):
            return None
        return f"o{k}", base

    def _operand(self, args: list, j: int, n: int, records: dict, name: str, lines: list) -> str:
        """The pointer (in terms of ``r``) of input j of the calls: into an input, one array, or a gathered one."""
        R, P = ("fzh_v", "fzh_vu") if self.lanes else ("double", "double")
        M = len(args)
        entries = [args[r][j] for r in range(M)]
        places = [[(f"i{records[a][1][0]}", records[a][1][1]) if records[a][0] == "OP_INPUT" else self.places.get(a)
                   for a in row] for row in entries]  # an input's entry, or an entry of an earlier call's outputs
        if n and all(None not in row for row in places):
            (a0, base), stride = places[0][0], (places[1][0][1] - places[0][0][1]) if M > 1 else 0
            if all(places[r][e] == (a0, base + r * stride + e) for r in range(M) for e in range(n)):
                return f"(const {P}*)({a0} + {base} + r * {stride})"
        if all(row == entries[0] for row in entries):  # the same for every call
            if n == 1 and entries[0][0] not in self.truth and entries[0][0] not in self.names:
                return f"(const {P}*)&v{entries[0][0]}"
            lines.append(f"  const {R} {name}[{max(n, 1)}] = {{{', '.join(self.real(a) for a in entries[0]) or '0'}}};")
            return f"(const {P}*){name}"
        values = ", ".join(self.real(a) for row in entries for a in row)
        lines.append(f"  const {R} {name}[{max(M * n, 1)}] = {{{values or '0'}}};")
        return f"(const {P}*)({name} + r * {n})"

    def statement(self, op: str, args: tuple, k: int, constant) -> str:
        R = "fzh_v" if self.lanes else "double"
        if op == "OP_INPUT":
            return f"  const {R} v{k} = i{args[0]}[{args[1]}];"
        if op == "OP_CONST":
            return f"  const {R} v{k} = {literal(constant, self.lanes)};"
        if op in LOGICAL:
            self.truth.add(k)
            return f"  const {'fzh_iv' if self.lanes else 'int'} v{k} = {self._logical(op, args)};"
        if op == "OP_IF_ELSE_ZERO":
            c, x = self.cond(args[0]), self.real(args[1])
            return f"  const {R} v{k} = " + (f"fzh_mask({c}, {x});" if self.lanes else f"({c} ? {x} : 0);")
        if op in ARITHMETIC:
            return f"  const {R} v{k} = {ARITHMETIC[op].format(*(self.real(a) for a in args))};"
        names = [self.real(a) for a in args]
        if self.lanes:  # a libm call, lane by lane
            call = ", ".join(f"{n}[l]" for n in names)
            return f"  {R} v{k};\n  for (l = 0; l < FZH_L; ++l) v{k}[l] = {CALLS[op]}({call});"
        return f"  const {R} v{k} = {CALLS[op]}({', '.join(names)});"

    def block(self, block, records: dict) -> list:
        """C lines of a :class:`~fuzzyhinf.engine.cblocks.Block`: its arm computed only where its condition
        holds (in the lane code: in some lane), each member ``c ? x : 0`` as the instruction gives it."""
        R = "fzh_v" if self.lanes else "double"
        cond = self.cond(block.cond)
        lines = [f"  {R} {', '.join(f'v{m}' for m in block.members)};",
                 f"  if ({f'fzh_any({cond})' if self.lanes else cond}) {{"]
        for k in block.arm:
            op, args, _, constant = records[k]
            lines += ["  " + line for line in self.statement(op, args, k, constant).split("\n")]
        for m in block.members:
            c, x = self.cond(records[m][1][0]), self.real(records[m][1][1])
            lines.append(f"    v{m} = fzh_mask({c}, {x});" if self.lanes else f"    v{m} = {x};")
        lines.append("  } else {")
        lines += [f"    v{m} = {literal(0.0, self.lanes)};" for m in block.members]
        lines.append("  }")
        return lines

    def _logical(self, op: str, args: tuple) -> str:
        if op == "OP_NOT":
            return f"(~{self.cond(args[0])})" if self.lanes else f"(!{self.cond(args[0])})"
        if op in ("OP_AND", "OP_OR"):
            return f"({self.cond(args[0])} {LOGICAL[op]} {self.cond(args[1])})"
        return f"({self.real(args[0])} {LOGICAL[op]} {self.real(args[1])})"


def sx_function(fun, name: str, lanes: bool = False, optional=(), branches: bool = True, inline: bool = False) -> str:
    """C of an SX Function (see the module docstring).

    Parameters
    ----------
    fun : casadi.Function
        An SX Function with dense inputs and outputs.
    name : str
        The C name (``static``, so several translation units may use it).
    lanes : bool, default False
        Print the :data:`LANES`-run vector code (needs :data:`LANE_PRELUDE`)
        instead of the scalar code (needs :data:`SCALAR_PRELUDE`).
    optional : sequence of int
        Outputs that may be NULL (their own instructions are skipped then).
    branches : bool, default True
        Print the ``if_else_zero`` of one condition and the instructions only
        they use as a C branch (:mod:`fuzzyhinf.engine.cblocks`: the same
        numbers, the inactive arm not computed).
    inline : bool, default False
        Print a ``static inline`` function (a Function that ``fun`` calls).

    Raises
    ------
    UnsupportedOperation
        ``fun`` holds an operation outside :data:`OPERATIONS`, or is not an SX Function.
    """
    if not fun.is_a("SXFunction"):
        raise UnsupportedOperation(f"{fun.name()!r} is not an SX Function")
    code = _instructions(fun)
    R = "fzh_vu" if lanes else "double"
    mandatory = [k for k in range(fun.n_out()) if k not in set(optional)]
    first = _needed(code, mandatory)
    params = [f"const {R}* restrict i{k}" for k in range(fun.n_in())]
    params += [f"{R}* restrict o{k}" for k in range(fun.n_out())]
    called, helpers = {}, []
    for r in code:  # the Functions it calls, printed before it (their own calls before them)
        if r[0] == "OP_CALL" and r[3].key not in called:
            called[r[3].key] = f"{name}_c{len(called)}"
            helpers.append(sx_function(r[3].fn, called[r[3].key], lanes=lanes, branches=branches, inline=True))
    lines = [f"static {'inline ' if inline else ''}void {name}({', '.join(params)}) {{"]
    if lanes:
        lines.append("  int l;")
    printer, later = _Printer(lanes, called), []
    records = {r[2]: r for r in code if r[0] != "OP_OUTPUT"}
    parts = ([r for r in code if (r[0] == "OP_OUTPUT" and r[2][0] in mandatory) or (r[0] != "OP_OUTPUT" and r[2] in first)],
             [r for r in code if not ((r[0] == "OP_OUTPUT" and r[2][0] in mandatory) or
                                      (r[0] != "OP_OUTPUT" and r[2] in first))])
    for target, part in zip((lines, later), parts):
        values = {r[2] for r in part if r[0] != "OP_OUTPUT"}
        printer.targets = {}
        if target is lines:  # a loop may write the mandatory outputs in place (not an optional one: it may be NULL)
            for r in part:
                if r[0] == "OP_OUTPUT":
                    printer.targets.setdefault(r[1][0], r[2])
        units = cblocks.call_loops(code, values) + (cblocks.branch_blocks(code, values) if branches else [])
        for item in cblocks.schedule(part, units):
            if isinstance(item, cblocks.Block):
                target += printer.block(item, records)
                continue
            if isinstance(item, cblocks.CallLoop):
                target += printer.calls([records[k] for k in item.calls], records)
                continue
            op, args, k, constant = item
            if op == "OP_CALL":
                target += printer.calls([item], records)
                continue
            if op == "OP_CALLOUT":
                continue
            if op == "OP_OUTPUT":
                if target is lines and k in printer.written:
                    continue
                value = printer.real(args[0])
                target.append(f"  o{k[0]}[{k[1]}] = {value};" if target is lines else
                              f"  if (o{k[0]}) o{k[0]}[{k[1]}] = {value};")
                continue
            target.append(printer.statement(op, args, k, constant))
    if later:
        lines.append(f"  if ({' || '.join(f'o{k}' for k in optional)}) {{")
        lines += ["  " + line.replace("\n", "\n  ") for line in later]
        lines.append("  }")
    if lanes:
        lines.append("  (void)l;")
    lines += [f"  (void)i{k};" for k in range(fun.n_in())]
    lines.append("}")
    return "".join(helpers) + "\n".join(lines) + "\n"
