"""Per-rule Functions printed as C loops, and branches that skip an inactive arm (engine/csource, cblocks).

A Function of one rule with ``never_inline``, applied to every rule with
``map`` (independent calls) or ``mapaccum`` (a sequential reduction), is a
row of CasADi call nodes; the C generator prints them as one ``for`` loop
over the rules.  The numbers must be CasADi's own evaluation of the same
Function bit for bit, and those of the same expressions written out rule by
rule (no call nodes), in the scalar and in the lane code, on ordinary and on
special values.  The same for the branches of ``if_else`` with a shared
condition.
"""
from __future__ import annotations

import ctypes
import subprocess

import casadi as ca
import numpy as np
import pytest

from fuzzyhinf.engine import cblocks, find_compiler
from fuzzyhinf.engine.csource import LANE_PRELUDE, LANES, SCALAR_PRELUDE, sx_function

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
RULES = 9


def rule_functions(never_inline: bool):
    """A rule's law (θ', z') and a sequential fold of θ_i ξ_i, with or without call nodes."""
    opts = {"never_inline": True} if never_inline else {}
    theta, z, xi, p = ca.SX.sym("theta"), ca.SX.sym("z"), ca.SX.sym("xi"), ca.SX.sym("p", 3)
    law = ca.Function("law", [ca.vertcat(theta, z), xi, p],
                      [ca.vertcat(-p[0] * p[2] * z + ca.if_else(theta > p[1], -theta, 0.0) * xi,
                                  -p[2] * z + xi), ca.exp(-xi * xi)], opts)
    acc, a, b = ca.SX.sym("acc"), ca.SX.sym("a"), ca.SX.sym("b")
    fold = ca.Function("fold", [acc, a, b], [acc + a * b], opts)
    return law, fold


def loop_function(never_inline: bool):
    """``(s, w, p) -> (ds, basis, Σ θ_i w_i)`` over RULES rules: s = (θ_1, z_1, ..., θ_R, z_R)."""
    law, fold = rule_functions(never_inline)
    s, w, p = ca.SX.sym("s", 2 * RULES), ca.SX.sym("w", RULES), ca.SX.sym("p", 3)
    xi = w * w  # an input computed before the calls (gathered into an array)
    ds, basis = law.map(RULES)(ca.reshape(s, 2, RULES), xi.T, ca.repmat(p, 1, RULES))
    first = s[0] * xi[0]  # the first term as the sum's start: the sum of the written-out form
    total = fold.mapaccum(RULES - 1)(first, s[2::2].T, xi[1:].T)
    return ca.Function("loops", [s, w, p], [ca.vec(ds), basis.T, total[-1]])


def chained_function(never_inline: bool):
    """A weight per rule from a first map, used by a second map (its output array read in place)."""
    opts = {"never_inline": True} if never_inline else {}
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    weight = ca.Function("weight", [a, b], [ca.exp(-a * a) * b], opts)
    use = ca.Function("use", [a, b], [a / (1 + b * b)], opts)
    s, c = ca.SX.sym("s", RULES), ca.SX.sym("c", RULES)
    w = weight.map(RULES)(s.T, c.T)
    return ca.Function("chained", [s, c], [use.map(RULES)(w, s.T).T])


def reused_function(never_inline: bool, chain: bool = True):
    """One Function in a map, a second map over the first's outputs and (``chain``) a mapaccum."""
    opts = {"never_inline": True} if never_inline else {}
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function("mix", [a, b], [a * b + a], opts)
    s, w = ca.SX.sym("s", RULES), ca.SX.sym("w")
    first = f.map(RULES)(s.T, w)
    second = f.map(RULES)(first, w)  # reads the first map's outputs: a loop of its own
    last = f.mapaccum(RULES - 1)(s[0], s[1:].T)[-1] if chain else s[0]  # call r reads call r - 1
    return ca.Function("reused", [s, w], [second.T, last + first[0]])


def test_a_mapped_function_prints_as_one_loop_per_function():
    f = loop_function(True)
    text = sx_function(f, "f")
    assert text.count("static inline void f_c") == 2  # the rule's law and the fold, printed once each
    assert text.count(f"for (r = 0; r < {RULES}; ++r) f_c0(") == 1
    assert text.count(f"for (r = 0; r < {RULES - 1}; ++r) f_c1(") == 1
    assert "(i0 + 0 + r * 2)" in text  # a rule's (θ, z) read in place from the state
    assert "f_c0(" not in sx_function(loop_function(False), "g")  # no call nodes: written out
    chained = sx_function(chained_function(True), "h")
    assert chained.count("for (r = 0;") == 2 and "_i0[" not in chained.split("h_c1(")[-1]  # read in place
    assert "(o0 + 0 + (r + 0) * 1)" in chained  # the second loop writes the caller's output in place
    reused = sx_function(reused_function(True, chain=False), "u")
    assert reused.count(f"for (r = 0; r < {RULES}; ++r) u_c0(") == 2  # two maps of one Function: two loops


def _harness(functions: dict, sizes: tuple) -> str:
    """C running each function over n points (scalar) and over blocks of lanes."""
    n_in, n_out = sizes
    body = SCALAR_PRELUDE + LANE_PRELUDE
    for name, f in functions.items():
        body += sx_function(f, f"{name}_s") + sx_function(f, f"{name}_l", lanes=True)
        ins = ", ".join(f"x + i * {sum(n_in)} + {sum(n_in[:j])}" for j in range(len(n_in)))
        outs = ", ".join(f"out + i * {sum(n_out)} + {sum(n_out[:j])}" for j in range(len(n_out)))
        lane_ins = ", ".join(f"X + {sum(n_in[:j])}" for j in range(len(n_in)))
        lane_outs = ", ".join(f"O + {sum(n_out[:j])}" for j in range(len(n_out)))
        body += f"""
void {name}(long n, const double* x, double* out, double* out_l) {{
  long i; int l, j;
  for (i = 0; i < n; ++i) {name}_s({ins}, {outs});
  for (i = 0; i < n; i += FZH_L) {{
    fzh_vu X[{sum(n_in)}], O[{sum(n_out)}];
    for (l = 0; l < FZH_L; ++l) for (j = 0; j < {sum(n_in)}; ++j) X[j][l] = x[(i + l) * {sum(n_in)} + j];
    {name}_l({lane_ins}, {lane_outs});
    for (l = 0; l < FZH_L; ++l) for (j = 0; j < {sum(n_out)}; ++j) out_l[(i + l) * {sum(n_out)} + j] = O[j][l];
  }}
}}
"""
    return body


def _bits_equal(a, b) -> bool:
    nan = np.isnan(a)
    return bool(np.array_equal(nan, np.isnan(b)) and np.array_equal(a[~nan].view(np.int64), b[~nan].view(np.int64)))


def _compiled(tmp_path, functions: dict, sizes: tuple):
    c, so = tmp_path / "loops.c", tmp_path / "loops.so"
    c.write_text(_harness(functions, sizes))
    subprocess.run([find_compiler(), "-O3", "-fno-tree-slp-vectorize", "-ffp-contract=off", "-march=native",
                    "-std=gnu99", "-Wall", "-Werror", "-Wno-unused-variable", "-Wno-maybe-uninitialized", "-fPIC", "-shared", "-o", str(so),
                    str(c), "-lm"], check=True)
    return ctypes.CDLL(str(so))


def _points(rng, n_in: int, count: int) -> np.ndarray:
    special = np.array([np.nan, 0.0, -0.0, 1.0, -2.5, np.inf, -np.inf, 1e-300, 3.0])
    x = rng.normal(0.0, 1.5, (count, n_in))
    mask = rng.random((count, n_in)) < 0.15
    x[mask] = rng.choice(special, mask.sum())
    return np.ascontiguousarray(x)


def _run(lib, name, x, n_out):
    out, out_l = np.zeros((x.shape[0], n_out)), np.zeros((x.shape[0], n_out))
    P = ctypes.c_void_p
    getattr(lib, name)(ctypes.c_long(x.shape[0]), P(x.ctypes.data), P(out.ctypes.data), P(out_l.ctypes.data))
    return out, out_l


@needs_cc
def test_loops_are_casadi_s_numbers_and_the_written_out_form_s_bit_for_bit(tmp_path):
    looped, written = loop_function(True), loop_function(False)
    n_in = tuple(looped.nnz_in(j) for j in range(looped.n_in()))
    n_out = tuple(looped.nnz_out(j) for j in range(looped.n_out()))
    lib = _compiled(tmp_path, {"looped": looped, "written": written}, (n_in, n_out))
    x = _points(np.random.default_rng(1), sum(n_in), 64 * LANES)
    results = {name: _run(lib, name, x, sum(n_out)) for name in ("looped", "written")}
    assert sum(n_in) == 2 * RULES + RULES + 3
    for k in range(x.shape[0]):
        args = np.split(x[k], np.cumsum(n_in)[:-1])
        ref = np.concatenate([np.array(o).ravel() for o in looped.call(args)])  # CasADi's own evaluation
        for name in ("looped", "written"):
            scalar, lanes = results[name]
            assert _bits_equal(scalar[k], ref), (name, "scalar", k)
            assert _bits_equal(lanes[k], ref), (name, "lanes", k)


def shared_condition_function():
    """A projection-like if_else: every entry scaled when the norm exceeds a bound (a shared condition)."""
    x, bound = ca.SX.sym("x", 6), ca.SX.sym("bound")
    norm = ca.sqrt(ca.sumsqr(x))
    scaled = ca.if_else(norm > bound, x * (bound / norm) + ca.sin(x) * ca.exp(-x), x)
    return ca.Function("project", [x, bound], [scaled, ca.if_else(x[0] > 0, x[1] * x[2], x[3])])


def test_a_shared_condition_is_one_branch():
    f = shared_condition_function()
    blocks = cblocks.branch_blocks(*_parts(f))
    assert len(blocks) == 1 and len(blocks[0].members) == 6 and len(blocks[0].arm) == 1 + 6 * 6  # only they use
    text = sx_function(f, "p")
    assert text.count("  if (") == 1 and "} else {" in text  # not the second if_else: too small an arm
    assert "  if (" not in sx_function(f, "p", branches=False)


def _parts(f):
    from fuzzyhinf.engine.csource import _instructions

    code = _instructions(f)
    return code, {r[2] for r in code if r[0] != "OP_OUTPUT"}


@needs_cc
def test_a_branch_gives_casadi_s_numbers_bit_for_bit(tmp_path):
    f = shared_condition_function()
    sizes = ((6, 1), (6, 1))
    lib = _compiled(tmp_path, {"branch": f}, sizes)
    rng = np.random.default_rng(2)
    x = _points(rng, 7, 128 * LANES)
    x[::3, 6] = np.abs(x[::3, 6]) * 1e3  # bounds no point exceeds: the inactive arm
    out, out_l = _run(lib, "branch", x, 7)
    for k in range(x.shape[0]):
        ref = np.concatenate([np.array(o).ravel() for o in f(x[k, :6], x[k, 6])])
        assert _bits_equal(out[k], ref), ("scalar", k, x[k])
        assert _bits_equal(out_l[k], ref), ("lanes", k, x[k])


def test_fewer_calls_than_a_loop_holds_are_printed_one_by_one():
    opts = {"never_inline": True}
    a = ca.SX.sym("a")
    f = ca.Function("cube", [a], [a * a * a], opts)
    s = ca.SX.sym("s", cblocks.MIN_LOOP)
    text = sx_function(ca.Function("few", [s], [f.map(cblocks.MIN_LOOP - 1)(s[1:].T).T]), "few")
    assert "for (r = 0;" not in text and text.count("r = 0; few_c0(") == cblocks.MIN_LOOP - 1
    text = sx_function(ca.Function("enough", [s], [f.map(cblocks.MIN_LOOP)(s.T).T]), "enough")
    assert text.count(f"for (r = 0; r < {cblocks.MIN_LOOP}; ++r) enough_c0(") == 1


@needs_cc
def test_reused_function_loops_are_casadi_s_numbers_bit_for_bit(tmp_path):
    looped, written = reused_function(True), reused_function(False)
    lib = _compiled(tmp_path, {"looped": looped, "written": written}, ((RULES, 1), (RULES, 1)))
    x = _points(np.random.default_rng(4), RULES + 1, 32 * LANES)
    for name in ("looped", "written"):
        scalar, lanes = _run(lib, name, x, RULES + 1)
        for k in range(x.shape[0]):
            ref = np.concatenate([np.array(o).ravel() for o in looped(x[k, :RULES], x[k, RULES])])
            assert _bits_equal(scalar[k], ref) and _bits_equal(lanes[k], ref), (name, k)


@needs_cc
def test_chained_loops_are_casadi_s_numbers_bit_for_bit(tmp_path):
    looped, written = chained_function(True), chained_function(False)
    lib = _compiled(tmp_path, {"looped": looped, "written": written}, ((RULES, RULES), (RULES,)))
    x = _points(np.random.default_rng(3), 2 * RULES, 32 * LANES)
    for name in ("looped", "written"):
        scalar, lanes = _run(lib, name, x, RULES)
        for k in range(x.shape[0]):
            ref = np.array(looped(x[k, :RULES], x[k, RULES:])).ravel()
            assert _bits_equal(scalar[k], ref) and _bits_equal(lanes[k], ref), (name, k)
