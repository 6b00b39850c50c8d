"""fuzzyhinf.simulate against an independent NumPy closed loop of spec §1–§6 (trolley, case A).

The reference (tests/reference_numpy.py) is written from the spec text and
reads only the design document: P0 (Lyapunov equation), the realisable K0′
(det(sI − A1 + K0Cᵀ)), the initial state, the rule grid and ξ, the
error-form observer, u_h, u_s, the L⁻¹(s) filters, both θ_g laws, Wang's
projection inside the right-hand side and the step projection after every
RK4 step.  Runs are short (T = 0.05 s, 500 steps) and every test design sets
``adaptation.g_regressor`` and ``adaptation.step_projection`` explicitly.
Increments (signal minus its initial value) are compared, relative to their
largest magnitude, so that a θ_g that moves by 1e-4 around 150 is really
checked.
"""
import copy
import json
from fractions import Fraction

import numpy as np
import pytest
from conftest import DESIGNS
from reference_numpy import Reference, lyapunov_P0, realisable_gain, rule_grid

import fuzzyhinf as fh

T, STEPS = 0.05, 500
LAWS = ("spec", "filtered_product")
RULES = ("f_norm", "g_norm", "g_eps", "f_step", "g_step_eps", "g_step_norm")
#: large γ, a small θ_f ball, a θ_g ball just outside θ_g(0) = 150·1 (|θ_g(0)| = 779.4) and ε = 140
ADVERSARIAL = {"controller": {"gamma": [1e5, 1e7]},
               "adaptation": {"M_f": 0.5, "M_g": 800, "epsilon": 140, "theta_g0": 150}}


def trolley_doc(g_regressor, step_projection, changes=None, xhat0=None) -> dict:
    doc = json.loads((DESIGNS / "trolley.json").read_text())
    doc["simulation"]["T"] = T
    doc["adaptation"].update(g_regressor=g_regressor, step_projection=step_projection)
    for section, values in (changes or {}).items():
        doc[section].update(copy.deepcopy(values))
    if xhat0 is not None:
        doc["simulation"]["xhat0"] = list(xhat0)
    return doc


def run_both(doc, sphere_tol=0.0):
    r = fh.simulate(fh.parse_design(doc), case="A")
    ref = Reference(doc, sphere_tol=sphere_tol)
    return r, ref, ref.run(STEPS)


def assert_increments_close(pkg, ref, what, upto=None, rtol=1e-9):
    pkg, ref = np.asarray(pkg)[:upto], np.asarray(ref)[:upto]
    scale = np.abs(ref - ref[0]).max()
    assert scale > 0, f"{what} does not move: the comparison would be trivial"
    err = np.abs(pkg - ref).max()
    assert err <= rtol * scale, (f"{what}: max |package − reference| = {err:.3g}, "
                                 f"{err / scale:.3g} of its range")


def assert_same_run(r, out, upto=None):
    for what, pkg, ref in (("y", r.y, out["y"]), ("u", r.u[:, 0], out["u"]), ("v", r.v, out["v"]),
                           ("theta_f", r.theta_f, out["theta_f"]), ("theta_g", r.theta_g, out["theta_g"])):
        assert_increments_close(pkg, ref, what, upto)


# --- the reference's own derivations against hand values ---------------------------------------
def test_reference_derivations_by_hand():
    # spec §5: printed K0 = (1, 2) -> det(sI − A1 + K0Cᵀ) = (s + 1)(s + 60) + 1002 = s² + 61 s + 1062
    np.testing.assert_allclose(realisable_gain([1000, 60], [1, 2]), [61, 1062], rtol=1e-13)
    # A1ᵀP + PA1 = −I with A1 = [[0, 1], [−1000, −60]]: (1,1) −2000 p12 = −1, (2,2) 2 p12 − 120 p22 = −1,
    # (1,2) p11 − 60 p12 − 1000 p22 = 0
    p12 = Fraction(1, 2000)
    p22 = (1 + 2 * p12) / 120
    p11 = 60 * p12 + 1000 * p22
    np.testing.assert_allclose(lyapunov_P0([1000, 60]), [[float(p11), float(p12)], [float(p12), float(p22)]],
                               rtol=1e-12)
    centres, widths = rule_grid(trolley_doc("spec", False)["fuzzy"]["inputs"])
    assert centres.shape == (27, 3) and tuple(centres[1]) == (0, -2, 0) and tuple(centres[9]) == (1, -2, -2)
    assert list(widths) == [0.5, 0.5, 0.5]


# --- the paper's numbers: nothing projects, both laws and both projection settings -------------
@pytest.mark.parametrize("step_projection", [False, True])
@pytest.mark.parametrize("law", LAWS)
def test_paper_trolley_matches_reference(law, step_projection):
    r, ref, out = run_both(trolley_doc(law, step_projection))
    assert not ref.fired  # θ stays far inside its bounds with the paper's γ
    assert_same_run(r, out)
    # the metrics of spec §9 from the reference's signals over the N + 1 grid points
    assert r.t.size == STEPS + 1
    assert r.MSE == pytest.approx(np.mean((1.0 - out["y"]) ** 2), rel=1e-9)
    assert r.MSEhat == pytest.approx(np.mean((1.0 - out["xhat1"]) ** 2), rel=1e-9)
    assert r.J1 == pytest.approx(1e-4 * np.sum(out["u"] ** 2), rel=1e-9)
    assert r.J2 == pytest.approx(1e-4 * np.sum(out["v"] ** 2), rel=1e-9)


def test_the_two_theta_g_laws_are_told_apart():
    # φ_g = L⁻¹(ξ v) and ξ_g'·v move θ_g differently by far more than the comparison's tolerance,
    # so a package that used the wrong law for a setting would fail the test above
    a = Reference(trolley_doc("spec", False)).run(STEPS)["theta_g"]
    b = Reference(trolley_doc("filtered_product", False)).run(STEPS)["theta_g"]
    assert np.abs(a - b).max() > 1e-3 * np.abs(a - a[0]).max()


# --- adversarial runs: every projection rule fires ---------------------------------------------
@pytest.mark.parametrize("law", LAWS)
def test_rhs_projection_rules_without_step_projection(law):
    # x̂1(0) = 2.5 > x1(0) = 2: θ_g first grows onto its sphere (norm rule), then falls to ε (ε rule)
    r, ref, out = run_both(trolley_doc(law, False, ADVERSARIAL, xhat0=(2.5, 1.2)))
    assert {"f_norm", "g_norm", "g_eps"} <= set(ref.fired)
    assert not {"f_step", "g_step_eps", "g_step_norm"} & set(ref.fired)
    assert_same_run(r, out)
    # without the step projection the bounds are only approximately kept (spec §6)
    assert np.linalg.norm(out["theta_g"], axis=1).max() > 800 * (1 + 1e-6)


def assert_bounds_on_every_grid_point(theta_f, theta_g, M_f, M_g, eps):
    assert np.linalg.norm(theta_f, axis=1).max() <= M_f * (1 + 1e-12)
    assert theta_g.min() >= eps * (1 - 1e-12)
    assert np.linalg.norm(theta_g, axis=1).max() <= M_g * (1 + 1e-12)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("case", ["g_sphere", "eps_and_f_sphere"])
def test_step_projection_matches_reference_until_the_sphere_is_met(law, case):
    """Every rule of §6 fires in one of the two runs before any decision is left to rounding.

    Once a step has put θ on a sphere, whether the norm rule fires at the next step's first RK4
    stage depends on the last bit of |θ|² (see test_step_projection_on_the_sphere_is_rounding_sensitive);
    the runs are compared up to that grid point.
    """
    changes = copy.deepcopy(ADVERSARIAL)
    if case == "g_sphere":
        xhat0, expected = (2.5, 1.2), {"g_norm", "g_step_norm"}
    else:
        changes["adaptation"]["M_g"] = 1e4
        xhat0, expected = (1.5, 1.2), {"g_eps", "g_step_eps", "f_norm", "f_step"}
    r, ref, out = run_both(trolley_doc(law, True, changes, xhat0=xhat0))
    k = ref.first_ambiguous
    assert k is not None and k > 10
    before = {rule for rule, step in ref.first_fired.items() if step < k}
    assert expected <= before, (ref.first_fired, k)
    assert_same_run(r, out, upto=k + 1)
    M_g = changes["adaptation"]["M_g"]
    for th_f, th_g in ((r.theta_f, r.theta_g), (out["theta_f"], out["theta_g"])):
        assert_bounds_on_every_grid_point(th_f, th_g, 0.5, M_g, 140)


@pytest.mark.parametrize("law", LAWS)
def test_step_projection_every_rule_fires_and_bounds_hold(law):
    r, ref, out = run_both(trolley_doc(law, True, ADVERSARIAL, xhat0=(2.5, 1.2)))
    assert set(RULES) <= set(ref.fired), dict(ref.fired)
    for th_f, th_g in ((r.theta_f, r.theta_g), (out["theta_f"], out["theta_g"])):
        assert_bounds_on_every_grid_point(th_f, th_g, 0.5, 800, 140)
    # the package's bounds are active, not merely respected: its retractions fired too
    assert np.linalg.norm(r.theta_f, axis=1).max() == pytest.approx(0.5, rel=1e-12)
    assert r.theta_g.min() == pytest.approx(140, rel=1e-12)
    assert np.linalg.norm(r.theta_g, axis=1).max() == pytest.approx(800, rel=1e-12)


def test_step_projection_on_the_sphere_is_rounding_sensitive():
    """Why the closed loop tests |θ|² ≥ M²(1 − 1e-12) when the step projection is on (spec §6 v2 gap).

    After a retraction θ lies on |θ| = M to rounding; the rule "|θ| ≥ M and the law points
    outward" is then decided by the last bit, and the θ_g retraction b + r·w is not radial, so the
    choice changes the next step at first order.  A 1-ulp change of x(0) moves θ_g by ~1e-3 of its
    range when the test is read literally, and by rounding only when it is |θ|² ≥ M²(1 − 1e-12).
    """
    def spread(sphere_tol):
        runs = []
        for x1 in (2.0, 2.0 + 4.4e-16):
            doc = trolley_doc("spec", True, ADVERSARIAL, xhat0=(2.5, 1.2))
            doc["simulation"]["x0"] = [x1, 1.3]
            runs.append(Reference(doc, sphere_tol=sphere_tol).run(STEPS)["theta_g"])
        return np.abs(runs[0] - runs[1]).max() / np.abs(runs[0] - runs[0][0]).max()

    assert spread(0.0) > 1e-5
    assert spread(1e-12) < 1e-12


@pytest.mark.parametrize("law", LAWS)
def test_step_projection_whole_run_matches_reference(law):
    doc = trolley_doc(law, True, ADVERSARIAL, xhat0=(2.5, 1.2))
    r, ref, out = run_both(doc, sphere_tol=1e-12)
    assert set(RULES) <= set(ref.fired)
    assert_same_run(r, out)
