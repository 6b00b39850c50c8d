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

The page's widgets and figures are its panels (:mod:`~fuzzyhinf.studio_app.panels`:
controls, pole map, verdict, run); its callbacks run on the page's event loop
(:class:`~fuzzyhinf.studio_app.session.PageLoop`).

Every callback catches what it raises: a bad input becomes a message on the
page, an unexpected error one line in the server log (``FUZZYHINF_DEBUG=1``
adds the traceback) and a message, never a traceback.
"""
from __future__ import annotations

import io
import logging
import os
import re
import threading
import time
from contextlib import contextmanager
from functools import partial

from ..design import Design, DesignError, design_text, loads_design
from ..errors import OptionError
from ..extras import require
from ..simulation import SimulationDiverged
from . import analysis
from .panels import ControlsPanel, PoleMapPanel, RunPanel, VerdictPanel, title_html
from .session import PageLoop, PageURL
from .state import (
    StateError,
    StudioState,
    format_pole,
    initial_state,
    parse_number,
    parse_pole_list,
    parse_query,
    parse_sample_time,
)
from .worker import LatestJob

pn = require("panel", feature="the studio")
set_curdoc = require("panel.io.state", "set_curdoc")

__all__ = ["StudioPage", "MAX_DESIGN_BYTES"]

_log = logging.getLogger("fuzzyhinf.studio")

#: Largest design file "Load" reads, bytes.
MAX_DESIGN_BYTES = 1_000_000


def _file_name(name: str) -> str:
    """A design name as a download file name (letters, digits, ``.``, ``_``, ``-``)."""
    stem = re.sub(r"[^\w.-]+", "_", name, flags=re.ASCII).strip(".")
    return (stem or "design") + ".json"


def read_upload(data: bytes, name: str) -> tuple:
    """``(design or None, message)`` of the file ``name`` given to Load (at most :data:`MAX_DESIGN_BYTES`)."""
    if len(data) > MAX_DESIGN_BYTES:
        return None, f"Load {name}: {len(data)} bytes; expected a design file of at most {MAX_DESIGN_BYTES} bytes"
    try:
        design = loads_design(data.decode("utf-8"), source=name)
    except UnicodeDecodeError:
        return None, f"Load {name}: not UTF-8 text; expected a design file (JSON)"
    except DesignError as err:
        return None, f"Load {name}: {err}"
    if design.is_baseline:
        return None, (f"Load {name}: a {design.kind} design has no poles of A1 and of the observer, α, λ and γ for "
                      "the page to edit; load a design of a fuzzy controller and choose the "
                      f"{design.kind} button (its baseline, docs/baselines.md)")
    return design, f"Loaded {name}: design '{design.name}'"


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
    controls, pole_map, verdict_panel, run_panel
        The panels (:mod:`fuzzyhinf.studio_app.panels`); ``verdict``, ``metrics``, ``messages``,
        ``save_button`` and ``poles_text`` are their panes and widgets.
    """

    def __init__(self, design: Design, source: str, query: str | None = None):
        self.base, self.source = design, source
        self.state = initial_state(design)
        self.placed = None
        self._placement_error = None
        self._generation = 0
        self._input_errors: dict = {}
        self._notes: list = []
        self._events = PageLoop(pn.state.curdoc, self._internal_error, self._push_notebook)
        self._syncing = False
        self._run_worker = LatestJob("fuzzyhinf-studio-run")
        self._proof_worker = LatestJob("fuzzyhinf-studio-proof")
        self._build()
        self._url = PageURL(self._events, lambda: self.state.query())
        state, errors = parse_query(self._url.initial(query), self.state)
        self._notes = list(errors)
        self.set_state(state, origin="url")
        self._url.follow()

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        self.controls = ControlsPanel(self.state, partial(self._guarded, self._typed_poles),
                                      partial(self._guarded, self._typed_number),
                                      partial(self._guarded, self._chose), partial(self._guarded, self._loaded),
                                      self._save_file, partial(self._guarded, self._typed_sample_time))
        self.pole_map = PoleMapPanel(self._guarded_bokeh)
        self.verdict_panel, self.run_panel = VerdictPanel(), RunPanel()
        c = self.controls
        self.poles_text, self.save_button, self.messages = c.poles_text, c.save_button, c.messages
        self.verdict, self.metrics = self.verdict_panel.pane, self.run_panel.pane
        self.title = pn.pane.HTML(sizing_mode="stretch_width")
        self._bokeh_panes = [pn.pane.Bokeh(f) for f in (self.pole_map.figure, self.verdict_panel.freq_fig,
                                                        *self.run_panel.figures)]
        self.layout = pn.Column(
            self.title,
            pn.Row(c.layout,
                   pn.Column(self.verdict, *self._bokeh_panes[:2], sizing_mode="stretch_width"),
                   pn.Column(self.metrics, *self._bokeh_panes[2:], sizing_mode="stretch_width"),
                   sizing_mode="stretch_width"),
            sizing_mode="stretch_width")

    # --------------------------------------------------------------- callbacks
    def _guarded(self, handler, *args) -> None:
        """A control's handler, run on the page's event loop; an error becomes a message, never a traceback."""
        if not self._syncing:
            self._events.call(partial(handler, *args))

    @contextmanager
    def _quiet(self):
        """The page sets widgets and figures: their callbacks do nothing meanwhile."""
        self._syncing = True
        try:
            yield
        finally:
            self._syncing = False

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

    def _refused(self, key: str, err: StateError) -> None:
        self._input_errors[key] = str(err)
        self._show_messages()

    def _typed_poles(self, field: str, event) -> None:
        try:
            poles = parse_pole_list(event.new, "Poles of A1" if field == "poles" else "Observer poles")
        except StateError as err:
            self._refused(field, err)
            return
        self._input_errors.pop(field, None)
        self.set_state(self.state.replace(**{field: poles}), origin="typed")

    def _typed_number(self, key: str, text: str) -> None:
        label = {"alpha": "α", "lambda": "λ", "gamma1": "γ1", "gamma2": "γ2"}[key]
        try:
            value = parse_number(text, label)
        except StateError as err:
            self._refused(key, err)
            return
        self._input_errors.pop(key, None)
        if key in ("gamma1", "gamma2"):
            gamma = list(self.state.gamma)
            gamma[0 if key == "gamma1" else 1] = value
            changes = {"gamma": tuple(gamma)}
        else:
            changes = {"alpha" if key == "alpha" else "lam": value}
        self.set_state(self.state.replace(**changes), origin="typed")

    def _typed_sample_time(self, event) -> None:
        try:
            value = parse_sample_time(event.new, "Sample time")
        except StateError as err:
            self._refused("sample_time", err)
            return
        self._input_errors.pop("sample_time", None)
        self.set_state(self.state.replace(sample_time=value), origin="typed")

    def _chose(self, field: str, event) -> None:
        self.set_state(self.state.replace(**{field: event.new}), origin="typed")

    def _dragged(self, which: str, data: dict) -> None:
        """A pole dragged on the map (:meth:`PoleMapPanel.dragged`)."""
        field = "poles" if which == "poles" else "observer_poles"
        current = [complex(p.replace(" ", "")) for p in getattr(self.state, field)]
        new = self.pole_map.dragged(which, data, current)
        if new is current:  # a point deleted (Backspace): put it back
            self._show_poles()
        elif new is not None:
            self.set_state(self.state.replace(**{field: tuple(format_pole(z) for z in new)}), origin="drag")

    def _loaded(self, event) -> None:
        if event.new is None:
            return
        name = self.controls.load_input.filename or "uploaded design"
        design, note = read_upload(event.new, name)
        self._notes = [note]
        if design is None:
            self._show_messages()
            return
        self.base, self.source = design, name
        self._input_errors = {}
        self.set_state(initial_state(design), origin="load")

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
        self._url.write()
        try:
            self.placed = analysis.place(self.base, state, self.source)
        except (DesignError, OptionError) as err:
            self.placed = None
            self._invalid(analysis.placement_message(err), query)
            return
        self._placement_error = None
        self._show_messages()
        self._show_title()
        self.controls.show_placed(self.placed, _file_name(self.placed.design.name))
        run_design = self.placed.run_design
        # a baseline has none of docs/equations.md §7's checks: the verdict stays the placed fuzzy design's
        checked = self.placed.design if run_design.is_baseline else run_design
        quick = analysis.quick_check(checked)
        self.verdict_panel.show_quick(quick, query)
        self._show_poles(quick.error_loop_eigenvalues, checked.alpha, origin, quick.effective_eigenvalues)
        started = time.perf_counter()
        ran = threading.Event()
        self._run_worker.submit(partial(self._run_job, generation, query, run_design, state.case, started, ran))
        self._proof_worker.submit(partial(self._proof_job, generation, query, checked, ran))

    def _invalid(self, message: str, query: str) -> None:
        self._placement_error = message
        self._show_messages()
        self.controls.show_invalid()
        self.verdict_panel.show_invalid(query)
        self.run_panel.show_invalid(query)
        self._show_poles()

    def _show_controls(self) -> None:
        """Put the state into the controls without their callbacks running."""
        with self._quiet():
            self.controls.show(self.state, self._input_errors, self.base.kind == "oiaftsfc")

    def _show_title(self) -> None:
        self.title.object = title_html(self.base, self.source)

    def _show_messages(self) -> None:
        items = list(self._notes) + list(self._input_errors.values())
        if self._placement_error:
            items.append(self._placement_error)
        self.controls.show_messages(items)

    def _show_poles(self, loop=None, alpha=None, origin: str = "typed", effective=None) -> None:
        """The pole map of the state (:meth:`PoleMapPanel.show`), its callbacks quiet."""
        with self._quiet():
            self.pole_map.show(self.state, self.base.n, loop, alpha, origin, effective)

    # ------------------------------------------------------------ background
    def _later(self, generation: int, show, *args) -> None:
        """Call ``show(*args)`` on the page's event loop, unless a newer state has been shown since."""
        def apply():
            if generation == self._generation:
                show(*args)

        self._events.call(apply)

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
            self._later(generation, self.run_panel.show_failure, query, f"DIVERGED: {exc}")
        except (DesignError, OptionError) as exc:
            self._later(generation, self.run_panel.show_failure, query, f"Case {case} cannot run: {exc}")
        except Exception as exc:  # noqa: BLE001
            self._later(generation, self._internal_error, exc)
        else:
            html_text, data = self.run_panel.view(query, result, time.perf_counter() - started, design.kind)
            self._later(generation, self.run_panel.show, html_text, data)

    def _proof_job(self, generation: int, query: str, design: Design, ran) -> None:
        """The exact proof at once; the KYP search (cvxpy, the slow part) after the run, not beside it."""
        if generation != self._generation:
            return
        exact_html, show = self.verdict_panel.exact_html, self.verdict_panel.show
        try:
            check = analysis.exact_check(design)
            self._later(generation, show, exact_html(query, check, None, not check.spr))
            if not check.spr:
                return
            while not ran.wait(timeout=0.05):  # the run of this state first (it may have been dropped)
                if generation != self._generation:
                    return
            if generation != self._generation:
                return
            kyp = analysis.kyp_certificate(check)
            self._later(generation, show, exact_html(query, check, kyp, True))
        except Exception as exc:  # noqa: BLE001
            self._later(generation, self._internal_error, exc)

    def close(self) -> None:
        """End the background threads (the session is gone)."""
        self._run_worker.close()
        self._proof_worker.close()
