"""The design notebooks execute top to bottom (so they cannot rot) and display their figures."""
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))


def execute(path: Path, cwd: Path):
    """Run a notebook in a fresh python3 kernel whose working directory is ``cwd``; fail on any error."""
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    return nb


def images(cell) -> int:
    return sum("image/png" in o.get("data", {}) for o in cell.get("outputs", []))


def plotting_cells(nb) -> list:
    """Code cells that end by showing a fuzzyhinf figure (fuzzyhinf.plotting, the ensemble or the robustness
    report's)."""
    return [c for c in nb.cells if c.cell_type == "code"
            and any(m in c.source for m in ("fuzzyhinf.plotting", "fuzzyhinf.ensemble_report",
                                            "fuzzyhinf.robustness_report"))]


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes_and_shows_figures(path, monkeypatch):
    # as Jupyter starts a kernel: no MPLBACKEND, so the kernel picks its inline backend
    monkeypatch.delenv("MPLBACKEND", raising=False)
    nb = execute(path, path.parent)
    cells = plotting_cells(nb)
    assert cells, "every notebook plots with fuzzyhinf.plotting"
    assert all(images(c) >= 1 for c in cells)


def test_trolley_notebook_runs_from_the_repository_root_headless(monkeypatch):
    # from the repository root, and with a non-interactive backend forced: the
    # figures the package returns still display (they carry their own PNG)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = execute(REPO / "notebooks" / "01_trolley_design.ipynb", REPO)
    cells = plotting_cells(nb)
    assert cells and all(images(c) >= 1 for c in cells)
