"""Heavy libraries load where their objects are made, not before.

Each statement runs in a fresh interpreter, so modules imported by other
tests cannot hide (or fake) a heavy import.  The simulation path (the
design loader, the closed loop, the engine, ensembles, the ``simulate``
verb) needs NumPy, SciPy and CasADi only; python-control loads where its
objects are made (placement, ``to_iosystem``, the checks' systems), sympy
for the exact proofs, cvxpy for the KYP certificate, optuna for tuning,
matplotlib for figures, pandas/pyarrow for tables and files, Dask for
scale-out, FMPy for FMU checks.
"""
import json
import subprocess
import sys

import pytest
from conftest import DESIGNS, ROOT

HEAVY = ("casadi", "sympy", "control", "cvxpy", "matplotlib", "optuna", "pandas", "distributed", "dask", "pyarrow",
         "fmpy", "jsonschema", "scipy")
#: What the simulation path may load (NumPy is not heavy here; scipy.linalg is the Lyapunov solve).
SIMULATION = ["casadi", "scipy"]


def _heavy_modules_after(statement: str) -> list:
    code = (f"{statement}\nimport sys, json\n"
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("statement", [
    "import fuzzyhinf",
    "import fuzzyhinf.design",
    "import fuzzyhinf.fuzzy",
    "from fuzzyhinf import Design, DesignError, load_design, parse_design, save_design",
])
def test_import_loads_no_heavy_module(statement):
    assert _heavy_modules_after(statement) == []


def test_loading_a_design_needs_only_the_schema_validator():
    loaded = _heavy_modules_after(
        f"import fuzzyhinf\nd = fuzzyhinf.load_design({str(DESIGNS / 'trolley.json')!r})\nd.rules, d.steps, d.K")
    assert loaded == ["jsonschema"]  # exact numbers are fractions.Fraction: no sympy


@pytest.mark.parametrize("statement", [
    "import fuzzyhinf.simulation",
    "import fuzzyhinf.ensembles",
    "import fuzzyhinf.engine",
    f"import fuzzyhinf\nfuzzyhinf.simulate({str(DESIGNS / 'trolley.json')!r}, T=0.01)",
])
def test_the_simulation_path_loads_numpy_scipy_and_casadi_only(statement):
    loaded = _heavy_modules_after(statement)
    assert set(loaded) <= set(SIMULATION + ["jsonschema"]), loaded


def test_an_ensemble_loads_no_control_sympy_cvxpy_optuna_or_plots():
    statement = (f"import fuzzyhinf\nd = fuzzyhinf.load_design({str(DESIGNS / 'trolley.json')!r})"
                 ".with_changes({'simulation': {'T': 0.01}})\n"
                 "fuzzyhinf.ensemble(d, [{'controller.lambda': 0.01, 'controller.alpha': 20}, "
                 "{'controller.lambda': 0.02, 'controller.alpha': 15}], 'A', progress=False)")
    loaded = _heavy_modules_after(statement)  # pandas holds the table
    assert not {"control", "matplotlib", "sympy", "cvxpy", "optuna"} & set(loaded), loaded


def test_the_simulate_verb_loads_no_control_sympy_or_plots(tmp_path):
    statement = ("from fuzzyhinf.cli import main\n"
                 f"rc = main(['simulate', {str(DESIGNS / 'trolley.json')!r}, '--case', 'A', '--T', '0.01', '--json'])\n"
                 "assert rc == 0, rc")
    loaded = _heavy_modules_after(statement)
    assert not {"control", "matplotlib", "sympy", "cvxpy", "optuna"} & set(loaded), loaded


def test_python_control_loads_where_its_objects_are_made():
    loaded = _heavy_modules_after(
        f"import fuzzyhinf\nd = fuzzyhinf.load_design({str(DESIGNS / 'trolley.json')!r})\n"
        "fuzzyhinf.feedback_gain([-10, -12])")
    assert "control" in loaded and "sympy" not in loaded  # (python-control imports matplotlib itself)


def test_lazy_names_still_resolve():
    import fuzzyhinf
    assert callable(fuzzyhinf.check_design) and callable(fuzzyhinf.simulate)
    with pytest.raises(AttributeError):
        fuzzyhinf.no_such_name  # noqa: B018


def test_json_of_the_heavy_list_is_a_list():  # the helper itself: a statement that loads nothing known
    assert json.loads(json.dumps(_heavy_modules_after("x = 1"))) == []
