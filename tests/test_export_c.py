"""``fuzzyhinf export c`` (issue 11, item 2; spec §14): the standalone C99 controller.

The C code is compiled with ``cc -std=c99 -O2 -Wall -Wextra -Werror -pedantic``
(once per export; ``-O0`` for the shipped designs other than the paper's two,
to stay in the time budget) and called through ctypes each sample period,
closing the loop with the y_m(t_k) of the simulator's sampled-data mode
(``simulate(..., sample_time=T_s)``) for every shipped design and cases A, D,
E, F (each case feeds its own sequence).  Its x̂, ū, θ_f, θ_g, u and v must
equal the simulator's at every sample, and its whole state that of
:class:`fuzzyhinf.controller_part.ControllerPart` in CasADi's virtual machine,
to 1e-12 over the whole run.  Independent facts are checked by hand: the sizes
from the rule count, x_c(0) from the design's numbers, a frozen θ staying
bitwise constant, the return codes, the example's tracking.
"""
import functools
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.design import load_design

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")

#: Every shipped design of the fuzzy controllers (design/*.json; the baselines' export, spec §15, is
#: tests/test_baselines_export.py).
SHIPPED = sorted(p.stem for p in DESIGNS.glob("*.json")
                 if json.loads(p.read_text())["controller"].get("kind", "ohinf") in ("ohinf", "oiaftsfc"))
#: Short horizons (s) of the simulations whose y_m sequences are fed to the C code: 400 sample periods for
#: the paper's two designs, 100 for the other shipped ones (each costs a compilation).
HORIZON = {"trolley.json": 0.04, "third_order.json": 0.4}


def horizon(design):
    return HORIZON.get(Path(design.source).name, 100 * design.dt)


def flags(name):
    """The strict flags; -O0 instead of -O2 for the shipped designs other than the paper's two (the
    compilation of the large generated functions is 4 times faster, within the suite's time budget)."""
    from fuzzyhinf.export.native import STRICT_FLAGS
    paper = f"{name}.json" in HORIZON
    return STRICT_FLAGS if paper else tuple("-O0" if f == "-O2" else f for f in STRICT_FLAGS)


def reference(design):
    """``(y_d, 0, ..., 0)``: the shipped designs track a step (checked)."""
    assert design.reference["kind"] == "step"
    return np.array([design.reference["value"]] + [0.0] * design.n)


_BUILT = {}


def built(tmp_path_factory, name, float32=False, **kw):
    """Export and compile once per (design, options) in this test session."""
    key = (name, float32, tuple(sorted(kw.items())))
    if key not in _BUILT:
        _BUILT[key] = _build(tmp_path_factory, name, float32, **kw)
    return _BUILT[key]


def _build(tmp_path_factory, name, float32=False, **kw):
    from fuzzyhinf.controller_part import ControllerPart
    from fuzzyhinf.export import export_c
    from fuzzyhinf.export.native import build_shared
    path = DESIGNS / f"{name}.json"
    design = load_design(path)
    folder = tmp_path_factory.mktemp(f"export_{name}")
    written = export_c(design, folder, float32=float32, **kw)
    part = ControllerPart(design, sample_time=kw.get("sample_time"), substeps=kw.get("substeps"))
    return {"design": design, "path": path, "part": part, "folder": folder, "written": written,
            "lib": build_shared(folder, flags=flags(name)), "float32": float32}


@pytest.fixture(scope="module", params=SHIPPED)
def export(request, tmp_path_factory):
    return built(tmp_path_factory, request.param)


@pytest.fixture(scope="module")
def trolley(tmp_path_factory):
    return built(tmp_path_factory, "trolley")


def controller(exp):
    from fuzzyhinf.export.native import CController
    return CController(exp["lib"], "fuzzyhinf_ctrl", exp["part"].state_size, float32=exp["float32"])


@functools.cache
def _sampled_run(path, case, T, sample_time):
    from fuzzyhinf.simulation import simulate
    return simulate(load_design(path), case, T=T, sample_time=sample_time, compile=False)


def sampled_run(exp, case, T=None):
    """The simulator's sampled-data run (spec §14) of the export's design and T_s under ``case``."""
    d = exp["design"]
    return _sampled_run(exp["path"], case, T or horizon(d), exp["part"].sample_time)


def measured(exp, case, T=None):
    """y_m(t) of a continuous (virtual-machine) simulation of the export's design under ``case``."""
    return _sampled_run(exp["path"], case, T or horizon(exp["design"]), None).y_m.copy()


def closed_loop(exp, run):
    """The C controller called each period with the y_m(t_k) of the simulator's sampled-data loop.

    Returns the worst relative gap of x̂, ū, θ_f, θ_g and v (C vs the simulator at every sample) and of
    the whole controller state (C vs ControllerPart in CasADi's virtual machine, fed the same y_k).
    """
    part, c, r = exp["part"], controller(exp), reference(exp["design"])
    q = part.substeps if abs(part.substeps * exp["design"].dt - part.sample_time) < 1e-15 else None
    assert q, "the simulator samples at multiples of dt"
    sl, x = part.slices, part.initial_state()
    rel = lambda a, b: float(np.max(np.abs(np.subtract(a, b)) / np.maximum(1.0, np.abs(b)), initial=0.0))  # noqa: E731
    sim_gap = part_gap = 0.0
    for k in range(0, len(run.t) - 1, q):
        xc = c.xc
        sim_gap = max(sim_gap, rel(xc[sl["xhat"]], run.xhat[k]), rel(xc[sl["ubar"]], run.u[k]),
                      rel(xc[sl["theta_f"]], run.theta_f[k]), rel(xc[sl["theta_g"]], run.theta_g[k]))
        code, u, v = c.step(run.y_m[k], r)
        assert code == 0
        sim_gap = max(sim_gap, rel(v, run.v[k]), rel(u, run.signals["u"][k]))  # u = v when m = 0
        x, _, _ = part.step(x, run.y_m[k], r)
        part_gap = max(part_gap, rel(c.xc, x))
    return sim_gap, part_gap, c


@pytest.mark.parametrize("case", ["A", "D", "E", "F"])
def test_c_states_equal_the_simulators_sampled_controller(export, case):
    run = sampled_run(export, case)
    others = [sampled_run(export, other).y_m for other in "ADEF" if other != case]
    assert all(not np.array_equal(run.y_m, o) for o in others)  # each case feeds its own sequence
    sim_gap, part_gap, c = closed_loop(export, run)
    assert sim_gap <= 1e-12 and part_gap <= 1e-12
    assert not np.array_equal(c.xc, export["part"].initial_state())


def test_sample_time_of_several_rk4_steps(tmp_path_factory):
    """T_s = 3 dt with 3 RK4 substeps, and T_s = 2.5 dt with an explicit substep count."""
    exp = built(tmp_path_factory, "trolley", sample_time=3e-4)
    assert exp["part"].substeps == 3
    sim_gap, part_gap, _ = closed_loop(exp, sampled_run(exp, "D", T=0.09))
    assert sim_gap <= 1e-12 and part_gap <= 1e-12
    odd = built(tmp_path_factory, "trolley", sample_time=2.5e-4, substeps=2)  # T_s no multiple of dt
    c, part, r = controller(odd), odd["part"], reference(odd["design"])
    x = part.initial_state()
    for y in measured(odd, "D")[::3]:
        x, u, v = part.step(x, y, r)
        assert c.step(y, r)[0] == 0
    assert np.max(np.abs(c.xc - x) / np.maximum(1.0, np.abs(x))) <= 1e-12
    header = exp["written"]["header"].read_text()
    assert re.search(r"#define fuzzyhinf_ctrl_SUBSTEPS 3\b", header)
    assert float(re.search(r"#define fuzzyhinf_ctrl_SAMPLE_TIME (\S+)", header).group(1)) == 3e-4


def test_header_sizes_and_initial_state(export):
    """NR = n + 1, NX = len(x_c), the offsets; x_c(0) is x̂(0), ū(0), θ_f0, θ_g0 and zero filters."""
    d, part, c = export["design"], export["part"], controller(export)
    header = export["written"]["header"].read_text()

    def macro(name):
        return int(re.search(rf"#define fuzzyhinf_ctrl_{name} (\d+)", header).group(1))
    assert macro("NR") == d.n + 1 and macro("N") == d.n
    # one θ_f and one θ_g entry per rule (the competitor: 3^n rules × (1, x̂, ū), spec §11);
    # a filter bank of n − 1 states per entry for each (the v2 regressor L⁻¹(ξ_g v))
    size = 3 ** d.n * (d.n + d.m + 1) if d.kind == "oiaftsfc" else d.rules
    assert macro("NTHETA_F") == macro("NTHETA_G") == size
    assert macro("NX") == part.state_size == d.n + d.m + 2 * size + 2 * (d.n - 1) * size
    xc = c.xc
    assert np.array_equal(xc[:d.n], d.xhat0)
    assert np.array_equal(xc[macro("UBAR_OFFSET"):macro("UBAR_OFFSET") + d.m], d.u0)
    thf = xc[macro("THETA_F_OFFSET"):macro("THETA_G_OFFSET")]
    assert thf.size == macro("NTHETA_F") and np.all(thf == d.document["adaptation"]["theta_f0"])
    assert np.all(xc[macro("ZF_OFFSET"):] == 0.0)
    assert c.ghat() == pytest.approx(float(part.approximators(xc, part.parameters)[1]), rel=1e-15)


def test_freezing_adaptation_keeps_theta_bitwise(trolley):
    d, part, c = trolley["design"], trolley["part"], controller(trolley)
    sl = slice(part.slices["theta_f"].start, part.slices["theta_g"].stop)
    r = reference(d)
    ym = measured(trolley, "D")
    for y in ym[:50]:
        c.step(y, r)
    c.call("set_adaptation", 0)
    frozen, xhat = c.xc[sl].copy(), c.xc[:d.n].copy()
    x = c.xc
    for y in ym[50:150]:
        assert c.step(y, r)[0] == 0
        x, _, _ = (np.asarray(a, float).ravel() for a in part.adaptive_period_step(x, y, r, part.parameters, 0.0))
    assert np.array_equal(c.xc[sl], frozen)           # θ_f, θ_g did not move at all
    assert not np.array_equal(c.xc[:d.n], xhat)       # the observer did
    assert np.max(np.abs(c.xc - x) / np.maximum(1, np.abs(x))) <= 1e-12
    c.call("reset")
    assert np.array_equal(c.xc, part.initial_state())
    for y in ym[:20]:
        c.step(y, r)
    assert np.array_equal(c.xc[sl], part.initial_state()[sl])  # reset kept the frozen setting
    c.call("set_adaptation", 1)
    for y in ym[20:40]:
        c.step(y, r)
    assert not np.array_equal(c.xc[sl], part.initial_state()[sl])


def test_non_finite_values_leave_the_state_unchanged(trolley):
    c, r = controller(trolley), reference(trolley["design"])
    for y in np.linspace(0.5, 1.5, 10):
        c.step(y, r)
    before = c.xc.copy()
    assert c.step(np.nan, r)[0] == -1
    assert c.step(1.0, [np.inf, 0, 0])[0] == -1
    assert c.step(1e300, r)[0] == -2   # K·e overflows: u, v not finite
    assert np.array_equal(c.xc, before)
    code, u, v = c.output(1.0, r)      # what the next step returns, without advancing
    assert code == 0 and np.array_equal(c.xc, before)
    assert c.step(1.0, r) == (0, u, v)


def test_make_builds_the_example_and_it_tracks(trolley):
    folder = trolley["folder"]
    run = subprocess.run(["make", "-C", str(folder)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "-Werror" in run.stdout and "warning" not in run.stderr
    out = subprocess.run([str(folder / "example")], capture_output=True, text=True, check=True).stdout
    match = re.search(r"max \|e\| (\S+), \|e\(T\)\| (\S+)", out)
    e_max, e_end = float(match.group(1)), float(match.group(2))
    e0 = abs(trolley["design"].x0[0] - trolley["design"].reference["value"])
    assert e_max >= e0 and e_end < 0.05 * e0   # starts at |x1(0) − y_d| = 1, ends within 5 % of it


def test_float32_build_runs_and_its_deviation(tmp_path_factory, record_property):
    """The float build compiles warning-free and follows the double one; the deviation is reported."""
    single = built(tmp_path_factory, "trolley", float32=True)
    assert "typedef float fuzzyhinf_ctrl_real;" in single["written"]["header"].read_text()
    ym = measured(single, "A")
    c32 = controller(single)
    part, r = single["part"], reference(single["design"])
    x = part.initial_state()
    du = dx = 0.0
    for y in ym:
        x, u, _ = part.step(x, y, r)
        code, u32, _ = c32.step(y, r)
        assert code == 0
        du = max(du, abs(u32 - u) / max(1.0, abs(u)))
        dx = max(dx, np.max(np.abs(c32.xc - x) / np.maximum(1.0, np.abs(x))))
    record_property("float32_max_relative_deviation_u", float(du))  # a plain float: xdist sends it to the
    record_property("float32_max_relative_deviation_state", float(dx))  # controller, which has no NumPy types
    print(f"float32 vs double over {len(ym)} periods: max relative deviation u {du:.3g}, state {dx:.3g}")
    assert 0 < dx < 1e-3 and du < 1e-3


@pytest.mark.parametrize("argv,needle", [
    (["--sample-time", "1.5e-4"], "integer multiple of dt"),
    (["--prefix", "9lives"], "C identifier"),
    (["--prefix", "int"], "C identifier"),
    (["--substeps", "0"], "positive integer"),
])
def test_bad_options_exit_2(tmp_path, capsys, argv, needle):
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "out"), *argv], needle)
    assert not (tmp_path / "out").exists()


def test_outputs_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "file")], "-o", "folder")
    foreign = tmp_path / "dir"
    foreign.mkdir()
    (foreign / "Makefile").write_text("mine\n")
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", str(foreign)], "--force", "Makefile")
    assert (foreign / "Makefile").read_text() == "mine\n"
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", str(DESIGNS / "trolley.json")], "-o")


def test_default_sample_time_is_the_designs_sampling_period(tmp_path):
    from fuzzyhinf.export import export_c
    from fuzzyhinf.simulation import with_sample_time
    design = with_sample_time(load_design(DESIGNS / "trolley.json"), 5e-4)
    header = export_c(design, tmp_path, prefix="ctl5")["header"].read_text()
    assert re.search(r"#define ctl5_SUBSTEPS 5\b", header)
    assert float(re.search(r"#define ctl5_SAMPLE_TIME (\S+)", header).group(1)) == 5e-4


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs nm")
def test_every_exported_symbol_carries_the_prefix(trolley):
    """So that controllers of several designs (different --prefix) link into one program."""
    out = subprocess.run(["nm", "-g", "--defined-only", str(trolley["lib"])], capture_output=True, text=True,
                         check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert "fuzzyhinf_ctrl_step" in names
    assert [n for n in names if not n.startswith("fuzzyhinf_ctrl_")] == []
