"""The closed loop's per-rule Functions hold the written-out arithmetic, bit for bit (fuzzyhinf/rule_loops.py).

The per-rule pieces of the closed loop — the grid products of ξ and the
interval type-2 mix (fuzzy.py), θᵀξ, the filter banks, the Wang law and its
sums, the ε rule, the step projection's floor, norms and scale
(controller.py) — are maps and mapaccums of ``never_inline`` Functions.
Built under :func:`fuzzyhinf.rule_loops.rules_written_out`, the same code
writes every rule out: what the closed loop held before it had per-rule
Functions.  The two must give the same numbers to the last bit, on ordinary
and on special values (NaN, ±0, ±∞, subnormal), in CasADi's virtual machine
(which evaluates the call nodes), in the engine's write-out of the calls
(:func:`fuzzyhinf.engine.inlining.written_out`, what the virtual-machine
backend runs) and in the generated C, scalar and lanes.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from test_call_loops import _bits_equal, _compiled, _run, needs_cc

from fuzzyhinf import fuzzy, rule_loops
from fuzzyhinf.closedloop import ClosedLoop
from fuzzyhinf.design import load_design
from fuzzyhinf.engine.csource import LANES
from fuzzyhinf.engine.inlining import has_calls, written_out
from fuzzyhinf.scenarios import build_scenario

#: A design of each kind of per-rule piece: type-1 (27 and 81 rules, error and model observer), interval
#: type-2 (Nie–Tan; m = 0), the first-order competitor (ε rule on every 4th entry), m = 2.
DESIGNS = ("trolley", "third_order", "trolley_it2", "pendulum_it2", "trolley_competitor_tuned", "rate_actuator")
SPECIAL = np.array([np.nan, 0.0, -0.0, np.inf, -np.inf, 1e-300, -5e-324])


def _loops(name: str, case: str = "A") -> tuple:
    """The closed loop of a shipped design with per-rule Functions, and the same written out."""
    design = load_design(f"design/{name}.json")
    scenario = build_scenario(design, case)
    with rule_loops.rules_written_out():
        written = ClosedLoop(design, scenario)
    return ClosedLoop(design, scenario), written


def _states(cl, count: int, seed: int) -> np.ndarray:
    """States near the initial one, some far (the projection's arms), some entries special."""
    rng = np.random.default_rng(seed)
    s0 = cl.initial_state()
    S = s0 + rng.normal(0.0, 1.0, (count, s0.size)) * np.where(rng.random((count, s0.size)) < 0.5, 1.0, 1e-3)
    S[::7] = np.abs(S[::7]) * 3
    mask = rng.random(S.shape) < 0.01
    S[mask] = rng.choice(SPECIAL, mask.sum())
    S[1], S[2] = -0.0, 0.0
    return S


def _outputs(fn, *args) -> np.ndarray:
    return np.concatenate([np.array(o, float).ravel() for o in fn.call([ca.DM(a) for a in args])])


@pytest.mark.parametrize("name", DESIGNS)
def test_the_loops_are_the_written_out_loop_bit_for_bit(name):
    cl, written = _loops(name)
    assert has_calls(cl.stage_signals_parametric) and not has_calls(written.stage_signals_parametric)
    assert cl.stage_signals_parametric.n_instructions() < written.stage_signals_parametric.n_instructions()
    q = cl.parameter_values()
    S = _states(cl, 120, 0)
    p = np.r_[0.0, 1.0, 0.1, np.zeros(cl.input_size - 3)]
    pairs = [(cl.stage_signals_parametric, written.stage_signals_parametric, lambda s: (0.25, s, p, q))]
    if cl.step_projection_parametric is not None:
        lo, hi = cl.projection_block
        assert has_calls(cl.step_projection_parametric)
        pairs.append((cl.step_projection_parametric, written.step_projection_parametric, lambda s: (s[lo:hi], q)))
    for looped, plain, args in pairs:
        inlined = written_out(looped)
        assert not has_calls(inlined)
        for k, s in enumerate(S):
            ref = _outputs(plain, *args(s))
            assert _bits_equal(_outputs(looped, *args(s)), ref), (name, looped.name(), k)
            assert _bits_equal(_outputs(inlined, *args(s)), ref), (name, looped.name(), "written_out", k)


def test_a_sampled_controller_s_sample_has_the_loops_too():
    design = load_design("design/trolley.json").with_changes({"simulation": {"sampling": {"period": 5e-4}}})
    scenario = build_scenario(design, "A")
    cl = ClosedLoop(design, scenario)
    with rule_loops.rules_written_out():
        plain = ClosedLoop(design, scenario).sample_update_parametric
    looped = cl.sample_update_parametric
    assert has_calls(looped) and not has_calls(plain)
    q = cl.parameter_values()
    for k, s in enumerate(_states(cl, 40, 1)):
        args = (0.1, s, [0.0, 1.0, 0.2], q)
        assert _bits_equal(_outputs(looped, *args), _outputs(plain, *args)), k


@pytest.mark.parametrize("eta", [0.0, 0.5, 1.0])
def test_a_number_in_a_per_rule_function_is_folded_as_written_out(eta):
    # a BMM weight given as a number is put into the mix's Function, where SX folds it as written out:
    # with η = 0, ξ̄ + 0·(ξ̲ − ξ̄) is ξ̄ (also where ξ̲ − ξ̄ is NaN); with η = 1, ξ̄ + (ξ̲ − ξ̄) is ξ̲
    design = load_design("design/trolley_it2.json")
    inputs = design.fuzzy_inputs
    z = ca.SX.sym("z", len(inputs))
    looped = ca.Function("xi", [z], [fuzzy.basis_sx(z, inputs, type_reduction="bmm", bmm_weight=eta)])
    with rule_loops.rules_written_out():
        plain = ca.Function("xi", [z], [fuzzy.basis_sx(z, inputs, type_reduction="bmm", bmm_weight=eta)])
    assert has_calls(looped) and not has_calls(plain)
    rng = np.random.default_rng(2)
    Z = rng.normal(0.0, 2.0, (200, len(inputs)))
    Z[rng.random(Z.shape) < 0.05] = rng.choice(SPECIAL, 1)
    Z[:4] = [[np.inf, 0, 0], [0, -np.inf, 1e300], [np.nan, 1, 1], [-0.0, 0.0, -0.0]]
    for k, point in enumerate(Z):
        assert _bits_equal(_outputs(looped, point), _outputs(plain, point)), (eta, k, point)


def _affine(a, b, c):
    return [a * b + c]


def test_a_rule_whose_argument_is_a_number_is_written_out():
    theta, law = ca.SX.sym("theta", 3), ca.SX.sym("law")
    z = ca.vertcat(ca.SX.sym("z0"), ca.SX(0.0), ca.SX.sym("z2"))
    rates = rule_loops.rule_map(_affine, 3, [theta, z], [law])[0]
    assert str(rates[1]) == "law"  # θ·0 + law written out: SX folds it, as the written-out code does
    assert has_calls(ca.Function("f", [theta, z[0], z[2], law], [rates[0], rates[2]]))  # the other rules call
    total = rule_loops.rule_sums(ca.vertcat(theta[0], ca.SX(0.0), theta[2]))
    assert str(total) == "(theta_0+theta_2)"  # a sum from its first term, a 0 among them folded
    assert str(rule_loops.rule_map(_affine, 1, [theta[0], z[0]], [0.0])[0]) == "rule_affine(theta_0,z0){0}"


@needs_cc
def test_the_generated_c_of_the_loops_is_the_written_out_loop_bit_for_bit(tmp_path):
    cl, written = _loops("trolley")
    f, plain = cl.stage_signals_parametric, written.stage_signals_parametric
    sizes = (tuple(f.nnz_in(j) for j in range(f.n_in())), tuple(f.nnz_out(j) for j in range(f.n_out())))
    lib = _compiled(tmp_path, {"stage": f}, sizes)
    q = cl.parameter_values()
    S = _states(cl, 16 * LANES, 3)
    x = np.ascontiguousarray(np.column_stack([np.full(S.shape[0], 0.25), S,
                                              np.tile([0.0, 1.0, 0.1], (S.shape[0], 1)),
                                              np.tile(q, (S.shape[0], 1))]))
    scalar, lanes = _run(lib, "stage", x, sum(sizes[1]))
    for k, s in enumerate(S):
        ref = _outputs(plain, 0.25, s, [0.0, 1.0, 0.1], q)
        assert _bits_equal(scalar[k], ref) and _bits_equal(lanes[k], ref), k
