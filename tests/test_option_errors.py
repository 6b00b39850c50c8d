"""Options, arguments and environment variables are OptionError, the content of a design DesignError.

Two checks: the source (every ``DesignError(field, ...)`` the package can raise names a field of the
design document, followed back through the variables and the callers that give it its name), and
the behaviour (public functions given bad options raise :class:`fuzzyhinf.OptionError` naming the
option; the command line reports both kinds in one line, exit 2).
"""
import ast
import json

import pytest
from conftest import DESIGNS, ROOT, refused

import fuzzyhinf as fh
from fuzzyhinf.errors import DesignError, OptionError

PACKAGE = ROOT / "fuzzyhinf"
#: The first component of every design field: the design document's top-level keys, "" (the whole
#: document) and "design" (the design as a whole, e.g. one whose runs diverge).
DESIGN_KEYS = frozenset(json.loads((PACKAGE / "schema" / "design-1.json").read_text())["properties"]) | {"", "design"}
#: First arguments that are not followed further: the field of a DesignError being re-raised with more
#: context (it was checked where it was raised), and the schema path of a jsonschema error.
RE_RAISED = ("exc.field", "err.field", "self.field", "json_path(")


# --- the source ---------------------------------------------------------------------------------------------

#: Fields that are design paths by construction, where the source cannot show it (each with why):
#: (module, function, the first argument's text).
BY_CONSTRUCTION = {
    ("fuzzyhinf/ensembles.py", "_numbers", "path"): "a column of the runs table, accepted by resolve_path",
    ("fuzzyhinf/ensembles.py", "_refuse_row", "path"): "a column of the runs table, accepted by resolve_path",
    ("fuzzyhinf/ensembles.py", "_check_projection_sets", "column"): "the varied column of a projection-rule field",
    ("fuzzyhinf/ensembles.py", "_row_design", "key"): "closedloop.structure_difference: the design field that differs",
    ("fuzzyhinf/sampling.py", "_check_domain", "path"): "a varied path, accepted by resolve_path before the draws",
    ("fuzzyhinf/projection_sets.py", "check_projection_sets", "field"): "projection_set_violation: an adaptation.* field",
}


class _Source:
    """Every module's functions, to follow a field name back to where it is written."""

    def __init__(self):
        self.modules = {p: ast.parse(p.read_text(), str(p)) for p in sorted(PACKAGE.rglob("*.py"))}
        self.parents = {}
        self._calls = None
        for path, tree in self.modules.items():
            self.add(path, tree)

    def add(self, path, tree):
        self.modules[path] = tree
        self._calls = None  # the index of calls by name, made again on the next calls_of
        for node in ast.walk(tree):
            for child in ast.iter_child_nodes(node):
                self.parents[child] = node

    def _calls_by_name(self) -> dict:
        """``name -> [(path, call), ...]``: every call of a function or method of that name, in module order
        and, within a module, in ``ast.walk`` order (made once, not per followed parameter)."""
        if self._calls is None:
            self._calls = {}
            for p, tree in self.modules.items():
                for node in ast.walk(tree):
                    if isinstance(node, ast.Call):
                        f = node.func
                        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
                        self._calls.setdefault(name, []).append((p, node))
        return self._calls

    def enclosing(self, node):
        node = self.parents.get(node)
        while node is not None and not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            node = self.parents.get(node)
        return node

    def calls_of(self, path, function):
        """``(path, call)`` of every call of ``function`` (a private one: in its own module only)."""
        for p, node in self._calls_by_name().get(function.name, ()):
            if not (function.name.startswith("_") and p != path):
                yield p, node

    def converted(self, call) -> bool:
        """Whether ``call`` sits in a ``try`` whose ``except DesignError`` raises another error instead."""
        node, child = self.parents.get(call), call
        while node is not None and not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if isinstance(node, ast.Try) and child in node.body:
                for handler in node.handlers:
                    if handler.type is not None and "DesignError" in ast.unparse(handler.type) and any(
                            isinstance(r, ast.Raise) and isinstance(r.exc, ast.Call)
                            and ast.unparse(r.exc.func) != "DesignError" for r in ast.walk(handler)):
                        return True
            node, child = self.parents.get(node), node
        return False

    def names(self, path, expr, depth=0):
        """The field names ``expr`` can hold: the literal start of each, or ``("?", text)`` when unknown."""
        text = ast.unparse(expr)
        if depth > 6 or text.startswith(RE_RAISED):
            return [("ok", text)]
        function = self.enclosing(expr)
        key = (str(path.relative_to(ROOT)), function.name if function else "", text)
        if key in BY_CONSTRUCTION:
            return [("ok", text)]
        if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
            return [("literal", expr.value)]
        if isinstance(expr, ast.JoinedStr):
            first = expr.values[0] if expr.values else ast.Constant("")
            if isinstance(first, ast.Constant):
                return [("literal", first.value)]
            return self.names(path, first.value, depth + 1)
        if isinstance(expr, ast.BoolOp):
            return [n for v in expr.values for n in self.names(path, v, depth + 1)]
        if isinstance(expr, ast.IfExp):
            return self.names(path, expr.body, depth + 1) + self.names(path, expr.orelse, depth + 1)
        if isinstance(expr, ast.Tuple):
            return [n for v in expr.elts for n in self.names(path, v, depth + 1)]
        if isinstance(expr, ast.Call) and ast.unparse(expr.func) == "str" and expr.args:
            return self.names(path, expr.args[0], depth + 1)
        if isinstance(expr, ast.Name):
            return self._variable(path, expr, function, depth)
        return [("?", text)]

    def _variable(self, path, expr, function, depth):
        """The values a variable can hold: its assignments, else (a parameter) what the callers pass;
        a nested function's free variable is looked up in the function around it."""
        while function is not None:
            found = self._assigned(path, expr.id, function, depth)
            if found is None:
                found = self._passed(path, expr.id, function, depth)
            if found is not None:
                return found
            function = self.enclosing(function)
        return [("?", expr.id)]

    def _assigned(self, path, name, function, depth):
        out = []
        for node in ast.walk(function):
            if not isinstance(node, ast.Assign) or self.enclosing(node) is not function:
                continue
            for target in node.targets:
                if isinstance(target, ast.Name) and target.id == name:
                    out += self.names(path, node.value, depth + 1)
                elif isinstance(target, ast.Tuple) and any(isinstance(e, ast.Name) and e.id == name
                                                           for e in target.elts):
                    k = next(i for i, e in enumerate(target.elts) if isinstance(e, ast.Name) and e.id == name)
                    values = [node.value.body, node.value.orelse] if isinstance(node.value, ast.IfExp) \
                        else [node.value]
                    for value in values:
                        item = value.elts[k] if isinstance(value, ast.Tuple) else value
                        out += self.names(path, item, depth + 1)
        return out or None

    def _passed(self, path, name, function, depth):
        args = function.args
        params = [a.arg for a in (*args.posonlyargs, *args.args)]
        if name not in params + [a.arg for a in args.kwonlyargs]:
            return None
        if params and params[0] in ("self", "cls") and isinstance(self.parents.get(function), ast.ClassDef):
            params = params[1:]
        out = []
        default = _default(args, name)
        for caller_path, call in self.calls_of(path, function):
            if self.converted(call):
                continue  # the caller turns this DesignError into an OptionError of its own
            given = _argument(call, params, name)
            if given is None:
                if default is None:
                    continue  # passed as *args or **kwargs: not followed
                given = default
            out += self.names(caller_path, given, depth + 1)
        if default is not None:
            out += self.names(path, default, depth + 1)
        return out or [("?", f"{name} (a parameter of {function.name} no call gives)")]


def _default(args, name):
    positional = [*args.posonlyargs, *args.args]
    for a, d in zip(positional[len(positional) - len(args.defaults):], args.defaults):
        if a.arg == name:
            return d
    for a, d in zip(args.kwonlyargs, args.kw_defaults):
        if a.arg == name:
            return d
    return None


def _argument(call, params, name):
    for kw in call.keywords:
        if kw.arg == name:
            return kw.value
    i = params.index(name) if name in params else None
    if i is not None and i < len(call.args) and not any(isinstance(a, ast.Starred) for a in call.args[:i + 1]):
        return call.args[i]
    return None


def _design_field(name: str) -> bool:
    head = name.split(".")[0].split("[")[0]
    return head in DESIGN_KEYS


@pytest.fixture(scope="module")
def source():
    return _Source()


def _design_error_sites(source):
    for path, tree in source.modules.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and ast.unparse(node.func) == "DesignError" and node.args:
                yield path, node


def test_every_design_error_names_a_field_of_the_design(source):
    """A DesignError whose field is an option, an argument or an environment variable is an OptionError."""
    sites = list(_design_error_sites(source))
    assert len(sites) > 50  # the scan sees the package (design.py alone raises dozens)
    offenders = []
    for path, call in sites:
        for kind, name in source.names(path, call.args[0]):
            where = f"{path.relative_to(ROOT)}:{call.lineno}"
            if kind == "?":
                offenders.append(f"{where}: the field {name!r} cannot be followed to a design path")
            elif kind == "literal" and (not _design_field(name) or name.startswith(("-", "$"))
                                        or "FUZZYHINF_" in name):
                offenders.append(f"{where}: DesignError({name!r}, ...) names no design field (an option: OptionError)")
    assert not offenders, "\n".join(offenders)


def test_the_source_check_catches_an_option_named_as_a_design_field(tmp_path, source):
    """The check above fails on each way an option name reaches a DesignError (it can fail)."""
    code = '''
def checked(value, name, low):
    if value < low:
        raise DesignError(name, value, "an integer")

def direct(seed):
    raise DesignError("seed", seed, "an integer >= 0")

def env():
    raise DesignError("FUZZYHINF_THREADS", "x", "a positive integer")

def through(runs):
    return checked(runs, "runs", 1)

def dashed(option="--resume"):
    raise DesignError(option, 1, "parts of the same computation")

def fine(value):
    raise DesignError(f"plant.params.{value}", value, "a number")
'''
    path = PACKAGE / "_probe.py"
    source.add(path, ast.parse(code))
    try:
        found = {}
        for p, call in _design_error_sites(source):
            if p == path:
                function = source.enclosing(call).name
                found[function] = [name for kind, name in source.names(p, call.args[0])
                                   if kind == "?" or not _design_field(name) or name.startswith(("-", "$"))]
        assert found["direct"] == ["seed"] and found["env"] == ["FUZZYHINF_THREADS"]
        assert found["checked"] == ["runs"] and found["dashed"] == ["--resume"] and found["fine"] == []
    finally:
        del source.modules[path]


# --- the behaviour --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def trolley():
    return fh.load_design(DESIGNS / "trolley.json")


VARY = {"plant.params.m": "uniform(0.8, 1.2)", "plant.params.k": "uniform(8, 12)"}


def _calls(d, tmp):
    from fuzzyhinf.ablation import simulate_variant
    from fuzzyhinf.certificates import clopper_pearson_upper, runs_needed, uncertain_inputs
    from fuzzyhinf.design import sensitivity_variant
    from fuzzyhinf.objective import parse_objective
    from fuzzyhinf.placement import place_design
    from fuzzyhinf.requirements import parse_requirements
    from fuzzyhinf.sampling import parse_distribution
    from fuzzyhinf.scaleout import map_chunks
    from fuzzyhinf.scenarios import build_scenario
    from fuzzyhinf.sobol import sobol_indices
    from fuzzyhinf.tuning import design_space
    return [
        ("seed", lambda: fh.simulate(d, seed=-1)),
        ("case", lambda: fh.simulate(d, case="Z")),
        ("observer_form", lambda: fh.simulate(d, observer_form="both")),
        ("parameters", lambda: fh.simulate(d, parameters={"no_such_entry": 1.0})),
        ("sample_time", lambda: fh.simulate(d, sample_time=1e-5)),
        ("on_loss", lambda: build_scenario(d, "E", on_loss="keep")),
        ("trials", lambda: fh.tune(d, trials=0)),
        ("sampler", lambda: fh.tune(d, sampler="grid")),
        ("space.nothing", lambda: design_space(d, {"nothing": [1, 2]})),
        ("confidence", lambda: fh.robustness(d, VARY, 10, "MSE<=1", confidence=2)),
        ("runs", lambda: fh.robustness(d, VARY, 0, "MSE<=1")),
        ("vary", lambda: uncertain_inputs(d, {"plant.params.m": "normal(1, 0.1)"}, "vary")),
        ("confidence", lambda: clopper_pearson_upper(0, 10, 2)),
        ("target", lambda: runs_needed(1.5)),
        ("sobol_samples", lambda: sobol_indices(VARY, lambda t: t.iloc[:, 0].to_numpy(), samples=100)),
        ("substeps", lambda: fh.export_c(d, tmp / "c", substeps=0)),
        ("sample_time", lambda: fh.ControllerPart(d, sample_time=-1.0)),
        ("part", lambda: fh.to_iosystem(d, part="observer")),
        ("case", lambda: fh.to_iosystem(d, part="plant", case="D")),
        ("n", lambda: fh.sample(d, VARY, 0)),
        ("method", lambda: fh.sample(d, VARY, 4, method="sobol")),
        ("vary['plant.params.m']", lambda: fh.sample(d, {"plant.params.m": "uniform(2, 1)"}, 4)),
        ("--vary", lambda: parse_distribution("triangle(1, 2)", "--vary")),
        ("runs", lambda: fh.ensemble(d, [])),
        ("seed", lambda: fh.ensemble(d, [{"plant.params.m": 1.0}], seed=-1)),
        ("signals", lambda: fh.ensemble(d, [{"plant.params.m": 1.0}], signals=("nothing",))),
        ("convention", lambda: fh.check_design(d, convention="both")),
        ("factor", lambda: sensitivity_variant(d, 0)),
        ("poles", lambda: place_design(d, ["-1"], spr_observer=30.0)),
        ("observer_poles", lambda: place_design(d, ["-1", "-2"])),  # neither observer_poles nor spr_observer
        ("variant", lambda: simulate_variant(d, "no_theta", T=0.001)),
        ("workers", lambda: map_chunks(print, [(1,)], workers=0)),
        ("objective", lambda: parse_objective("MSE - J2")),
        ("--require", lambda: parse_requirements("MSE < 0.2")),
    ]


def test_bad_options_of_public_functions_are_option_errors(trolley, tmp_path):
    for option, call in _calls(trolley, tmp_path):
        with pytest.raises(OptionError) as info:
            call()
        assert not isinstance(info.value, DesignError)
        assert info.value.option == option, (option, str(info.value))
        assert option in str(info.value)
    assert not (tmp_path / "c").exists()  # refused before anything was written


def test_environment_variables_are_option_errors(monkeypatch):
    from fuzzyhinf.ensembles import check_ensemble_size, max_ensemble_memory

    monkeypatch.setenv("FUZZYHINF_MAX_ENSEMBLE_MEMORY", "lots")
    for call in (max_ensemble_memory, lambda: check_ensemble_size(10, 2)):
        with pytest.raises(OptionError) as info:
            call()
        assert info.value.option == "$FUZZYHINF_MAX_ENSEMBLE_MEMORY"
        assert str(info.value) == "FUZZYHINF_MAX_ENSEMBLE_MEMORY = 'lots': expected a positive number of bytes"
    monkeypatch.setenv("FUZZYHINF_MAX_ENSEMBLE_MEMORY", "1000")
    with pytest.raises(OptionError, match="runs"):
        check_ensemble_size(10**6, 2)


def test_grammar_errors_and_the_part_store_are_option_errors(tmp_path):
    import pandas as pd

    from fuzzyhinf.objective import ObjectiveError
    from fuzzyhinf.requirements import RequirementError
    from fuzzyhinf.study_folder import PartStore

    assert issubclass(RequirementError, OptionError) and issubclass(ObjectiveError, OptionError)
    assert not issubclass(RequirementError, DesignError) and not issubclass(ObjectiveError, DesignError)
    store = PartStore(tmp_path)
    store.save("A-00000", pd.DataFrame({"run": [0, 1], "seed": [0, 1]}))
    with pytest.raises(OptionError) as info:
        store.load("A-00000", pd.DataFrame({"run": [0, 1], "seed": [5, 6]}))
    assert info.value.option == "--resume"


def test_design_content_stays_a_design_error(trolley):
    with pytest.raises(DesignError) as info:
        fh.simulate(trolley.with_changes({"simulation": {"T": 1e7}}))  # a horizon the memory cannot hold
    assert info.value.field == "simulation.T" and not isinstance(info.value, OptionError)
    with pytest.raises(DesignError, match="plant.params.m"):
        fh.sample(trolley, {"plant.params.m": "uniform(-1, 1)"}, 4)  # a mass the plant cannot take


def test_option_error_is_public():
    assert "OptionError" in fh.__all__ and fh.OptionError is OptionError
    assert OptionError.__module__ == "fuzzyhinf.errors"


def test_the_command_line_reports_both_in_one_line_exit_2(capsys, tmp_path, write_doc, trolley_doc):
    err = refused(capsys, ["simulate", str(DESIGNS / "trolley.json"), "--case", "Z"], "field 'case'")
    assert len(err.strip().splitlines()) == 1 and err.startswith("fuzzyhinf simulate: error: ")
    trolley_doc["controller"]["lambda"] = -1
    err = refused(capsys, ["simulate", str(write_doc(trolley_doc))], "controller.lambda")
    assert len(err.strip().splitlines()) == 1 and err.startswith("fuzzyhinf simulate: error: ")
    err = refused(capsys, ["simulate", str(DESIGNS / "pendulum.json"), "--case", "I"], "field 'case'")
    assert len(err.strip().splitlines()) == 1  # a case the design cannot take (m = 0: no input rate)
