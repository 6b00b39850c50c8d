"""The m = 2 example of spec §10.3 (issue #10 item 1): plant, input chain, fuzzy inputs on ū, shipped design."""
import json
import math

import numpy as np
import pytest
from conftest import DESIGNS

from fuzzyhinf.design import DesignError, load_design, parse_design
from fuzzyhinf.plants import get_plant, plant_defaults

SHIPPED = DESIGNS / "rate_actuator.json"


def test_defaults_are_the_numbers_of_spec_10_3():
    assert plant_defaults("rate_actuator") == {"a1": 4.0, "a2": 1.2, "s": 0.5, "b0": 2.0, "b1": 0.5,
                                               "c": 0.4, "g0": 0.8, "g1": 0.4}


def test_f_and_g_at_a_point_hand_computed():
    plant = get_plant("rate_actuator")
    assert (plant.n, plant.m) == (2, 2)
    f, g = plant.functions()
    x1, x2, u, du = 0.7, -0.3, 1.5, -2.0
    # spec §10.3: x2' = -4 x1 - 1.2 x2 + 0.5 sin x1 + (2 + 0.5 tanh u') u + 0.4 u' + (0.8 + 0.4/(1 + u²)) u''
    want_f = -4 * x1 - 1.2 * x2 + 0.5 * math.sin(x1) + (2 + 0.5 * math.tanh(du)) * u + 0.4 * du
    want_g = 0.8 + 0.4 / (1 + u * u)
    assert float(f([x1, x2], [u, du])) == pytest.approx(want_f, rel=1e-14)
    assert float(g([x1, x2], [u, du])) == pytest.approx(want_g, rel=1e-14)


@pytest.mark.parametrize("params,field", [({"g0": 0}, "plant.params.g0"), ({"g0": 0.3, "g1": -0.3}, "plant.params.g1")])
def test_parameters_that_make_g_nonpositive_are_refused(params, field):
    with pytest.raises(DesignError) as info:
        get_plant("rate_actuator", params)
    assert info.value.field == field


def test_m2_closed_loop_chain_and_fuzzy_inputs():
    from fuzzyhinf.closedloop import SIGNALS, ClosedLoop
    d = load_design(SHIPPED)
    assert (d.n, d.m, d.rules) == (2, 2, 81) and [fi.name for fi in d.fuzzy_inputs][2:] == ["u", "du"]
    cl = ClosedLoop(d)
    sl, p = cl.slices, [0.0, 1.0, 0.0]
    s = cl.initial_state()
    s[sl["ubar"]] = [1.2, -0.7]
    s[sl["theta_f"]] = np.linspace(-1, 1, 81)

    def signal(state, name):
        return float(cl.signals(0.0, state, p)[SIGNALS.index(name)])

    ds = np.array(cl.rhs(0.0, s, p)).ravel()
    # the chain of m = 2 integrators: (u)' = u', (u')' = v
    assert ds[sl["ubar"]][0] == -0.7
    assert ds[sl["ubar"]][1] == pytest.approx(signal(s, "v"), rel=1e-12)
    # ξ has u' as its fourth input: another u' gives another f̂ (θ_f ≠ 0) and another true f
    s2 = s.copy()
    s2[sl["ubar"].start + 1] = 3.0
    assert signal(s, "fhat") != signal(s2, "fhat") and signal(s, "f") != signal(s2, "f")


def test_shipped_design_passes_check_spr(capsys):
    from fuzzyhinf.cli import main
    assert main(["check-spr", str(SHIPPED)]) == 0
    out = capsys.readouterr().out
    assert "exact verdict: SPR" in out and "Verdict: PASS" in out


def reference_design():
    """Spec §10.3's reference gains: K = (100, 20), realisable K0 = (40, 400), α = 10, λ = 0.05, γ = (1, 1)."""
    doc = json.loads(SHIPPED.read_text())
    doc["controller"].update(K=[100, 20], K0=[40, 400], observer_convention="realizable", alpha=10,
                             **{"lambda": 0.05, "gamma": [1, 1]})
    return parse_design(doc)


def test_shipped_design_settles_no_later_than_the_reference_gains():
    from fuzzyhinf.simulation import simulate
    # CasADi's virtual machine: the compiled runs' numbers (fuzzyhinf simulate), without two compilations
    shipped = simulate(load_design(SHIPPED), "A", compile=False)
    assert shipped.Ts is not None and abs(shipped.y[-1] - 1) < 0.02
    # the reference's better form is the error form (Ts ≈ 0.46 s; ≈ 2.35 s in the model form, spec §10.3)
    ref = simulate(reference_design(), "A", observer_form="error", compile=False)
    assert ref.Ts is not None and shipped.Ts <= ref.Ts, (shipped.Ts, ref.Ts)


def test_expression_rate_actuator_equals_the_builtin_bitwise():
    from fuzzyhinf.simulation import simulate
    doc = json.loads(SHIPPED.read_text())
    builtin = simulate(parse_design(doc), "A", T=0.3)
    doc["plant"] = {"model": "expression",
                    "f": "-a1*x1 - a2*x2 + s*sin(x1) + (b0 + b1*tanh(du))*u + c*du",
                    "g": "g0 + g1/(1 + u**2)", "params": doc["plant"]["params"]}
    written = simulate(parse_design(doc), "A", T=0.3)
    for key in ("x", "xhat", "u", "v", "theta_g", "f", "g"):
        assert np.array_equal(getattr(builtin, key), getattr(written, key)), key


def test_competitor_runs_with_m2():
    from fuzzyhinf.comparison import competitor_of
    from fuzzyhinf.simulation import simulate
    rival = competitor_of(load_design(SHIPPED))
    # first-order consequents affine in (1, x̂1, x̂2, u, u'): 3^2 rules × (n + m + 1) = 45 entries
    assert rival.regressor_size == 9 * 5
    r = simulate(rival, "A", T=0.3)
    assert r.u.shape == (301, 2) and np.all(np.isfinite(r.y))


def test_expression_plant_parameters_vary_in_an_ensemble():
    import fuzzyhinf as fh
    doc = json.loads(SHIPPED.read_text())
    doc["plant"] = {"model": "expression",
                    "f": "-a1*x1 - a2*x2 + s*sin(x1) + (b0 + b1*tanh(du))*u + c*du",
                    "g": "g0 + g1/(1 + u**2)", "params": doc["plant"]["params"]}
    doc["simulation"]["T"] = 0.3
    d = parse_design(doc)
    table = fh.ensemble(d, [{"plant.params.a1": 4.0}, {"plant.params.a1": 6.0}], progress=False).table
    single = [fh.simulate(d.with_changes({"plant": {"params": {"a1": a}}}), "A").MSE for a in (4.0, 6.0)]
    assert table["MSE"].tolist() == single and single[0] != single[1]
