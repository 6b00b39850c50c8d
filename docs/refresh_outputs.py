"""Rewrite the command outputs quoted in the docs.

A block in a Markdown file of docs/ of the form

    <!-- output of: fuzzyhinf ARGS... -->
    ...
    <!-- end of output -->

holds exactly what ``fuzzyhinf ARGS...`` prints (run from the repository
root); a block opened with ``<!-- text output of: fuzzyhinf ARGS... -->``
holds it inside a ```` ```text ```` fence.  ``python docs/refresh_outputs.py`` reruns every such command and
rewrites the blocks; ``tests/test_docs_outputs.py`` reruns them and fails
when a block differs from what the command prints now.
"""
from __future__ import annotations

import contextlib
import io
import re
import shlex
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- (text )?output of: (fuzzyhinf [^>]*?) -->\n)(.*?)(<!-- end of output -->)", re.S)


def run(command: str) -> str:
    """stdout of ``fuzzyhinf ...`` run in this process from the repository root."""
    from fuzzyhinf.cli import main

    args = shlex.split(command)[1:]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = main(args)
    if rc not in (0, 1):
        raise RuntimeError(f"{command!r} exited {rc}")
    return buf.getvalue()


def blocks(path: Path):
    """(command, quoted text) for every block of a file."""
    return [(m.group(3), bool(m.group(2)), m.group(4)) for m in BLOCK.finditer(path.read_text(encoding="utf-8"))]


def render(output: str, fenced: bool = False) -> str:
    """The block text for a command's output (in a text fence when ``fenced``)."""
    body = output if output.endswith("\n") else output + "\n"
    return f"```text\n{body}```\n" if fenced else body


def refresh(path: Path) -> int:
    text = path.read_text(encoding="utf-8")
    count = 0

    def sub(m):
        nonlocal count
        count += 1
        return m.group(1) + render(run(m.group(3)), bool(m.group(2))) + m.group(5)

    new = BLOCK.sub(sub, text)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return count


if __name__ == "__main__":
    import os
    os.chdir(ROOT)
    files = [Path(p) for p in sys.argv[1:]] or sorted((ROOT / "docs").glob("*.md"))
    for f in files:
        n = refresh(f)
        if n:
            print(f"{f}: {n} block(s) refreshed")
