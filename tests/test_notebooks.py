"""The design notebooks execute top to bottom (so they cannot rot) and display their figures; each is
committed executed, with its figures, stripped of volatile metadata, and its committed outputs are
what executing it gives (``python docs/execute_notebooks.py NOTEBOOK`` writes them)."""
import copy
import importlib.util
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((REPO / "notebooks").glob("*.ipynb"))
_spec = importlib.util.spec_from_file_location("execute_notebooks", REPO / "docs" / "execute_notebooks.py")
executor = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(executor)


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
    """Code cells that end by showing a fuzzyhinf figure (fuzzyhinf.plotting, the ensemble, the robustness or
    the benchmark report's)."""
    return [c for c in nb.cells if c.cell_type == "code"
            and any(m in c.source for m in ("fuzzyhinf.plotting", "fuzzyhinf.ensemble_report",
                                            "fuzzyhinf.robustness_report", "fuzzyhinf.benchmark_report"))]


def test_there_are_notebooks():
    assert len(NOTEBOOKS) >= 4


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes_and_shows_figures(path, monkeypatch):
    # as Jupyter starts a kernel: no MPLBACKEND, so the kernel picks its inline backend
    monkeypatch.delenv("MPLBACKEND", raising=False)
    committed = nbformat.read(path, as_version=4)
    nb = execute(path, path.parent)
    cells = plotting_cells(nb)
    assert cells, "every notebook plots with fuzzyhinf.plotting"
    assert all(images(c) >= 1 for c in cells)
    # deterministic outputs: no timing, address or path that changes from run to run or machine to machine
    assert executor.volatile_text(nb) == []
    assert executor.text_outputs(executor.strip(nb)) == executor.text_outputs(committed), \
        f"the committed outputs of {path.name} are not what it prints now: run python docs/execute_notebooks.py {path.relative_to(REPO)}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_executed_and_stripped(path):
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), "run docs/execute_notebooks.py"
    assert all(images(c) >= 1 for c in plotting_cells(nb)), "committed without its figures"
    assert executor.volatile_text(nb) == []
    assert not any(o.get("output_type") == "error" for c in code for o in c.outputs)
    assert executor.strip(copy.deepcopy(nb)) == nb, "volatile metadata left in (python docs/execute_notebooks.py)"
    assert set(nb.metadata) == {"kernelspec", "language_info"} and nb.metadata.language_info == {"name": "python"}


def test_strip_removes_volatile_metadata_and_volatile_text_finds_paths():
    nb = nbformat.v4.new_notebook(metadata={"language_info": {"name": "python", "version": "3.11.2"},
                                            "widgets": {"state": {}}})
    cell = nbformat.v4.new_code_cell("print(1)", execution_count=7,
                                     metadata={"execution": {"iopub.execute_input": "2026-01-01T00:00:00Z"}})
    cell.outputs = [nbformat.v4.new_output("stream", text=f"wrote {REPO}/x.json at 0x7f3a2b4c5d60\n")]
    nb.cells = [cell]
    executor.strip(nb)
    assert nb.metadata["language_info"] == {"name": "python"} and "widgets" not in nb.metadata
    assert cell.metadata == {} and cell.execution_count == 1
    problems = executor.volatile_text(nb)
    assert any("memory address" in p for p in problems) and any("absolute path" in p for p in problems)


def test_text_outputs_do_not_depend_on_how_the_kernel_split_a_stream():
    def notebook(*texts):
        nb = nbformat.v4.new_notebook()
        cell = nbformat.v4.new_code_cell("...")
        cell.outputs = [nbformat.v4.new_output("stream", text=t) for t in texts]
        nb.cells = [cell]
        return nb
    one, split = notebook("a\nb\n"), notebook("a\n", "b\n")  # timing decides whether "b" is a message of its own
    assert executor.text_outputs(one) == executor.text_outputs(split) == [["a\nb\n"]]
    err = notebook("a\n")
    err.cells[0].outputs.append(nbformat.v4.new_output("stream", name="stderr", text="b\n"))
    assert executor.text_outputs(err) == [["a\n", "b\n"]]  # stdout and stderr stay apart
    assert len(split.cells[0].outputs) == 2  # the notebook itself is not changed


def test_user_guide_lists_every_notebook():
    guide = (REPO / "docs" / "user-guide.md").read_text(encoding="utf-8")
    missing = [p.name for p in NOTEBOOKS if p.name not in guide]
    assert not missing, f"docs/user-guide.md (Notebooks) does not list {missing}"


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
