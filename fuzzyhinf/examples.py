"""The example designs shipped with the package: list them, find one by name, copy them.

The examples are package data (``fuzzyhinf/designs/NAME.json``; in a
checkout ``fuzzyhinf/designs`` is a link to the repository's ``design/``,
whose files setuptools copies into the sdist and the wheel), so every
install has them.
Wherever a design file is read (:func:`fuzzyhinf.load_design` and every verb
that takes a design), a shipped example's name may stand for it:
``fuzzyhinf check-spr trolley`` reads the shipped ``trolley.json``.

A path that exists always wins: ``trolley`` names the shipped example only
where no file ``trolley`` exists.  A name that is neither an existing file
nor a shipped example is refused with the list of the shipped ones.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

from .errors import DesignError

__all__ = ["EXAMPLES", "example_names", "example_path", "example_summary", "resolve_design", "copy_examples"]

EXAMPLES = Path(__file__).resolve().with_name("designs")
"""The folder of the shipped example designs (``NAME.json``)."""


def example_names() -> list[str]:
    """The names of the shipped examples, sorted (``["pendulum", ..., "trolley_tuned"]``)."""
    return sorted(p.stem for p in EXAMPLES.glob("*.json"))


def _shipped_name(text: str) -> str | None:
    """``text`` as a shipped example's name (``"trolley"`` or ``"trolley.json"``), or None."""
    if not text or os.sep in text or "/" in text:
        return None
    stem = text[:-len(".json")] if text.endswith(".json") else text
    return stem if stem in example_names() else None


def _unknown(text: str) -> DesignError:
    return DesignError("", text, "an existing design file, or the name of a shipped example: "
                       + ", ".join(example_names()) + " (fuzzyhinf examples lists them)")


def example_path(name: str) -> Path:
    """The file of the shipped example ``name``.

    Parameters
    ----------
    name : str
        A shipped example's name, ``"trolley"`` or ``"trolley.json"`` (:func:`example_names`).

    Returns
    -------
    Path
        ``fuzzyhinf/designs/NAME.json`` of the installed package.

    Raises
    ------
    DesignError
        When ``name`` is not a shipped example; the message lists them.
    """
    stem = _shipped_name(str(name))
    if stem is None:
        raise _unknown(str(name))
    return EXAMPLES / f"{stem}.json"


def resolve_design(path: str | os.PathLike) -> Path:
    """The design file ``path`` stands for: itself when it exists, else the shipped example of that name.

    Parameters
    ----------
    path : str or path-like
        A design file, or a shipped example's name (``"trolley"``,
        ``"trolley.json"``; :func:`example_names`).

    Returns
    -------
    Path
        ``path`` unchanged when something exists there (a path always wins),
        else the shipped example's file.

    Raises
    ------
    DesignError
        When nothing exists at ``path`` and it is not a shipped example's
        name; the message lists the shipped examples.
    """
    p = Path(path)
    if os.path.lexists(p):
        return p
    stem = _shipped_name(os.fspath(path))
    if stem is None:
        raise _unknown(os.fspath(path))
    return EXAMPLES / f"{stem}.json"


def example_summary(name: str, width: int = 120) -> str:
    """One line about the shipped example ``name``: name, n, m, controller and its description's first clause.

    Parameters
    ----------
    name : str
        A shipped example (:func:`example_names`).
    width : int, default 120
        Longest line, characters; a longer description is cut with ``…``.
    """
    doc = json.loads(example_path(name).read_text(encoding="utf-8"))
    kind = (doc.get("controller") or {}).get("kind", "ohinf")
    head = f"{name:<29}n={doc.get('n')} m={doc.get('m')} {kind:<9}"
    text = " ".join(str(doc.get("description", "")).split())
    while re.search(r"\([^()]*\)", text):  # without its parentheses, to the end of its first clause
        text = re.sub(r"\s?\([^()]*\)", "", text)
    for stop in (". ", "; ", ": "):
        text = text.split(stop, 1)[0]
    text = text.rstrip(".")
    room = max(width - len(head), 10)
    return head + (text if len(text) <= room else text[:room - 1].rstrip() + "…")


def copy_examples(folder: str | os.PathLike, force: bool = False, option: str = "folder") -> list[Path]:
    """Copy every shipped example into ``folder`` (created when missing) for editing.

    Each file is written atomically, after the whole folder has been checked
    (:class:`fuzzyhinf.files.OutputFolder`): an existing file is replaced
    only when fuzzyhinf wrote it there and it is unchanged since, or with
    ``force``.  A copy edited since is never replaced without ``force``.

    Parameters
    ----------
    folder : str or path-like
        Where to copy them (``folder/NAME.json``).
    force : bool, default False
        Replace existing files fuzzyhinf did not write (or that were edited).
    option : str, default "folder"
        The option that gave ``folder``, for error messages (``"--copy"``).

    Returns
    -------
    list of Path
        The files written, in the order of :func:`example_names`.

    Raises
    ------
    fuzzyhinf.files.OutputError
        Before anything is written, when ``folder`` is a file, cannot be
        written, or holds a file of the same name it must not replace.
    """
    from .files import OutputFolder

    names = [f"{n}.json" for n in example_names()]
    written = []
    with OutputFolder(folder, option, names, force=force) as out:
        for name in names:
            written.append(out.write_bytes(name, (EXAMPLES / name).read_bytes()))
    return written
