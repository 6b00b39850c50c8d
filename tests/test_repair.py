"""Design repair (spec §12, issue 9 item 3): ``repair_design`` and ``check-spr --repair -o``.

The references are derived by hand for n = 2: with ``L(s) = s + α`` and
``det(sI − A2) = s² + a1 s + a2``, ``Re G(jω)`` has the numerator
``α a2 + (a1 − α) ω²``, so ``G`` is SPR iff ``a1 > α`` and ``a2 > 0``.  For the
trolley's realisable reading (``a1 = 1, a2 = 2, α = 20``) the nearest SPR pole
set in log-pole distance is then found by a brute-force scan written here.
"""
import json
import math

import numpy as np
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design
from fuzzyhinf.exact import as_rational
from fuzzyhinf.repair import log_pole_distance, repair_design


@pytest.fixture
def realisable_trolley(trolley_doc, write_doc):
    trolley_doc["controller"]["observer_convention"] = "realizable"
    return write_doc(trolley_doc, "trolley_realisable.json")


def _nearest_n2_distance(a1, a2, alpha):
    """Brute force: min log-pole distance from the roots of s² + a1 s + a2 to an SPR pair (a1' > α)."""
    r0, phi0 = math.sqrt(a2), math.acos(a1 / (2 * math.sqrt(a2)))  # complex start poles -r0 e^{±i phi0}
    a0 = math.log(r0)
    best = math.inf
    for phi in np.linspace(0.0, phi0, 20001):  # complex pair -r e^{±i phi}: needs 2 r cos(phi) > alpha
        u = math.log(alpha / (2 * math.cos(phi))) - a0
        best = min(best, 2 * (max(u, 0.0) ** 2 + (phi - phi0) ** 2))
    for x1 in np.linspace(math.log(alpha / 2), math.log(alpha), 20001):  # two real poles: r1 + r2 > alpha
        x2 = math.log(alpha - math.exp(x1)) if math.exp(x1) < alpha else -math.inf
        cost = (x1 - a0) ** 2 + (max(x2, a0) - a0) ** 2 + 2 * phi0 ** 2
        best = min(best, cost)
    return math.sqrt(best)


def test_log_pole_distance_by_hand():
    assert log_pole_distance([-1, -2], [-2, -1]) == pytest.approx(0.0, abs=1e-15)  # pairing ignores the order
    assert log_pole_distance([-1.0], [-math.e]) == pytest.approx(1.0)
    # -1 ± j = -√2 e^{±iπ/4}: against a double pole at -√2 each pole is a rotation by π/4
    assert log_pole_distance([-1 + 1j, -1 - 1j], [-math.sqrt(2)] * 2) == pytest.approx(math.pi / 4 * math.sqrt(2))
    assert log_pole_distance([-1.0], [-1.0], alpha=20, alpha_reference=10) == pytest.approx(math.log(2))


def test_repair_fixes_the_realisable_trolley(realisable_trolley):
    design = load_design(realisable_trolley)
    r = repair_design(design, kyp=False)
    assert r.status == "repaired" and r.varied == ("observer poles",)
    assert not r.check.spr and r.fixed_check.passed and r.fixed_check.spr
    ctl, ctl0 = r.fixed.document["controller"], design.document["controller"]
    a1, a2 = (as_rational(k) for k in ctl["K0"])
    assert ctl["observer_convention"] == "realizable"
    assert a1 > 20 and a2 > 0  # the hand-derived SPR condition, on the written rationals
    for key in ("K", "alpha", "lambda", "gamma", "observer_form"):
        assert ctl[key] == ctl0[key], key
    # the reported distance is that of the written gains, and near the brute-force optimum
    roots = np.roots([1.0, float(a1), float(a2)])
    d_written = math.sqrt(min(sum(abs(np.log(-p) - np.log(-q)) ** 2 for p, q in zip(roots, perm))
                              for perm in ([-0.5 + 1.3228757j, -0.5 - 1.3228757j],
                                           [-0.5 - 1.3228757j, -0.5 + 1.3228757j])))
    assert r.distance == pytest.approx(d_written, rel=1e-6)
    reference = _nearest_n2_distance(1.0, 2.0, 20.0)
    assert reference - 1e-6 <= r.distance <= reference * 1.002


def test_alpha_joins_only_when_asked_or_needed(realisable_trolley):
    design = load_design(realisable_trolley)
    r = repair_design(design, alpha=True, kyp=False)
    assert r.status == "repaired" and "alpha" in r.varied
    a1 = as_rational(r.fixed.document["controller"]["K0"][0])
    assert a1 > as_rational(r.fixed.document["controller"]["alpha"])  # the n = 2 condition with the new alpha
    assert r.distance < repair_design(design, alpha=False, kyp=False).distance  # one more freedom


def test_cli_repair_writes_a_passing_design(realisable_trolley, tmp_path, capsys):
    out = tmp_path / "fixed.json"
    assert main(["check-spr", str(realisable_trolley), "--repair", "-o", str(out), "--no-kyp"]) == 0
    text = capsys.readouterr().out
    assert "observer poles (-0.5-1.32288j, -0.5+1.32288j) ->" in text and "log-pole distance" in text
    assert text.rstrip().endswith("Verdict: PASS (SPR, A1 and A2 Hurwitz, error loop stable)")
    assert main(["check-spr", str(out), "--no-kyp"]) == 0
    assert json.loads(out.read_text())["controller"]["observer_convention"] == "realizable"


def test_cli_repair_leaves_a_passing_design_alone(tmp_path, capsys):
    out = tmp_path / "fixed.json"
    assert main(["check-spr", str(DESIGNS / "trolley.json"), "--repair", "-o", str(out), "--no-kyp"]) == 0
    assert "nothing to repair" in capsys.readouterr().out
    assert not out.exists()


def test_cli_repair_not_repairable_is_exit_1(third_doc, write_doc, tmp_path, capsys):
    third_doc["controller"]["observer_form"] = "error"  # unstable error loop with lambda = 4e-5 (spec §7)
    path = write_doc(third_doc)
    out = tmp_path / "fixed.json"
    assert main(["check-spr", str(path), "--repair", "-o", str(out), "--no-kyp"]) == 1
    assert "not repairable" in capsys.readouterr().out
    assert not out.exists()


def test_cli_repair_bad_input(realisable_trolley, tmp_path, capsys):
    refused(capsys, ["check-spr", str(realisable_trolley), "--repair"], "--output", "-o FIXED.json")
    refused(capsys, ["check-spr", str(realisable_trolley), "-o", str(tmp_path / "x.json")], "--output", "--repair")
    refused(capsys, ["check-spr", str(realisable_trolley), "--repair", "-o", str(realisable_trolley)],
            "--output", "input file")
    mine = tmp_path / "mine.json"
    mine.write_text("keep me")
    refused(capsys, ["check-spr", str(realisable_trolley), "--repair", "-o", str(mine)], "--output", "--force")
    assert mine.read_text() == "keep me"
    refused(capsys, ["check-spr", str(realisable_trolley), "--repair", "-o", str(tmp_path)], "--output", "folder")


@pytest.mark.parametrize("changes,needle", [
    ({"K": [-1000, 60]}, "A1 = A0 - B K^T is not Hurwitz"),  # s^2 + 60 s - 1000: the observer cannot fix K
    ({"K0": [1, 0], "observer_convention": "realizable"}, "pole is at s = 0"),
])
def test_refused_repairs_say_why(changes, needle):
    design = load_design(DESIGNS / "trolley.json").with_changes({"controller": changes})
    r = repair_design(design, kyp=False)
    assert r.status == "not repairable" and needle in r.reason and r.fixed is None
