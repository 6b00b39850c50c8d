"""The studio without a browser: its state and URL grammar, the placed design, the checks, the page object.

The page in a real browser is tested in ``test_studio_browser.py``.
"""
import html
import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import DESIGNS, ROOT, refused
from reference_linear import companion, lyapunov

from fuzzyhinf.cli import main
from fuzzyhinf.design import load_design
from fuzzyhinf.errors import OptionError
from fuzzyhinf.studio_app import analysis
from fuzzyhinf.studio_app.state import (
    StateError,
    StudioState,
    initial_state,
    parse_number,
    parse_pole_list,
    parse_query,
)
from fuzzyhinf.studio_app.worker import LatestJob

TROLLEY = DESIGNS / "trolley.json"
ISSUE_QUERY = "?poles=-10,-12&observer_poles=-30,-40&alpha=20&lambda=0.01&gamma=1,2&case=A"


@pytest.fixture(scope="module")
def trolley():
    return load_design(TROLLEY)


@pytest.fixture(scope="module")
def base_state(trolley):
    return initial_state(trolley)


# --- the state and its URL query ---------------------------------------------------------------------------

def test_issue_query_is_read_exactly(base_state):
    state, errors = parse_query(ISSUE_QUERY, base_state)
    assert errors == []
    assert state == StudioState(("-10", "-12"), ("-30", "-40"), "20", "0.01", ("1", "2"), "A", "proposed")
    assert state.query() == ISSUE_QUERY[1:] + "&controller=proposed&sample_time="  # empty: continuous
    assert parse_query(state.query(), base_state) == (state, [])


def test_complex_poles_keep_their_plus_sign(base_state):
    # a '+' typed in a URL is a plus here (not a form-encoded space); %2B is the same pole
    for query in ("poles=-3+4j,-3-4j", "poles=-3%2B4j,-3-4j"):
        state, errors = parse_query(query, base_state)
        assert errors == [] and state.poles == ("-3+4j", "-3-4j")
    assert "poles=-3%2B4j,-3-4j" in state.query()


@pytest.mark.parametrize("query, needle", [
    ("alpha=__import__('os').system('id')", "alpha: got"),
    ("alpha=1/0", "a decimal number"),
    ("alpha=nan", "a decimal number"),
    ("alpha=1e999999", "a decimal number"),
    ("lambda=2**3", "a decimal number"),
    ("poles=-1,abc", "poles such as -10 or -3+4j"),
    ("poles=(-1+2j),(-1-2j)", "poles such as"),
    ("gamma=1", "2 numbers"),
    ("case=Z", "one of the case letters"),
    ("controller=rival", "'proposed' or 'competitor'"),
    ("sample_time=5ms", "a sample time in seconds"),
    ("sample_time", "has no value"),
    ("colour=red", "unknown parameter 'colour'"),
    ("alpha", "has no value"),
    ("alpha=20&alpha=30", "given twice"),
    ("poles=" + "-1," * 3000, "at most 2000"),
])
def test_malformed_query_is_refused_by_name_and_keeps_the_base(base_state, query, needle):
    state, errors = parse_query(query, base_state)
    assert len(errors) == 1 and needle in errors[0], errors
    if "twice" in needle:
        assert state.alpha == "20"
    else:
        assert state == base_state


def test_number_and_pole_grammar():
    assert parse_number(" 1e-3 ", "x") == "1e-3"
    assert parse_pole_list("-10, -12", "p") == ("-10", "-12")
    assert parse_pole_list("-3+4j -3-4j", "p") == ("-3+4j", "-3-4j")
    for bad in ("1_000", "inf", "0x10", "", "1j", "--1", "-1+j", "-1+2i"):
        with pytest.raises(StateError):
            parse_pole_list(bad, "p")
    for bad in ("1j", "1/2", "+-1", "1e", ".", "20 30"):
        with pytest.raises(StateError):
            parse_number(bad, "x")


def test_initial_state_places_the_design_back(trolley, base_state):
    # det(sI - A1) = s^2 + 60 s + 1000: -30 ± 10j; the paper's K0 = (1, 2) reads as K0' = (61, 1062)
    assert base_state.poles == ("-30+10j", "-30-10j")
    assert base_state.observer_poles[0].startswith("-30.5+11.47824")
    placed = analysis.place(trolley, base_state, "design/trolley.json")
    assert placed.design.K == (1000, 60) and placed.design.observer_gain == (61, 1062)
    assert placed.design.observer_convention == "realizable"
    third = load_design(DESIGNS / "third_order.json")
    placed3 = analysis.place(third, initial_state(third), "x")
    assert placed3.design.K == third.K and placed3.design.observer_gain == third.observer_gain


# --- the placed design is design place's ------------------------------------------------------------------

def test_placed_design_is_what_design_place_writes(trolley, base_state, tmp_path, capsys):
    state = base_state.replace(poles=("-10", "-12"), observer_poles=("-3+4j", "-3-4j"), alpha="25", lam="0.02",
                               gamma=("1", "3"))
    placed = analysis.place(trolley, state, str(TROLLEY))
    out = tmp_path / "placed.json"
    assert main(["design", "place", str(TROLLEY), "--poles", "-10", "-12", "--observer-poles", "-3+4j", "-3-4j",
                 "--alpha", "25", "--lambda", "0.02", "--gamma", "1", "3", "-o", str(out)]) == 0
    from fuzzyhinf.design import design_text
    assert design_text(placed.design) == out.read_text(encoding="utf-8")
    doc = json.loads(out.read_text())
    # (s + 10)(s + 12) = s^2 + 22 s + 120; (s + 3)^2 + 16 = s^2 + 6 s + 25
    assert doc["controller"]["K"] == [120, 22] and doc["controller"]["K0"] == [6, 25]
    assert doc["controller"]["lambda"] == 0.02 and doc["controller"]["gamma"] == [1, 3]
    assert placed.command[:3] == ("design", "place", str(TROLLEY)) and "--lambda" in placed.command
    # the values the base already has are not passed, as a user of the command would not pass them
    same = analysis.place(trolley, state.replace(lam="0.01", gamma=("1", "2"), alpha="20"), str(TROLLEY))
    assert "--lambda" not in same.command and "--gamma" not in same.command and "--alpha" not in same.command


def test_design_place_lambda_and_gamma_options(tmp_path, capsys):
    out = tmp_path / "p.json"
    refused(capsys, ["design", "place", str(TROLLEY), "--poles", "-10", "-12", "--observer-poles", "-30", "-40",
                     "--lambda", "-1", "-o", str(out)], "'--lambda'", "a number > 0")
    refused(capsys, ["design", "place", str(TROLLEY), "--poles", "-10", "-12", "--observer-poles", "-30", "-40",
                     "--gamma", "1", "-o", str(out)], "'--gamma'", "two adaptation gains")
    refused(capsys, ["design", "place", str(TROLLEY), "--poles", "-10", "-12", "--observer-poles", "-30", "-40",
                     "--gamma", "1,x", "-o", str(out)], "'--gamma'")
    assert not out.exists()
    assert main(["design", "place", str(TROLLEY), "--poles", "-10,-12", "--observer-poles", "-30,-40",
                 "--gamma", "1,4", "-o", str(out)]) == 0
    assert load_design(out).gamma == (1, 4) and load_design(out).lam == load_design(TROLLEY).lam


def test_invalid_state_names_the_control(trolley, base_state):
    cases = [(dict(poles=("3", "-2")), "Poles of A1: every pole needs a negative real part"),
             (dict(observer_poles=("-1",)), "Observer poles: got -1; expected 2 poles"),
             (dict(poles=("-1+2j", "-1+3j")), "conjugate pairs"),
             (dict(alpha="0"), "α: got 0; expected a number > 0"),
             (dict(lam="0"), "λ: got 0; expected a number > 0")]
    for change, needle in cases:
        with pytest.raises(OptionError) as info:
            analysis.place(trolley, base_state.replace(**change), "x")
        assert needle in analysis.placement_message(info.value), analysis.placement_message(info.value)


# --- the checks -------------------------------------------------------------------------------------------

@pytest.mark.parametrize("observer, spr, numerator", [
    # α = 20: Re[(jω + 20)((jω)^2 + a jω + b)*] by hand: p(w) = 20 b + (a - 20) w
    (("-30", "-40"), True, "50*w + 24000"),   # s^2 + 70 s + 1200
    (("-1", "-2"), False, "40 - 17*w"),       # s^2 + 3 s + 2
])
def test_cheap_and_exact_verdicts(trolley, base_state, observer, spr, numerator):
    placed = analysis.place(trolley, base_state.replace(poles=("-10", "-12"), observer_poles=observer), "x")
    quick = analysis.quick_check(placed.run_design)
    assert quick.sweep.verdict is spr and quick.A1_hurwitz and quick.A2_hurwitz
    check = analysis.exact_check(placed.run_design)
    assert check.spr is spr and check.proof.re_numerator_expr == numerator
    assert check.kyp is None  # the page asks for it separately
    kyp = analysis.kyp_certificate(check)
    assert (kyp is not None) is spr
    if kyp is not None:
        assert kyp.margin > 0 and kyp.min_eig_P > 0 and kyp.max_eig_lyap < 0
    assert quick.error_loop_stable == check.error_loop_stable


def test_competitor_runs_the_twin(trolley, base_state):
    placed = analysis.place(trolley, base_state.replace(controller="competitor"), "x")
    assert placed.run_design.kind == "oiaftsfc" and placed.design.kind == "ohinf"
    assert placed.run_design.K == placed.design.K


def test_sample_time_in_the_state_and_the_url(trolley, base_state):
    assert base_state.sample_time == ""  # the trolley is continuous
    state, errors = parse_query("sample_time=0.005", base_state)
    assert errors == [] and state.sample_time == "0.005" and state.query().endswith("&sample_time=0.005")
    assert parse_query(state.query(), base_state) == (state, [])
    assert parse_query("sample_time=", state) == (base_state, [])  # empty: continuous
    sampled_base = trolley.with_changes({"simulation": {"sampling": {"period": 0.002}}})
    assert initial_state(sampled_base).sample_time == "0.002"
    # the sample time is the run's and the checks': the saved design is design place's (the base's sampling)
    continuous = analysis.place(sampled_base, initial_state(sampled_base).replace(sample_time=""), "x")
    assert continuous.run_design.sample_period is None and continuous.design.sample_period == 0.002
    placed = analysis.place(trolley, base_state.replace(sample_time="0.005"), "x")
    assert placed.run_design.sample_period == 0.005 and placed.design.sample_period is None
    for text, needle in (("0.00015", "nearest multiples: 0.0001 s and 0.0002 s"), ("-1", "got -1; expected"),
                         ("2", "no longer than the horizon T = 1 s")):
        with pytest.raises(OptionError) as info:
            analysis.place(trolley, base_state.replace(sample_time=text), "x")
        message = analysis.placement_message(info.value)
        assert message.startswith("Sample time: ") and needle in message, message


def test_effective_poles_against_numpy(trolley, base_state):
    # poles -10, -12: s² + 22 s + 120, K = (120, 22); observer poles -30, -40: s² + 70 s + 1200, K0' = (70, 1200)
    placed = analysis.place(trolley, base_state.replace(poles=("-10", "-12"), observer_poles=("-30", "-40")), "x")
    quick = analysis.quick_check(placed.run_design)
    P0 = lyapunov(companion((120, 22)), np.eye(2))  # A1ᵀP0 + P0A1 = −I (Q0 = I), Kronecker form
    gain = P0 @ np.array([70.0, 1200.0])
    effective = np.linalg.eigvals(companion(np.array([120.0, 22.0]) + gain))  # A0 − B(K + P0K0)ᵀ
    assert np.allclose(quick.compensation_gain, gain, rtol=1e-10)
    assert np.allclose(np.sort_complex(quick.effective_eigenvalues), np.sort_complex(effective), rtol=1e-10)
    assert np.allclose(np.sort_complex(quick.A1_eigenvalues), [-12, -10], rtol=1e-12)
    check = analysis.exact_check(placed.run_design)
    assert np.array_equal(check.effective_eigenvalues, quick.effective_eigenvalues)
    # the competitor has no u_s: the effective poles are the placed ones, and the page says so
    twin = analysis.quick_check(analysis.place(trolley, base_state.replace(controller="competitor"), "x").run_design)
    assert twin.effective_eigenvalues is None
    from fuzzyhinf.studio_app.panels import VerdictPanel
    assert "effective: the placed ones" in VerdictPanel.tracking_html(twin.A1_eigenvalues, None, None)


@pytest.mark.parametrize("name, sample_time, stable", [
    ("third_order", "0.02", False), ("third_order", "0.001", True), ("trolley", "0.005", True),
])
def test_sampled_verdict_is_check_designs(name, sample_time, stable):
    from fuzzyhinf.checks import check_design

    design = load_design(DESIGNS / f"{name}.json")
    placed = analysis.place(design, initial_state(design).replace(sample_time=sample_time), "x")
    quick = analysis.quick_check(placed.run_design)
    library = check_design(design, kyp=False, sample_time=float(sample_time)).sampled
    assert quick.sampled_error is None and quick.sampled.stable is stable is library.stable
    assert quick.sampled.spectral_radius == pytest.approx(library.spectral_radius, rel=1e-12)
    assert quick.sampled.substeps == library.substeps == round(float(sample_time) / design.dt)
    exact = analysis.exact_check(placed.run_design)
    assert exact.sampled.spectral_radius == pytest.approx(library.spectral_radius, rel=1e-12)
    assert exact.passed is (stable and check_design(design, kyp=False).passed)
    assert analysis.quick_check(analysis.place(design, initial_state(design), "x").run_design).sampled is None


def test_metric_text_has_four_significant_digits():
    assert [analysis.metric_text(v) for v in (0.12905579, 1, 1234.4, 12345.6, 3e-7, None)] == \
        ["0.1291", "1.000", "1234", "1.235e+04", "3.000e-07", "not settled"]


def test_latest_job_drops_the_jobs_that_waited():
    gate, ran = threading.Event(), []
    worker = LatestJob("test")
    worker.submit(lambda: (gate.wait(5), ran.append("first")))
    time.sleep(0.1)
    for name in ("second", "third", "fourth"):
        worker.submit(lambda name=name: ran.append(name))
    gate.set()
    end = time.monotonic() + 5
    while not worker.idle() and time.monotonic() < end:
        time.sleep(0.01)
    worker.close()
    assert ran == ["first", "fourth"]


# --- the page object (no browser) -------------------------------------------------------------------------

def _wait(predicate, timeout=120):
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "the page did not update"
        time.sleep(0.02)


def test_page_shows_the_cheap_verdict_while_the_proof_runs(trolley, monkeypatch):
    pytest.importorskip("panel")
    from fuzzyhinf.studio_app.page import StudioPage

    gate = threading.Event()
    exact = analysis.exact_check
    monkeypatch.setattr(analysis, "exact_check", lambda design: (gate.wait(60), exact(design))[1])
    page = StudioPage(trolley, "design/trolley.json", query="poles=-10,-12&observer_poles=-1,-2&case=A")
    try:
        shown = page.verdict.object
        assert 'data-phase="numeric"' in shown and "SPR: no" in shown and "exact proof (docs/checks.md) is running" in shown
        gate.set()
        _wait(lambda: 'data-phase="exact"' in page.verdict.object)
        assert "SPR: no" in page.verdict.object and "40 - 17*w" in page.verdict.object
        _wait(lambda: 'data-phase="run"' in page.metrics.object)
        from fuzzyhinf import simulate
        mse = simulate(page.placed.run_design, "A").MSE
        assert f'fh-metric-MSE">{analysis.metric_text(mse)}<' in page.metrics.object
        assert page._save_file().read().decode() == __import__("fuzzyhinf").design.design_text(page.placed.design)
    finally:
        gate.set()
        page.close()


def test_page_shows_both_tracking_poles_the_premise_warnings_and_the_sampled_verdict(trolley):
    pytest.importorskip("panel")
    from fuzzyhinf import simulate
    from fuzzyhinf.checks import check_design
    from fuzzyhinf.formatting import eigenvalue_pairs_text
    from fuzzyhinf.studio_app.page import StudioPage

    page = StudioPage(trolley, "design/trolley.json", query="sample_time=0.005")
    try:
        check = check_design(trolley, kyp=False, sample_time=0.005)  # the library's numbers for the same design
        quick = html.unescape(page.verdict.object)
        placed, effective = (eigenvalue_pairs_text(v) for v in (check.A1_eigenvalues, check.effective_eigenvalues))
        assert (placed, effective) == ("−30.00±10.00j", "−34.44±18.02j")  # the issue's numbers
        assert f"placed (A1) {placed}; effective (A0 − B(K + P0K0)ᵀ, u_s on) {effective}" in quick
        assert "P0K0 = (511.2, 8.889)" in quick
        assert f"spectral radius {check.sampled.spectral_radius:.6g}, stable" in quick
        assert 'data-sampled="stable"' in quick
        source = page.pole_map.sources["effective"].data
        shown = np.array(source["x"]) + 1j * np.array(source["y"])
        assert np.allclose(np.sort_complex(shown), np.sort_complex(check.effective_eigenvalues), rtol=1e-12)
        _wait(lambda: 'data-phase="exact"' in page.verdict.object)
        exact = html.unescape(page.verdict.object)
        # |θ*_g| ≈ 200·√27 ≈ 1039 > M_g = 1000: a warning, and the verdict stays SPR: yes
        assert check.warnings() and all(f'class="fh-warning">Warning (a premise estimate, not a failed check): {w}<'
                                        in exact for w in check.warnings())
        assert "|θ*_g| ≈ 1039 exceeds M_g = 1000" in exact and "SPR: yes" in exact and "fh-yes" in exact
        assert f"spectral radius {check.sampled.spectral_radius:.6g}, stable" in exact
        _wait(lambda: 'data-phase="run"' in page.metrics.object)
        assert "sampled every 0.005 s" in page.metrics.object
        mse = simulate(trolley, "A", sample_time=0.005).MSE
        assert mse != simulate(trolley, "A").MSE
        assert f'fh-metric-MSE">{analysis.metric_text(mse)}<' in page.metrics.object
        page.controls.sample_time_text.value = ""  # back to continuous: no sampled verdict
        assert page.state.sample_time == "" and "fh-sampled" not in page.verdict.object
        assert page.state.query().endswith("&sample_time=")
        page.controls.sample_time_text.value = "0.00015"
        assert "Sample time: got 0.00015" in html.unescape(page.messages.object)
        assert 'data-phase="invalid"' in page.verdict.object
    finally:
        page.close()


def test_page_reports_bad_input_and_internal_errors_without_raising(trolley, monkeypatch, caplog):
    pytest.importorskip("panel")
    from fuzzyhinf.studio_app.page import StudioPage

    page = StudioPage(trolley, "design/trolley.json", query="poles=1,-2&alpha=x")
    try:
        text = html.unescape(page.messages.object)
        assert "alpha: got 'x'" in text and "negative real part" in text
        assert 'data-phase="invalid"' in page.verdict.object and page.save_button.disabled
        page.poles_text.value = "-1, oops"
        assert "Poles of A1: got 'oops'; expected poles such as" in html.unescape(page.messages.object)
        monkeypatch.setattr(analysis, "quick_check", lambda design: 1 / 0)
        page.poles_text.value = "-10, -12"
        assert "internal error: ZeroDivisionError" in page.messages.object
        assert "Traceback" not in caplog.text and "ZeroDivisionError" in caplog.text
    finally:
        page.close()


# --- the package and the command line ---------------------------------------------------------------------

def test_import_fuzzyhinf_loads_no_web_stack():
    code = ("import sys, fuzzyhinf\nassert callable(fuzzyhinf.studio)\n"
            "print(sorted(m for m in ('panel', 'bokeh', 'selenium', 'tornado') if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert run.stdout.strip() == "[]"


def test_studio_verb_refuses_bad_input(capsys, tmp_path):
    refused(capsys, ["studio", str(tmp_path / "missing.json"), "--no-browser"], "an existing design file")
    refused(capsys, ["studio", str(TROLLEY), "--port", "70000"], "expected a TCP port")
    refused(capsys, ["studio", str(TROLLEY), "--host", "evil.example"], "expected an IP address")


def test_studio_verb_refuses_a_port_in_use(capsys):
    import socket
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        refused(capsys, ["studio", str(TROLLEY), "--no-browser", "--port", str(port)], "'--port'",
                "an address the server can bind")


def test_studio_in_jupyter(tmp_path):
    """``fuzzyhinf.studio(design)`` in a real kernel: it displays, and its page computes the verdict and the run."""
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_code_cell("import time, fuzzyhinf\n"
                                  f"view = fuzzyhinf.studio({str(TROLLEY)!r}, 'observer_poles=-1,-2')\nview"),
        # the page's results arrive on the kernel's event loop: wait with await, not time.sleep
        nbformat.v4.new_code_cell("import asyncio\npage = view.studio_page\nend = time.time() + 300\n"
                                  "while 'data-phase=\"run\"' not in page.metrics.object and time.time() < end:\n"
                                  "    await asyncio.sleep(0.1)\n"
                                  "print('SPR: no' in page.verdict.object, 'fh-metric-MSE' in page.metrics.object)"),
    ]
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}).execute()
    shown = nb.cells[0].outputs
    assert any("application/vnd.holoviews_exec.v0+json" in o.get("data", {}) for o in shown), shown
    assert nb.cells[1].outputs[0]["text"].strip() == "True True"
