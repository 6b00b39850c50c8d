"""Scenarios of spec §8: parsing, components, sampling, case G."""
import casadi as ca
import numpy as np
import pytest
import sympy

from fuzzyhinf.design import DesignError, load_design, parse_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.scenarios import (
    DeadZone,
    MeasurementNoise,
    PulseDisturbance,
    SineDisturbance,
    build_scenario,
    noise_standard_deviation,
    parse_case,
)


@pytest.fixture(scope="module")
def trolley():
    return load_design("design/trolley.json")


def test_parse_case_spellings():
    assert parse_case("A") == ("A",)
    assert parse_case("D+F") == ("D", "F")
    assert parse_case(["F", "D"]) == ("D", "F")
    assert parse_case("df") == ("D", "F")
    assert parse_case("A+B") == ("B",)
    for bad in ["Z", "", "D+K", ["D", "X"]]:
        with pytest.raises(OptionError) as exc:
            parse_case(bad)
        assert exc.value.field == "case"


def test_missing_section_takes_the_spec_default_and_h_without_one_names_it(trolley):
    # a section the design leaves out takes the spec §8 default of its plant (the trolley: 40 dB);
    # saturation (H) has none, so asking for H without cases.saturation names the section
    doc = trolley.to_document()
    del doc["cases"]["noise"], doc["cases"]["saturation"]
    d = parse_design(doc)
    assert build_scenario(d, "D+F").noise == MeasurementNoise(40.0)
    with pytest.raises(DesignError) as exc:
        build_scenario(d, "D+H")
    assert exc.value.field == "cases.saturation"


def _eval(expr_fun, values):
    t = ca.SX.sym("t")
    f = ca.Function("f", [t], [expr_fun(t)])
    return [float(f(v)) for v in values]


def test_pulse_interval_is_closed():
    p = PulseDisturbance(1.0, 0.3, 0.6)
    assert _eval(p.expression, [0.3, 0.45, 0.6]) == [1.0, 1.0, 1.0]
    assert _eval(p.expression, [0.3 - 1e-12, 0.6 + 1e-12, 0.0, 1.0]) == [0.0, 0.0, 0.0, 0.0]


def test_sine_is_in_rad_per_s(trolley):
    s = build_scenario(trolley, "B")
    vals = _eval(s.disturbance, [0.1, 0.25])
    np.testing.assert_allclose(vals, [3 * np.sin(20 * 0.1), 3 * np.sin(20 * 0.25)], rtol=1e-14)
    assert isinstance(s.components[0], SineDisturbance)


def test_dead_zone_and_slope_at_breakpoints():
    dz = DeadZone(m_r=0.4, m_l=0.3, b_r=0.5, b_l=-0.9)
    f = dz.function()
    cases = {  # u: (D(u), D'(u)) by hand
        0.5: (0.0, 0.4), -0.9: (0.0, 0.3), 0.0: (0.0, 0.0), 0.49: (0.0, 0.0), -0.89: (0.0, 0.0),
        1.5: (0.4, 0.4), -1.9: (-0.3, 0.3),
    }
    for u, (D, dD) in cases.items():
        out = f(u)
        assert float(out[0]) == pytest.approx(D, abs=1e-15), u
        assert float(out[1]) == dD, u
    with pytest.raises(DesignError):
        DeadZone(0.4, 0.4, -1.0, 1.0)


def test_dead_zone_actuator_replaces_u_and_scales_derivatives(trolley):
    s = build_scenario(trolley, "F")
    ub = ca.SX.sym("ub", 2)
    v = ca.SX.sym("v")
    up, vp = s.actuator(ub, v)
    f = ca.Function("a", [ub, v], [up, vp])
    up_val, vp_val = f([1.5, 2.0], 3.0)
    np.testing.assert_allclose(np.array(up_val).ravel(), [0.4 * (1.5 - 0.5), 0.4 * 2.0])
    assert float(vp_val) == pytest.approx(0.4 * 3.0)
    up_val, vp_val = f([0.0, 2.0], 3.0)
    np.testing.assert_allclose(np.array(up_val).ravel(), [0.0, 0.0])
    assert float(vp_val) == 0.0


def test_noise_power_definition():
    yd = np.ones(1001)
    assert noise_standard_deviation(40, yd) == pytest.approx(0.01, rel=1e-14)
    yd2 = 2 * np.ones(11)
    assert noise_standard_deviation(20, yd2) == pytest.approx(np.sqrt(4 / 100))


def test_sampling_seeded_and_composable(trolley):
    d = build_scenario(trolley, "D")
    de = build_scenario(trolley, "D+E")
    yd = np.ones(20001)
    n1, a1 = d.sample(np.random.default_rng(3), 20000, yd)
    n2, a2 = de.sample(np.random.default_rng(3), 20000, yd)
    np.testing.assert_array_equal(n1, n2)  # adding the data loss does not shift the noise stream
    assert (a1 == 1).all()
    assert abs(a2.mean() - 0.65) < 0.02
    assert abs(n1.std() - 0.01) < 0.0005
    n3, _ = d.sample(np.random.default_rng(4), 20000, yd)
    assert not np.array_equal(n1, n3)


def test_data_loss_options(trolley):
    s = build_scenario(trolley, "E")
    assert s.on_loss == "hold"
    assert build_scenario(trolley, "E", on_loss="zero").on_loss == "zero"
    with pytest.raises(OptionError):
        build_scenario(trolley, "E", on_loss="drop")


def test_case_g_scales_as_written(trolley):
    g = build_scenario(trolley, "G").apply_to_design(trolley)
    r = sympy.Rational
    assert g.K == (900, 54)
    assert g.K0_written == (r(9, 10), r(9, 5))
    assert g.gamma == (r(9, 10), r(9, 5))
    assert g.alpha == 18 and g.lam == r(9, 1000)
    # the lowered printed K0 is converted with the lowered K: det(sI - A1 + K0 C^T)
    s = sympy.Symbol("s")
    A = sympy.Matrix([[-r(9, 10), 1], [-900 - r(9, 5), -54]])
    coeffs = sympy.Poly((s * sympy.eye(2) - A).det(), s).all_coeffs()
    assert g.observer_gain == tuple(coeffs[1:])
    assert build_scenario(trolley, "A").apply_to_design(trolley) is trolley


def test_case_values_and_arrival_probability_are_not_part_of_the_key(trolley):
    # spec §13: one compiled step serves every disturbance, dead-zone, saturation and backlash value
    # and every arrival probability; which blocks are present is structure
    other = trolley.with_changes({"cases": {"sine_disturbance": {"amplitude": 0.5, "omega": 10},
                                            "pulse_disturbance": {"amplitude": 4, "end": 0.9},
                                            "data_loss": {"arrival_probability": 0.3},
                                            "dead_zone": {"b_r": 0.7, "m_l": 0.2},
                                            "saturation": {"u_max": 0.9}, "backlash": {"h": 0.3}}})
    for case in ("B+C+E", "F+H+I"):
        assert build_scenario(trolley, case).key() == build_scenario(other, case).key()
    assert build_scenario(trolley, "B").key() != build_scenario(trolley, "C").key()
    a, b = build_scenario(trolley, "B+C+E"), build_scenario(other, "B+C+E")
    assert a.value_names() == ("sine_disturbance.amplitude", "sine_disturbance.omega",
                               "pulse_disturbance.amplitude", "pulse_disturbance.start", "pulse_disturbance.end")
    assert b.values() == (0.5, 10.0, 4.0, 0.3, 0.9)
    f = build_scenario(other, "F+H+I")
    assert f.value_names() == ("dead_zone.m_r", "dead_zone.m_l", "dead_zone.b_r", "dead_zone.b_l",
                               "saturation.u_min", "saturation.u_max", "backlash.h")
    assert f.values() == (0.4, 0.2, 0.7, -0.9, -0.6, 0.9, 0.3)
    twice = build_scenario(trolley, "B") + build_scenario(other, "B")
    assert twice.value_names() == ("sine_disturbance.amplitude", "sine_disturbance.omega",
                                   "sine_disturbance[1].amplitude", "sine_disturbance[1].omega")
    moved = a.with_values([7.0, 1.0, 8.0, 0.1, 0.2])
    assert moved.values() == (7.0, 1.0, 8.0, 0.1, 0.2) and moved.key() == a.key() and moved.letters == a.letters
