"""Command-line verbs of ``fuzzyhinf``.

Each module here defines ``register(subparsers)``, which adds its sub-parser
and sets ``func`` to a handler ``handler(args) -> int`` returning the exit
code (0 success, 1 negative verdict).  :mod:`fuzzyhinf.cli` turns a
:class:`fuzzyhinf.design.DesignError` raised by a handler into exit code 2.
"""
