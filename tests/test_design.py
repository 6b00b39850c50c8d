"""Design files: loading, exact reading, conversion, saving (spec §5, §10)."""
import json
import os

import numpy as np
import pytest
import sympy

from fuzzyhinf.design import (Design, DesignError, load_design, parse_design, save_design,
                              sensitivity_variant, to_json_number)
from conftest import DESIGNS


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
