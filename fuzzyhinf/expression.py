"""Plant expressions written in a design file (``"plant": {"model": "expression", ...}``).

A small parser, **without** ``eval``, ``compile``, ``ast`` or
``sympy.parse_expr``: a tokenizer and a recursive-descent grammar that
accept only what is listed below, and a converter of the parse tree to
CasADi SX (:func:`to_casadi`).

Grammar (Python's precedence and associativity)::

    expression := term (("+" | "-") term)*
    term       := unary (("*" | "/") unary)*
    unary      := ("-" | "+") unary | power
    power      := atom ("**" unary)?             right-associative, binds tighter than unary minus
    atom       := NUMBER | NAME | FUNCTION "(" expression ("," expression)* ")" | "(" expression ")"

so ``-x1**2`` is ``-(x1**2)``, ``2**-1`` is ``0.5`` and ``a/b*c`` is ``(a/b)*c``.
Numbers are decimals (``3``, ``0.5``, ``.5``, ``1e-3``).  Names are the plant
states ``x1 .. xn``, the input ``u`` and its derivatives ``du``, ``d2u``, ...,
``d{m-1}u`` (``u^(m)`` is the control and enters only through g; for m = 0
there are none: ``x_n' = f(x) + g(x)·u``, f and g over ``x1 .. xn``), and the
design's parameters (``plant.params``) by name.  Functions and their arities:
:data:`FUNCTIONS`.

Every error is a :class:`~fuzzyhinf.design.DesignError` naming the field
(``plant.f`` or ``plant.g``) and the column (1-based) of the offending token:
an unknown name or function, a wrong number of arguments, a character or a
token that the grammar does not allow there, or the end of the text where
something was still expected.
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from .errors import DesignError

__all__ = ["FUNCTIONS", "MAX_LENGTH", "MAX_DEPTH", "Node", "variable_names", "check_parameter_name",
           "parse_expression", "to_casadi", "check_on_universes"]

#: Functions an expression may call: name -> number of arguments.
FUNCTIONS = {"sin": 1, "cos": 1, "tan": 1, "exp": 1, "log": 1, "sqrt": 1, "tanh": 1, "sinh": 1,
             "cosh": 1, "atan": 1, "abs": 1, "min": 2, "max": 2}

#: CasADi function of each name of :data:`FUNCTIONS` (looked up when converting).
_CASADI = {"abs": "fabs", "min": "fmin", "max": "fmax"}

#: Longest expression text accepted, characters, and deepest nesting of parentheses and
#: unary operators (the parser is recursive; a bound keeps it far from Python's recursion limit).
MAX_LENGTH = 10_000
MAX_DEPTH = 100

_TOKEN = re.compile(r"""
    (?P<space>\s+)
  | (?P<number>(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<op>\*\*|[-+*/(),])
""", re.VERBOSE)


@dataclass(frozen=True)
class Node:
    """A node of the parse tree.

    Attributes
    ----------
    kind : {"number", "name", "neg", "pos", "+", "-", "*", "/", "**", "call"}
    value : float or str or None
        The number, the name or the function name.
    args : tuple of Node
        Operands (one for ``neg``/``pos``, two for a binary operator, the
        arguments of a call).
    column : int
        1-based column of the token the node comes from.
    """

    kind: str
    value: object = None
    args: tuple = ()
    column: int = 0


def variable_names(n: int, m: int) -> tuple:
    """The signal names of a plant of order n with m input derivatives: ``x1..xn, u, du, d2u, ...``."""
    inputs = ["u", "du"] + [f"d{k}u" for k in range(2, m)]
    return tuple(f"x{i}" for i in range(1, n + 1)) + tuple(inputs[:m])


_RESERVED = re.compile(r"^(x\d+|u|du|d\d+u)$")


def check_parameter_name(name: str, field: str) -> None:
    """Refuse a parameter name that is not an identifier or that reads as a signal or a function."""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise DesignError(field, name, "a parameter name made of letters, digits and '_' that does not "
                                       "start with a digit (it is written as is in plant.f and plant.g)")
    if _RESERVED.match(name) or name in FUNCTIONS:
        raise DesignError(field, name, "a parameter name other than the signal names x1, x2, ..., u, du, "
                                       "d2u, ... and the function names " + ", ".join(FUNCTIONS))


def _signal_hint(name: str, names: Sequence[str]) -> str:
    """Why a signal-like name is not one of this plant's (``""`` for any other name)."""
    if not re.fullmatch(r"u|du|d\d+u", name):
        return ""
    m = sum(bool(re.fullmatch(r"u|du|d\d+u", k)) for k in names)
    if m == 0:
        return ("; with m = 0 the control u enters only as g·u (x_n' = f(x) + g(x)·u): write f and g over "
                "x1..xn and the parameters, and put the factor of u in plant.g")
    control = variable_names(1, m + 1)[-1]
    return (f"; with m = {m} the control is u^(m) = {control}, which enters only as g·{control}: f and g "
            f"may use x1..xn and {', '.join(variable_names(0, m))}")


class _Parser:
    """Recursive descent over the tokens of one text (see the module docstring)."""

    def __init__(self, text: str, field: str, names: Sequence[str]):
        self.text, self.field, self.names = text, field, tuple(names)
        self.tokens = self._tokenize(text)
        self.pos = 0
        self.depth = 0

    def fail(self, column: int, expected: str):
        raise DesignError(self.field, self.text, f"at column {column}: {expected}")

    def _tokenize(self, text: str) -> list:
        """``(kind, text, column)`` triples; a character no token starts with becomes a ``bad`` token,
        refused when the parser reaches it (so an unknown name before it is reported first)."""
        tokens, i = [], 0
        while i < len(text):
            match = _TOKEN.match(text, i)
            if match is None:
                tokens.append(("bad", text[i], i + 1))
                i += 1
                continue
            if match.lastgroup != "space":
                tokens.append((match.lastgroup, match.group(), i + 1))
            i = match.end()
        tokens.append(("end", "", len(text) + 1))
        return tokens

    def peek(self):
        return self.tokens[self.pos]

    def take(self):
        token = self.tokens[self.pos]
        self.pos += 1
        return token

    def expect(self, text: str, what: str):
        kind, got, column = self.take()
        if (kind, got) != ("op", text):
            self.fail(column, f"{what}, got {self._shown(kind, got)}")

    @staticmethod
    def _shown(kind: str, got: str) -> str:
        return "the end of the expression" if kind == "end" else repr(got)

    def deeper(self, column: int):
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self.fail(column, f"at most {MAX_DEPTH} nested parentheses or signs")

    def expression(self) -> Node:
        node = self.term()
        while self.peek()[0] == "op" and self.peek()[1] in "+-":
            _, op, column = self.take()
            node = Node(op, args=(node, self.term()), column=column)
        return node

    def term(self) -> Node:
        node = self.unary()
        while self.peek()[0] == "op" and self.peek()[1] in ("*", "/"):
            _, op, column = self.take()
            node = Node(op, args=(node, self.unary()), column=column)
        return node

    def unary(self) -> Node:
        kind, op, column = self.peek()
        if kind == "op" and op in "+-":
            self.take()
            self.deeper(column)
            node = Node("neg" if op == "-" else "pos", args=(self.unary(),), column=column)
            self.depth -= 1
            return node
        return self.power()

    def power(self) -> Node:
        base = self.atom()
        if self.peek()[:2] == ("op", "**"):
            _, _, column = self.take()
            self.deeper(column)
            node = Node("**", args=(base, self.unary()), column=column)
            self.depth -= 1
            return node
        return base

    def atom(self) -> Node:
        kind, text, column = self.take()
        if kind == "number":
            value = float(text)
            if not math.isfinite(value):
                self.fail(column, f"a number of magnitude at most 1.8e308, got {text!r}")
            return Node("number", value, column=column)
        if kind == "name":
            if self.peek()[:2] == ("op", "("):
                return self.call(text, column)
            if text in FUNCTIONS:
                self.fail(column, f"'(' after the function {text!r} (it takes {_arguments(FUNCTIONS[text])})")
            if text not in self.names:
                self.fail(column, f"a known name, not {text!r} (names: {', '.join(self.names)})"
                          + _signal_hint(text, self.names))
            return Node("name", text, column=column)
        if (kind, text) == ("op", "("):
            self.deeper(column)
            node = self.expression()
            self.expect(")", f"')' closing the '(' at column {column}")
            self.depth -= 1
            return node
        self.fail(column, f"a number, a name, a function call or '(', got {self._shown(kind, text)}")

    def call(self, name: str, column: int) -> Node:
        if name not in FUNCTIONS:
            self.fail(column, f"a known function, not {name!r} (functions: {', '.join(FUNCTIONS)})")
        self.take()  # "("
        self.deeper(column)
        args = [self.expression()]
        while self.peek()[:2] == ("op", ","):
            self.take()
            args.append(self.expression())
        self.expect(")", f"')' or ',' in the call of {name!r} opened at column {column}")
        self.depth -= 1
        if len(args) != FUNCTIONS[name]:
            self.fail(column, f"{name}() with {_arguments(FUNCTIONS[name])}, got {len(args)}")
        return Node("call", name, tuple(args), column)


def _arguments(count: int) -> str:
    return "1 argument" if count == 1 else f"{count} arguments"


def parse_expression(text: str, field: str, names: Sequence[str]) -> Node:
    """Parse one expression into a :class:`Node` tree.

    Parameters
    ----------
    text : str
        The expression (``plant.f`` or ``plant.g``).
    field : str
        Field named in errors.
    names : sequence of str
        The names the expression may use (:func:`variable_names` and the
        parameters).

    Raises
    ------
    DesignError
        Naming ``field`` and the column: a character, token or name that is not
        allowed there, a wrong arity, an unclosed parenthesis, trailing text.
    """
    if not isinstance(text, str) or not text.strip():
        raise DesignError(field, text, "a non-empty expression string")
    if len(text) > MAX_LENGTH:
        raise DesignError(field, text[:40] + "...", f"an expression of at most {MAX_LENGTH} characters")
    parser = _Parser(text, field, names)
    node = parser.expression()
    kind, rest, column = parser.take()
    if kind != "end":
        parser.fail(column, f"an operator (+ - * / **) or the end of the expression, got {rest!r}")
    return node


def to_casadi(node: Node, env: Mapping, field: str = "plant.f", text: str = ""):
    """The value of a tree: a CasADi SX expression, or a float when every leaf is a number.

    The operators are Python's own on the values of ``env`` (SX or float), in
    the order of the tree, so that ``"-(k/m)*x1"`` builds exactly the graph of
    the Python expression ``-(k / m) * x[0]``.

    Parameters
    ----------
    node : Node
    env : mapping of str to SX or float
        A value for every name the tree uses.
    field, text : str
        For errors in constant subexpressions (``1/0``, ``log(-1)``).

    Raises
    ------
    DesignError
        A constant subexpression without a finite real value, naming the
        column of its operator or function.
    """
    import casadi as ca

    def bad(n: Node):
        raise DesignError(field, text, f"at column {n.column}: a constant part with a finite real value")

    def apply(n: Node, args: list):
        """The value of an operator or call node from the values of its operands."""
        constant = all(isinstance(a, float) for a in args)
        try:
            if n.kind == "neg":
                out = -args[0]
            elif n.kind == "pos":
                out = args[0]
            elif n.kind == "call":
                out = getattr(ca, _CASADI.get(n.value, n.value))(*args)
            else:
                a, b = args
                out = {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                       "/": lambda: a / b, "**": lambda: a ** b}[n.kind]()
        except (ArithmeticError, ValueError):
            bad(n)
        if constant:
            if isinstance(out, complex) or not math.isfinite(float(out)):
                bad(n)
            out = float(out)
        return out

    # Post-order over an explicit stack (no recursion: a sum of thousands of terms is a left-deep tree
    # thousands of nodes deep), operands left to right, so the operations run in the order a recursive
    # walk -- and the Python expression written the same way -- would run them.
    values: list = []
    stack = [(node, False)]
    while stack:
        n, expanded = stack.pop()
        if n.kind == "number":
            values.append(n.value)
        elif n.kind == "name":
            values.append(env[n.value])
        elif expanded:
            k = len(n.args)
            args = values[len(values) - k:]
            del values[len(values) - k:]
            values.append(apply(n, args))
        else:
            stack.append((n, True))
            stack.extend((a, False) for a in reversed(n.args))
    return values[0]


#: Most grid points :func:`check_on_universes` evaluates (the points per axis follow from it).
GRID_POINTS = 200_000


def _axis_points(free: int) -> int:
    """Odd number of points per sampled axis, 3 to 21, with at most :data:`GRID_POINTS` in all."""
    k = 21
    while k > 3 and k ** free > GRID_POINTS:
        k -= 2
    return k


def _g_hint(g_val, m: int) -> str:
    """What a g that fails everywhere usually means (``""`` otherwise)."""
    import numpy as np

    if not np.isfinite(g_val).all():
        return ""
    if m >= 1 and np.all(g_val == 0):
        control = variable_names(1, m + 1)[-1]
        return (f". g is 0 everywhere: g is the factor of the control u^(m) = {control}. If u itself (not "
                f"{control}) multiplies the dynamics, x_n' = f(x) + g(x)·u, the plant has m = 0: set \"m\": 0, "
                "write the factor of u as plant.g and f without u, over x1..xn, and keep only the x̂ inputs "
                "in fuzzy.inputs")
    if np.all(g_val < 0):
        return (". g < 0 everywhere: the class of docs/equations.md §1 needs g > 0; define the control with the "
                "opposite sign (u -> −u: negate plant.g, and any u terms in plant.f)")
    return ""


def check_on_universes(plant, axes: Sequence, texts: Mapping, where: str) -> None:
    """Refuse a plant whose g is not positive (or f or g not finite) on a grid of the operating set.

    Parameters
    ----------
    plant : fuzzyhinf.plants.Plant
        Built with numbers.
    axes : sequence of n + m entries
        For each of ``x1..xn, u, ..., d{m-1}u``: ``(lo, hi)`` of its universe
        (sampled at an odd number of equally spaced points, endpoints and
        midpoint included), or a single float for a variable without a
        universe (held at that value).
    texts : mapping
        ``{"plant.f": text, "plant.g": text}`` for the messages.
    where : str
        Which universes the grid spans (``"fuzzy.inputs"``), for the message.

    Raises
    ------
    DesignError
        ``plant.g`` when g ≤ 0 or not finite somewhere (the point of the
        smallest g is named), ``plant.f`` when f is not finite somewhere; a
        constant subexpression without a finite value (``1/0``).
    """
    import numpy as np

    n, m = plant.n, plant.m
    free = sum(not isinstance(a, float) for a in axes)
    k = _axis_points(free)
    lines = [np.array([a]) if isinstance(a, float) else np.linspace(a[0], a[1], k) for a in axes]
    grid = np.stack([g.ravel() for g in np.meshgrid(*lines, indexing="ij")])  # (n+m, P)
    f_fun, g_fun = plant.functions()
    P = grid.shape[1]
    f_val = np.asarray(f_fun.map(P)(grid[:n], grid[n:])).ravel()
    g_val = np.asarray(g_fun.map(P)(grid[:n], grid[n:])).ravel()
    names = variable_names(n, m)
    size = " × ".join(str(len(line)) for line in lines)

    def at(i: int) -> str:
        return ", ".join(f"{name} = {grid[j, i]:.6g}" for j, name in enumerate(names))

    bad_g = ~np.isfinite(g_val) | (g_val <= 0)
    if bad_g.any():
        i = int(np.argmax(~np.isfinite(g_val))) if (~np.isfinite(g_val)).any() else int(np.argmin(g_val))
        raise DesignError("plant.g", texts["plant.g"],
                          f"g > 0 on the operating set (docs/equations.md §1); g = {g_val[i]:.6g} at {at(i)} "
                          f"(grid of {size} points over {where}), {int(bad_g.sum())} of {P} points fail"
                          + _g_hint(g_val, m))
    bad_f = ~np.isfinite(f_val)
    if bad_f.any():
        i = int(np.argmax(bad_f))
        raise DesignError("plant.f", texts["plant.f"],
                          f"f finite on the operating set (docs/equations.md §1); f = {f_val[i]:.6g} at {at(i)} "
                          f"(grid of {size} points over {where})")
