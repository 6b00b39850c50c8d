import json
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "design"

os.environ.setdefault("MPLBACKEND", "Agg")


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
