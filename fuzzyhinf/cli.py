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
import warnings
from pathlib import Path

from . import __version__, commands
from .design import DesignError
from .engine.libcache import cache_limit
from .errors import MissingExtraError, OptionError
from .files import OutputError

__all__ = ["main", "build_parser", "load_plugin"]

EXIT_OK, EXIT_NEGATIVE, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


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
                raise OptionError("--plugin", spec, "an existing .py file or an importable module name")
            name = "fuzzyhinf_plugin_" + path.stem
            module_spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module
            module_spec.loader.exec_module(module)
            return module
        return importlib.import_module(spec)
    except (DesignError, OptionError):
        raise
    except Exception as exc:  # the plugin's own error, reported with its type
        raise OptionError("--plugin", spec, f"a module that imports cleanly "
                          f"(import failed: {type(exc).__name__}: {exc})") from exc


def _say(command, text: str) -> None:
    """One line on stderr: ``fuzzyhinf VERB: error: text``."""
    line = " ".join(str(text).split()) or "(no message)"
    print(f"fuzzyhinf{' ' + command if command else ''}: error: {line}", file=sys.stderr)


def _exit_code(exc: BaseException, command) -> int:
    """The exit code and the one-line message for an exception that reached :func:`main`.

    Bad input of every kind (DesignError, OptionError, OutputError, other ValueErrors from
    option values, OSError on inputs and outputs, MemoryError of a too large
    run) and a missing optional library (MissingExtraError: the extra to
    install) is exit 2 with the message; an unexpected exception (a bug, or bad
    input the checks missed) is also exit 2, with its type, the hint
    ``FUZZYHINF_DEBUG=1`` for the traceback, and a request to report it.
    Interrupted (Ctrl-C): 130.
    """
    if isinstance(exc, KeyboardInterrupt):
        print(f"fuzzyhinf{' ' + command if command else ''}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    if isinstance(exc, (DesignError, OptionError, OutputError, MissingExtraError)):
        _say(command, exc)  # MissingExtraError: an optional library not installed, with its pip install line
    elif isinstance(exc, MemoryError):
        _say(command, "out of memory (a shorter --T, a larger --dt or fewer fuzzy sets need less)")
    elif isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        _say(command, f"{where}{exc.strerror or exc}")
    elif isinstance(exc, ValueError):
        _say(command, exc)
    else:
        _say(command, f"internal error: {type(exc).__name__}: {exc} (set FUZZYHINF_DEBUG=1 to see the traceback; "
                      f"please report it)")
    return EXIT_BAD_INPUT


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Print a warning as ``fuzzyhinf: warning: ...`` (no source file, no code line)."""
    text = str(message)
    print(text if text.startswith("fuzzyhinf") else f"fuzzyhinf: warning: {text}", file=file or sys.stderr)


def _run(args) -> int:
    """Load the plugins and run the verb's handler (warnings printed as one line each)."""
    plugins = [p for p in os.environ.get("FUZZYHINF_PLUGINS", "").split(os.pathsep) if p] + args.plugin
    cache_limit()  # a bad $FUZZYHINF_CACHE_MAX (ValueError naming it) is bad input, reported before any work
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _one_line_warning
        for plugin in plugins:
            load_plugin(plugin)
        return int(args.func(args))


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (never raises, never prints a traceback).

    0 success, 1 negative verdict, 2 bad input (and unexpected errors, with
    one line naming the exception), 130 interrupted.  With the environment
    variable ``FUZZYHINF_DEBUG=1`` an unexpected exception propagates with
    its traceback.
    """
    command = None
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help, --version, or a bad option (argparse printed why)
            return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        command = args.command
        if getattr(args, "func", None) is None:
            parser.print_help(sys.stderr)
            return EXIT_BAD_INPUT
        return _run(args)
    except BrokenPipeError:  # the reader of our output went away (| head)
        return EXIT_OK
    except BaseException as exc:  # noqa: B036 -- every exception ends in an exit code
        if isinstance(exc, SystemExit):
            return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
        if os.environ.get("FUZZYHINF_DEBUG") and not isinstance(exc, (DesignError, OptionError, OutputError,
                                                                       MissingExtraError, KeyboardInterrupt)):
            raise
        return _exit_code(exc, command)


if __name__ == "__main__":
    sys.exit(main())
