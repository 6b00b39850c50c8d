"""Execute notebooks in place, with their figures, and strip what would change from run to run.

    python docs/execute_notebooks.py                       # every notebooks/*.ipynb
    python docs/execute_notebooks.py notebooks/01_trolley_design.ipynb ...
    python docs/execute_notebooks.py --check               # execute a copy, compare, write nothing

Each notebook runs top to bottom in a fresh ``python3`` kernel whose working directory is the
notebook's folder, without ``MPLBACKEND`` (so the kernel uses its inline backend, as Jupyter does);
an error in a cell stops with the cell's traceback and leaves the file as it was.  Then:

- the notebook's metadata keeps only ``kernelspec`` and ``language_info.name`` (no Python version,
  no widget state), every cell's metadata loses ``execution`` (timestamps), ``collapsed``,
  ``scrolled`` and ``jupyter``; execution counts run 1, 2, ... over the code cells;
- the outputs are checked (:func:`volatile_text`): no memory address (``0x7f...``), no absolute
  path of this machine (the repository, the home folder, the temporary folder) — a notebook that
  prints one is refused, naming the cell, so the author makes the output deterministic;
- the file is written atomically, in nbformat's layout (one space indent, a final new line).

``--check`` executes each notebook and compares its text outputs with the committed ones
(:func:`text_outputs`): the committed notebook must be what executing it gives.  Timings are not
detected by pattern: ``--check`` (and ``tests/test_notebooks.py``) finds them, since they differ from
run to run.
"""
from __future__ import annotations

import argparse
import copy
import os
import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KEPT_CELL_METADATA_DROP = ("execution", "collapsed", "scrolled", "jupyter", "ExecuteTime")
_ADDRESS = re.compile(r"\b0x[0-9a-fA-F]{6,}\b")


def _machine_paths() -> list[str]:
    paths = {str(ROOT), str(Path.home()), tempfile.gettempdir(), os.path.realpath(tempfile.gettempdir())}
    return sorted((p for p in paths if len(p) > 1), key=len, reverse=True)


def execute(nb, folder: Path, timeout: int = 900):
    """Execute ``nb`` (nbformat v4) in a fresh python3 kernel in ``folder``; returns it executed."""
    from nbclient import NotebookClient

    saved = os.environ.pop("MPLBACKEND", None)
    try:
        NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=False,
                       resources={"metadata": {"path": str(folder)}}).execute()
    finally:
        if saved is not None:
            os.environ["MPLBACKEND"] = saved
    return nb


def strip(nb):
    """``nb`` without volatile metadata, with execution counts 1, 2, ... (in place; returned)."""
    language = nb.metadata.get("language_info", {}).get("name", "python")
    nb.metadata = {"kernelspec": nb.metadata.get("kernelspec", {"display_name": "Python 3", "language": "python",
                                                                 "name": "python3"}),
                   "language_info": {"name": language}}
    count = 0
    for cell in nb.cells:
        for key in KEPT_CELL_METADATA_DROP:
            cell.metadata.pop(key, None)
        if cell.cell_type == "code":
            count += 1
            cell.execution_count = count
            for output in cell.outputs:
                if "execution_count" in output:
                    output["execution_count"] = count
    return nb


def coalesce_streams(outputs) -> list:
    """``outputs`` with each run of consecutive stream outputs of one name (stdout, stderr) joined into one.

    How a kernel splits what a cell prints into stream messages depends on timing (a print after a long
    computation arrives as a message of its own), so :func:`text_outputs` compares the joined text: the
    comparison does not depend on the split."""
    merged = []
    for output in outputs:
        if (output.get("output_type") == "stream" and merged and merged[-1].get("output_type") == "stream"
                and merged[-1].get("name") == output.get("name")):
            merged[-1] = copy.deepcopy(merged[-1])
            merged[-1]["text"] = _joined(merged[-1].get("text", "")) + _joined(output.get("text", ""))
        else:
            merged.append(output)
    return merged


def _joined(text) -> str:
    return "".join(text) if isinstance(text, list) else text


def _texts(output) -> list[str]:
    if output.get("output_type") == "stream":
        return [output.get("text", "")]
    data = output.get("data", {})
    return [data[k] for k in ("text/plain", "text/html", "text/markdown") if k in data]


def volatile_text(nb) -> list[str]:
    """Problems of the outputs of ``nb``: memory addresses and absolute paths of this machine."""
    problems = []
    paths = _machine_paths()
    for index, cell in enumerate(nb.cells):
        for output in cell.get("outputs", []):
            for text in _texts(output):
                text = "".join(text) if isinstance(text, list) else text
                if _ADDRESS.search(text):
                    problems.append(f"cell {index}: a memory address ({_ADDRESS.search(text).group(0)})")
                for path in paths:
                    if path in text:
                        problems.append(f"cell {index}: an absolute path ({path})")
                        break
    return problems


def text_outputs(nb) -> list[list[str]]:
    """Per code cell, its text outputs (streams, text/plain, text/html) and the kinds of its images."""
    out = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        row = []
        for output in coalesce_streams(cell.outputs):
            row += [_joined(t) for t in _texts(output)]
            row += sorted(k for k in output.get("data", {}) if k.startswith("image/"))
        out.append(row)
    return out


def write(nb, path: Path) -> None:
    """Write ``nb`` to ``path`` atomically."""
    import nbformat

    text = nbformat.writes(nb)
    if not text.endswith("\n"):
        text += "\n"
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def run(path: Path, check: bool = False) -> list[str]:
    """Execute one notebook: write it back (or, with ``check``, compare); the problems found."""
    import nbformat

    path = Path(path).resolve()
    committed = nbformat.read(path, as_version=4)
    nb = strip(execute(copy.deepcopy(committed), path.parent))
    problems = volatile_text(nb)
    if check:
        if text_outputs(nb) != text_outputs(committed):
            problems.append("the committed outputs differ from what executing the notebook gives "
                            f"(run python docs/execute_notebooks.py {path.relative_to(ROOT)})")
        return problems
    if not problems:
        write(nb, path)
    return problems


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("notebooks", nargs="*", type=Path, help="notebooks (default: notebooks/*.ipynb)")
    parser.add_argument("--check", action="store_true", help="execute and compare with the committed outputs")
    args = parser.parse_args(argv)
    paths = args.notebooks or sorted((ROOT / "notebooks").glob("*.ipynb"))
    failed = 0
    for path in paths:
        problems = run(path, check=args.check)
        print(f"{path}: " + ("; ".join(problems) if problems else ("as committed" if args.check else "executed")))
        failed += bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
