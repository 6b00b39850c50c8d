"""Where the studio page's callbacks run (:class:`PageLoop`) and its URL (:class:`PageURL`).

Panel calls widget watchers without Bokeh's document lock, and a result
comes from a worker thread; Bokeh models (the figures' data, their ranges)
may only change under the lock, in a next-tick callback of the server's
loop.  In a notebook there is no lock: a callback runs at once, or on the
kernel's event loop when it comes from another thread.  A change made
before the page is in the browser waits, and runs in order once it is.
"""
from __future__ import annotations

import asyncio
import contextlib
import threading

from ..extras import require

pn = require("panel", feature="the studio")
set_curdoc = require("panel.io.state", "set_curdoc")
from collections.abc import Callable
from functools import partial

__all__ = ["PageLoop", "PageURL"]


class PageLoop:
    """The event loop of one page (server session or notebook cell).

    Parameters
    ----------
    doc : bokeh.document.Document or None
        The page's document (``pn.state.curdoc``).
    on_error : callable(exception)
        Called with what a callback raised (the page reports it; nothing propagates).
    after : callable()
        Called after each callback in a notebook (to push the figures' changed data).
    """

    def __init__(self, doc, on_error: Callable[[BaseException], None], after: Callable[[], None]):
        self.doc, self._on_error, self._after = doc, on_error, after
        self._queue_lock = threading.Lock()
        self._queue = [] if (doc is not None and doc.session_context) else None
        try:
            self._loop, self._loop_thread = asyncio.get_running_loop(), threading.get_ident()
        except RuntimeError:
            self._loop, self._loop_thread = None, None

    @property
    def server(self) -> bool:
        """Whether the page is a server session (else a notebook)."""
        return self.doc is not None and self.doc.session_context is not None

    @property
    def loaded(self) -> bool:
        """Whether the page is in the browser (always, in a notebook)."""
        return self._queue is None

    def take_waiting(self) -> list:
        """The page has loaded: the callbacks that waited for it, in order (later ones run at once)."""
        with self._queue_lock:
            waiting, self._queue = self._queue or [], None
        return waiting

    def call(self, fn) -> None:
        """Run ``fn()`` holding the document's lock: on the next tick of the server's loop, or at once."""
        doc, loop = self.doc, self._loop
        if doc is not None and doc.session_context is not None:
            with self._queue_lock:
                if self._queue is not None:  # the page is not in the browser yet: after it loads, in order
                    self._queue.append(fn)
                    return
            doc.add_next_tick_callback(partial(self.run, fn))
        elif loop is not None and loop.is_running() and threading.get_ident() != self._loop_thread:
            loop.call_soon_threadsafe(self.run, fn)  # a notebook: the kernel's event loop
        else:
            self.run(fn)

    def run(self, fn) -> None:
        """``fn()`` with the page's document current and its changes sent as one message (errors reported)."""
        server = self.server
        with set_curdoc(self.doc), (pn.io.hold(self.doc) if server else contextlib.nullcontext()):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 -- the page must survive anything a handler meets
                self._on_error(exc)
        if not server:
            self._after()


class PageURL:
    """The page's URL query, which holds the state it shows (a server session; a notebook has no URL).

    Parameters
    ----------
    events : PageLoop
        The page's event loop.
    query : callable() -> str
        The query of the state shown now.
    """

    def __init__(self, events: PageLoop, query: Callable[[], str]):
        doc = events.doc
        self.events, self.query = events, query
        self.location = pn.state.location if (doc is not None and doc.session_context) else None

    def initial(self, given: str | None) -> str:
        """The query the page opens with: the browser's own (a server session), else ``given``."""
        return self.location.search if self.location is not None else (given or "")

    def follow(self) -> None:
        """Write the URL once the page has loaded, and again whenever the browser sends its own."""
        if self.location is not None:
            pn.state.onload(self._loaded)
            self.location.param.watch(self._browser_url, "search")

    def _loaded(self) -> None:
        """The page is in the browser: write the URL (the browser sent its own as it loaded), show what waited.

        Panel applies a change made before the websocket opens later, on its own schedule, and
        would then overwrite a newer one made meanwhile; so results that arrive before the page
        has loaded wait (:meth:`PageLoop.call`) and are shown in the order they came.
        """
        waiting = self.events.take_waiting()
        self.events.run(self.write)
        for fn in waiting:
            self.events.run(fn)

    def _browser_url(self, event) -> None:
        """The browser sent its address (it may arrive after :meth:`_loaded` wrote ours): the state wins.

        The page's state was read from the address it opened with; refused values were replaced by
        the base design's, so the address must say what the page shows (a shared link reproduces it).
        """
        if self.events.loaded:  # otherwise _loaded writes it
            self.events.call(self.write)

    def write(self) -> None:
        """Put the state's query into the page's URL (nothing in a notebook)."""
        if self.location is not None and self.location.search != "?" + self.query():
            self.location.search = "?" + self.query()
