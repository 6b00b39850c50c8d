"""fuzzyhinf studio in a real browser: Debian's headless chromium driven by Selenium.

One server for the module (``fuzzyhinf studio design/trolley.json --no-browser --port 0``, the command
a user types), one browser; each test opens the page and moves its controls as a user does (typing,
dragging the slider's handle and a pole with the mouse, clicking, choosing a file).  At the end the
server is stopped with Ctrl-C and its log must hold no traceback.

The screenshots the tests take go to ``$FUZZYHINF_STUDIO_SCREENSHOTS`` when it is set (the docs'
pictures: ``FUZZYHINF_STUDIO_SCREENSHOTS=docs/_static/studio pytest tests/test_studio_browser.py``),
else to a temporary folder.
"""
import html
import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import pytest
from conftest import DESIGNS, ROOT

from fuzzyhinf.studio_app.browser import Browser, browser_available

TROLLEY = DESIGNS / "trolley.json"
BASE = "design/trolley.json"  # as a user types it in the repository root (the page and the saved design name it)
ISSUE_QUERY = "poles=-10,-12&observer_poles=-30,-40&alpha=20&lambda=0.01&gamma=1,2&case=A"

if not browser_available():
    if os.environ.get("CI"):  # CI installs them (.ci/run): there, missing is a failure, not a skip
        raise RuntimeError("the studio's browser tests need Debian's chromium and chromium-driver and selenium")
    pytest.skip("needs Debian's chromium and chromium-driver (apt) and selenium", allow_module_level=True)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """The studio served by the command line on a free loopback port: ``(url, log path)``."""
    log = tmp_path_factory.mktemp("studio") / "server.log"
    env = dict(os.environ, FUZZYHINF_THREADS="1", PYTHONUNBUFFERED="1")
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "fuzzyhinf.cli", "studio", BASE, "--no-browser",
                                 "--port", "0"], stdout=out, stderr=subprocess.STDOUT, cwd=ROOT, env=env)
    try:
        end, url = time.monotonic() + 300, None
        while url is None:
            found = re.search(r"serving (http://127\.0\.0\.1:\d+/)", log.read_text())
            url = found.group(1) if found else None
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < end, log.read_text()
            time.sleep(0.2)
        yield url, log, proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    text = log.read_text()
    assert "Traceback" not in text, text
    assert proc.returncode == 0 and "fuzzyhinf studio: stopped" in text, text


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    with Browser(download_dir=tmp_path_factory.mktemp("downloads")) as b:
        yield b


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    folder = os.environ.get("FUZZYHINF_STUDIO_SCREENSHOTS")
    path = Path(folder) if folder else tmp_path_factory.mktemp("screenshots")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _shoot(b, shots, name):
    time.sleep(0.5)  # let the figures finish drawing
    path = shots / name
    b.driver.save_screenshot(str(path))
    assert path.stat().st_size > 20_000  # a real picture of a page, not a blank one


def _open(b, url, query=ISSUE_QUERY):
    b.driver.get(url + ("?" + query if query else ""))
    return _settled(b)


def _settled(b, timeout=300):
    """Wait until the verdict is exact (KYP done) and the run shows, for the same state; that state."""
    def done():
        v = b.attribute(".fh-verdict", "data-state")
        if v is None or b.attribute(".fh-metrics", "data-state") != v:
            return None
        if b.attribute(".fh-metrics", "data-phase") not in ("run", "failed", "invalid"):
            return None
        phase, kyp = b.attribute(".fh-verdict", "data-phase"), b.attribute(".fh-verdict", "data-kyp")
        return v if phase == "invalid" or (phase == "exact" and kyp == "done") else None
    return b.wait(done, timeout=timeout, what="the verdict and the run")


def _changed(b, old, timeout=300):
    b.wait(lambda: b.attribute(".fh-verdict", "data-state") != old, timeout=timeout, what="a new state")
    return _settled(b, timeout)


def _query(b) -> dict:
    return {k: v[0] for k, v in urllib.parse.parse_qs(urllib.parse.urlsplit(b.driver.current_url).query).items()}


def _type(b, selector, text):
    from selenium.webdriver.common.keys import Keys
    box = b.find(selector + " >> input")
    old = box.get_attribute("value") or ""  # erase it as a user does (clear() would send "" as a value first)
    box.send_keys(Keys.END + Keys.BACKSPACE * len(old) + text + Keys.ENTER)


def _messages(b) -> list:
    return b.run("return window.deepAll('.fh-message').map((e) => e.textContent);")


def _mse(b) -> str:
    return b.text(".fh-metric-MSE")


def _reference_mse(poles, observer, **values) -> str:
    """``simulate`` of the design the command line places for the same values (metrics as the page shows them)."""
    from fuzzyhinf import simulate
    from fuzzyhinf.comparison import competitor_of
    from fuzzyhinf.design import load_design
    from fuzzyhinf.placement import place_design
    from fuzzyhinf.studio_app.analysis import metric_text

    competitor = values.pop("competitor", False)
    design = place_design(load_design(TROLLEY), poles, observer, **values)
    return metric_text(simulate(competitor_of(design) if competitor else design, "A").MSE)


def test_verdict_changes_between_an_spr_and_a_non_spr_observer(server, browser, shots):
    url, _, _ = server
    state = _open(browser, url)
    assert browser.text(".fh-spr") == "SPR: yes"
    verdict = browser.text(".fh-verdict")
    assert "p(w) = 50*w + 24000" in verdict and "KYP margin: 0." in verdict and "A1 Hurwitz: yes" in verdict
    _shoot(browser, shots, "studio-spr.png")
    _type(browser, ".fh-text-observer_poles", "-1, -2")  # α = 20, the trolley: -30, -40 are SPR, -1, -2 not
    _changed(browser, state)
    assert browser.text(".fh-spr") == "SPR: no"
    assert "p(w) = 40 - 17*w" in browser.text(".fh-verdict")
    assert _query(browser)["observer_poles"] == "-1,-2"
    assert _mse(browser) == _reference_mse(["-10", "-12"], ["-1", "-2"])
    _shoot(browser, shots, "studio-not-spr.png")


def test_slider_pole_drag_and_controller_match_simulate(server, browser, shots):
    url, _, _ = server
    state = _open(browser, url)
    assert _mse(browser) == _reference_mse(["-10", "-12"], ["-30", "-40"])
    handle = browser.find(".fh-slider-lambda >> .noUi-handle")
    x, y = browser.center(handle)
    browser.drag((x, y), (x + 30, y))  # λ up, by the mouse
    state = _changed(browser, state)
    lam = _query(browser)["lambda"]
    assert float(lam) > 0.01 and f"lambda={lam}&" in state
    assert _mse(browser) == _reference_mse(["-10", "-12"], ["-30", "-40"], lam=lam)

    start, end = browser.plot_point("polemap", -10, 0), browser.plot_point("polemap", -20, 0)
    browser.drag(start, end)  # the pole at -10 to about -20
    state = _changed(browser, state)
    poles = _query(browser)["poles"].split(",")
    assert poles[1] == "-12" and -21 < float(poles[0]) < -19, poles
    assert browser.text(".fh-text-poles >> input") is not None
    assert _mse(browser) == _reference_mse(poles, ["-30", "-40"], lam=lam)
    _shoot(browser, shots, "studio-overview.png")

    browser.run("""const host = window.deepOne('.fh-controller');
                   window.deepAll('button', host.shadowRoot).find((b) => b.textContent.includes('competitor')).click();""")
    _changed(browser, state)
    assert _query(browser)["controller"] == "competitor"
    assert "OIAFTSFC (competitor)" in browser.text(".fh-metrics")
    assert _mse(browser) == _reference_mse(poles, ["-30", "-40"], lam=lam, competitor=True)


def _effective_points(b) -> list:
    """The effective tracking poles the pole map draws (its read-only renderer's data), as complex."""
    data = b.run("const r = Bokeh.documents[0].get_model_by_name('effective_poles'); "
                 "return [Array.from(r.data_source.data.x), Array.from(r.data_source.data.y)];")
    return [complex(x, y) for x, y in zip(*data)]


def test_tracking_poles_premise_warnings_and_the_sampled_verdict(server, browser, shots):
    import numpy as np

    from fuzzyhinf import simulate
    from fuzzyhinf.checks import check_design
    from fuzzyhinf.design import load_design
    from fuzzyhinf.formatting import eigenvalue_pairs_text
    from fuzzyhinf.placement import place_design
    from fuzzyhinf.studio_app.analysis import metric_text

    url, _, _ = server
    state = _open(browser, url)
    design = place_design(load_design(TROLLEY), ["-10", "-12"], ["-30", "-40"])  # as design place writes it
    check = check_design(design, kyp=False)
    shown = browser.text(".fh-poles")
    assert f"placed (A1) {eigenvalue_pairs_text(check.A1_eigenvalues)}" in shown
    assert f"effective (A0 − B(K + P0K0)ᵀ, u_s on) {eigenvalue_pairs_text(check.effective_eigenvalues)}" in shown
    assert np.allclose(np.sort_complex(_effective_points(browser)), np.sort_complex(check.effective_eigenvalues),
                       rtol=1e-12)
    warnings = browser.run("return window.deepAll('.fh-warning').map((e) => e.textContent);")
    assert warnings == [f"Warning (a premise estimate, not a failed check): {w}" for w in check.warnings()]
    assert any("|θ*_g| ≈ 1039 exceeds M_g = 1000" in w for w in warnings)  # a warning: still SPR: yes
    assert browser.text(".fh-spr") == "SPR: yes" and browser.find(".fh-sampled") is None
    assert _query(browser).get("sample_time", "") == ""

    _type(browser, ".fh-text-sample_time", "0.005")
    state = _changed(browser, state)
    assert _query(browser)["sample_time"] == "0.005" and "sample_time=0.005" in state
    sampled = check_design(design, kyp=False, sample_time=0.005).sampled
    assert browser.attribute(".fh-sampled", "data-sampled") == "stable"
    assert f"spectral radius {sampled.spectral_radius:.6g}, stable" in browser.text(".fh-sampled")
    assert "sampled every 0.005 s" in browser.text(".fh-metrics")
    assert _mse(browser) == metric_text(simulate(design, "A", sample_time=0.005).MSE)
    _shoot(browser, shots, "studio-sampled.png")
    _type(browser, ".fh-text-sample_time", "0.1")  # this design's linear check: stable at 50 ms, unstable at 0.1 s
    _changed(browser, state)
    unstable = check_design(design, kyp=False, sample_time=0.1).sampled
    assert not unstable.stable and browser.attribute(".fh-sampled", "data-sampled") == "unstable"
    assert f"spectral radius {unstable.spectral_radius:.6g}, UNSTABLE" in browser.text(".fh-sampled")


def test_save_downloads_what_design_place_writes(server, browser, tmp_path):
    url, _, _ = server
    _open(browser, url, ISSUE_QUERY.replace("lambda=0.01", "lambda=0.02").replace("gamma=1,2", "gamma=1,3"))
    for old in Path(browser.download_dir).glob("*"):
        old.unlink()
    browser.find(".fh-save >> button").click()
    saved = browser.wait(lambda: [p for p in Path(browser.download_dir).glob("*.json")], what="the download")
    out = tmp_path / "placed.json"
    run = subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "design", "place", BASE, "--poles", "-10",
                          "-12", "--observer-poles", "-30", "-40", "--lambda", "0.02", "--gamma", "1", "3", "-o",
                          str(out)], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert saved[0].name == "trolley-placed.json"
    assert saved[0].read_bytes() == out.read_bytes()
    shown = html.unescape(browser.text(".fh-command"))
    assert f"design place {BASE} --poles -10 -12 --observer-poles -30 -40 --lambda 0.02 --gamma 1 3" in shown


def test_load_validates_the_file_and_switches_design(server, browser, tmp_path, shots):
    url, _, _ = server
    state = _open(browser, url)
    bad = tmp_path / "broken.json"
    bad.write_text('{"format": "fuzzyhinf.design/1", "name": "x", "n": 2,', encoding="utf-8")
    browser.find(".fh-load >> input[type=file]").send_keys(str(bad))
    browser.wait(lambda: any("Load broken.json" in m for m in _messages(browser)), what="the load error")
    assert any("valid JSON" in m for m in _messages(browser)), _messages(browser)
    assert browser.attribute(".fh-verdict", "data-state") == state  # the design in use is kept
    # a design of the trolley's structure (no new closed loop to compile): other gains, another name
    doc = json.loads(TROLLEY.read_text())
    doc.update(name="trolley-loaded")
    doc["controller"].update(K=[120, 22], K0=[70, 1200], observer_convention="realizable", gamma=[2, 4])
    good = tmp_path / "loaded.json"
    good.write_text(json.dumps(doc), encoding="utf-8")
    browser.find(".fh-load >> input[type=file]").send_keys(str(good))
    _changed(browser, state)
    assert "trolley-loaded" in browser.text("h2")
    query = _query(browser)
    assert query["poles"] == "-10,-12" and query["observer_poles"] == "-30,-40" and query["gamma"] == "2,4"
    assert browser.text(".fh-spr") == "SPR: yes"
    assert any("Loaded loaded.json" in m for m in _messages(browser))
    from fuzzyhinf import simulate
    from fuzzyhinf.design import load_design
    from fuzzyhinf.studio_app.analysis import metric_text
    assert _mse(browser) == metric_text(simulate(load_design(good), "A").MSE)


def test_invalid_states_show_a_message_and_no_traceback(server, browser, shots):
    url, log, _ = server
    state = _open(browser, url)
    _type(browser, ".fh-text-poles", "3, -2")  # an unstable pole
    state = _changed(browser, state)
    assert any("Poles of A1: every pole needs a negative real part" in m for m in _messages(browser))
    assert browser.attribute(".fh-verdict", "data-phase") == "invalid"
    assert browser.find(".fh-save >> button").get_attribute("disabled") is not None
    _type(browser, ".fh-text-lambda", "0.0x1")  # not a number
    browser.wait(lambda: any("λ: got '0.0x1'" in m for m in _messages(browser)), what="the λ message")
    _shoot(browser, shots, "studio-messages.png")
    _open(browser, url, "poles=__import__('os').system('touch%20/tmp/fuzzyhinf-pwned')&alpha=1e3e3&case=Q&x=1")
    messages = _messages(browser)
    assert any("URL query: poles: got" in m for m in messages) and any("URL query: alpha" in m for m in messages)
    assert any("unknown parameter 'x'" in m for m in messages) and any("case letters" in m for m in messages)
    assert not Path("/tmp/fuzzyhinf-pwned").exists()
    assert browser.text(".fh-spr") == "SPR: yes"  # the base design's values stand in for the refused ones
    # and the address now says so (the page rewrites it after the refused values; wait for it on a busy machine)
    browser.wait(lambda: _query(browser).get("case") == "A", what="the address to say case=A")
    assert "Traceback" not in log.read_text()


def test_page_loads_nothing_from_elsewhere_and_server_binds_loopback(server, browser):
    url, _, proc = server
    _open(browser, url, "")
    hosts = set(browser.run("return performance.getEntriesByType('resource').map((e) => new URL(e.name).host);"))
    assert hosts == {urllib.parse.urlsplit(url).netloc}, hosts
    port = urllib.parse.urlsplit(url).port
    listening = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hexport = local.rsplit(":", 1)
            if state == "0A" and int(hexport, 16) == port:
                listening.append(address)
    assert listening == ["0100007F"], listening  # 127.0.0.1 only
