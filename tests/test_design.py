"""Design files: loading, exact reading, conversion, saving (spec §5, §10)."""
import copy
import json
import os

import numpy as np
import pytest
import sympy
from conftest import DESIGNS

from fuzzyhinf.design import (
    Design,
    DesignError,
    load_design,
    parse_design,
    save_design,
    sensitivity_variant,
    to_json_number,
)


def _charpoly_of_printed(K, K0):
    """Independent reference: det(sI - (A1 - K0 C^T)) written out with sympy."""
    n = len(K)
    s = sympy.Symbol("s")
    A = sympy.Matrix(n, n, lambda i, j: 1 if j == i + 1 else 0)
    A[n - 1, :] = -sympy.Matrix([K])
    A[:, 0] -= sympy.Matrix(K0)
    return sympy.Poly((s * sympy.eye(n) - A).det(), s).all_coeffs()[1:]


def test_trolley_loads_and_converts_paper_gain():
    d = load_design(DESIGNS / "trolley.json")
    assert isinstance(d, Design)
    assert (d.n, d.m, d.rules) == (2, 1, 27)
    assert d.observer_convention == "paper"
    assert d.K0_written == (1, 2)
    # spec §5: K0 = (1, 2) becomes K0' = (61, 1062); by hand: (s+1)(s+60) + 1002
    assert d.observer_gain == (61, 1062)
    assert d.observer_gain == tuple(_charpoly_of_printed([1000, 60], [1, 2]))
    assert d.lam == sympy.Rational(1, 100)  # read from its decimal text, exactly
    assert d.steps == 10000


def test_third_order_loads_and_converts_paper_gain():
    d = load_design(DESIGNS / "third_order.json")
    assert (d.n, d.m, d.rules) == (3, 1, 81)
    assert d.observer_gain == (150, 5700, 52100)
    assert d.observer_gain == tuple(_charpoly_of_printed([600, 400, 100], [50, 300, 1500]))
    assert d.lam == sympy.Rational(1, 25000)
    assert d.observer_form == "model"


def test_realizable_convention_keeps_gain(trolley_doc):
    trolley_doc["controller"]["observer_convention"] = "realizable"
    d = parse_design(trolley_doc)
    assert d.observer_gain == d.K0_written == (1, 2)


def test_decimal_strings_and_ratios_are_exact(trolley_doc):
    trolley_doc["controller"]["lambda"] = "1/300"
    trolley_doc["controller"]["K"] = ["1000.5", 60]
    d = parse_design(trolley_doc)
    assert d.lam == sympy.Rational(1, 300)
    assert d.K == (sympy.Rational(2001, 2), 60)


def test_defaults(trolley_doc):
    del trolley_doc["simulation"]["u0"]
    del trolley_doc["controller"]["observer_form"]
    del trolley_doc["controller"]["compensation"]
    del trolley_doc["simulation"]["reference"]
    d = parse_design(trolley_doc)
    assert d.observer_form == "error" and d.compensation is True
    assert np.array_equal(d.u0, [0.0])
    assert d.reference == {"kind": "step", "value": 1.0}
    assert np.array_equal(d.Q0, np.eye(2))


def test_save_round_trip_keeps_everything(tmp_path):
    d = load_design(DESIGNS / "third_order.json")
    out = save_design(d, tmp_path / "sub" / "copy.json")
    again = load_design(out)
    assert again == d
    assert json.loads(out.read_text()) == json.loads((DESIGNS / "third_order.json").read_text())


def test_save_is_atomic(tmp_path, monkeypatch):
    target = tmp_path / "d.json"
    target.write_text("original")
    d = load_design(DESIGNS / "trolley.json")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        save_design(d, target)
    assert target.read_text() == "original"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json"]  # no temporary file left


def test_saved_files_get_normal_permissions(tmp_path):
    d = load_design(DESIGNS / "trolley.json")
    old = os.umask(0o022)
    try:
        new = save_design(d, tmp_path / "new.json")
        assert new.stat().st_mode & 0o777 == 0o644  # as open() would create it, not mkstemp's 0o600
        kept = tmp_path / "kept.json"
        kept.write_text("x")
        kept.chmod(0o640)
        save_design(d, kept)
        assert kept.stat().st_mode & 0o777 == 0o640  # an existing file keeps its mode
        os.umask(0o077)
        assert save_design(d, tmp_path / "private.json").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


def test_save_validates_documents(tmp_path, trolley_doc):
    trolley_doc["n"] = 3
    with pytest.raises(DesignError):
        save_design(trolley_doc, tmp_path / "bad.json")
    assert not (tmp_path / "bad.json").exists()


def test_with_changes_revalidates():
    d = load_design(DESIGNS / "trolley.json")
    d2 = d.with_changes({"controller": {"observer_form": "model"}})
    assert d2.observer_form == "model" and d2.K == d.K
    with pytest.raises(DesignError, match="controller.observer_form"):
        d.with_changes({"controller": {"observer_form": "both"}})


def test_sensitivity_variant_scales_printed_gain_then_converts():
    d = load_design(DESIGNS / "trolley.json")
    g = sensitivity_variant(d, "0.9")
    assert g.K == (900, 54)
    assert g.K0_written == (sympy.Rational(9, 10), sympy.Rational(9, 5))
    assert g.gamma == (sympy.Rational(9, 10), sympy.Rational(9, 5))
    assert g.alpha == 18 and g.lam == sympy.Rational(9, 1000)
    # converted with the lowered K: by hand (s + 0.9)(s + 54) + 900 + 1.8
    assert g.observer_gain == tuple(_charpoly_of_printed([900, 54], [sympy.Rational(9, 10), sympy.Rational(9, 5)]))
    assert g.observer_gain[0] == sympy.Rational(549, 10)
    assert g.observer_gain[1] == sympy.Rational(9, 10) * 54 + 900 + sympy.Rational(9, 5)


def test_to_json_number():
    assert to_json_number(sympy.Rational(61)) == 61
    assert to_json_number(sympy.Rational(1, 100)) == 0.01
    assert to_json_number(sympy.Rational(1, 3)) == "1/3"
    assert to_json_number(2.5) == 2.5


def test_initial_parameters_fill_and_projection_sets():
    d = load_design(DESIGNS / "trolley.json")
    np.testing.assert_array_equal(d.initial_theta_g(), np.full(27, 150.0))
    np.testing.assert_array_equal(d.initial_theta_f(), np.zeros(27))
    # the competitor: 3^2 rules × (1, x̂1, x̂2, u); θ_g0 fills the constant entries only (spec §11)
    comp = d.with_changes({"controller": {"kind": "oiaftsfc"},
                           "fuzzy": {"inputs": d.document["fuzzy"]["inputs"][:2]}})
    thg = comp.initial_theta_g()
    assert thg.shape == (36,)
    np.testing.assert_array_equal(thg[0::4], np.full(9, 150.0))
    assert not thg[1::4].any() and not thg[2::4].any() and not thg[3::4].any()
    np.testing.assert_array_equal(comp.epsilon_indices(), np.arange(0, 36, 4))
    # |θ_g(0)| = 150·3 = 450 for the competitor but 150·√27 ≈ 779 for the proposed controller
    comp.with_changes({"adaptation": {"M_g": 500}})
    with pytest.raises(DesignError) as err:
        d.with_changes({"adaptation": {"M_g": 500}})
    assert err.value.field == "adaptation.theta_g0" and "M_g = 500" in str(err.value)


# --- spec v2 §6 defaults (issue 12, item 1) -------------------------------------------------

def test_v2_defaults_and_v1_switches(trolley_doc):
    d = load_design(DESIGNS / "trolley.json")  # the shipped designs take the defaults
    assert (d.g_regressor, d.step_projection) == ("filtered_product", True)
    for name in ("trolley.json", "third_order.json"):
        assert "g_regressor" not in json.loads((DESIGNS / name).read_text())["adaptation"]
    trolley_doc["adaptation"].update(g_regressor="spec", step_projection=False)
    v1 = parse_design(trolley_doc)
    assert (v1.g_regressor, v1.step_projection) == ("spec", False)
    trolley_doc["adaptation"]["step_projection"] = "no"
    with pytest.raises(DesignError) as err:
        parse_design(trolley_doc)
    assert err.value.field == "adaptation.step_projection"


def _nine_rules(doc, epsilon, M_g, theta_g0=1):
    doc["fuzzy"]["inputs"][0]["sets"] = 1  # 1 × 3 × 3 = 9 rules
    doc["adaptation"].update(epsilon=epsilon, M_g=M_g, theta_g0=theta_g0)
    return doc


def test_epsilon_vector_must_be_strictly_inside_the_Mg_ball(trolley_doc):
    # b = (1, ..., 1) over 9 components has |b| = 3: M_g = 3 leaves only θ_g = b (degenerate), refused,
    # although ε < M_g and |θ_g(0)| = 3 <= M_g (which the v1 checks accepted)
    with pytest.raises(DesignError) as err:
        parse_design(_nine_rules(copy.deepcopy(trolley_doc), 1, 3))
    assert err.value.field == "adaptation.epsilon"
    assert "sqrt(9)" in str(err.value) and "|b| = 3" in str(err.value) and "M_g = 3" in str(err.value)
    parse_design(_nine_rules(copy.deepcopy(trolley_doc), 1, "3.000000001"))
    # 27 components: |b| = 200·√27 ≈ 1039.23 > M_g = 1000 (reported before θ_g(0) < ε)
    trolley_doc["adaptation"]["epsilon"] = 200
    with pytest.raises(DesignError, match=r"\|b\| = 1039\.23") as err:
        parse_design(trolley_doc)
    assert err.value.field == "adaptation.epsilon"


def test_epsilon_ball_of_the_competitor_counts_constant_terms_only(trolley_doc):
    doc = _nine_rules(copy.deepcopy(trolley_doc), 1, 4)
    doc["controller"]["kind"] = "oiaftsfc"
    doc["fuzzy"]["inputs"] = doc["fuzzy"]["inputs"][1:]  # x̂ antecedents: 3 × 3 = 9 rules, 36 entries
    comp = parse_design(doc)  # |b| = 1·√9 = 3 < 4 (all 36 entries would give 6 > 4)
    assert comp.epsilon_indices().size == 9
    doc["adaptation"]["M_g"] = 3
    with pytest.raises(DesignError, match=r"sqrt\(9\)"):
        parse_design(doc)


@pytest.mark.parametrize("name", ["trolley.json", "third_order.json"])
def test_shipped_designs_and_their_competitors_pass_the_epsilon_ball(name):
    from fuzzyhinf.comparison import competitor_of
    d = load_design(DESIGNS / name)
    comp = competitor_of(d)  # what compare simulates: parsed again, so checked again
    for x in (d, comp):
        count = x.epsilon_indices().size
        assert x.epsilon * np.sqrt(count) < x.M_g


# --- bad input refused in the design layer (issue 12, item 2) -----------------------------

TROLLEY_TEXT = (DESIGNS / "trolley.json").read_text()


@pytest.mark.parametrize("edit,field", [
    (lambda t: t.replace('"alpha": 20,', '"alpha": 20, "alpha": 30,'), "controller.alpha"),
    (lambda t: t.replace('"n": 2,', '"n": 2, "n": 3,'), "n"),
    (lambda t: t.replace('"sets": 3, "width": 0.5},\n      {"name": "u"',
                         '"sets": 3, "sets": 5, "width": 0.5},\n      {"name": "u"'), "fuzzy.inputs[1].sets"),
])
def test_duplicate_keys_are_refused_with_their_path(edit, field, write_doc):
    text = edit(TROLLEY_TEXT)
    assert text != TROLLEY_TEXT
    with pytest.raises(DesignError) as err:
        load_design(write_doc(text))
    assert err.value.field == field and "twice" in str(err.value)


def test_rule_count_is_exact_beyond_int64():
    from types import SimpleNamespace

    from fuzzyhinf.fuzzy import rule_count
    inputs = [SimpleNamespace(sets=50)] * 18
    assert rule_count(inputs) == 3814697265625000000000000000000  # 50**18 by hand: 5**18 · 10**18
    assert rule_count([]) == 1


def _with_sets(doc, sets):
    for fi, q in zip(doc["fuzzy"]["inputs"], sets):
        fi["sets"] = q
    doc["adaptation"].update(theta_g0=1, epsilon=1)
    return doc


def test_rule_cap_refuses_before_building(trolley_doc):
    from fuzzyhinf.design import MAX_RULES
    assert MAX_RULES == 2187
    parse_design(_with_sets(copy.deepcopy(trolley_doc), [3, 27, 27]))  # 2187 rules, 8753 states
    with pytest.raises(DesignError) as err:
        parse_design(_with_sets(copy.deepcopy(trolley_doc), [50, 50, 50]))
    # 125 000 rules; states 2n + m + 2·125000 (θ_f, θ_g) + (n−1)·2·125000 (two filter banks)
    # + 1 (case I's play operator, counted for the largest loop of the design) = 500 006
    assert err.value.field == "fuzzy.inputs"
    assert "125000 rules" in str(err.value) and "500006 states" in str(err.value)
    assert "MAX_RULES = 2187" in str(err.value)


def test_state_cap_refuses_a_large_competitor(trolley_doc):
    doc = _with_sets(copy.deepcopy(trolley_doc), [46, 46])
    doc["controller"]["kind"] = "oiaftsfc"
    doc["fuzzy"]["inputs"] = doc["fuzzy"]["inputs"][:2]
    # 2116 rules <= MAX_RULES, but 4 entries per rule: 5 + 2·8464 + 2·8464 filter states + 1 (case I's
    # play operator) = 33862
    with pytest.raises(DesignError, match="33862 states"):
        parse_design(doc)


def test_state_count_matches_the_closed_loop():
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.comparison import competitor_of
    d = load_design(DESIGNS / "trolley.json")
    for x in (d, d.with_changes({"adaptation": {"g_regressor": "spec"}}), competitor_of(d)):
        assert ClosedLoop(x).state_size == x.state_count


def test_eighteen_inputs_of_fifty_sets_do_not_overflow(trolley_doc):
    doc = copy.deepcopy(trolley_doc)
    doc.update(n=12, m=6)
    doc["controller"].update(K=[1] * 12, K0=[1] * 12, observer_convention="realizable")
    doc["simulation"].update(x0=[0] * 12, xhat0=[0] * 12, u0=[0] * 6)
    doc["fuzzy"]["inputs"] = [{"name": f"z{i}", "range": [-1, 1], "sets": 50, "width": 0.5} for i in range(18)]
    with pytest.raises(DesignError, match="3814697265625000000000000000000 rules"):
        parse_design(doc)


@pytest.mark.parametrize("path,value,field", [
    (["simulation", "T"], 1e300, "simulation.T"),          # 1e304 steps of dt = 1e-4
    (["simulation", "T"], "1e400", "simulation.T"),        # beyond float64
    (["simulation", "dt"], "1e-400", "simulation.dt"),     # > 0 exactly, 0.0 as a float
    (["controller", "alpha"], "1e400", "controller.alpha"),
    (["controller", "K", 0], "-1e309", "controller.K[0]"),
    (["fuzzy", "inputs", 0, "width"], "1e-330", "fuzzy.inputs[0].width"),
])
def test_absurd_numbers_are_refused(path, value, field, trolley_doc):
    doc = copy.deepcopy(trolley_doc)
    target = doc
    for p in path[:-1]:
        target = target[p]
    target[path[-1]] = value
    with pytest.raises(DesignError) as err:
        parse_design(doc)
    assert err.value.field == field


def test_steps_of_a_long_horizon_are_exact(trolley_doc):
    trolley_doc["simulation"].update(T=1e9, dt=1e-4)  # refused later by simulate's memory limit, not here
    assert parse_design(trolley_doc).steps == 10**13


def test_derived_values_are_computed_once_per_design_and_not_shared():
    # Design.cached: the closed loop's structure key and parameter column are kept with the design
    d = load_design("design/trolley.json")
    calls = []
    assert d.cached("x", lambda: calls.append(1) or 41) == 41
    assert d.cached("x", lambda: calls.append(1) or 42) == 41 and calls == [1]
    other = d.with_changes({"controller": {"lambda": 0.02}})
    assert other.cached("x", lambda: 7) == 7  # a derived design computes its own
    assert other == other.with_changes({}) and d.to_document() == load_design("design/trolley.json").to_document()


#: Changes that break the schema in the changed section, or add an unknown top-level key.
BAD_CHANGES = [{"controller": {"lambda": "x"}}, {"controller": {"gamma": [1.0]}}, {"controller": {"kind": "pid"}},
               {"controller": {"extra": 1}}, {"adaptation": {"M_g": [1, 2]}}, {"simulation": {"T": "long"}},
               {"simulation": {"x0": {"a": 1}}}, {"fuzzy": {"inputs": 3}}, {"cases": {"noise": {"snr_db": "x"}}},
               {"unknown_section": {}}, {"n": "two"}, {"name": 5}]


@pytest.mark.parametrize("changes", BAD_CHANGES, ids=range(len(BAD_CHANGES)))
def test_with_changes_refuses_what_the_full_schema_refuses_with_the_same_message(changes):
    design = load_design(DESIGNS / "trolley.json")
    doc = copy.deepcopy(design.document)
    for key, value in changes.items():  # the merge of Design.with_changes
        if isinstance(value, dict) and isinstance(doc.get(key), dict):
            doc[key].update(value)
        else:
            doc[key] = value
    with pytest.raises(DesignError) as full:
        parse_design(doc)
    with pytest.raises(DesignError) as changed:
        design.with_changes(changes)
    assert str(changed.value) == str(full.value)
