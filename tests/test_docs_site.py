"""The documentation site's sources: the API reference covers ``fuzzyhinf.__all__``, every public
function documents its parameters (numpydoc), and the generated pages and quoted errors are built
from the code (in the spirit of python-control's ``doc/test_*`` and ``docstrings_test.py``).

The site itself is built by ``.ci/run`` (``python -m sphinx -W -n -b html docs docs/_build/html``,
then ``python docs/check_site.py``); these tests need no Sphinx.
"""
import ast
import importlib.util
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
_spec = importlib.util.spec_from_file_location("fuzzyhinf_docs", DOCS / "_ext" / "fuzzyhinf_docs.py")
site = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(site)

#: numpydoc validation codes a public function must pass: every parameter documented (PR01), none
#: documented that does not exist (PR02), in the signature's order (PR03), "name : type" (PR10),
#: and a docstring at all (GL08).
CHECKS = ("PR01", "PR02", "PR03", "PR10", "GL08")


def public_objects():
    """(qualified name, object) of every name in ``fuzzyhinf.__all__`` and of the public methods and
    properties that the package's public classes define."""
    import fuzzyhinf

    for name in fuzzyhinf.__all__:
        obj = getattr(fuzzyhinf, name)
        yield f"fuzzyhinf.{name}", obj
        if not inspect.isclass(obj):
            continue
        for member_name, raw in vars(obj).items():
            if member_name.startswith("_"):
                continue
            function = raw.fget if isinstance(raw, property) else getattr(raw, "__func__", raw)
            if inspect.isfunction(function):
                yield f"fuzzyhinf.{name}.{member_name}", getattr(obj, member_name)


def attribute_names(obj) -> set:
    """Names documented in a class docstring's Attributes section (``f, g : callable`` gives both)."""
    from numpydoc.docscrape import ClassDoc

    names = set()
    for entry in ClassDoc(obj, config={"show_class_members": False})["Attributes"]:
        names.update(n.strip() for n in entry.name.split(","))
    return names


def numpydoc_problems(qualname: str, obj) -> list:
    """The :data:`CHECKS` failures of one object.  A class documents its constructor's parameters
    under Parameters or, for the result objects the package returns, under Attributes; private
    fields (``_arrays``) need no entry."""
    from numpydoc.validate import validate

    errors = [(code, text) for code, text in validate(qualname)["errors"] if code in CHECKS]
    if inspect.isclass(obj):
        documented = attribute_names(obj)
        kept = []
        for code, text in errors:
            if code == "PR01":
                missing = set(re.findall(r"'([^']+)'", text)) - documented
                missing = {m for m in missing if not m.startswith("_")}
                if not missing:
                    continue
                text = f"Parameters {sorted(missing)} not documented"
            kept.append((code, text))
        errors = kept
    return errors


PUBLIC = list(public_objects())


def test_all_names_resolve_and_import_stays_light():
    code = ("import sys, fuzzyhinf\n"
            "heavy = [m for m in ('casadi', 'sympy', 'control', 'cvxpy', 'matplotlib') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "missing = [n for n in fuzzyhinf.__all__ if not hasattr(fuzzyhinf, n)]\n"
            "assert not missing, missing\n"
            "assert set(fuzzyhinf.__all__) <= set(dir(fuzzyhinf))\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


@pytest.mark.parametrize("name", ["SimulationDiverged", "Result", "compare", "export_c", "export_fmu",
                                  "register_plant", "write_report", "format_table", "repair_design"])
def test_all_has_the_entry_points_the_docs_use(name):
    import fuzzyhinf
    assert name in fuzzyhinf.__all__


def test_api_reference_lists_every_public_name():
    import fuzzyhinf

    text = (DOCS / "api.md").read_text(encoding="utf-8")
    listed = re.findall(r"^\s{0,4}(?:fuzzyhinf\.)?([A-Za-z_][A-Za-z0-9_]*)\s*$", text, re.M)
    missing = [n for n in fuzzyhinf.__all__ if n not in listed]
    assert not missing, f"docs/api.md has no autosummary entry for {missing}"
    unknown = [n for n in listed if n not in fuzzyhinf.__all__]
    assert not unknown, f"docs/api.md lists names that are not in fuzzyhinf.__all__: {unknown}"


def test_every_public_function_is_referenced_outside_the_api_page():
    # a public function the guides never mention is one a user cannot find
    import fuzzyhinf

    pages = [p for p in DOCS.glob("*.md") if p.name != "api.md"]
    text = "\n".join(p.read_text(encoding="utf-8") for p in pages)
    text += "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "notebooks").glob("*.ipynb"))
    unmentioned = [n for n in fuzzyhinf.__all__ if not re.search(rf"\b{n}\b", text)]
    assert not unmentioned, f"public names no page of docs/ or notebook mentions: {unmentioned}"


def top_level_names(tree) -> set:
    """The names a module binds at its top level (definitions, assignments, imports, also under if/try)."""
    names = set()
    for node in tree.body:
        for sub in ([node] if not isinstance(node, (ast.If, ast.Try)) else list(ast.walk(node))):
            if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(sub.name)
            elif isinstance(sub, (ast.Assign, ast.AnnAssign)):
                for target in (sub.targets if isinstance(sub, ast.Assign) else [sub.target]):
                    names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
            elif isinstance(sub, (ast.Import, ast.ImportFrom)):
                names.update((a.asname or a.name).split(".")[0] for a in sub.names)
    return names


def test_every_module_lists_its_public_names():
    # docs/engine.md, "Layout": __all__ in every module of the package, each name it lists bound by the
    # module (the packages' __init__ re-export lazily; test_all_names_resolve_... checks fuzzyhinf's)
    problems = []
    for path in sorted((ROOT / "fuzzyhinf").rglob("*.py")):
        if path.name == "__init__.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        found = [n.value for n in tree.body if isinstance(n, ast.Assign)
                 and any(isinstance(t, ast.Name) and t.id == "__all__" for t in n.targets)]
        if not found:
            problems.append((str(path.relative_to(ROOT)), "no __all__"))
            continue
        unbound = [n for n in ast.literal_eval(found[0]) if n not in top_level_names(tree)]
        if unbound:
            problems.append((str(path.relative_to(ROOT)), unbound))
    assert not problems, problems


#: A section label of docs/equations.md (``(eq-s13-1)=`` for §13.1) and the heading it labels.
LABELLED = re.compile(r"^\((eq-s(\d+)(?:-(\d+))?)\)=\n(#+ .*)$", re.M)
#: How the package cites a section (docs/engine.md, "Layout"): ``:ref:`§5 <eq-s5>``` in a docstring the site
#: renders, ``docs/equations.md §5`` (``§2–§6, §14``; ``section 14`` in ASCII C) everywhere else.
LINKED = re.compile(r":ref:`§(\d+(?:\.\d+)?) <([^>]*)>`")
PLAIN = re.compile(r"docs/equations\.md\s+((?:§|section )\d+(?:\.\d+)?"
                   r"(?:(?:[ \t]*[,–/][ \t]*|[ \t]+(?:and|or)[ \t]+)§\d+(?:\.\d+)?)*)")


def section_label(number: str) -> str:
    """``eq-s13-1`` for ``"13.1"``."""
    return "eq-s" + number.replace(".", "-")


def test_every_section_the_package_cites_has_its_label_on_the_equations_page():
    labels = set()
    for m in LABELLED.finditer((DOCS / "equations.md").read_text(encoding="utf-8")):
        number = m.group(2) + (f".{m.group(3)}" if m.group(3) else "")
        assert re.search(rf"§{re.escape(number)}(?!\d|\.\d)", m.group(4)), (m.group(1), m.group(4))
        labels.add(m.group(1))
    cited, stale = {}, []
    for path in sorted((ROOT / "fuzzyhinf").rglob("*")):
        if path.suffix not in (".py", ".json", ".in", ".c", ".h"):
            continue
        where, text = str(path.relative_to(ROOT)), path.read_text(encoding="utf-8")
        stale += [f"{where}: {m.group(0)!r}" for m in re.finditer(r"\b[Ss]pec(?:\s+v\d)?\s+(?:§|section )\d", text)]
        for m in LINKED.finditer(text):
            assert m.group(2) == section_label(m.group(1)), (where, m.group(0))
            cited.setdefault(m.group(2), where)
        for m in PLAIN.finditer(text):
            for number in re.findall(r"\d+(?:\.\d+)?", m.group(1)):
                cited.setdefault(section_label(number), where)
    assert not stale, f"the spec is not the users': cite docs/equations.md instead: {stale}"
    assert {"eq-s5", "eq-s13-1", "eq-s15-4"} <= set(cited)  # both forms were found
    missing = {label: where for label, where in cited.items() if label not in labels}
    assert not missing, f"sections cited but not labelled in docs/equations.md: {missing}"


def test_rendered_docstrings_link_the_equations_page():
    # the API reference renders these: a section there is a link, not the path
    plain = [q for q, obj in PUBLIC if not inspect.ismodule(obj) and PLAIN.search(inspect.getdoc(obj) or "")]
    assert not plain, plain
    linked = [q for q, obj in PUBLIC if LINKED.search(inspect.getdoc(obj) or "")]
    assert "fuzzyhinf.simulate" in linked and "fuzzyhinf.Design" in linked


@pytest.mark.parametrize("qualname,obj", PUBLIC, ids=[q for q, _ in PUBLIC])
def test_numpydoc_finds_no_undocumented_parameter(qualname, obj):
    assert numpydoc_problems(qualname, obj) == []


def test_numpydoc_check_catches_an_undocumented_parameter():
    from numpydoc.validate import validate
    errors = [code for code, _ in validate(f"{__name__}._undocumented")["errors"]]
    assert "PR01" in errors


def _undocumented(x, y):
    """Add.

    Parameters
    ----------
    x : float
        One.
    """
    return x + y


def option_is_help(action) -> bool:
    import argparse
    return isinstance(action, argparse._HelpAction)


def test_cli_reference_has_every_verb_and_option():
    from fuzzyhinf.cli import build_parser

    text = site.cli_markdown()
    verbs = site._subparsers(build_parser())
    for name, _, sub in verbs:
        assert f"`fuzzyhinf {name}`" in text
        for action in sub._actions:
            for option in ([] if option_is_help(action) else action.option_strings):
                assert f"`{option}" in text or f", {option}" in text, (name, option)
    assert "`fuzzyhinf design place`" in text and "`fuzzyhinf export fmu`" in text
    assert "| `--poles` | `P [P ...]` | yes |" in text


def test_design_reference_has_every_schema_field():
    from fuzzyhinf.design import design_schema

    text = site.schema_markdown()
    schema = design_schema()
    for section, node in schema["properties"].items():
        assert f"`{section}`" in text
        for key in node.get("properties", {}):
            assert f"`{section}.{key}`" in text, (section, key)
    assert "`fuzzy.inputs[].width`" in text
    assert "when model is \"expression\"" in text


def test_pages_have_their_generated_blocks():
    assert "<!-- generated: cli -->" in (DOCS / "cli.md").read_text(encoding="utf-8")
    assert "<!-- generated: design-schema -->" in (DOCS / "design-reference.md").read_text(encoding="utf-8")
    with pytest.raises(ValueError, match="unknown generated block"):
        site.expand_markers("<!-- generated: nothing -->")


OWN_PLANT = site.example_blocks((DOCS / "own-plant.md").read_text(encoding="utf-8"))


def test_own_plant_page_quotes_errors():
    assert len(OWN_PLANT) >= 8


@pytest.mark.parametrize("block", OWN_PLANT, ids=[b["args"] + " " + b["body"][:40] for b in OWN_PLANT])
def test_own_plant_error_is_what_the_command_says(block):
    rc, text, expected = site.run_block(block)
    assert rc == expected, text
    assert "Traceback" not in text and "internal error" not in text
    if expected == 2:
        assert "error:" in text and text.count("\n") == 0, text  # one line naming the field
