"""``fuzzyhinf studio [DESIGN.json] [--port P] [--host H] [--no-browser]``: the interactive design page."""
from __future__ import annotations

import argparse
import ipaddress
import sys

from ..design import load_design
from ..errors import OptionError
from . import options

__all__ = ["register", "handler"]


def _port(text: str) -> int:
    """``--port``: an integer 0..65535 (0: any free port)."""
    value = str(text).strip()
    if not value.isdigit() or int(value) > 65535:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected a TCP port 0..65535 (0: any free port)")
    return int(value)


def _host(text: str) -> str:
    """``--host``: an IP address or ``localhost`` (the address the server binds)."""
    value = str(text).strip()
    if value == "localhost":
        return "127.0.0.1"
    try:
        return str(ipaddress.ip_address(value.strip("[]")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"got {text!r}; expected an IP address such as 127.0.0.1 "
                                         f"(or localhost)") from None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "studio", help="serve the interactive design page (poles, verdicts and a simulation live)",
        description="Serve the studio: drag or type the poles of A1 and of the observer, set alpha, lambda, "
                    "gamma1, gamma2, the case and the controller, and see Hurwitz, the SPR verdict (numeric "
                    "at once, then the exact proof with the Re G(jw) numerator and the KYP margin), the pole "
                    "map, Re H(jw)L(jw), the error loop and a simulation with its metrics. The state lives in "
                    "the URL query. Runs until Ctrl-C (exit 0).")
    p.add_argument("design", nargs="?", default=None,
                   help="base design file or shipped example's name (default: the shipped trolley)")
    p.add_argument("--port", type=_port, default=5006, help="TCP port (default 5006; 0: any free port)")
    p.add_argument("--host", type=_host, default="127.0.0.1",
                   help="address to bind (default 127.0.0.1, this machine only; anything else exposes the "
                        "page to the network)")
    p.add_argument("--no-browser", action="store_true", help="do not open a web browser")
    p.set_defaults(func=handler)


def _base(args) -> tuple:
    """The base design and how to name it (the path as given)."""
    if args.design is not None:
        design = load_design(args.design)
        if design.is_baseline:
            raise OptionError("design", args.design, "a design of a fuzzy controller (the page edits the poles of "
                              f"A1 and of the observer, α, λ and γ; a {design.kind} design has none): start from "
                              f"one and choose the {design.kind} button, which runs its baseline")
        return design, args.design
    return load_design("trolley"), "trolley"


def handler(args: argparse.Namespace) -> int:
    """Run ``studio`` until Ctrl-C (then exit 0); bad input (a design, a port in use) exits 2 before serving."""
    options.require_extras(args, "fuzzyhinf studio", "panel", "bokeh")
    design, source = _base(args)
    from ..studio_app.server import serve

    def ready(url: str) -> None:
        print(f"fuzzyhinf studio: serving {url} for {source} (Ctrl-C stops)", flush=True)

    try:
        serve(design, source, port=args.port, host=args.host, show=not args.no_browser, on_ready=ready)
    except KeyboardInterrupt:  # Ctrl-C is how a server is stopped: success
        pass
    except OSError as exc:
        raise OptionError("--port" if exc.errno in (98, 13) else "--host", f"{args.host}:{args.port}",
                          f"an address the server can bind ({exc.strerror or exc})") from None
    print("fuzzyhinf studio: stopped", file=sys.stderr)
    return 0
