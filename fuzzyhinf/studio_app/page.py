"""The studio page: controls, live results, Save/Load and the URL, on Panel.

One :class:`StudioPage` per browser session (or per notebook cell).  Every
change of a control becomes a new :class:`~fuzzyhinf.studio_app.state.StudioState`
and goes through :meth:`StudioPage.set_state`:

1. the URL query is rewritten (server sessions), the design is placed
   (:func:`~fuzzyhinf.studio_app.analysis.place`) and an invalid state is
   reported on the page, with its results cleared;
2. the cheap checks run at once (milliseconds) and show the numeric SPR
   verdict, saying that the exact proof is running;
3. the run (:func:`fuzzyhinf.simulate`) and the exact checks
   (:func:`fuzzyhinf.check_design`) run on two background threads that keep
   only the latest state (:class:`~fuzzyhinf.studio_app.worker.LatestJob`);
   their results are shown on the page's event loop if no newer state came
   in meanwhile.

Every callback catches what it raises: a bad input becomes a message on the
page, an unexpected error one line in the server log (``FUZZYHINF_DEBUG=1``
adds the traceback) and a message, never a traceback.
"""
from __future__ import annotations

import asyncio
import contextlib
import html
import io
import logging
import os
import re
import threading
import time
from functools import partial

import numpy as np

from ..design import Design, DesignError, design_text, loads_design
from ..extras import require
from ..simulation import SimulationDiverged
from . import analysis, figures
from .controls import LogControl
from .state import (
    CASE_LETTERS,
    StateError,
    StudioState,
    format_pole,
    initial_state,
    parse_number,
    parse_pole_list,
    parse_query,
)
from .worker import LatestJob

pn = require("panel", feature="the studio")
set_curdoc = require("panel.io.state", "set_curdoc")

__all__ = ["StudioPage", "MAX_DESIGN_BYTES"]

_log = logging.getLogger("fuzzyhinf.studio")

#: Largest design file "Load" reads, bytes.
MAX_DESIGN_BYTES = 1_000_000

CASE_NAMES = {"A": "ideal", "B": "sine disturbance", "C": "pulse disturbance", "D": "measurement noise",
              "E": "data loss", "F": "dead-zone", "G": "sensitivity (×0.9)", "H": "saturation",
              "I": "backlash", "J": "input delay"}
CONTROLLER_LABELS = {"proposed": "OH∞IAZTSFC (proposed)", "competitor": "OIAFTSFC (competitor)"}

_CSS = """
.fh-verdict p, .fh-metrics p {margin: 0.2em 0;}
.fh-spr {font-size: 1.4em; font-weight: bold;}
.fh-yes {color: #1e8449;} .fh-no {color: #c0392b;} .fh-pending {color: #7f8c8d;}
.fh-message {color: #922b21; background: #fdedec; border-left: 4px solid #c0392b; padding: 4px 8px; margin: 4px 0;}
.fh-metrics table {border-collapse: collapse; font-size: 1.05em;}
.fh-metrics th, .fh-metrics td {border-bottom: 1px solid #ddd; padding: 2px 10px; text-align: left;}
.fh-metrics td {font-family: monospace;}
.fh-command code {font-size: 0.85em; word-break: break-all;}
"""


def _esc(value) -> str:
    return html.escape(str(value), quote=True)


def _yes(flag) -> str:
    return "yes" if flag else "no"


def _eigen_text(values) -> str:
    """Eigenvalues as ``-10.3±32.7j, -50.2`` (four significant digits, pairs joined)."""
    out, z = [], sorted(np.asarray(values, complex).ravel().tolist(), key=lambda v: (v.real, -v.imag))
    for v in z:
        if v.imag < 0 and any(abs(w - v.conjugate()) < 1e-9 * (1 + abs(v)) for w in z):
            continue
        re_text = analysis.metric_text(v.real).replace("-", "−")
        out.append(re_text if v.imag == 0 else f"{re_text}±{analysis.metric_text(abs(v.imag))}j")
    return ", ".join(out)


def _file_name(name: str) -> str:
    """A design name as a download file name (letters, digits, ``.``, ``_``, ``-``)."""
    stem = re.sub(r"[^\w.-]+", "_", name, flags=re.ASCII).strip(".")
    return (stem or "design") + ".json"


class StudioPage:
    """The studio for one session.

    Parameters
    ----------
    design : Design
        The base design: every field the page does not control comes from it.
    source : str
        How the base is named (its path as given): in the saved design's description and in
        the equivalent ``fuzzyhinf design place`` command.
    query : str, optional
        A URL query to start from (in a server session the page's own URL is read instead).

    Attributes
    ----------
    layout : panel.viewable.Viewable
        The page.
    state : StudioState
        What the controls hold now.
    """

    def __init__(self, design: Design, source: str, query: str | None = None):
        self.base, self.source = design, source
        self.state = initial_state(design)
        self.placed = None
        self._placement_error = None
        self._generation = 0
        self._input_errors: dict = {}
        self._notes: list = []
        self._doc = pn.state.curdoc
        self._queue_lock = threading.Lock()
        self._queue = [] if (self._doc is not None and self._doc.session_context) else None
        try:
            self._loop, self._loop_thread = asyncio.get_running_loop(), threading.get_ident()
        except RuntimeError:
            self._loop, self._loop_thread = None, None
        self._syncing = False
        self._run_worker = LatestJob("fuzzyhinf-studio-run")
        self._proof_worker = LatestJob("fuzzyhinf-studio-proof")
        self._build()
        location = pn.state.location if (self._doc is not None and self._doc.session_context) else None
        self._location = location
        search = location.search if location is not None else (query or "")
        state, errors = parse_query(search, self.state)
        self._notes = list(errors)
        self.set_state(state, origin="url")
        if location is not None:
            pn.state.onload(self._page_loaded)
            location.param.watch(self._browser_url, "search")

    def _page_loaded(self) -> None:
        """The page is in the browser: write the URL (the browser sent its own as it loaded), show what waited.

        Panel applies a change made before the websocket opens later, on its own schedule, and
        would then overwrite a newer one made meanwhile; so results that arrive before the page
        has loaded wait here and are shown in the order they came.
        """
        with self._queue_lock:
            waiting, self._queue = self._queue or [], None
        self._run_guarded(self._write_url)
        for fn in waiting:
            self._run_guarded(fn)

    def _browser_url(self, event) -> None:
        """The browser sent its address (it may arrive after :meth:`_page_loaded` wrote ours): the state wins.

        The page's state was read from the address it opened with; refused values were replaced by
        the base design's, so the address must say what the page shows (a shared link reproduces it).
        """
        if self._queue is None:  # loaded: otherwise _page_loaded writes it
            self._on_loop(self._write_url)

    def _write_url(self) -> None:
        """Put the state into the page's URL query (a server session; a notebook has no URL)."""
        if self._location is not None and self._location.search != "?" + self.state.query():
            self._location.search = "?" + self.state.query()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        self.poles_text = pn.widgets.TextInput(label="Poles of A1 (give K)", css_classes=["fh-text-poles"],
                                               sizing_mode="stretch_width")
        self.observer_text = pn.widgets.TextInput(label="Observer poles (give K0)",
                                                  css_classes=["fh-text-observer_poles"], sizing_mode="stretch_width")
        self.poles_text.param.watch(partial(self._guarded, self._typed_poles, "poles"), "value")
        self.observer_text.param.watch(partial(self._guarded, self._typed_poles, "observer_poles"), "value")
        on_value = partial(self._guarded, self._typed_number)
        self.logs = {
            "alpha": LogControl("alpha", "α of L(s) = (s+α)^(n−1) (1/s)", self.state.alpha, on_value),
            "lambda": LogControl("lambda", "λ (H∞ term u_h = −ẽ1/λ)", self.state.lam, on_value),
            "gamma1": LogControl("gamma1", "γ1 (θ_f law)", self.state.gamma[0], on_value),
            "gamma2": LogControl("gamma2", "γ2 (θ_g law)", self.state.gamma[1], on_value),
        }
        self.case_select = pn.widgets.Select(label="Case (docs/simulation.md)", css_classes=["fh-case"],
                                             options={f"{c}: {CASE_NAMES[c]}": c for c in CASE_LETTERS})
        self.case_select.param.watch(partial(self._guarded, self._chose, "case"), "value")
        self.controller_choice = pn.widgets.RadioButtonGroup(
            label="Controller", options={v: k for k, v in CONTROLLER_LABELS.items()}, css_classes=["fh-controller"])
        self.controller_choice.param.watch(partial(self._guarded, self._chose, "controller"), "value")
        self.save_button = pn.widgets.FileDownload(callback=self._save_file, filename="design.json",
                                                   label="Save design", color="primary", embed=False,
                                                   css_classes=["fh-save"])
        self.load_input = pn.widgets.FileInput(accept=".json", multiple=False, css_classes=["fh-load"])
        self.load_input.param.watch(partial(self._guarded, self._loaded), "value")
        self.title = pn.pane.HTML(sizing_mode="stretch_width")
        self.messages = pn.pane.HTML("", sizing_mode="stretch_width", stylesheets=[_CSS])
        self.verdict = pn.pane.HTML("", sizing_mode="stretch_width", height=215, stylesheets=[_CSS])
        self.metrics = pn.pane.HTML("", sizing_mode="stretch_width", height=215, stylesheets=[_CSS])
        self.command = pn.pane.HTML("", sizing_mode="stretch_width", stylesheets=[_CSS])
        self.pole_fig, self.pole_sources, _ = figures.pole_map()
        for key in ("poles", "observer"):
            self.pole_sources[key].on_change("data", partial(self._guarded_bokeh, key))
        self.freq_fig, self.freq_source = figures.frequency_figure()
        self.response_figs, self.response_source = figures.response_figures()
        self._bokeh_panes = [pn.pane.Bokeh(f) for f in (self.pole_fig, self.freq_fig, *self.response_figs)]
        controls = pn.Column(
            self.poles_text, self.observer_text, *(c.layout for c in self.logs.values()), self.case_select,
            pn.pane.HTML("<b>Controller</b>"), self.controller_choice,
            pn.Row(self.save_button, pn.Column(pn.pane.HTML("<b>Load design</b>"), self.load_input)),
            self.messages, self.command, width=380)
        self.layout = pn.Column(
            self.title,
            pn.Row(controls,
                   pn.Column(self.verdict, *self._bokeh_panes[:2], sizing_mode="stretch_width"),
                   pn.Column(self.metrics, *self._bokeh_panes[2:], sizing_mode="stretch_width"),
                   sizing_mode="stretch_width"),
            sizing_mode="stretch_width")

    # --------------------------------------------------------------- callbacks
    def _guarded(self, handler, *args) -> None:
        """A control's handler, run on the page's event loop; an error becomes a message, never a traceback."""
        if not self._syncing:
            self._on_loop(partial(handler, *args))

    def _on_loop(self, fn) -> None:
        """Run ``fn()`` holding the document's lock: on the next tick of the server's loop, or at once.

        Panel calls widget watchers without Bokeh's document lock, and a result comes from a
        worker thread; Bokeh models (the figures' data, their ranges) may only change under the
        lock, in a next-tick callback.  In a notebook there is no lock: ``fn`` runs at once.
        """
        doc, loop = self._doc, self._loop
        if doc is not None and doc.session_context is not None:
            with self._queue_lock:
                if self._queue is not None:  # the page is not in the browser yet: after it loads, in order
                    self._queue.append(fn)
                    return
            doc.add_next_tick_callback(partial(self._run_guarded, fn))
        elif loop is not None and loop.is_running() and threading.get_ident() != self._loop_thread:
            loop.call_soon_threadsafe(self._run_guarded, fn)  # a notebook: the kernel's event loop
        else:
            self._run_guarded(fn)

    def _run_guarded(self, fn) -> None:
        """``fn()`` with the page's document current and its changes sent as one message (errors reported)."""
        server = self._doc is not None and self._doc.session_context is not None
        with set_curdoc(self._doc), (pn.io.hold(self._doc) if server else contextlib.nullcontext()):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 -- the page must survive anything a handler meets
                self._internal_error(exc)
        if self._doc is None or self._doc.session_context is None:
            self._push_notebook()

    def _push_notebook(self) -> None:
        """In a notebook, send the figures' changed data to the output (a server session syncs by itself)."""
        try:
            pn.io.push_notebook(*self._bokeh_panes)
        except Exception:  # noqa: BLE001 -- not displayed yet, or not in a notebook: nothing to push
            pass

    def _guarded_bokeh(self, which, attr, old, new) -> None:
        self._guarded(self._dragged, which, new)

    def _internal_error(self, exc: BaseException) -> None:
        if os.environ.get("FUZZYHINF_DEBUG"):
            _log.exception("internal error")
        else:
            _log.error("internal error: %s: %s (set FUZZYHINF_DEBUG=1 to see the traceback)",
                       type(exc).__name__, exc)
        self._notes.append(f"internal error: {type(exc).__name__}: {exc} (please report it)")
        self._show_messages()

    def _typed_poles(self, field: str, event) -> None:
        try:
            poles = parse_pole_list(event.new, "Poles of A1" if field == "poles" else "Observer poles")
        except StateError as err:
            self._input_errors[field] = str(err)
            self._show_messages()
            return
        self._input_errors.pop(field, None)
        self.set_state(self.state.replace(**{field: poles}), origin="typed")

    def _typed_number(self, key: str, text: str) -> None:
        label = {"alpha": "α", "lambda": "λ", "gamma1": "γ1", "gamma2": "γ2"}[key]
        try:
            value = parse_number(text, label)
        except StateError as err:
            self._input_errors[key] = str(err)
            self._show_messages()
            return
        self._input_errors.pop(key, None)
        if key == "alpha":
            self.set_state(self.state.replace(alpha=value), origin="typed")
        elif key == "lambda":
            self.set_state(self.state.replace(lam=value), origin="typed")
        else:
            gamma = list(self.state.gamma)
            gamma[0 if key == "gamma1" else 1] = value
            self.set_state(self.state.replace(gamma=tuple(gamma)), origin="typed")

    def _chose(self, field: str, event) -> None:
        self.set_state(self.state.replace(**{field: event.new}), origin="typed")

    def _dragged(self, which: str, data: dict) -> None:
        """A pole dragged on the map: conjugates follow, real poles stay real, values rounded to the zoom."""
        field = "poles" if which == "poles" else "observer_poles"
        current = [complex(p.replace(" ", "")) for p in getattr(self.state, field)]
        xs, ys = list(data.get("x", [])), list(data.get("y", []))
        self.pole_sources[which].selected.indices = []
        if len(xs) != len(current) or len(ys) != len(current):  # a point deleted (Backspace): put it back
            self._show_poles()
            return
        moved = [i for i in range(len(current)) if complex(xs[i], ys[i]) != current[i]]
        if not moved:
            return
        x0, x1 = self.pole_fig.x_range.start, self.pole_fig.x_range.end
        step = 10.0 ** (np.floor(np.log10(max(abs(x1 - x0), 1e-12))) - 2)
        new = list(current)
        for i in moved:
            z = complex(round(xs[i] / step) * step, round(ys[i] / step) * step if current[i].imag else 0.0)
            if current[i].imag:
                partner = min((j for j in range(len(current)) if j != i),
                              key=lambda j: abs(current[j] - current[i].conjugate()), default=None)
                if partner is not None:
                    new[partner] = z.conjugate()
            new[i] = z
        self.set_state(self.state.replace(**{field: tuple(format_pole(z) for z in new)}), origin="drag")

    def _loaded(self, event) -> None:
        data, name = event.new, self.load_input.filename or "uploaded design"
        if data is None:
            return
        self._notes = []
        if len(data) > MAX_DESIGN_BYTES:
            self._notes.append(f"Load {name}: {len(data)} bytes; expected a design file of at most "
                               f"{MAX_DESIGN_BYTES} bytes")
            self._show_messages()
            return
        try:
            design = loads_design(data.decode("utf-8"), source=name)
        except UnicodeDecodeError:
            self._notes.append(f"Load {name}: not UTF-8 text; expected a design file (JSON)")
        except DesignError as err:
            self._notes.append(f"Load {name}: {err}")
        else:
            self.base, self.source = design, name
            self._input_errors = {}
            self._notes.append(f"Loaded {name}: design '{design.name}'")
            self.set_state(initial_state(design), origin="load")
            return
        self._show_messages()

    def _save_file(self):
        """The design file "Save design" downloads (the text ``fuzzyhinf design place`` writes)."""
        try:
            placed = self.placed
            text = design_text(placed.design) if placed is not None else ""
        except Exception as exc:  # noqa: BLE001
            self._internal_error(exc)
            text = ""
        return io.BytesIO(text.encode("utf-8"))

    # ------------------------------------------------------------- the state
    def set_state(self, state: StudioState, origin: str = "typed") -> None:
        """Show ``state``: controls, URL, placement, the cheap verdict now, the run and the proof next.

        A control that gives back the state already shown (a value typed again) changes nothing.
        """
        if origin in ("typed", "drag") and state == self.state:
            self._notes = []
            self._show_messages()
            self._show_controls()
            return
        self.state = state
        self._generation += 1
        generation = self._generation
        if origin in ("typed", "drag"):
            self._notes = []
        self._show_controls()
        query = state.query()
        self._write_url()
        try:
            self.placed = analysis.place(self.base, state, self.source)
        except DesignError as err:
            self.placed = None
            self._invalid(analysis.placement_message(err), query)
            return
        self._placement_error = None
        self._show_messages()
        self._show_title()
        self.save_button.disabled = False
        self.save_button.filename = _file_name(self.placed.design.name)
        cmd = " ".join(["fuzzyhinf", *self.placed.command])
        self.command.object = (f'<div class="fh-command">Equivalent command (writes the same file as Save):<br>'
                               f"<code>{_esc(cmd)}</code></div>")
        run_design = self.placed.run_design
        quick = analysis.quick_check(run_design)
        self._show_quick(quick, query, origin)
        started = time.perf_counter()
        ran = threading.Event()
        self._run_worker.submit(partial(self._run_job, generation, query, run_design, state.case, started, ran))
        self._proof_worker.submit(partial(self._proof_job, generation, query, run_design, ran))

    def _invalid(self, message: str, query: str) -> None:
        self._placement_error = message
        self._show_messages()
        self.save_button.disabled = True
        self.command.object = ""
        self.verdict.object = (f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="invalid">'
                               f'<p class="fh-spr fh-pending">No verdict: the design cannot be placed</p></div>')
        self.metrics.object = (f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="invalid">'
                               f"<p>No run: the design cannot be placed</p></div>")
        self.response_source.data = {k: [] for k in ("t", "y", "yd", "u", "v")}
        self.freq_source.data = {"omega": [], "re_g": []}
        self._show_poles()

    def _show_controls(self) -> None:
        """Put the state into the controls without their callbacks running."""
        self._syncing = True
        try:
            s = self.state
            if "poles" not in self._input_errors:
                self.poles_text.value = ", ".join(s.poles)
            if "observer_poles" not in self._input_errors:
                self.observer_text.value = ", ".join(s.observer_poles)
            for key, text in (("alpha", s.alpha), ("lambda", s.lam), ("gamma1", s.gamma[0]),
                              ("gamma2", s.gamma[1])):
                if key not in self._input_errors:
                    self.logs[key].show(text)
            self.case_select.value = s.case
            self.controller_choice.value = s.controller
            self.controller_choice.disabled = self.base.kind == "oiaftsfc"
        finally:
            self._syncing = False

    def _show_title(self) -> None:
        d = self.base
        self.title.object = (f"<h2>fuzzyhinf studio — {_esc(d.name)}</h2><p>Plant <b>{_esc(d.plant_model)}</b> "
                             f"(n = {d.n}, m = {d.m}), {d.rules} rules, {_esc(d.observer_form)}-form observer, "
                             f"T = {d.T:g} s, dt = {d.dt:g} s; base design: <code>{_esc(self.source)}</code></p>")

    def _show_messages(self) -> None:
        items = list(self._notes) + list(self._input_errors.values())
        if self._placement_error:
            items.append(self._placement_error)
        self.messages.object = "".join(f'<div class="fh-message">{_esc(m)}</div>' for m in items)

    def _show_poles(self, loop=None, alpha=None, origin: str = "typed") -> None:
        """The pole map: A1's and the observer's poles, the error loop's eigenvalues, the zeros of L(s)."""
        values = {}
        for key, field in (("poles", "poles"), ("observer", "observer_poles")):
            try:
                values[key] = [complex(p) for p in getattr(self.state, field)]
            except ValueError:
                values[key] = []
        values["loop"] = [] if loop is None else list(loop)
        values["zeros"] = [] if alpha is None or self.base.n < 2 else [complex(-float(alpha), 0.0)]
        self._syncing = True
        try:
            for key, vals in values.items():
                self.pole_sources[key].data = figures.points(vals)
        finally:
            self._syncing = False
        everything = [z for vals in values.values() for z in vals]
        (x0, x1), (y0, y1) = figures.pole_ranges(everything)
        xr, yr = self.pole_fig.x_range, self.pole_fig.y_range
        outside = any(not (xr.start <= z.real <= xr.end and yr.start <= z.imag <= yr.end) for z in everything)
        if origin != "drag" or outside:
            xr.start, xr.end, yr.start, yr.end = x0, x1, y0, y1

    def _show_quick(self, quick, query: str, origin: str) -> None:
        verdict = quick.sweep.verdict
        spr = "SPR: yes" if verdict else ("SPR: no" if verdict is False else "SPR: inconclusive")
        flag = "yes" if verdict else ("no" if verdict is False else "unknown")
        form = quick.observer_form
        self.verdict.object = (
            f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="numeric" data-spr="{flag}">'
            f'<p class="fh-spr fh-pending">{spr}</p>'
            f"<p><i>numeric frequency sweep; the exact proof (docs/checks.md) is running…</i></p>"
            f"<p>A1 Hurwitz: {_yes(quick.A1_hurwitz)} · A2 Hurwitz: {_yes(quick.A2_hurwitz)}</p>"
            f"<p>Re G(jω) numerator: (exact proof running…)</p><p>KYP margin: (running…)</p>"
            f"<p>Error loop ({_esc(form)} form): {'stable' if quick.error_loop_stable else 'UNSTABLE'}; "
            f"eigenvalues {_esc(_eigen_text(quick.error_loop_eigenvalues))}</p></div>")
        omega, re_g = analysis.frequency_curve(quick.sweep)
        self.freq_source.data = {"omega": omega.tolist(), "re_g": re_g.tolist()}
        self._show_poles(quick.error_loop_eigenvalues, self.placed.run_design.alpha, origin)

    # ------------------------------------------------------------ background
    def _later(self, generation: int, show, *args) -> None:
        """Call ``show(*args)`` on the page's event loop, unless a newer state has been shown since."""
        def apply():
            if generation == self._generation:
                show(*args)

        self._on_loop(apply)

    def _run_job(self, generation: int, query: str, design: Design, case: str, started: float, ran) -> None:
        try:
            if generation == self._generation:
                self._run(generation, query, design, case, started)
        finally:
            ran.set()

    def _run(self, generation: int, query: str, design: Design, case: str, started: float) -> None:
        try:
            result = analysis.run(design, case)
        except SimulationDiverged as exc:
            self._later(generation, self._show_run_failure, query, f"DIVERGED: {exc}")
        except DesignError as exc:
            self._later(generation, self._show_run_failure, query, f"Case {case} cannot run: {exc}")
        except Exception as exc:  # noqa: BLE001
            self._later(generation, self._internal_error, exc)
        else:
            html_text, data = self._run_view(query, result, time.perf_counter() - started, design.kind)
            self._later(generation, self._show_run, html_text, data)

    def _proof_job(self, generation: int, query: str, design: Design, ran) -> None:
        """The exact proof at once; the KYP search (cvxpy, the slow part) after the run, not beside it."""
        if generation != self._generation:
            return
        try:
            check = analysis.exact_check(design)
            self._later(generation, self._show_verdict, self._exact_html(query, check, None, not check.spr))
            if not check.spr:
                return
            while not ran.wait(timeout=0.05):  # the run of this state first (it may have been dropped)
                if generation != self._generation:
                    return
            if generation != self._generation:
                return
            kyp = analysis.kyp_certificate(check)
            self._later(generation, self._show_verdict, self._exact_html(query, check, kyp, True))
        except Exception as exc:  # noqa: BLE001
            self._later(generation, self._internal_error, exc)

    def _show_run(self, html_text: str, data: dict) -> None:
        self.metrics.object = html_text
        self.response_source.data = data

    @staticmethod
    def _run_view(query: str, result, seconds: float, kind: str) -> tuple:
        """The metrics pane and the y, u, v data of a run (built on the worker); ``kind`` the design's."""
        rows = "".join(f"<tr><th>{_esc(label)}</th><td class=\"fh-metric-{attr}\">"
                       f"{_esc(analysis.metric_text(getattr(result, attr)))}</td></tr>"
                       for label, attr in analysis.METRIC_ROWS)
        who = CONTROLLER_LABELS["competitor" if kind == "oiaftsfc" else "proposed"]
        letter = result.case.split("+")[0]
        text = (
            f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="run">'
            f"<p><b>Case {_esc(result.case)}</b> ({_esc(CASE_NAMES.get(letter, ''))}), {_esc(who)}, "
            f"seed 0: {result.t.size - 1} RK4 steps of {result.dt:g} s, {_esc(result.backend)}, "
            f"{1000 * seconds:.0f} ms</p><table>{rows}</table>"
            f"<p>Ts: 2 % settling time, s; J1 = ∫u² dt, J2 = ∫v² dt</p></div>")
        cut = analysis.decimate(result.t.size)
        index = np.r_[np.arange(result.t.size)[cut], result.t.size - 1]
        index = np.unique(index)
        return text, {"t": result.t[index], "y": result.y[index], "yd": result.yd[index],
                      "u": result.u[index, 0], "v": result.v[index]}

    def _show_run_failure(self, query: str, message: str) -> None:
        self.metrics.object = (f'<div class="fh-metrics" data-state="{_esc(query)}" data-phase="failed">'
                               f'<p class="fh-no"><b>{_esc(message)}</b></p></div>')
        self.response_source.data = {k: [] for k in ("t", "y", "yd", "u", "v")}

    def _show_verdict(self, text: str) -> None:
        self.verdict.object = text

    @staticmethod
    def _exact_html(query: str, check, kyp, kyp_done: bool) -> str:
        """The verdict pane of the exact checks (built on the worker: sympy's printing takes a while)."""
        proof, spr = check.proof, check.spr
        shown = proof.to_dict()
        if not spr:
            kyp_text = "none (not SPR)"
        elif not kyp_done:
            kyp_text = "(the LMI is being solved…)"
        elif kyp is not None:
            kyp_text = f"{analysis.metric_text(kyp.margin)} (P > 0, A2ᵀP + PA2 < 0, P B_c = C)"
        else:
            kyp_text = "no certificate found (the exact proof decides)"
        reasons = "".join(f"<p class=\"fh-no\">{_esc(r)}</p>" for r in proof.reasons)
        form = check.error_loop_form
        loop = check.error_loop_eigenvalues.get(form, [])
        return (
            f'<div class="fh-verdict" data-state="{_esc(query)}" data-phase="exact" data-spr="{_yes(spr)}" '
            f'data-kyp="{"done" if kyp_done else "pending"}">'
            f'<p class="fh-spr {"fh-yes" if spr else "fh-no"}">SPR: {_yes(spr)}</p>'
            f"<p><i>exact proof (docs/checks.md; sympy, rationals); H(s)L(s) = "
            f"({_esc(shown['numerator_expr'])}) / ({_esc(shown['denominator_expr'])})</i></p>"
            f"<p>A1 Hurwitz: {_yes(check.A1_hurwitz)} · A2 Hurwitz: {_yes(check.A2_hurwitz)}</p>"
            f"<p>Re G(jω) numerator: p(w) = {_esc(proof.re_numerator_expr)}, w = ω²</p>{reasons}"
            f"<p>KYP margin: {_esc(kyp_text)}</p>"
            f"<p>Error loop ({_esc(form)} form): {'stable' if check.error_loop_stable else 'UNSTABLE'}; "
            f"eigenvalues {_esc(_eigen_text(loop))}</p></div>")

    def close(self) -> None:
        """End the background threads (the session is gone)."""
        self._run_worker.close()
        self._proof_worker.close()
