"""What a user reads cites the project's own documentation, never a spec file or an issue number they lack."""
import ast
import contextlib
import io
import re

from conftest import ROOT

import fuzzyhinf
from fuzzyhinf.cli import build_parser, main

#: "spec §7", "spec v2", "issue 9", "#11", the spec file: what the user does not have.  "docs/equations.md §7"
#: is fine (the section is there); CSS colours such as "#222" are not issue numbers.  A Sphinx role
#: (":ref:`§7 <eq-s7>`", which only the docstrings of the site use) is markup the user would see as such.
NOT_THEIRS = re.compile(r"\bspec\b|(?<!\.md )§|\bissues?\b|(?<![:\w#])#\d+(?![0-9a-fA-F])|controller\.md|\.\./seed"
                        r"|:(?:ref|func|class|mod|meth|attr|data):`", re.I)


def _docstrings(tree) -> set:
    """ids of the string constants that are docstrings (a string expression statement)."""
    return {id(node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)}


def user_strings():
    """(file:line, text) of every string literal of the package that is not a docstring: messages, help,
    report text (f-string parts included)."""
    for path in sorted((ROOT / "fuzzyhinf").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                yield f"{path.relative_to(ROOT)}:{node.lineno}", node.value


def test_messages_help_and_reports_cite_the_docs():
    bad = [(where, text[:100]) for where, text in user_strings() if NOT_THEIRS.search(text)]
    assert not bad, bad


def _help_texts():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, verb in sub.choices.items():
        yield name, " ".join(verb.format_help().split())  # argparse wraps lines: "docs/equations.md\n §11"
        for action in verb._actions:
            if action.__class__.__name__ == "_SubParsersAction":  # export c, export fmu, design place ...
                for inner, parser2 in action.choices.items():
                    yield f"{name} {inner}", " ".join(parser2.format_help().split())


def test_every_help_page_cites_docs_not_the_spec():
    pages = dict(_help_texts())
    assert {"simulate", "compare", "tune", "report", "check-spr"} <= set(pages)
    for name, text in pages.items():
        assert not NOT_THEIRS.search(text), (name, NOT_THEIRS.search(text).group(0))
    assert "docs/deployment.md" in pages["simulate"] and "docs/checks.md" in pages["check-spr"]


def test_the_cited_pages_exist_and_equations_md_explains_the_section_numbers():
    cited = {m for _, text in user_strings() for m in re.findall(r"docs/[\w-]+\.md", text)}
    assert cited and all((ROOT / c).is_file() for c in cited), cited
    equations = (ROOT / "docs" / "equations.md").read_text(encoding="utf-8")
    for section in ("§7", "§8", "§12", "§13", "§14"):
        assert f"| {section}" in equations, section


def test_help_of_simulate_lists_the_cases_and_has_an_example():
    doc = fuzzyhinf.simulate.__doc__
    for letter in "ABCDEFGHIJ":
        assert re.search(rf"^\s+{letter}\s{{2,}}\S", doc, re.M), letter
    assert "Examples\n    --------" in doc and "fh.simulate(design, case=" in doc
    with contextlib.redirect_stdout(io.StringIO()) as out:
        help(fuzzyhinf.simulate)
    assert "J     input delay" in out.getvalue()


def test_design_files_md_says_what_a_varied_parameter_making_g_negative_does(trolley_doc, write_doc, tmp_path,
                                                                            capsys):
    text = " ".join((ROOT / "docs" / "design-files.md").read_text(encoding="utf-8").split())
    assert "Plant parameters varied in an ensemble are not re-checked on the grid" not in text
    assert "**Varied plant parameters.**" in text
    doc = dict(trolley_doc, plant={"model": "expression", "f": "-(k/m)*x1 - (f/m)*x2 + (k/m)*u",
                                   "g": "gg + 0.0*x1", "params": {"m": 1, "k": 10, "f": 200, "gg": 200}})
    doc["simulation"] = dict(doc["simulation"], T=0.001)
    assert main(["montecarlo", str(write_doc(doc)), "--vary", "plant.params.gg=list(100,-5)", "--runs", "2",
                 "-o", str(tmp_path / "mc")]) == 2
    err = capsys.readouterr().err
    quoted = "values the design can take; -5 is refused: field 'plant.g'"
    assert quoted in err and quoted in text  # the docs quote the message the command prints
    assert "g = -5 at x1 = 0, x2 = -2, u = -2" in err and "g = -5 at x1 = 0, x2 = -2, u = -2" in text
