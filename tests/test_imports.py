"""``import fuzzyhinf`` stays light: the heavy libraries load when first needed (issue 12, item 4).

Each statement runs in a fresh interpreter, so modules imported by other
tests cannot hide (or fake) a heavy import.
"""
import subprocess
import sys

import pytest
from conftest import DESIGNS, ROOT

HEAVY = ("casadi", "sympy", "control", "cvxpy", "matplotlib")


def _heavy_modules_after(statement: str) -> list:
    code = (f"{statement}\nimport sys\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return eval(run.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("statement", [
    "import fuzzyhinf",
    "import fuzzyhinf.design",
    "import fuzzyhinf.fuzzy",
    "from fuzzyhinf import Design, DesignError, load_design, parse_design, save_design",
])
def test_import_loads_no_heavy_module(statement):
    assert _heavy_modules_after(statement) == []


def test_loading_a_design_needs_only_sympy():
    loaded = _heavy_modules_after(
        f"import fuzzyhinf\nd = fuzzyhinf.load_design({str(DESIGNS / 'trolley.json')!r})\nd.rules, d.steps")
    assert loaded == ["sympy"]  # the exact gains are sympy Rationals; no casadi, control, cvxpy, matplotlib


def test_lazy_names_still_resolve():
    import fuzzyhinf
    assert callable(fuzzyhinf.check_design) and callable(fuzzyhinf.simulate)
    with pytest.raises(AttributeError):
        fuzzyhinf.no_such_name  # noqa: B018
