"""Interval type-2 antecedents (spec §3.1, issue 19 items 3–4): ξ against PyIT2FLS, hand values, the
degenerate footprint (type-1 bit for bit), ξ ≥ 0 and Σξ = 1 everywhere, the design fields and the loop.

The independent reference is PyIT2FLS (Haghrah & Ghaemi; a test-only dependency of the ``dev``
extra).  What it provides and what these tests take from it: the interval sets
``IT2FS_Gaussian_UncertStd`` (uncertain width) and ``IT2FS_Gaussian_UncertMean`` (uncertain centre),
their upper and lower membership functions, the product t-norm, the rule evaluation of ``IT2TSK``
(each rule's firing interval [f̲_l, f̄_l] = products over the inputs), and the type reducers
``NT_algorithm`` (Nie–Tan) and ``BMM_algorithm`` (weights m on the lower, n on the upper normalised
firing).  What it does not provide: the fuzzy basis ξ itself — its reducers return the crisp output
Σ_l y_l ξ_l — so ξ_l is read off as the output of a TSK system whose consequent is 1 in rule l and 0
elsewhere (one output per rule).  ``IT2TSK.evaluate`` passes the reducer's result through ``crisp``,
which expects an interval, so the reducer is wrapped to return ``(y, y)``.  PyIT2FLS writes a
Gaussian as exp(−(x − c)²/(2σ²)); the spec's exp(−((x − c)/δ)²) is σ = δ/√2.
"""
import functools
import itertools
import json
import math

import numpy as np
import pytest
from conftest import DESIGNS, refused
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzyhinf import fuzzy
from fuzzyhinf.design import DesignError, Footprint, FuzzyInput, load_design, parse_design
from fuzzyhinf.errors import OptionError

#: The shipped designs with fuzzy systems (the baselines of spec §15 have none).
SHIPPED = sorted(p.stem for p in DESIGNS.glob("*.json")
                 if json.loads(p.read_text())["controller"].get("kind", "ohinf") in ("ohinf", "oiaftsfc"))
SQRT2 = math.sqrt(2.0)


# --- the PyIT2FLS reference ----------------------------------------------------------------

@pytest.fixture(scope="module")
def pyit2fls():
    """PyIT2FLS, for the reference comparison only (in the dev extra: CI has it); the field validation,
    the hand values and the simulations below run without it."""
    return pytest.importorskip("pyit2fls")


def _pyit2fls_set(pyit2fls, domain, centre, fi):
    """The IT2FS of one set of an input with a footprint (σ = δ/√2)."""
    if fi.fou.kind == "width":
        lo, hi = fi.fou.lower / SQRT2, fi.fou.upper / SQRT2  # UncertStd: centre ± spread/2 of σ
        return pyit2fls.IT2FS_Gaussian_UncertStd(domain, [centre, (lo + hi) / 2, hi - lo, 1.0])
    # UncertMean: the mean in [c − spread/2, c + spread/2]: spread/2 = Δ
    return pyit2fls.IT2FS_Gaussian_UncertMean(domain, [centre, 2 * fi.fou.spread, fi.width / SQRT2, 1.0])


def pyit2fls_xi(pyit2fls, inputs, z, reduction="nie_tan", eta=0.5):
    """ξ(z) by PyIT2FLS: an IT2 TSK system with rule l's consequent the unit vector e_l."""
    names = [f"z{j}" for j in range(len(inputs))]
    sets = [[_pyit2fls_set(pyit2fls, np.linspace(fi.lo - 1, fi.hi + 1, 3), c, fi) for c in fuzzy.set_centres(fi)]
            for fi in inputs]
    tsk = pyit2fls.IT2TSK(pyit2fls.product_t_norm, pyit2fls.max_s_norm)
    for name in names:
        tsk.add_input_variable(name)
    rules = list(itertools.product(*sets))
    outputs = [f"xi{l}" for l in range(len(rules))]
    for out in outputs:
        tsk.add_output_variable(out)
    for l, antecedent in enumerate(rules):
        consequent = [(out, {"const": float(k == l), **{name: 0.0 for name in names}})
                      for k, out in enumerate(outputs)]
        tsk.add_rule(list(zip(names, antecedent)), consequent)
    if reduction == "nie_tan":
        reducer = pyit2fls.NT_algorithm
    else:
        reducer = functools.partial(pyit2fls.BMM_algorithm, params=[eta, 1.0 - eta])
    tsk.algorithm = lambda intervals: (reducer(intervals),) * 2  # crisp() takes an interval
    result = tsk.evaluate({name: float(v) for name, v in zip(names, z)})
    return np.array([result[out] for out in outputs])


def with_footprints(inputs, kinds, scale=1.0):
    """The partition with a footprint on every input: kind "width" δ·(0.8, 1.25)·scale, kind "mean"
    Δ = 0.2·δ·scale, a kind per input from ``kinds`` (cycled)."""
    out = []
    for fi, kind in zip(inputs, itertools.cycle(kinds)):
        fou = (Footprint("width", lower=0.8 * fi.width * scale, upper=1.25 * fi.width * scale) if kind == "width"
               else Footprint("mean", spread=0.2 * fi.width * scale))
        out.append(FuzzyInput(fi.name, fi.lo, fi.hi, fi.sets, fi.width, fou))
    return tuple(out)


def universe_points(inputs, count, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([fi.lo for fi in inputs])
    hi = np.array([fi.hi for fi in inputs])
    return lo + (hi - lo) * rng.random((count, len(inputs)))


def partitions_of_shipped_designs():
    """(id, partition) for every shipped design: its own footprints when it is interval type-2, else
    its type-1 partition with widths, means and a mix of both."""
    out = []
    for name in SHIPPED:
        d = load_design(DESIGNS / f"{name}.json")
        if d.interval_type2:
            out.append((f"{name}", d.fuzzy_inputs))
            continue
        for kinds in (("width",), ("mean",), ("width", "mean")):
            out.append((f"{name}-{'+'.join(kinds)}", with_footprints(d.fuzzy_inputs, kinds)))
    return out


PARTITIONS = partitions_of_shipped_designs()


@pytest.mark.parametrize("label, inputs", PARTITIONS, ids=[p[0] for p in PARTITIONS])
def test_nie_tan_and_bmm_against_pyit2fls_on_the_universes(pyit2fls, label, inputs):
    points = universe_points(inputs, 4 if len(inputs) > 3 else 6, seed=sum(map(ord, label)))
    for reduction, eta in (("nie_tan", 0.5), ("bmm", 0.5), ("bmm", 0.2)):
        ours = fuzzy.evaluate_basis(inputs, points, reduction, eta)
        for z, xi in zip(points, ours):
            ref = pyit2fls_xi(pyit2fls, inputs, z, reduction, eta)
            assert np.max(np.abs(xi - ref)) <= 1e-12, (label, reduction, eta, z)


def test_the_reference_sees_what_it_should(pyit2fls):
    # a check of the reference itself: one set per input is a single rule (ξ = 1), and with
    # identical lower and upper memberships PyIT2FLS's Nie–Tan is the type-1 ξ
    one = (FuzzyInput("a", 0, 1, 1, 0.5, Footprint("width", lower=0.3, upper=0.6)),)
    assert pyit2fls_xi(pyit2fls, one, [0.2]) == pytest.approx([1.0])
    grid = (FuzzyInput("a", 0, 1, 2, 0.5, Footprint("mean", spread=0.0)),
            FuzzyInput("b", -1, 1, 3, 0.4, Footprint("mean", spread=0.0)))
    z = np.array([0.3, -0.2])
    t1 = fuzzy.evaluate_basis(tuple(FuzzyInput(f.name, f.lo, f.hi, f.sets, f.width) for f in grid), z)
    np.testing.assert_allclose(pyit2fls_xi(pyit2fls, grid, z), t1, rtol=0, atol=1e-13)


# --- hand values ----------------------------------------------------------------------------

# Two rules: one input, sets at 0 and 1 (range [0, 1], 2 sets).  Kind "width", δ_lo = 0.5,
# δ_hi = 1, at z = 0.25: f̲ = (e^−0.25, e^−2.25), f̄ = (e^−0.0625, e^−0.5625); Nie–Tan
# ξ_l = (f̲_l + f̄_l)/Σ(f̲ + f̄), BMM (η = 0.3) ξ_l = 0.3 f̲_l/Σf̲ + 0.7 f̄_l/Σf̄; digits from mpmath.
WIDTH_NT = [0.71789788281446567, 0.28210211718553433]
WIDTH_BMM = [0.69996065523466293, 0.30003934476533707]
# Kind "mean", δ = 0.5, Δ = 0.1, at z = 0.05 (inside [c − Δ, c + Δ] of the first set):
# f̄ = (1, e^−(0.85/0.5)²) = (1, e^−2.89), f̲ = (e^−(0.15/0.5)², e^−(1.05/0.5)²) = (e^−0.09, e^−4.41)
MEAN_NT = [0.96582092645113835, 0.03417907354886165]
MEAN_BMM = [0.95920732159415712, 0.040792678405842878]


@pytest.mark.parametrize("fou, z, nt, bmm", [
    (Footprint("width", lower=0.5, upper=1.0), 0.25, WIDTH_NT, WIDTH_BMM),
    (Footprint("mean", spread=0.1), 0.05, MEAN_NT, MEAN_BMM)])
def test_two_rule_example_by_hand(fou, z, nt, bmm):
    inputs = (FuzzyInput("z", 0.0, 1.0, 2, 0.5, fou),)
    np.testing.assert_allclose(fuzzy.evaluate_basis(inputs, [z], "nie_tan"), nt, rtol=1e-14, atol=0)
    np.testing.assert_allclose(fuzzy.evaluate_basis(inputs, [z], "bmm", 0.3), bmm, rtol=1e-14, atol=0)
    # η = 1 and η = 0 are the type-1 systems of the lower and of the upper memberships
    lower, upper = fuzzy.membership_bounds(inputs[0], [z])
    np.testing.assert_allclose(fuzzy.evaluate_basis(inputs, [z], "bmm", 1.0), lower[0] / lower.sum(), rtol=1e-15)
    np.testing.assert_allclose(fuzzy.evaluate_basis(inputs, [z], "bmm", 0.0), upper[0] / upper.sum(), rtol=1e-15)


def test_membership_bounds_by_hand():
    fi = FuzzyInput("z", -1.0, 1.0, 3, 0.5, Footprint("mean", spread=0.2))
    lower, upper = fuzzy.membership_bounds(fi, [0.1, 0.9])
    # centres −1, 0, 1; at z = 0.1: |z − c| = 1.1, 0.1, 0.9
    np.testing.assert_allclose(upper[0], [math.exp(-(0.9 / 0.5) ** 2), 1.0, math.exp(-(0.7 / 0.5) ** 2)], rtol=1e-15)
    np.testing.assert_allclose(lower[0], [math.exp(-(1.3 / 0.5) ** 2), math.exp(-(0.3 / 0.5) ** 2),
                                          math.exp(-(1.1 / 0.5) ** 2)], rtol=1e-15)
    assert (lower <= upper).all()


# --- the degenerate footprint is the type-1 system ---------------------------------------------

def degenerate(inputs, kind):
    fou = lambda fi: Footprint("width", lower=fi.width, upper=fi.width) if kind == "width" \
        else Footprint("mean", spread=0.0)  # noqa: E731
    return tuple(FuzzyInput(fi.name, fi.lo, fi.hi, fi.sets, fi.width, fou(fi)) for fi in inputs)


@pytest.mark.parametrize("name", ["trolley", "third_order", "rate_actuator"])
@pytest.mark.parametrize("kind", ["width", "mean"])
def test_degenerate_footprint_gives_the_type1_basis_bit_for_bit(name, kind):
    inputs = load_design(DESIGNS / f"{name}.json").fuzzy_inputs
    rng = np.random.default_rng(3)
    Z = np.vstack([universe_points(inputs, 40, 5), rng.normal(scale=50.0, size=(10, len(inputs))),
                   np.full((1, len(inputs)), 1e6)])
    t1 = fuzzy.evaluate_basis(inputs, Z)
    it2 = degenerate(inputs, kind)
    assert np.array_equal(fuzzy.evaluate_basis(it2, Z, "nie_tan"), t1)  # the spec asks: bit for bit
    for eta in (0.5, 0.37, 1.0):  # the spec asks to rounding; this form gives it bit for bit too
        assert np.array_equal(fuzzy.evaluate_basis(it2, Z, "bmm", eta), t1)


def it2_document(doc, fou, reduction="nie_tan", eta=None):
    doc = json.loads(json.dumps(doc))
    doc["fuzzy"]["type"] = "interval_type2"
    doc["fuzzy"]["type_reduction"] = reduction
    if eta is not None:
        doc["fuzzy"]["bmm_weight"] = eta
    for item in doc["fuzzy"]["inputs"]:
        item["fou"] = fou(item) if callable(fou) else dict(fou)
    return doc


@pytest.fixture(scope="module")
def trolley_short():
    return load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.03}})


@pytest.mark.parametrize("compile_", [False, True])
def test_degenerate_footprint_gives_the_type1_run_bit_for_bit(trolley_short, compile_):
    from fuzzyhinf import simulate
    t1 = simulate(trolley_short, "D", seed=4, compile=compile_)
    doc = trolley_short.to_document()
    for fou, reduction in ((lambda item: {"kind": "width", "lower": item["width"], "upper": item["width"]},
                            "nie_tan"), ({"kind": "mean", "spread": 0}, "bmm")):
        run = simulate(parse_design(it2_document(doc, fou, reduction, eta=0.3)), "D", seed=4, compile=compile_)
        for key in ("y", "x", "xhat", "u", "v", "fhat", "ghat", "theta_f", "theta_g"):
            assert np.array_equal(getattr(run, key), getattr(t1, key)), key
    # and a real footprint does change the run
    wide = simulate(parse_design(it2_document(doc, {"kind": "width", "lower": 0.3, "upper": 0.8})), "D", seed=4,
                    compile=compile_)
    assert not np.array_equal(wide.fhat, t1.fhat)


# --- ξ ≥ 0 and Σξ = 1 for any footprint, far outside the universes too -------------------------

@functools.cache
def symbolic_basis(kinds: tuple, reduction: str):
    """ξ(z, footprints, η) with the footprints and η as inputs (run-time values, as in the closed loop)
    over a 3×2×3 grid: centres (0, 1, 2), (−1, 1), (−2, 0, 2), width δ per input an input too."""
    import casadi as ca
    sets, centres = (3, 2, 3), ([0, 1, 2], [-1, 1], [-2, 0, 2])
    inputs = tuple(FuzzyInput(f"z{j}", c[0], c[-1], q, 1.0, Footprint(k, 1.0, 1.0, 0.0))
                   for j, (q, c, k) in enumerate(zip(sets, centres, kinds)))
    z, fp, delta, eta = ca.SX.sym("z", 3), ca.SX.sym("fp", 3, 2), ca.SX.sym("delta", 3), ca.SX.sym("eta")
    values = [(c, delta[j], (fp[j, 0], fp[j, 1]) if k == "width" else (fp[j, 0],))
              for j, (c, k) in enumerate(zip(centres, kinds))]
    xi = fuzzy.basis_sx(z, inputs, values, reduction, eta)
    return ca.Function("xi", [z, fp, delta, eta], [xi])


coordinate = st.one_of(st.floats(-5, 5), st.floats(-1e6, 1e6), st.sampled_from([-1e100, 1e100, -300.0, 250.0]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kinds=st.tuples(*[st.sampled_from(["width", "mean"])] * 3), reduction=st.sampled_from(["nie_tan", "bmm"]),
       z=st.tuples(coordinate, coordinate, coordinate),
       widths=st.lists(st.tuples(st.floats(0.02, 3.0), st.floats(0.02, 3.0)), min_size=3, max_size=3),
       spreads=st.lists(st.floats(0.0, 2.0), min_size=3, max_size=3), eta=st.floats(0.0, 1.0))
def test_xi_is_a_partition_of_unity_for_any_footprint(kinds, reduction, z, widths, spreads, eta):
    fp = np.array([[min(w), max(w)] if k == "width" else [s, 0.0] for k, w, s in zip(kinds, widths, spreads)])
    delta = np.array([w[0] for w in widths])
    xi = np.array(symbolic_basis(kinds, reduction)(np.array(z), fp, delta, eta)).reshape(-1)
    assert np.isfinite(xi).all() and (xi >= 0).all()
    assert abs(xi.sum() - 1.0) <= 1e-12


# --- design fields ------------------------------------------------------------------------------

def test_shipped_twins_are_their_type1_designs_with_footprints():
    for name in ("trolley", "third_order", "pendulum"):
        t1, it2 = (load_design(DESIGNS / f"{n}.json") for n in (name, f"{name}_it2"))
        assert it2.interval_type2 and not t1.interval_type2 and it2.type_reduction == "nie_tan"
        assert [(f.lo, f.hi, f.sets, f.width) for f in it2.fuzzy_inputs] == \
            [(f.lo, f.hi, f.sets, f.width) for f in t1.fuzzy_inputs]
        for key in ("plant", "controller", "adaptation", "simulation", "cases"):
            assert it2.document[key] == t1.document[key], key


def test_issue_example_fields_and_defaults(trolley_doc):
    doc = it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6}, eta=0.5)
    doc["fuzzy"]["inputs"][1]["fou"] = {"kind": "mean", "spread": 0.1}
    d = parse_design(doc)
    assert (d.fuzzy_type, d.type_reduction, d.bmm_weight) == ("interval_type2", "nie_tan", 0.5)
    assert d.fuzzy_inputs[0].fou == Footprint("width", lower=0.4, upper=0.6)
    assert d.fuzzy_inputs[1].fou == Footprint("mean", spread=0.1)
    t1 = load_design(DESIGNS / "trolley.json")
    assert (t1.fuzzy_type, t1.interval_type2) == ("type1", False) and t1.fuzzy_inputs[0].fou is None


def _bad(doc, path, value):
    node = doc
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


BAD = [  # (id, path, value, field named, words of the expectation)
    ("lower-above-upper", ["fuzzy", "inputs", 1, "fou"], {"kind": "width", "lower": 0.7, "upper": 0.6},
     "fuzzy.inputs[1].fou.lower", "<= the upper width"),
    ("lower-zero", ["fuzzy", "inputs", 0, "fou", "lower"], 0, "fuzzy.inputs[0].fou.lower", "> 0"),
    ("upper-negative", ["fuzzy", "inputs", 2, "fou", "upper"], -0.6, "fuzzy.inputs[2].fou.upper", "> 0"),
    ("spread-negative", ["fuzzy", "inputs", 1, "fou"], {"kind": "mean", "spread": -0.1},
     "fuzzy.inputs[1].fou.spread", ">= 0"),
    ("eta-above-1", ["fuzzy", "bmm_weight"], 1.5, "fuzzy.bmm_weight", "[0, 1]"),
    ("eta-negative", ["fuzzy", "bmm_weight"], "-1/10", "fuzzy.bmm_weight", "[0, 1]"),
    ("no-fou", ["fuzzy", "inputs", 2, "fou"], None, "fuzzy.inputs[2].fou", "interval_type2"),
    ("fou-under-type1", ["fuzzy", "type"], "type1", "fuzzy.inputs[0].fou", "'type1'"),
    ("kind-unknown", ["fuzzy", "inputs", 0, "fou", "kind"], "height", "fuzzy.inputs[0].fou.kind", "'width', 'mean'"),
    ("width-without-upper", ["fuzzy", "inputs", 0, "fou"], {"kind": "width", "lower": 0.4},
     "fuzzy.inputs[0].fou.upper", "required"),
    ("spread-with-width", ["fuzzy", "inputs", 0, "fou", "spread"], 0.1, "fuzzy.inputs[0].fou.spread",
     "no spread with fou.kind 'width'"),
    ("reducer-unknown", ["fuzzy", "type_reduction"], "karnik_mendel", "fuzzy.type_reduction", "'nie_tan', 'bmm'"),
    ("type-unknown", ["fuzzy", "type"], "type2", "fuzzy.type", "'interval_type2'"),
]


@pytest.mark.parametrize("label, path, value, field, words", BAD, ids=[b[0] for b in BAD])
def test_bad_it2_fields_are_refused_naming_the_field(label, path, value, field, words, trolley_doc, write_doc,
                                                     capsys):
    doc = _bad(it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6}, "bmm", 0.5), path, value)
    if label == "fou-under-type1":  # only the footprints left over
        del doc["fuzzy"]["type_reduction"], doc["fuzzy"]["bmm_weight"]
    with pytest.raises(DesignError) as err:
        parse_design(doc)
    assert err.value.field == field and words in str(err.value), str(err.value)
    refused(capsys, ["simulate", str(write_doc(doc)), "--T", "0.001"], field)


def test_reducer_fields_under_type1_and_it2_competitor_refused(trolley_doc, write_doc, capsys):
    doc = json.loads(json.dumps(trolley_doc))
    doc["fuzzy"]["type_reduction"] = "bmm"
    refused(capsys, ["simulate", str(write_doc(doc)), "--T", "0.001"], "fuzzy.type_reduction", "'type1'")
    doc = it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6})
    doc["controller"]["kind"] = "oiaftsfc"
    doc["fuzzy"]["inputs"] = doc["fuzzy"]["inputs"][:2]
    refused(capsys, ["check-spr", str(write_doc(doc))], "fuzzy.type", "stays type-1")


def test_schema_documents_every_it2_field():
    from fuzzyhinf.design import design_schema
    schema = design_schema()
    fz = schema["properties"]["fuzzy"]["properties"]
    for key in ("type", "type_reduction", "bmm_weight"):
        assert fz[key]["description"], key
    assert schema["$defs"]["fuzzy_input"]["properties"]["fou"] == {"$ref": "#/$defs/footprint"}
    for key, spec in schema["$defs"]["footprint"]["properties"].items():
        assert spec["description"], key


# --- run-time values of the closed loop -----------------------------------------------------------

def test_footprints_and_eta_are_entries_of_q_and_not_structure(trolley_doc):
    from fuzzyhinf.closedloop import ClosedLoop, is_value_path, structure_key
    a = parse_design(it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6}, "bmm", 0.5))
    b = parse_design(it2_document(trolley_doc, {"kind": "width", "lower": 0.2, "upper": 0.9}, "bmm", 0.8))
    assert structure_key(a) == structure_key(b)
    assert is_value_path(a, "fuzzy.inputs[0].fou.lower") and is_value_path(a, "fuzzy.bmm_weight")
    assert not is_value_path(a, "fuzzy.inputs[0].fou.kind") and not is_value_path(a, "fuzzy.type_reduction")
    cl = ClosedLoop(a.with_changes({"simulation": {"T": 0.01}}))
    names = cl.parameter_names
    assert names[names.index("fuzzy.inputs[0].width") + 1:][:2] == ("fuzzy.inputs[0].fou.lower",
                                                                     "fuzzy.inputs[0].fou.upper")
    assert "fuzzy.bmm_weight" in names and "fuzzy.inputs[0].fou.spread" not in names
    qa = dict(zip(names, cl.parameter_values()))
    qb = dict(zip(names, cl.parameter_values(b.with_changes({"simulation": {"T": 0.01}}))))
    assert (qa["fuzzy.inputs[2].fou.upper"], qb["fuzzy.inputs[2].fou.upper"]) == (0.6, 0.9)
    assert (qa["fuzzy.bmm_weight"], qb["fuzzy.bmm_weight"]) == (0.5, 0.8)
    # kind and reducer change the equations: another structure
    c = parse_design(it2_document(trolley_doc, {"kind": "mean", "spread": 0.1}, "bmm", 0.5))
    assert structure_key(c) != structure_key(a)
    t1 = load_design(DESIGNS / "trolley.json")
    assert not any(".fou." in n or "bmm" in n for n in ClosedLoop(t1).parameter_names)


def test_one_compiled_library_for_any_footprint(trolley_doc):
    """Two footprints, one build: the second design's run reuses the first one's closed loop and library."""
    from fuzzyhinf import simulate
    from fuzzyhinf.simulation import build
    short = {"simulation": {"T": 0.02}}
    a = parse_design(it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6})).with_changes(short)
    b = parse_design(it2_document(trolley_doc, {"kind": "width", "lower": 0.3, "upper": 0.8})).with_changes(short)
    ra, rb = simulate(a, "A", compile=False), simulate(b, "A", compile=False)
    from fuzzyhinf.scenarios import build_scenario
    assert build(a, build_scenario(a, "A"), compile=False)[0] is build(b, build_scenario(b, "A"), compile=False)[0]
    assert not np.array_equal(ra.fhat, rb.fhat)


def test_ensemble_varies_a_footprint_as_single_runs_do(trolley_doc):
    from fuzzyhinf import ensemble, simulate
    from fuzzyhinf.sampling import apply_run
    d = parse_design(it2_document(trolley_doc, {"kind": "width", "lower": 0.4, "upper": 0.6},
                                  "bmm", 0.5)).with_changes({"simulation": {"T": 0.02}})
    rows = [{"fuzzy.inputs[0].fou.lower": 0.3, "fuzzy.bmm_weight": 0.9},
            {"fuzzy.inputs[0].fou.lower": 0.5, "fuzzy.bmm_weight": 0.1}]
    table = ensemble(d, rows, case="A", progress=False).table
    for i, row in enumerate(rows):
        single = simulate(apply_run(d, row)[0], "A", seed=i, compile=False)
        assert table["MSE"][i] == single.MSE
    assert table["MSE"][0] != table["MSE"][1]
    with pytest.raises(DesignError, match="fuzzy.inputs.0..fou.lower"):
        ensemble(d, [{"fuzzy.inputs[0].fou.lower": 0.7}], case="A", progress=False)  # above upper = 0.6


def test_competitor_of_an_it2_design_is_type1_and_rival_compare(capsys):
    from fuzzyhinf.cli import main
    from fuzzyhinf.comparison import competitor_of, controller_label, type1_twin
    it2 = load_design(DESIGNS / "trolley_it2.json")
    comp = competitor_of(it2)
    assert comp.kind == "oiaftsfc" and not comp.interval_type2 and comp.fuzzy_inputs[0].fou is None
    assert type1_twin(it2).document["fuzzy"] == load_design(DESIGNS / "trolley.json").document["fuzzy"]
    assert controller_label(it2) == "IT2 OH∞IAZTSFC (Nie–Tan)"
    argv = ["compare", str(DESIGNS / "trolley_it2.json"), "--rival", str(DESIGNS / "trolley.json"),
            "--cases", "A", "D", "--T", "0.02", "--no-progress", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["labels"] == {"proposed": "IT2 OH∞IAZTSFC (Nie–Tan)", "competitor": "OH∞IAZTSFC"}
    assert all(row["paper_claim"] is None for row in out["rows"])  # the paper's claims are against OIAFTSFC
    refused(capsys, ["compare", str(DESIGNS / "trolley_it2.json"), "--rival", str(DESIGNS / "third_order.json"),
                     "--T", "0.02"], "--rival", "same plant")


def test_pendulum_it2_twin_is_m0_and_compares_with_its_rival(capsys):
    from fuzzyhinf.cli import main
    it2 = load_design(DESIGNS / "pendulum_it2.json")
    assert (it2.m, it2.rules, [f.name for f in it2.fuzzy_inputs]) == (0, 9, ["xhat1", "xhat2"])
    argv = ["compare", str(DESIGNS / "pendulum_it2.json"), "--rival", str(DESIGNS / "pendulum.json"),
            "--cases", "A", "H", "J", "--T", "0.05", "--no-progress", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["labels"] == {"proposed": "IT2 OH∞IAZTSFC (Nie–Tan)", "competitor": "OH∞IAZTSFC"}
    assert [r["case"] for r in out["rows"]] == ["A", "H", "J"]
    for row in out["rows"]:  # the IT2 twin and its type-1 rival run side by side
        assert not row["proposed"]["diverged"] and not row["competitor"]["diverged"], row["case"]
        assert row["proposed"]["J1"] == row["proposed"]["J2"]  # m = 0: J2 = J1
    refused(capsys, ["compare", str(DESIGNS / "pendulum_it2.json"), "--rival", str(DESIGNS / "pendulum.json"),
                     "--cases", "I", "--T", "0.05"], "--cases", "input rate")


def test_cli_verbs_run_an_it2_design(tmp_path, capsys):
    from fuzzyhinf.cli import main
    path = str(DESIGNS / "third_order_it2.json")
    assert main(["check-spr", path]) == 0
    out = tmp_path / "rep"
    assert main(["report", str(DESIGNS / "trolley_it2.json"), "--cases", "A", "--T", "0.02", "--no-sample-sweep",
                 "-o", str(out), "--no-progress"]) == 0
    md = (out / "report.md").read_text()
    assert "interval type-2, Nie–Tan type reduction" in md and "FOU δ ∈ [0.4, 0.6]" in md
    assert (out / "figures" / "fuzzy_sets.png").stat().st_size > 5000


def test_tuning_space_includes_the_footprints():
    from fuzzyhinf.tuning import candidate_design, design_space, start_point
    d = load_design(DESIGNS / "trolley_it2.json")
    space = design_space(d, {"fuzzy.inputs[1].fou.lower": [0.2, 0.5], "fuzzy.inputs[1].fou.upper": [0.5, 1.0]})
    start = start_point(d, space)
    assert (start["fuzzy.inputs[1].fou.lower"], start["fuzzy.inputs[1].fou.upper"]) == (0.4, 0.6)
    c = candidate_design(d, dict(start, **{"fuzzy.inputs[1].fou.upper": 0.9}), space)
    assert c.fuzzy_inputs[1].fou == Footprint("width", lower=0.4, upper=0.9)
    with pytest.raises(OptionError, match="space.fuzzy.bmm_weight"):
        design_space(d, {"fuzzy.bmm_weight": [0.1, 0.9]})  # Nie–Tan has no η
    with pytest.raises(DesignError, match="fou.lower"):
        candidate_design(d, dict(start, **{"fuzzy.inputs[1].fou.lower": 0.7}), space)  # above upper


def test_to_iosystem_and_the_controller_part_of_an_it2_design():
    import fuzzyhinf
    from fuzzyhinf.controller_part import ControllerPart
    d = load_design(DESIGNS / "trolley_it2.json")
    part = ControllerPart(d, sample_time=2 * d.dt)
    assert "fuzzy.inputs[2].fou.upper" in part.parameter_names
    ctrl = fuzzyhinf.to_iosystem(d, "controller", sample_time=2 * d.dt)
    rng = np.random.default_rng(2)
    xc = part.initial_state() + 0.1 * rng.standard_normal(part.state_size)
    y, r = 0.7, np.array([1.0, 0.0, 0.0])
    nxt, u, v = part.step(xc, y, r)
    assert np.array_equal(ctrl.dynamics(0.0, xc, np.r_[y, r]), nxt)
    assert np.array_equal(ctrl.output(0.0, xc, np.r_[y, r]), [u, v])
    # the type-1 twin's controller differs (the footprint is not ignored)
    t1 = ControllerPart(load_design(DESIGNS / "trolley.json"), sample_time=2 * d.dt)
    assert not np.array_equal(t1.step(xc, y, r)[0], nxt)


def test_fmu_of_an_it2_design_is_valid_and_steps_as_the_controller_part(tmp_path):
    import shutil
    if shutil.which("cc") is None:
        pytest.skip("needs a C compiler (cc)")
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.validation import validate_fmu

    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export import export_fmu
    d = load_design(DESIGNS / "trolley_it2.json")
    path = export_fmu(d, tmp_path / "it2_ctrl.fmu")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), unzipdir=str(tmp_path / "u")),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="it2")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    part = ControllerPart(d)
    xc, r = part.initial_state(), [1.0, 0.0, 0.0]
    for k, y in enumerate(np.linspace(2.0, 1.2, 50)):  # a measurement moving towards the reference
        fmu.setReal([vr["y"], vr["r[0]"], vr["r[1]"], vr["r[2]"]], [y, *r])
        u, v = fmu.getReal([vr["u"], vr["v"]])
        fmu.doStep(currentCommunicationPoint=k * part.sample_time, communicationStepSize=part.sample_time)
        xc, u_ref, v_ref = part.step(xc, y, r)
        assert abs(u - u_ref) <= 1e-12 * max(1.0, abs(u_ref)) and abs(v - v_ref) <= 1e-12 * max(1.0, abs(v_ref))
    fmu.terminate()
    fmu.freeInstance()
