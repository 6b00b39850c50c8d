"""``fuzzyhinf examples [--copy DIR [--force]] [--json]``: the shipped example designs."""
from __future__ import annotations

import argparse
import json

from . import options

__all__ = ["register", "handler"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "examples", help="list the shipped example designs, or copy them into a folder for editing",
        description="List the example designs shipped with fuzzyhinf, one line each (name, n, m, controller, "
                    "what it is). Every verb that takes a design accepts such a name where no file of that name "
                    "exists: fuzzyhinf check-spr trolley. With --copy DIR, write them to DIR/NAME.json to edit.")
    p.add_argument("--copy", default=None, metavar="DIR",
                   help="copy every example to DIR/NAME.json (DIR created when missing; a file there is "
                        "replaced only when fuzzyhinf wrote it and it is unchanged, or with --force)")
    p.add_argument("--json", action="store_true", help="print one JSON object: the names and their files")
    options.add_force(p, "existing files in --copy DIR (an edited copy too)")
    p.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run ``examples``: list them, or copy them with ``--copy``; 0."""
    from ..examples import copy_examples, example_names, example_path, example_summary

    if args.copy is not None:
        written = copy_examples(args.copy, force=args.force, option="--copy")
        if args.json:
            print(json.dumps({"copied": [str(p) for p in written]}, indent=2))
        else:
            print(f"copied {len(written)} example designs to {args.copy}/ (fuzzyhinf check-spr "
                  f"{written[0]} ...)")
        return 0
    if args.json:
        print(json.dumps({"examples": {n: str(example_path(n)) for n in example_names()}}, indent=2))
        return 0
    for name in example_names():
        print(example_summary(name))
    return 0
