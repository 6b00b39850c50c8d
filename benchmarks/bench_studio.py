"""Latency of fuzzyhinf studio in a real browser: from releasing a control to the new verdict and run on the page.

Starts ``fuzzyhinf studio design/trolley.json --no-browser --port 0`` (a subprocess, as a user
does) and Debian's headless chromium (Selenium, :mod:`fuzzyhinf.studio_app.browser`), opens the
trolley's page at the issue's state (poles -10, -12, observer poles -30, -40, α = 20, λ = 0.01,
γ = (1, 2), case A) and moves each control ``--repeat`` times as a user does:

* ``lambda slider``: drags the λ slider's handle 25 px and releases it (λ is a run-time value);
* ``observer typed``: types new observer poles and presses Enter (K0 is run-time);
* ``pole dragged``: drags a pole of A1 on the pole map (K is run-time);
* ``alpha slider``: drags the α slider (``--alpha-repeat`` times; α is a run-time value, spec v3 §13);
* ``sample time typed``: types a sample time (5 ms and 2 ms in turn, each run once before: a new
  period builds its closed loop once, the period being structure) and presses Enter: the sampled-data
  check and the sampled run;
* ``observer, sampled``: types observer poles while the sample time is 5 ms (every control then
  also computes the sampled-data check);
* ``new period``: types a sample time not run before (4 ms): the build of its closed loop, once.

``quick checks`` (in this process, no browser) times :func:`fuzzyhinf.studio_app.analysis.quick_check`
(the checks the page computes at once, effective poles included) continuous and at T_s = 5 ms.

The times are taken in the browser (``performance.now()``): from the release (``pointerup`` or the
Enter ``keydown``, captured on the document) to the moment the page's DOM holds, for the new state,
the numeric verdict (``numeric``), the exact verdict (``exact``), the metrics of the new run
(``run``); ``both`` is the later of ``exact`` and ``run``, the issue's measure (target ≤ 300 ms for
the trolley).  ``server run`` is the time the page reports for its ``simulate`` call (submitting it
to its worker thread included).  Medians and maxima over the repetitions, and the load average of
the machine, are printed; the machine is shared, so run it on a quiet one for numbers to quote.

Run from the repository root: ``python benchmarks/bench_studio.py [--repeat R] [--alpha-repeat A] [--json]``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fuzzyhinf.studio_app.browser import Browser  # noqa: E402

DESIGN = ROOT / "design" / "trolley.json"
QUERY = "poles=-10,-12&observer_poles=-30,-40&alpha=20&lambda=0.01&gamma=1,2&case=A"

#: Installs the recorder: the release time, then the first moments the new state's verdict
#: (numeric, exact) and run are in the DOM (polled every ~2 ms; the panes' shadow roots found once).
RECORDER = """
const old = arguments[0];
if (!window.__fhRoots) {
  window.__fhRoots = [window.deepOne('.fh-verdict').getRootNode(), window.deepOne('.fh-metrics').getRootNode()];
  const start = () => { if (window.__fh && window.__fh.t0 === null) window.__fh.t0 = performance.now(); };
  document.addEventListener('pointerup', start, true);
  document.addEventListener('keydown', (e) => { if (e.key === 'Enter') start(); }, true);
}
window.__fh = {t0: null, state: null, numeric: null, exact: null, run: null, server: null};
const poll = () => {
  const f = window.__fh, now = performance.now();
  const v = window.__fhRoots[0].querySelector('.fh-verdict'), m = window.__fhRoots[1].querySelector('.fh-metrics');
  if (f.t0 !== null && v && m) {
    const vs = v.getAttribute('data-state');
    if (vs !== old) {
      f.state = vs;
      if (f.numeric === null) f.numeric = now;
      if (f.exact === null && v.getAttribute('data-phase') === 'exact') f.exact = now;
      if (f.run === null && m.getAttribute('data-state') === vs && ['run', 'failed'].includes(m.getAttribute('data-phase'))) {
        f.run = now;
        const ms = /(\\d+) ms/.exec(m.textContent);
        f.server = ms ? Number(ms[1]) : null;
      }
    }
  }
  if (f.exact === null || f.run === null) setTimeout(poll, 2);
};
poll();
"""


def start_server() -> tuple:
    """The studio as a user starts it; ``(process, url, log path)``."""
    log = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_studio_{os.getpid()}.log"
    out = open(log, "w")
    proc = subprocess.Popen([sys.executable, "-m", "fuzzyhinf.cli", "studio", str(DESIGN), "--no-browser",
                             "--port", "0"], stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    end = time.monotonic() + 300
    while time.monotonic() < end:
        found = re.search(r"serving (http://127\.0\.0\.1:\d+/)", log.read_text())
        if found:
            return proc, found.group(1), log
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.kill()
    raise SystemExit(f"the studio did not start:\n{log.read_text()}")


def settled(b, timeout=300) -> str:
    """Wait for the page's exact verdict, KYP certificate and run of one state; that state."""
    def done():
        v = b.attribute(".fh-verdict", "data-state")
        ok = (v is not None and b.attribute(".fh-metrics", "data-state") == v
              and b.attribute(".fh-metrics", "data-phase") in ("run", "failed")
              and b.attribute(".fh-verdict", "data-phase") == "exact"
              and b.attribute(".fh-verdict", "data-kyp") in ("done", None))
        return v if ok else None
    return b.wait(done, timeout=timeout, what="the page")


def measure(b, action, timeout=120) -> dict:
    """Install the recorder, do ``action()``, return the times (ms after the release)."""
    old = settled(b)
    b.run(RECORDER, old)
    action()
    try:
        f = b.wait(lambda: (lambda r: r if r and r["exact"] is not None and r["run"] is not None else None)(
            b.run("return window.__fh;")), timeout=timeout, what="the new state")
    except TimeoutError:
        raise TimeoutError(f"no new state on the page after the move: {b.run('return window.__fh;')}") from None
    if f["t0"] is None:
        raise RuntimeError("no release was seen")
    out = {k: f[k] - f["t0"] for k in ("numeric", "exact", "run")}
    out["both"] = max(out["exact"], out["run"])
    out["server run"] = f["server"]
    settled(b)  # the KYP certificate of this state too, before the next move
    return out


def query(b) -> dict:
    return {k: v[0] for k, v in urllib.parse.parse_qs(urllib.parse.urlsplit(b.driver.current_url).query).items()}


def slider_action(b, key, sign):
    handle = b.find(f".fh-slider-{key} >> .noUi-handle")
    x, y = b.center(handle)
    return lambda: b.drag((x, y), (x + sign * 25, y))


def typed_action(b, text, field="observer_poles"):
    from selenium.webdriver.common.keys import Keys

    def act():  # erase what the box holds and type (clear() would send an empty value first)
        box = b.find(f".fh-text-{field} >> input")
        old = box.get_attribute("value") or ""
        box.send_keys(Keys.END + Keys.BACKSPACE * len(old) + text + Keys.ENTER)
    return act


def pole_action(b, target):
    pole = float(query(b)["poles"].split(",")[0])
    start, end = b.plot_point("polemap", pole, 0), b.plot_point("polemap", target, 0)
    return lambda: b.drag(start, end)


def check_times(repeat: int = 50) -> dict:
    """Median ms of the page's at-once checks (``quick_check``) of the benchmark's state, continuous and sampled."""
    from fuzzyhinf.design import load_design
    from fuzzyhinf.studio_app import analysis
    from fuzzyhinf.studio_app.state import initial_state, parse_query

    base = load_design(DESIGN)
    state, _ = parse_query(QUERY, initial_state(base))
    out = {}
    for label, ts in (("continuous", ""), ("T_s = 5 ms", "0.005")):
        design = analysis.place(base, state.replace(sample_time=ts), str(DESIGN)).run_design
        analysis.quick_check(design)
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            analysis.quick_check(design)
            times.append(1000 * (time.perf_counter() - t))
        out[label] = statistics.median(times)
    return out


def summary(rows: list) -> dict:
    keys = ("numeric", "exact", "run", "both", "server run")
    out = {}
    for k in keys:
        values = [r[k] for r in rows if r[k] is not None]
        out[k] = {"median": statistics.median(values), "max": max(values)} if values else None
    out["repeats"] = len(rows)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="moves per run-time control (default 7)")
    parser.add_argument("--alpha-repeat", type=int, default=2, help="moves of the alpha slider (default 2)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    proc, url, log = start_server()
    results = {}
    try:
        with Browser() as b:
            b.driver.get(url + "?" + QUERY)
            settled(b)
            measure(b, typed_action(b, "-31, -41"))  # warm-up: the first move of a page
            plan = [("lambda slider", lambda i: slider_action(b, "lambda", 1 if i % 2 == 0 else -1), args.repeat),
                    ("observer typed", lambda i: typed_action(b, "-35, -45" if i % 2 == 0 else "-30, -40"),
                     args.repeat),
                    ("pole dragged", lambda i: pole_action(b, -15 if i % 2 == 0 else -10), args.repeat),
                    ("alpha slider", lambda i: slider_action(b, "alpha", 1 if i % 2 == 0 else -1),
                     args.alpha_repeat)]
            for name, make, count in plan:
                print(f"{name} ...", file=sys.stderr, flush=True)
                results[name] = summary([measure(b, make(i)) for i in range(count)])
            print("sample time ...", file=sys.stderr, flush=True)
            for ts in ("0.002", "0.005"):  # each period's closed loop built once, before it is timed
                measure(b, typed_action(b, ts, "sample_time"))
            sampled = [("sample time typed", lambda i: typed_action(b, "0.002" if i % 2 == 0 else "0.005",
                                                                      "sample_time"), args.repeat),
                       ("observer, sampled", lambda i: typed_action(b, "-36, -46" if i % 2 == 0 else "-32, -42"),
                        args.repeat),
                       ("new period", lambda i: typed_action(b, "0.004", "sample_time"), 1)]
            for name, make, count in sampled:
                results[name] = summary([measure(b, make(i)) for i in range(count)])
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    load = os.getloadavg()
    checks = check_times()
    report = {"design": "design/trolley.json", "target_ms": 300, "load_average": list(load), "controls": results,
              "quick_checks_ms": checks, "server_traceback": "Traceback" in log.read_text()}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"fuzzyhinf studio latency, trolley (T = 1 s, 10 000 RK4 steps), ms after the release; "
          f"load average {load[0]:.2f} on {os.cpu_count()} cores")
    print(f"  {'control':<16}{'n':>3}  {'numeric':>15}  {'exact':>15}  {'run':>15}  {'both':>15}  {'server run':>15}")
    for name, r in results.items():
        cells = [f"{r[k]['median']:6.0f} ({r[k]['max']:5.0f})" if r[k] else f"{'-':>15}"
                 for k in ("numeric", "exact", "run", "both", "server run")]
        print(f"  {name:<16}{r['repeats']:>3}  " + "  ".join(f"{c:>15}" for c in cells))
    print("  median (max); target: both <= 300 ms")
    print("  quick checks (in process, median of 50): " + ", ".join(f"{k} {v:.2f} ms" for k, v in checks.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
