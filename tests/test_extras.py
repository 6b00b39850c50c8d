"""A lean core and named extras (issue 26, item 2).

The core install runs check-spr, design, simulate, compare (without tuning),
report, demo, export c, ablation and repair; everything else needs an extra
of ``pyproject.toml``.  The libraries of the extras are blocked here in a
fresh interpreter (an import of one raises ``ModuleNotFoundError``, as in an
install without them): the core verbs must not import them, and the others
must stop with ``MissingExtraError`` naming the extra (exit 2, one line).
"""
import ast
import json
import subprocess
import sys
import textwrap
import tomllib

import pytest
from conftest import ROOT

import fuzzyhinf
from fuzzyhinf.errors import MissingExtraError
from fuzzyhinf.extras import EXTRA_OF, FEATURE_OF, require

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
#: The distribution of each optional library's top-level module (the names pyproject.toml lists).
DISTRIBUTION = {"optuna": "optuna", "cmaes": "cmaes", "pandas": "pandas", "pyarrow": "pyarrow", "SALib": "salib",
                "distributed": "distributed", "dask": "distributed", "fmpy": "fmpy", "panel": "panel",
                "bokeh": "bokeh", "selenium": "selenium"}
BLOCK = """
import importlib.abc, sys
BLOCKED = {blocked!r}
class _NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, _NotInstalled())
"""


def _requirement_names(entries) -> set:
    import re
    return {re.split(r"[<>=!\[;\s]", e, maxsplit=1)[0].lower() for e in entries}


def _run(code: str, blocked=tuple(EXTRA_OF), cwd=None) -> subprocess.CompletedProcess:
    script = BLOCK.format(blocked=sorted(blocked)) + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=cwd or ROOT,
                          timeout=900)


def test_the_core_dependencies_hold_no_extra_library():
    core = _requirement_names(PYPROJECT["dependencies"])
    assert core == {"numpy", "scipy", "sympy", "control", "casadi", "cvxpy", "clarabel", "jsonschema",
                    "matplotlib"}
    assert not core & set(DISTRIBUTION.values())


def test_each_library_is_in_the_extra_the_helper_names():
    extras = PYPROJECT["optional-dependencies"]
    for module, extra in EXTRA_OF.items():
        assert DISTRIBUTION[module] in _requirement_names(extras[extra]) or (
            module == "dask" and "distributed" in _requirement_names(extras[extra])), (module, extra)
        assert extra in FEATURE_OF
    assert extras["all"] == ["fuzzyhinf[tune,studies,cluster,fmu,studio]"]
    assert "fuzzyhinf[tune]" in extras["studies"]  # robustness's worst-case search is tune's CMA-ES
    assert "fuzzyhinf[all,docs]" in extras["dev"] and "pytest-xdist" in _requirement_names(extras["dev"])


def test_no_module_imports_an_extra_library_but_through_require():
    direct, unknown = [], []
    for path in sorted((ROOT / "fuzzyhinf").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                     else [])
            direct += [f"{path.relative_to(ROOT)}:{node.lineno} {n}" for n in names
                       if n.split(".")[0] in EXTRA_OF]
            if (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "require" and node.args
                    and isinstance(node.args[0], ast.Constant)):
                if node.args[0].value.split(".")[0] not in EXTRA_OF:
                    unknown.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.args[0].value}")
    assert not direct, f"import these through fuzzyhinf.extras.require: {direct}"
    assert not unknown, f"require() of a module no extra brings: {unknown}"


def test_require_imports_and_names_the_extra():
    from optuna.trial import TrialState

    assert require("optuna.trial", "TrialState") is TrialState
    assert require("optuna").trial.TrialState is TrialState
    assert require("bokeh.models", "Span", "Range1d")[1].__name__ == "Range1d"
    with pytest.raises(KeyError):
        require("numpy")  # not an optional library: a mistake in fuzzyhinf
    err = MissingExtraError("tune", "optuna", "tuning (Optuna)")
    assert isinstance(err, ImportError) and fuzzyhinf.MissingExtraError is MissingExtraError
    assert str(err) == "tuning (Optuna) needs optuna, which is not installed: pip install 'fuzzyhinf[tune]'"
    assert (err.extra, err.module, err.name, err.install) == ("tune", "optuna", "optuna",
                                                              "pip install 'fuzzyhinf[tune]'")


def test_the_core_verbs_import_no_extra(tmp_path):
    run = _run(f"""
        import json, sys
        import fuzzyhinf
        from fuzzyhinf.cli import main
        from fuzzyhinf.design import load_design, save_design
        save_design(load_design("trolley").with_changes({{"simulation": {{"T": 0.02}}}}), "short.json")
        verbs = [["check-spr", "trolley"], ["check-spr", "trolley", "--convention", "realizable", "--repair",
                  "-o", "fixed.json"], ["design", "validate", "third_order"],
                 ["design", "place", "trolley", "--poles", "-10", "-12", "--spr-observer", "60", "-o", "p.json"],
                 ["simulate", "pendulum", "--case", "A", "--T", "0.02", "--json"],
                 ["compare", "trolley", "--cases", "A", "D", "--T", "0.02", "--ablation", "--no-progress"],
                 ["report", "short.json", "--cases", "A", "--no-sample-sweep", "-o", "rep", "--no-progress"],
                 ["demo", "--designs", "short.json", "--out", "demo"],
                 ["export", "c", "rate_actuator", "-o", "c"], ["examples"]]
        codes = [main(v) for v in verbs]
        fuzzyhinf.simulate(fuzzyhinf.load_design("third_order"), T=0.02)
        print(json.dumps({{"codes": codes, "loaded": sorted(m for m in {sorted(EXTRA_OF)!r} if m in sys.modules)}}))
        """, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out == {"codes": [0] * 10, "loaded": []}, run.stderr[-3000:]
    assert "internal error" not in run.stderr


@pytest.mark.parametrize("argv, extra", [
    (["tune", "trolley", "--trials", "2", "-o", "t.json"], "tune"),
    (["compare", "trolley", "--tune-both", "--trials", "2"], "tune"),
    (["montecarlo", "trolley", "--vary", "plant.params.m=uniform(0.9,1.1)", "--runs", "4", "-o", "mc"], "studies"),
    (["robustness", "trolley", "--vary", "plant.params.m=uniform(0.9,1.1)", "--runs", "4", "--require",
      "MSE<=0.2", "-o", "rob"], "studies"),
    (["benchmark", "trolley", "--trials", "2", "-o", "bench"], "tune"),
    (["benchmark", "trolley", "--trials", "2", "--vary", "plant.params.m=uniform(0.9,1.1)", "--runs", "4",
      "--require", "MSE<=0.2", "-o", "bench"], "studies"),
    (["studio", "trolley", "--no-browser"], "studio"),
    (["export", "fmu", "trolley", "-o", "trolley.fmu"], "fmu"),
])
def test_a_verb_without_its_extra_exits_2_naming_it(argv, extra, tmp_path):
    run = _run(f"import sys\nfrom fuzzyhinf.cli import main\nsys.exit(main({argv!r}))", cwd=tmp_path)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    assert lines[0].endswith(f"pip install 'fuzzyhinf[{extra}]'") and "internal error" not in lines[0], lines
    assert list(tmp_path.iterdir()) == []  # refused before any work


def test_a_cluster_option_without_dask_names_the_cluster_extra(tmp_path):
    argv = ["montecarlo", "trolley", "--vary", "plant.params.m=uniform(0.9,1.1)", "--runs", "4", "--dask-workers",
            "2", "-o", "mc"]
    run = _run(f"import sys\nfrom fuzzyhinf.cli import main\nsys.exit(main({argv!r}))", blocked=["distributed", "dask"],
               cwd=tmp_path)
    assert run.returncode == 2 and run.stderr.strip().endswith("pip install 'fuzzyhinf[cluster]'"), run.stderr


def test_the_python_api_raises_missing_extra_error():
    run = _run("""
        import json
        import fuzzyhinf as fh
        d = fh.load_design("trolley").with_changes({"simulation": {"T": 0.01}})
        calls = {"tune": lambda: fh.tune(d, cases=["A"], trials=2, progress=False),
                 "to_pandas": lambda: fh.simulate(d).to_pandas(),
                 "ensemble": lambda: fh.ensemble(d, [{"controller.lambda": 0.01}], "A", progress=False),
                 "studio": lambda: fh.studio(d),
                 "export_fmu": lambda: fh.export_fmu(d, "x.fmu", sample_time=0.001)}
        out = {}
        for name, call in calls.items():
            try:
                call()
                out[name] = None
            except fh.MissingExtraError as exc:
                out[name] = [exc.extra, isinstance(exc, ImportError), str(exc)]
        print(json.dumps(out))
        """)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    expected = {"tune": "tune", "to_pandas": "studies", "ensemble": "studies", "studio": "studio", "export_fmu": "fmu"}
    assert {k: v and v[0] for k, v in out.items()} == expected, out
    assert all(v[1] and v[2].endswith(f"pip install 'fuzzyhinf[{v[0]}]'") for v in out.values()), out
