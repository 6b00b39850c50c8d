"""The closed loop's SX Functions as C over a block of runs in SIMD lanes.

A batch (:meth:`fuzzyhinf.integrator.RK4Integrator.run_batch`) integrates
independent runs of one structure.  The compiled driver can advance
:data:`LANES` of them at once: every SX instruction of the stage, the held
update and the step projection becomes one operation on a GCC vector of
:data:`LANES` doubles (``vector_size``), one lane per run, so gcc emits SIMD
instructions for the arithmetic.  Each lane performs the very IEEE operations
CasADi's own scalar C performs, in the same order (the code is compiled
without FMA contraction, like the rest), so each run's numbers equal its
scalar run to the last bit; the functions of ``math.h`` (``exp``, ``sqrt`` ...)
are called lane by lane, the same libm calls as the scalar code.

The semantics of each operation are those CasADi's code generator prints
(``casadi/core/calculus.h``): a comparison or a logical operation gives 1.0 or
0.0, ``if_else_zero(c, x)`` is ``c != 0 ? x : 0`` (NaN counts as true),
``fmax``/``fmin`` are C99's.  A Function with an instruction outside
:data:`SUPPORTED` gets no lane version (:func:`lane_source` returns None) and
its batches run one run at a time.
"""
from __future__ import annotations

import math

__all__ = ["LANES", "lane_source", "LANE_PRELUDE", "SUPPORTED"]

#: Runs per block (the vector width: 4 doubles, one AVX register).
LANES = 4

#: Operations written as one vector expression (``{0}``, ``{1}``: the operands).
_VECTOR = {"OP_ADD": "{0} + {1}", "OP_SUB": "{0} - {1}", "OP_MUL": "{0} * {1}", "OP_DIV": "{0} / {1}",
           "OP_NEG": "-{0}", "OP_SQ": "{0} * {0}", "OP_TWICE": "fzh_splat(2.) * {0}",
           "OP_INV": "fzh_splat(1.) / {0}",
           "OP_LT": "fzh_bool({0} < {1})", "OP_LE": "fzh_bool({0} <= {1})",
           "OP_EQ": "fzh_bool({0} == {1})", "OP_NE": "fzh_bool({0} != {1})",
           "OP_NOT": "fzh_bool({0} == fzh_splat(0.))",
           "OP_AND": "fzh_bool(({0} != fzh_splat(0.)) & ({1} != fzh_splat(0.)))",
           "OP_OR": "fzh_bool(({0} != fzh_splat(0.)) | ({1} != fzh_splat(0.)))",
           "OP_IF_ELSE_ZERO": "fzh_mask({0} != fzh_splat(0.), {1})"}
#: Operations that call a C function of one or two arguments, lane by lane.
_LANEWISE = {"OP_EXP": "exp", "OP_LOG": "log", "OP_SQRT": "sqrt", "OP_SIN": "sin", "OP_COS": "cos",
             "OP_TAN": "tan", "OP_ASIN": "asin", "OP_ACOS": "acos", "OP_ATAN": "atan", "OP_SINH": "sinh",
             "OP_COSH": "cosh", "OP_TANH": "tanh", "OP_FABS": "fabs", "OP_FLOOR": "floor", "OP_CEIL": "ceil",
             "OP_ERF": "erf", "OP_FMAX": "fmax", "OP_FMIN": "fmin", "OP_POW": "pow", "OP_CONSTPOW": "pow",
             "OP_ATAN2": "atan2"}
#: Every operation a lane Function may hold (besides inputs, outputs and constants).
SUPPORTED = frozenset(_VECTOR) | frozenset(_LANEWISE)

#: The vector type and helpers the lane Functions use (before them in the translation unit).
LANE_PRELUDE = f"""
#define FZH_L {LANES}
typedef double fzh_v __attribute__((vector_size(8 * FZH_L)));
typedef long long fzh_iv __attribute__((vector_size(8 * FZH_L)));
/* the same lanes at any double's alignment (arrays from NumPy) */
typedef double fzh_vm __attribute__((vector_size(8 * FZH_L), aligned(8)));
static inline fzh_v fzh_splat(double x) {{
  fzh_v v;
  int l;
  for (l = 0; l < FZH_L; ++l) v[l] = x;
  return v;
}}
/* a comparison's -1/0 lanes as 1.0/0.0 (C's value of a comparison) */
static inline fzh_v fzh_bool(fzh_iv m) {{ return __builtin_convertvector(-m, fzh_v); }}
/* c ? x : 0 lane by lane: x where the mask is set, +0.0 elsewhere */
static inline fzh_v fzh_mask(fzh_iv m, fzh_v x) {{ return (fzh_v)((fzh_iv)x & m); }}
"""


def _literal(x: float) -> str:
    """A C literal of exactly the double ``x``."""
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return x.hex()


def _op_names() -> dict:
    import casadi as ca
    return {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


def lane_source(fun, name: str) -> str | None:
    """C of ``fun`` over :data:`LANES` runs: ``static void name(const fzh_vm* const* arg, fzh_vm* const* res)``.

    Parameters
    ----------
    fun : casadi.Function
        An SX Function with dense inputs and outputs.
    name : str
        The C name.

    Returns
    -------
    str or None
        The function's C (input i's entry j of lane l at ``arg[i][j][l]``, the
        same for the outputs; a NULL ``res[i]`` skips output i), or None when
        ``fun`` is not an SX Function or holds an operation outside
        :data:`SUPPORTED`.
    """
    if not fun.is_a("SXFunction"):
        return None
    ops = _op_names()
    w = "a{}".format
    body = []
    for k in range(fun.n_instructions()):
        op, i, o = ops.get(fun.instruction_id(k)), fun.instruction_input(k), fun.instruction_output(k)
        if op == "OP_INPUT":
            body.append(f"  {w(o[0])} = arg[{i[0]}][{i[1]}];")
        elif op == "OP_OUTPUT":
            body.append(f"  if (res[{o[0]}]) res[{o[0]}][{o[1]}] = {w(i[0])};")
        elif op == "OP_CONST":
            body.append(f"  {w(o[0])} = fzh_splat({_literal(float(fun.instruction_constant(k)))});")
        elif op in _VECTOR:
            body.append(f"  {w(o[0])} = " + _VECTOR[op].format(*(w(j) for j in i)) + ";")
        elif op in _LANEWISE:
            args = ", ".join(f"{w(j)}[l]" for j in i)
            body.append(f"  for (l = 0; l < FZH_L; ++l) {w(o[0])}[l] = {_LANEWISE[op]}({args});")
        else:
            return None
    size = fun.sz_w()
    head = [f"static __attribute__((noinline)) void {name}(const fzh_vm* const* arg, fzh_vm* const* res) {{",
            "  int l;"]
    if size:
        head.append("  fzh_v " + ", ".join(w(j) for j in range(size)) + ";")
    return "\n".join(head + body + ["  (void)l;", "}", ""])
