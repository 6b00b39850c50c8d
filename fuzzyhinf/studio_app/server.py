"""Serving the studio: a Panel (Bokeh) server on loopback.

:func:`serve` starts the server for one base design and blocks until
Ctrl-C.  It binds ``127.0.0.1`` unless told otherwise, accepts the page's
websocket only from the address it serves, never opens the admin or REST
endpoints, and serves Bokeh's and Panel's JavaScript itself (nothing is
fetched from elsewhere).
"""
from __future__ import annotations

import html
import ipaddress
import logging
import socket
import sys
import threading
from collections.abc import Callable

from ..design import Design
from ..extras import require

__all__ = ["serve", "free_port", "websocket_origins", "DEFAULT_PORT", "DEFAULT_HOST"]

DEFAULT_PORT = 5006
DEFAULT_HOST = "127.0.0.1"

_log = logging.getLogger("fuzzyhinf.studio")


def free_port(host: str) -> int:
    """A TCP port free on ``host`` now (the operating system's choice)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def _is_unspecified(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_unspecified
    except ValueError:
        return False


def websocket_origins(host: str, port: int) -> list:
    """The ``host:port`` origins whose pages may open the session websocket.

    The address served and, on loopback, ``localhost`` and ``127.0.0.1``; for an unspecified
    address (``0.0.0.0``, ``::``) also this machine's host names.
    """
    names = {host}
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if loopback:
        names |= {"localhost", "127.0.0.1"}
    if _is_unspecified(host):
        names |= {"localhost", "127.0.0.1", socket.gethostname(), socket.getfqdn()}
    return sorted(f"[{n}]:{port}" if ":" in n else f"{n}:{port}" for n in names)


def _warm(design: Design) -> None:
    """Build the base design's closed loop (and compile it) before the first page asks."""
    try:
        from ..simulation import simulate
        simulate(design, "A", T=design.dt * 2)
    except Exception as exc:  # noqa: BLE001 -- the page reports problems of its own runs
        _log.warning("warm-up run failed: %s: %s", type(exc).__name__, exc)


def _quiet_logs() -> None:
    """One line per record on stderr; Tornado's access log off (every request would print a line)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("fuzzyhinf studio: %(levelname)s: %(name)s: %(message)s"))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(logging.WARNING)
    logging.getLogger("tornado.access").setLevel(logging.ERROR)


def serve(design: Design, source: str, *, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST,
          show: bool = True, on_ready: Callable[[str], None] | None = None) -> None:
    """Serve the studio for ``design`` until interrupted (Ctrl-C).

    Parameters
    ----------
    design : Design
        The base design.
    source : str
        Its name as given (path), for the page and the saved design's description.
    port : int, default 5006
        TCP port; 0 picks a free one.
    host : str, default "127.0.0.1"
        Address to bind.  Anything other than loopback exposes the page (and the CPU it can
        spend on runs) to the network.
    show : bool, default True
        Open the page in the default web browser.
    on_ready : callable(url), optional
        Called with the page's address once the server listens (the command line prints it).
    """
    pn = require("panel")

    from .page import StudioPage

    _quiet_logs()
    if port == 0:
        port = free_port(host)

    def session():
        pn.state.curdoc.title = f"fuzzyhinf studio — {design.name}"
        try:
            page = StudioPage(design, source)
        except Exception as exc:  # noqa: BLE001 -- a page that cannot be built says why, no traceback
            _log.error("the page could not be built: %s: %s", type(exc).__name__, exc)
            return pn.pane.HTML(f'<div class="fh-message">The studio page could not be built: '
                                f"{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</div>")
        pn.state.on_session_destroyed(lambda context: page.close())
        return page.layout

    pn.extension(notifications=False)
    threading.Thread(target=_warm, args=(design,), name="fuzzyhinf-studio-warm", daemon=True).start()
    server = pn.serve({"/": session}, port=port, address=host, websocket_origin=websocket_origins(host, port),
                      show=False, start=False, title=f"fuzzyhinf studio — {design.name}", admin=False,
                      location=True)
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{'localhost' if _is_unspecified(host) else shown}:{server.port}/"
    if on_ready is not None:
        on_ready(url)
    if show:
        server.io_loop.add_callback(lambda: _open(url))
    try:
        server.start()
        server.io_loop.start()
    finally:
        server.stop()


def _open(url: str) -> None:
    import webbrowser
    try:
        webbrowser.open(url)
    except Exception as exc:  # noqa: BLE001 -- no browser is not an error: the address was printed
        _log.warning("could not open a browser (%s); open %s yourself", exc, url)
