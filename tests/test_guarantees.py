"""What a design really does and what is proved (issue #29, spec v4 §4, §16).

Effective tracking poles, the premises of the theorem with their status, placing the effective
poles, the universe metric, the competitor at the effective gain and the joint Clopper–Pearson
statement.  References are independent: NumPy written from the spec (a Kronecker-product Lyapunov
solve, the printed gain's conversion by ``numpy.poly``, the plants' f and g as formulas), hand values.
"""
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from reference_linear import companion, lyapunov, realisable
from scipy.stats import beta

from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "design"


# --- independent references written from the spec -----------------------------------------------------

def reference_effective(K, K0):
    P0 = lyapunov(companion(K), np.eye(len(K)))
    gain = P0 @ np.asarray(K0, float)
    return gain, np.linalg.eigvals(companion(np.asarray(K, float) + gain))


def sorted_c(z):
    return np.sort_complex(np.asarray(z, dtype=complex))


# --- 1. effective tracking poles ---------------------------------------------------------------------

@pytest.mark.parametrize("name,K,K0p,want", [
    ("trolley", (1000, 60), (1, 2), [-34.44 + 18.02j, -34.44 - 18.02j]),
    ("third_order", (600, 400, 100), (50, 300, 1500), [-368.09, -48.017, -1.0975]),
])
def test_effective_poles_against_numpy(name, K, K0p, want):
    from fuzzyhinf.checks import check_design

    check = check_design(load_design(DESIGNS / f"{name}.json"), kyp=False)
    gain, eigs = reference_effective(K, realisable(K, K0p))
    assert np.allclose(check.compensation_gain, gain, rtol=1e-9)
    assert np.allclose(sorted_c(check.effective_eigenvalues), sorted_c(eigs), rtol=1e-9)
    assert np.allclose(sorted_c(check.effective_eigenvalues), sorted_c(want), atol=5e-3)
    assert np.allclose(sorted_c(check.A1_eigenvalues), sorted_c(np.roots([1, *K[::-1]])), rtol=1e-9)
    if name == "trolley":
        assert np.allclose(check.compensation_gain, (511.2, 8.889), atol=1e-3)


def test_no_effective_poles_without_compensation():
    from fuzzyhinf.checks import check_design

    d = load_design(DESIGNS / "trolley.json").with_changes({"controller": {"compensation": False}})
    c = check_design(d, kyp=False)
    assert c.effective_eigenvalues is None and c.compensation_gain is None
    assert c.to_dict()["effective_poles"] is None


# --- 2. premises ---------------------------------------------------------------------------------------

def _premises(name):
    from fuzzyhinf.checks import check_design

    return {p.key: p for p in check_design(load_design(DESIGNS / f"{name}.json"), kyp=False).premises}


def test_trolley_premises_and_theta_g_star():
    p = _premises("trolley")
    assert [p[k].status for k in ("a", "b")] == ["proved", "proved"] and p["a"].holds and p["b"].holds
    assert p["loop"].status == "checked numerically" and p["loop"].holds
    assert p["c"].status == p["e"].status == "not checkable before a run"
    assert p["f"].status == "not covered" and p["f"].holds is False  # n = 2: the direct realisation
    assert p["g"].holds is True                                       # error form
    assert p["d"].status == "estimated" and p["d"].holds is False and p["d"].warning
    # g = f/m = 200 at every one of the 27 rule centres: |θ*_g| = 200·√27
    assert f"|θ*_g| ≈ {200 * math.sqrt(27):.4g} exceeds M_g = 1000" in p["d"].detail
    # f = −(k/m) x1 − (f/m) x2 + (k/m) u at the centres x1 ∈ {0,1,2}, x2, u ∈ {−2,0,2}
    f_star = [-10 * a - 200 * b + 10 * c for a, b, c in itertools.product((0, 1, 2), (-2, 0, 2), (-2, 0, 2))]
    assert f"|θ*_f| ≈ {np.linalg.norm(f_star):.4g}" in p["d"].detail


def test_third_order_premises():
    p = _premises("third_order")
    assert p["d"].holds is True and not p["d"].warning
    assert p["g"].status == "not covered" and "separation" in p["g"].detail  # model form
    from fuzzyhinf.premises import ideal_consequents

    d = load_design(DESIGNS / "third_order.json")
    tf, tg = ideal_consequents(d)
    centres = list(itertools.product(*[fi.centres for fi in d.fuzzy_inputs]))
    # spec §10 stand-in: f = −x1 − 2x2 − 3x3 + 0.5 sin(x1 x2) + (1 + 0.2 cos x1) u, g = 1 + 0.5/(1 + x1² + u²)
    f_ref = [-a - 2 * b - 3 * c + 0.5 * math.sin(a * b) + (1 + 0.2 * math.cos(a)) * u for a, b, c, u in centres]
    g_ref = [1 + 0.5 / (1 + a * a + u * u) for a, b, c, u in centres]
    assert np.allclose(tf, f_ref, rtol=1e-12) and np.allclose(tg, g_ref, rtol=1e-12)


def test_competitor_premises_do_not_estimate_theta_star():
    p = _premises("trolley_competitor_tuned")
    assert p["d"].status == "not covered" and p["d"].holds is None


# --- the CLI: check-spr ---------------------------------------------------------------------------------

def test_check_spr_trolley_prints_effective_poles_and_warns(capsys):
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--no-kyp"]) == 0  # a warning, not a failure
    out = capsys.readouterr().out
    assert "-30-10j, -30+10j" in out and "-34.4447-18.0213j, -34.4447+18.0213j" in out
    assert "P0 K0 = (511.203, 8.88935)" in out
    assert "Warnings (premise estimates, not failures)" in out and "|θ*_g| ≈ 1039 exceeds M_g = 1000" in out


def test_check_spr_third_order_json_holds_effective_poles(capsys):
    assert main(["check-spr", str(DESIGNS / "third_order.json"), "--json", "--no-kyp"]) == 0
    d = json.loads(capsys.readouterr().out)
    eff = sorted(complex(*z).real for z in d["effective_poles"])
    assert np.allclose(eff, [-368.09, -48.02, -1.098], atol=6e-3)
    assert [p["key"] for p in d["premises"]] == ["a", "a-kyp", "b", "loop", "c", "d", "e", "f", "g", "h"]
    assert d["sampled_data"] is None and d["warnings"] == []


def test_check_spr_markdown(capsys):
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--markdown", "--no-kyp"]) == 0
    md = capsys.readouterr().out
    assert "| effective, A0 − B(K + P0K0)ᵀ | -34.4447-18.0213j, -34.4447+18.0213j |" in md
    assert "| (d) " in md and "**warning**" in md and "**Verdict: PASS**" in md
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--markdown", "--json"]) == 2


# --- design place --effective ---------------------------------------------------------------------------

def test_effective_feedback_gain_round_trip_and_independent_poles():
    from fuzzyhinf.placement import effective_feedback_gain

    K0 = realisable((1000, 60), (1, 2))
    target = [-34.444675 + 18.0212938162j, -34.444675 - 18.0212938162j]
    K = effective_feedback_gain(target, K0)
    assert np.allclose(K, (1000, 60), rtol=1e-8)  # of the two roots, the one nearest the targets
    K = effective_feedback_gain([-40, -90], K0)
    assert np.allclose(sorted_c(reference_effective(K, K0)[1]), [-90, -40], rtol=1e-8)


def test_effective_poles_n1_by_hand():
    """n = 1: k + K0/(2k) = k_eff, reachable iff k_eff ≥ √(2 K0); the larger root is nearer the target."""
    from fuzzyhinf.placement import PlacementError, effective_feedback_gain

    K = effective_feedback_gain([-11], [50])
    assert K[0] == pytest.approx((11 + math.sqrt(121 - 100)) / 2, rel=1e-10)
    with pytest.raises(PlacementError, match=r"-sqrt\(2 K0\) = -10"):
        effective_feedback_gain([-9.9], [50])


def test_design_place_effective_cli(tmp_path, capsys):
    out = tmp_path / "p.json"
    assert main(["design", "place", str(DESIGNS / "trolley.json"), "--effective", "--poles", "-40", "-90",
                 "--spr-observer", "60", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "effective (A0 - B (K + P0 K0)^T) -90, -40" in text
    d = load_design(out)
    assert np.allclose(sorted_c(reference_effective(d.K_array, d.observer_gain_array)[1]), [-90, -40], rtol=1e-8)
    assert "effective tracking poles" in d.document["description"]
    # n = 2, Q0 = I: the effective poles' sum must be below −√(2 K0[1]) = −√2400 ≈ −48.99 for K0 = (80, 1200)
    assert main(["design", "place", str(DESIGNS / "trolley.json"), "--effective", "--poles", "-20", "-20",
                 "--spr-observer", "60", "-o", str(tmp_path / "q.json")]) == 2
    err = capsys.readouterr().err
    assert "--poles" in err and "-48.9898" in err and not (tmp_path / "q.json").exists()


# --- universes (premise (c)) ----------------------------------------------------------------------------

def test_universe_excursions_by_hand():
    from fuzzyhinf.universes import universe_excursions

    z = np.array([[0.0, 0.5], [1.5, -3.0], [3.0, 0.0], [-0.5, 1.0]])  # 4 grid points, universes [0, 2], [-1, 1]
    u = universe_excursions(z, [0, -1], [2, 1], ["a", "b"])
    assert u["a"] == {"range": [0.0, 2.0], "fraction_outside": 0.5, "largest_excursion": 1.0, "value": 3.0}
    assert u["b"] == {"range": [-1.0, 1.0], "fraction_outside": 0.25, "largest_excursion": 2.0, "value": -3.0}
    inside = universe_excursions(np.zeros((3, 1)), [0], [1], ["c"])["c"]  # the closed universe: 0 is inside
    assert inside["fraction_outside"] == 0 and inside["largest_excursion"] == 0 and inside["value"] is None


def test_simulate_third_order_reports_time_outside(capsys):
    assert main(["simulate", str(DESIGNS / "third_order.json"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    u = s["universes"]
    assert list(u) == ["xhat1", "xhat2", "xhat3", "u"]
    assert u["xhat3"]["fraction_outside"] > 0 and u["u"]["fraction_outside"] > 0
    assert u["xhat3"]["value"] < -60 and u["u"]["value"] < -90  # x̂3 reaches −68 on [−1, 1], u −93 on [0, 2]


# --- compare --competitor-gain effective -------------------------------------------------------------------

def test_competitor_at_the_effective_gain():
    from fuzzyhinf.comparison import competitor_of

    d = load_design(DESIGNS / "trolley.json")
    gain, _ = reference_effective((1000, 60), realisable((1000, 60), (1, 2)))
    twin = competitor_of(d, "effective")
    assert twin.kind == "oiaftsfc" and np.allclose(twin.K_array, np.array([1000, 60]) + gain, rtol=1e-12)
    assert competitor_of(d).K == d.K  # the default stays the paper's


def test_compare_competitor_gain_cli(capsys):
    args = ["compare", str(DESIGNS / "trolley.json"), "--cases", "A", "--T", "0.05", "--no-progress"]
    assert main([*args, "--competitor-gain", "effective", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["competitor_gain"] == "effective" and data["rows"][0]["paper_claim"] is None
    assert main([*args, "--competitor-gain", "effective", "--rival", str(DESIGNS / "trolley_competitor_tuned.json")]) == 2
    assert "--competitor-gain" in capsys.readouterr().err


# --- the joint Clopper–Pearson statement (item 5) -----------------------------------------------------------

def test_joint_statement_union_bound():
    from fuzzyhinf.joint_bound import joint_statement

    results = {"A": {"runs": 100, "violations": 0}, "B": {"runs": 100, "violations": 3},
               "C": {"runs": 50, "violations": 1}}
    j = joint_statement(results, 0.95)
    assert j["joint_confidence"] == pytest.approx(1 - 3 * 0.05)
    c = 1 - 0.05 / 3
    assert j["per_case_confidence_for_joint"] == pytest.approx(c)
    assert j["p_upper_for_joint"]["A"] == pytest.approx(1 - (1 - c) ** (1 / 100), rel=1e-9)
    assert j["p_upper_for_joint"]["B"] == pytest.approx(beta.ppf(c, 4, 97), rel=1e-9)
    assert j["p_upper_for_joint"]["C"] == pytest.approx(beta.ppf(c, 2, 49), rel=1e-9)


def test_tuning_seed_warning():
    from fuzzyhinf.joint_bound import tuning_seed_warning

    doc = json.loads((DESIGNS / "trolley_tuned.json").read_text())
    assert doc["tuning"]["seed"] == 0
    assert "the certifying seed is the tuning seed" in tuning_seed_warning(doc, 0, 10)
    assert "run 3 uses the tuning seed" in tuning_seed_warning({"tuning": {"seed": 7}}, 4, 10)
    assert tuning_seed_warning(doc, 1, 10) is None
    assert tuning_seed_warning(json.loads((DESIGNS / "trolley.json").read_text()), 0, 10) is None


# --- docs/guarantees.md holds what docs/guarantees_table.py prints -------------------------------------------

def test_guarantees_page_table_is_current(monkeypatch):
    import importlib.util
    import re

    monkeypatch.chdir(ROOT)
    spec = importlib.util.spec_from_file_location("guarantees_table", ROOT / "docs" / "guarantees_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    page = (ROOT / "docs" / "guarantees.md").read_text(encoding="utf-8")
    quoted = re.search(r"<!-- table of: docs/guarantees_table.py -->\n(.*?)<!-- end of table -->", page, re.S)
    assert quoted and quoted.group(1).strip() == module.table(), "run python docs/guarantees_table.py"
