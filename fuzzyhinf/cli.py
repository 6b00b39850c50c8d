"""The ``fuzzyhinf`` command line.

Exit codes (every verb): 0 success, 1 a negative verdict (a check failed, a
run diverged), 2 bad input (unreadable file, schema violation, wrong
dimensions, bad option value).

Plants of your own (:func:`fuzzyhinf.plants.register_plant`) reach the
command line through plugins: ``fuzzyhinf --plugin my_plants.py simulate
my_design.json --case A`` imports ``my_plants.py`` (a file path, or the
dotted name of an importable module) before the verb runs, so that its
``register_plant`` calls take effect.  ``--plugin`` may be repeated; the
environment variable ``FUZZYHINF_PLUGINS`` (entries separated by
``os.pathsep``) adds more, loaded first.
"""
from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import pkgutil
import sys
from pathlib import Path

from . import __version__, commands
from .design import DesignError
from .integrator import cache_limit

EXIT_OK, EXIT_NEGATIVE, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse already exits 2; keep its message short
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every verb found in :mod:`fuzzyhinf.commands`."""
    parser = _Parser(prog="fuzzyhinf", description=__doc__.splitlines()[0],
                     epilog="Exit codes: 0 success, 1 negative verdict, 2 bad input.")
    parser.add_argument("--version", action="version", version=f"fuzzyhinf {__version__}")
    parser.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                        help="import MODULE (a .py file or a dotted module name) first, e.g. one that "
                             "registers plants with fuzzyhinf.plants.register_plant; repeatable; "
                             "FUZZYHINF_PLUGINS adds more")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def load_plugin(spec: str):
    """Import a plugin: a path to a ``.py`` file or a dotted module name.

    Raises
    ------
    DesignError
        Field ``--plugin`` when the file does not exist or the import fails.
    """
    try:
        if spec.endswith(".py") or os.sep in spec or "/" in spec:
            path = Path(spec)
            if not path.is_file():
                raise DesignError("--plugin", spec, "an existing .py file or an importable module name")
            name = "fuzzyhinf_plugin_" + path.stem
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            module_spec.loader.exec_module(module)
            return module
        return importlib.import_module(spec)
    except DesignError:
        raise
    except Exception as exc:  # the plugin's own error, reported with its type
        raise DesignError("--plugin", spec, f"a module that imports cleanly "
                          f"(import failed: {type(exc).__name__}: {exc})") from exc


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    plugins = [p for p in os.environ.get("FUZZYHINF_PLUGINS", "").split(os.pathsep) if p] + args.plugin
    try:
        cache_limit()  # a bad $FUZZYHINF_CACHE_MAX is bad input, reported before any work
    except ValueError as exc:
        print(f"fuzzyhinf {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        for plugin in plugins:
            load_plugin(plugin)
        return int(args.func(args))
    except DesignError as exc:
        print(f"fuzzyhinf {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
