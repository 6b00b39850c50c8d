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
    """Code cells that end by showing a fuzzyhinf figure (fuzzyhinf.plotting or the ensemble report's)."""
    return [c for c in nb.cells if c.cell_type == "code"
            and ("fuzzyhinf.plotting" in c.source or "fuzzyhinf.ensemble_report" in c.source)]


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


def test_trolley_notebook_lambda_sweep_tick_labels_do_not_overlap():
    # the figure cell of the λ sweep, run on made-up metrics (MPLBACKEND=Agg, conftest): its visible x tick
    # labels keep apart (they were 3×10⁻³, 4×10⁻³, 6×10⁻³ minor labels running into each other)
    from types import SimpleNamespace

    nb = nbformat.read(REPO / "notebooks" / "01_trolley_design.ipynb", as_version=4)
    cell = next(c for c in nb.cells if c.cell_type == "code" and "semilogx" in c.source)
    lambdas = [0.0025, 0.005, 0.01, 0.02, 0.04, 0.08]
    scope = {"lambdas": lambdas, "runs": [SimpleNamespace(MSE=0.01 * (i + 1), J2=10.0 * (i + 1)) for i in range(6)]}
    exec(cell.source, scope)
    fig = scope["fig"]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        lo, hi = ax.get_xlim()
        ticks = [(tick, label) for tick, label in zip(ax.xaxis.get_major_ticks() + ax.xaxis.get_minor_ticks(),
                                                      ax.get_xticklabels() + ax.get_xticklabels(minor=True))
                 if label.get_text() and lo <= tick.get_loc() <= hi]
        boxes = sorted((label.get_window_extent(renderer) for _, label in ticks), key=lambda b: b.x0)
        assert len(boxes) >= 3
        assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:])), [label.get_text() for _, label in ticks]
    scope["plt"].close(fig)
