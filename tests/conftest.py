import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "design"

os.environ.setdefault("MPLBACKEND", "Agg")


def _session_home() -> Path:
    """One temporary folder for the whole test session, shared by the pytest-xdist workers.

    The first process to import this file (pytest itself, or the xdist
    controller) makes it and records it in ``$FUZZYHINF_TEST_HOME``; the
    workers it starts inherit the variable and use the same folder.
    """
    given = os.environ.get("FUZZYHINF_TEST_HOME")
    if given and Path(given).is_dir():
        return Path(given)
    folder = Path(tempfile.mkdtemp(prefix="fuzzyhinf-tests-"))  # mode 0700: the library cache accepts it
    os.environ["FUZZYHINF_TEST_HOME"] = str(folder)
    os.environ["FUZZYHINF_TEST_HOME_OWNER"] = str(os.getpid())
    return folder


#: Where the suite keeps what tools would write into the user's home: the compiled-library cache
#: (shared by the xdist workers; its writes are atomic and verified), Matplotlib's, IPython's,
#: Jupyter's and JupyterLab's folders, the XDG cache and Selenium's cache.
SESSION_HOME = _session_home()
HOME_VARIABLES = {
    "FUZZYHINF_CACHE": "fuzzyhinf-cache",
    "MPLCONFIGDIR": "matplotlib",
    "IPYTHONDIR": "ipython",
    "JUPYTER_CONFIG_DIR": "jupyter/config",
    "JUPYTER_DATA_DIR": "jupyter/data",
    "JUPYTER_RUNTIME_DIR": "jupyter/runtime",
    "JUPYTERLAB_SETTINGS_DIR": "jupyterlab/settings",
    "JUPYTERLAB_WORKSPACES_DIR": "jupyterlab/workspaces",
    "XDG_CACHE_HOME": "xdg-cache",
    "XDG_CONFIG_HOME": "xdg-config",
    "SE_CACHE_PATH": "selenium",
}
for _variable, _sub in HOME_VARIABLES.items():
    (SESSION_HOME / _sub).mkdir(parents=True, exist_ok=True)
    os.environ[_variable] = str(SESSION_HOME / _sub)


#: Test modules whose module-scoped fixtures are costly (a served page and a browser, a robustness study, a
#: Dask cluster, compiled exports and firmware kept per process, a written report): with ``--dist loadgroup``
#: (pyproject.toml) all their tests run in one xdist worker, so the fixture is built once; every other test
#: goes where a worker is free.
XDIST_TOGETHER = ("test_studio_browser", "test_certificates", "test_scaleout", "test_export_c", "test_export_fmu",
                  "test_report", "test_export_mcu", "test_baselines_export",
                  "test_benchmark")


#: The modules of the longest tests (the notebooks' executions, the browser, the property and fuzz tests, the
#: docs' quoted outputs, the firmware under QEMU): collected first, so that the workers do not end on one of
#: them while the other waits.  Within a module the order stays the file's.
SLOW_FIRST = ("test_notebooks", "test_studio_browser", "test_spr_property", "test_fuzz_cli", "test_docs_outputs",
              "test_export_mcu")


def pytest_configure(config):
    """Per-test CPU seconds when ``$FUZZYHINF_TEST_CPU`` names a JSON file (tests/cpu_record.py)."""
    import cpu_record
    cpu_record.register(config)


def _module(item) -> str:
    return item.module.__name__.rpartition(".")[2] if getattr(item, "module", None) is not None else ""


def pytest_collection_modifyitems(config, items):
    for item in items:
        if _module(item) in XDIST_TOGETHER:
            item.add_marker(pytest.mark.xdist_group(_module(item)))
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(_module(item), len(rank)))  # stable: the rest keep their order


def pytest_unconfigure(config):
    """The process that made the session folder removes it (not an xdist worker)."""
    if hasattr(config, "workerinput") or os.environ.get("FUZZYHINF_TEST_HOME_OWNER") != str(os.getpid()):
        return
    shutil.rmtree(SESSION_HOME, ignore_errors=True)


@pytest.fixture
def trolley_doc():
    return json.loads((DESIGNS / "trolley.json").read_text())


@pytest.fixture
def third_doc():
    return json.loads((DESIGNS / "third_order.json").read_text())


@pytest.fixture(scope="module")
def short_trolley():
    """The trolley's case-A closed loop over 0.05 s (500 steps) and its run design."""
    from fuzzyhinf.closedloop import ClosedLoop
    from fuzzyhinf.design import load_design
    from fuzzyhinf.scenarios import build_scenario

    design = load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}})
    scenario = build_scenario(design, "A")
    run_design = scenario.apply_to_design(design)
    return ClosedLoop(run_design, scenario), run_design


@pytest.fixture
def write_doc(tmp_path):
    """Write a document (dict or raw text) to a temporary file and return its path."""
    def _write(doc, name="design.json"):
        p = tmp_path / name
        p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
        return p
    return _write


def refused(capsys, argv, *needles):
    """Run ``fuzzyhinf.cli.main(argv)``: exit 2, no traceback, a message holding each needle."""
    from fuzzyhinf.cli import main
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    return err
