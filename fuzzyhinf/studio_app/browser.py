"""Driving the studio in a real browser: headless Debian Chromium through Selenium.

Used by the browser tests (``tests/test_studio_browser.py``) and the latency
benchmark (``benchmarks/bench_studio.py``); nothing of the page needs it.
Chromium is Debian's (``apt-get install chromium chromium-driver``:
``/usr/bin/chromium``, ``/usr/bin/chromedriver``); Selenium is told both paths
and runs offline, so it never tries to download a browser or a driver.

Panel renders every component in a shadow root, so ``document.querySelector``
does not see the page's elements: :data:`DEEP_QUERY` is a script that
searches through the shadow roots (``"A >> B"``: a B inside the first A), and
:meth:`Browser.find` returns such an element as a Selenium ``WebElement``.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import time

from ..extras import require

__all__ = ["Browser", "CHROMIUM", "CHROMEDRIVER", "CHROMIUM_FLAGS", "DEEP_QUERY", "browser_available"]

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: Flags for a headless Chromium as root on a machine without network (its background
#: connections would be refused and retried), with a fixed window size for the screenshots.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--window-size=1600,1250", "--hide-scrollbars")

#: ``deepAll(selector)`` / ``deepOne(selector)``: elements matching ``selector`` in the document
#: and in every (nested) shadow root.
DEEP_QUERY = """
window.deepAll = window.deepAll || function (selector, start) {
  const out = [];
  const walk = (root) => {
    root.querySelectorAll(selector).forEach((e) => out.push(e));
    root.querySelectorAll('*').forEach((e) => { if (e.shadowRoot) walk(e.shadowRoot); });
  };
  walk(start || document);
  return out;
};
window.deepOne = window.deepOne || function (selector) {
  // "A >> B": B inside (the shadow root of) the first A
  let roots = [document];
  for (const part of selector.split('>>')) {
    const found = [];
    for (const root of roots) { found.push(...window.deepAll(part.trim(), root)); }
    if (!found.length) return null;
    roots = [found[0].shadowRoot || found[0]];
    var last = found[0];
  }
  return last;
};
"""


def browser_available() -> bool:
    """Whether Debian's chromium and chromedriver and the selenium package are installed."""
    try:
        require("selenium")
    except ImportError:  # MissingExtraError
        return False
    return os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)


class Browser:
    """A headless Chromium with a private profile and download folder.

    Parameters
    ----------
    download_dir : path-like, optional
        Where downloads go (default: a new temporary folder, :attr:`download_dir`).

    Use as a context manager, or call :meth:`quit`.
    """

    def __init__(self, download_dir=None):
        os.environ.setdefault("SE_OFFLINE", "true")  # Selenium Manager: never download a driver
        webdriver = require("selenium.webdriver")
        Service = require("selenium.webdriver.chrome.service", "Service")

        self._profile = tempfile.mkdtemp(prefix="fuzzyhinf-chromium-")
        self.download_dir = str(download_dir or tempfile.mkdtemp(prefix="fuzzyhinf-downloads-"))
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in CHROMIUM_FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={self._profile}")
        options.add_experimental_option("prefs", {"download.default_directory": self.download_dir,
                                                  "download.prompt_for_download": False})
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        self.driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
        self.driver.execute_cdp_cmd("Browser.setDownloadBehavior",
                                    {"behavior": "allow", "downloadPath": self.download_dir})

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.quit()

    def quit(self) -> None:
        """Close the browser and remove its profile."""
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self._profile, ignore_errors=True)

    def run(self, script: str, *args):
        """Run ``script`` (with :data:`DEEP_QUERY` defined) and return its value."""
        return self.driver.execute_script(DEEP_QUERY + script, *args)

    def find(self, selector: str):
        """The first element matching ``selector`` anywhere (shadow roots included), or None."""
        return self.run("return window.deepOne(arguments[0]);", selector)

    def text(self, selector: str) -> str | None:
        """The text of the first element matching ``selector`` (None when there is none)."""
        return self.run("const e = window.deepOne(arguments[0]); return e ? e.textContent : null;", selector)

    def attribute(self, selector: str, name: str) -> str | None:
        """An attribute of the first element matching ``selector``."""
        return self.run("const e = window.deepOne(arguments[0]); return e ? e.getAttribute(arguments[1]) : null;",
                        selector, name)

    def plot_point(self, name: str, x: float, y: float) -> tuple:
        """Viewport pixels ``(px, py)`` of the data point ``(x, y)`` in the Bokeh figure named ``name``."""
        return tuple(self.run("""
            const model = Bokeh.documents[0].get_model_by_name(arguments[0]);
            const view = Bokeh.index.find_one(model);
            const box = view.canvas_view.el.getBoundingClientRect();
            return [box.left + view.frame.x_scale.compute(arguments[1]),
                    box.top + view.frame.y_scale.compute(arguments[2])];""", name, x, y))

    def drag(self, start: tuple, end: tuple, steps: int = 12) -> None:
        """Move the mouse to viewport pixel ``start``, press it, move it to ``end`` in ``steps``, release it there."""
        ActionBuilder = require("selenium.webdriver.common.actions.action_builder", "ActionBuilder")

        actions = ActionBuilder(self.driver, duration=0)
        pointer = actions.pointer_action
        pointer.move_to_location(int(round(start[0])), int(round(start[1])))
        pointer.pause(0.1)
        pointer.pointer_down()
        # Bokeh starts a pan once the pointer is 5 px away, and only within 300 ms of the press (a
        # press held longer is a "press" gesture): the first move goes 6 px along the way at once
        dx, dy = end[0] - start[0], end[1] - start[1]
        length = max((dx * dx + dy * dy) ** 0.5, 1e-9)
        first = min(1.0, 6.0 / length)
        for f in [first] + [first + (1 - first) * k / steps for k in range(1, steps + 1)]:
            pointer.move_to_location(int(round(start[0] + f * dx)), int(round(start[1] + f * dy)))
        pointer.pointer_up()
        actions.perform()

    def center(self, element) -> tuple:
        """Viewport pixels of an element's centre."""
        return tuple(self.driver.execute_script(
            "const r = arguments[0].getBoundingClientRect(); return [r.left + r.width / 2, r.top + r.height / 2];",
            element))

    def wait(self, predicate, timeout: float = 30.0, interval: float = 0.05, what: str = "the page"):
        """Poll ``predicate()`` until it returns a true value (returned); TimeoutError after ``timeout`` s."""
        end = time.monotonic() + timeout
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() > end:
                raise TimeoutError(f"waited {timeout:g} s for {what}")
            time.sleep(interval)
