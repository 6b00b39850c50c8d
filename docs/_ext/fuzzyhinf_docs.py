"""Pages of the documentation site generated at build time from the code.

Three generators, so that nothing on these pages is copied by hand:

``<!-- generated: cli -->``
    A line of a Markdown page replaced (Sphinx ``source-read``) by the CLI
    reference: one section per verb of :func:`fuzzyhinf.cli.build_parser`,
    with its description, usage and a table of its arguments.
``<!-- generated: design-schema -->``
    Replaced by the design-file reference: one table per section of the JSON
    Schema ``fuzzyhinf/schema/design-1.json`` (:func:`fuzzyhinf.design.design_schema`).
``fuzzyhinf-error`` directive
    Runs ``fuzzyhinf ARGS`` on a design written for the purpose (a shipped
    design with a change merged in) and quotes what the command prints on
    stderr, with its exit code; the build fails when the exit code is not the
    expected one.  Used by ``docs/own-plant.md``; ``tests/test_docs_site.py``
    runs the same examples.

The functions :func:`cli_markdown`, :func:`schema_markdown` and
:func:`run_example` are plain Python, usable without Sphinx.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shlex
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- generated: ([a-z-]+) -->$", re.M)
_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>|{}#$~])")


def md_escape(text) -> str:
    """``text`` with the Markdown punctuation backslash-escaped (for table cells and paragraphs)."""
    return _MD_SPECIAL.sub(r"\\\1", re.sub(r"\s+", " ", str(text)))


def md_text(text) -> str:
    """Help text as Markdown: its RST literals (````x````) as code spans, the rest escaped, each
    "docs/equations.md §N" a link to that section of the equations page (:func:`md_section_links`)."""
    parts = re.split(r"``(.+?)``", " ".join(str(text).split()))
    return "".join(md_code(part) if i % 2 else md_section_links(md_escape(part)) for i, part in enumerate(parts))


#: "docs/equations.md §13.1" in a message, help text or schema description (the convention of docs/engine.md, "Layout").
EQUATIONS_SECTION = re.compile(r"docs/equations\.md (§(\d+)(?:\.(\d+))?)")


def md_section_links(escaped: str) -> str:
    """Escaped Markdown with each "docs/equations.md §N" (or §N.M) a ``{ref}`` to the label ``eq-sN``
    (``eq-sN-M``) of ``docs/equations.md``; the build's nitpicky mode fails on a section that has no label."""
    def link(m):
        label = "eq-s" + m.group(2) + (f"-{m.group(3)}" if m.group(3) else "")
        return f"{{ref}}`docs/equations.md {m.group(1)} <{label}>`"
    return EQUATIONS_SECTION.sub(link, escaped)


def md_code(text) -> str:
    """``text`` as an inline code span (pipes escaped, for table cells)."""
    text = " ".join(str(text).split()).replace("|", "\\|")
    fence = "``" if "`" in text else "`"
    return f"{fence}{text}{fence}" if fence == "`" else f"{fence} {text} {fence}"


# --- the CLI reference ----------------------------------------------------------


def _subparsers(parser: argparse.ArgumentParser):
    """(name, help, sub-parser) of the verbs of ``parser``, in the order of its help."""
    for action in parser._actions:  # noqa: SLF001 -- argparse has no public walk
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            helps = {a.dest: a.help for a in action._choices_actions}  # noqa: SLF001
            for name, sub in action.choices.items():
                yield name, helps.get(name), sub


def _argument_row(parser: argparse.ArgumentParser, action: argparse.Action) -> str:
    formatter = parser._get_formatter()  # noqa: SLF001
    if action.option_strings:
        name = ", ".join(action.option_strings)
        takes = "" if action.nargs == 0 else formatter._format_args(action, action.dest.upper())  # noqa: SLF001
    else:
        name = formatter._metavar_formatter(action, action.dest)(1)[0]  # noqa: SLF001
        takes = ""
    if action.choices and not isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
        takes = "{" + ",".join(str(c) for c in action.choices) + "}" + (" ..." if action.nargs in ("+", "*") else "")
    text = formatter._expand_help(action) if action.help else ""  # noqa: SLF001
    default = action.default
    shown_default = "" if (default in (None, False, [], argparse.SUPPRESS) or action.required
                           or isinstance(action, argparse._VersionAction)) else md_code(default)  # noqa: SLF001
    required = "yes" if action.required or not action.option_strings else ""
    cells = [md_code(name), md_code(takes) if takes else "", required, shown_default, md_text(text)]
    return "| " + " | ".join(cells) + " |"


def _parser_section(parser: argparse.ArgumentParser, title: str, help_text, level: int) -> list[str]:
    lines = [f"{'#' * level} `{title}`", ""]
    for text in (parser.description or help_text,):
        if text:
            lines += [md_text(text), ""]
    usage = parser.format_usage().strip()
    lines += ["```text", usage, "```", ""]
    rows = [_argument_row(parser, a) for a in parser._actions  # noqa: SLF001
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))]  # noqa: SLF001
    if rows:
        lines += ["| argument | value | required | default | meaning |", "|---|---|---|---|---|", *rows, ""]
    if parser.epilog:
        lines += [md_text(parser.epilog), ""]
    for name, sub_help, sub in _subparsers(parser):
        lines += _parser_section(sub, f"{title} {name}", sub_help, level + 1)
    return lines


def cli_markdown(level: int = 2) -> str:
    """The CLI reference as Markdown: a section per verb of :func:`fuzzyhinf.cli.build_parser`."""
    from fuzzyhinf.cli import build_parser

    parser = build_parser()
    lines = _parser_section(parser, "fuzzyhinf", None, level)
    return "\n".join(lines) + "\n"


# --- the design-file reference ------------------------------------------------------

def _resolve(node: dict, schema: dict) -> tuple[dict, str | None]:
    """A schema node with its ``$ref`` followed, and the name of the definition it named."""
    ref = node.get("$ref")
    if ref:
        name = ref.rsplit("/", 1)[-1]
        merged = dict(schema["$defs"][name])
        merged.update({k: v for k, v in node.items() if k != "$ref"})
        return merged, name
    return node, None


_DEF_NAMES = {"real": "real", "vector": "list of reals", "fuzzy_input": "fuzzy input"}


def _type_text(node: dict, schema: dict) -> str:
    node, name = _resolve(node, schema)
    if name in _DEF_NAMES:
        text = _DEF_NAMES[name]
        if name == "vector" and "minItems" in node and node["minItems"] != 1:
            text += f" (≥ {node['minItems']})"
        return text
    if "const" in node:
        return "`" + json.dumps(node["const"]) + "`"
    if "enum" in node:
        return " or ".join("`" + json.dumps(v) + "`" for v in node["enum"])
    if "anyOf" in node:
        return " or ".join(_type_text(n, schema) for n in node["anyOf"])
    kind = node.get("type")
    if kind == "array":
        items = _type_text(node.get("items", {}), schema)
        count = ""
        if node.get("minItems") is not None and node.get("minItems") == node.get("maxItems"):
            count = f" of {node['minItems']}"
        elif node.get("minItems"):
            count = f" (≥ {node['minItems']})"
        return f"list{count} of {items}"
    if kind == "object":
        extra = node.get("additionalProperties")
        if isinstance(extra, dict):
            return f"object: name → {_type_text(extra, schema)}"
        return "object"
    if kind == "null":
        return "`null`"
    if kind == "integer":
        bounds = [f"≥ {node['minimum']}" if "minimum" in node else "", f"≤ {node['maximum']}" if "maximum" in node else ""]
        bounds = ", ".join(b for b in bounds if b)
        return "integer" + (f" ({bounds})" if bounds else "")
    if kind == "string":
        return "string" + (" (non-empty)" if node.get("minLength") else "")
    return str(kind or "any")


def _schema_rows(node: dict, schema: dict, path: str, rows: list, sections: list, seen: dict) -> None:
    """Rows ``(path, type, required, default, description)`` of an object's properties; nested
    objects with properties of their own go to ``sections`` (a list item type once: ``seen`` maps
    a ``$ref`` to the section that shows it)."""
    required = set(node.get("required", ()))
    condition = node.get("if", {}).get("properties", {})
    then_required = set(node.get("then", {}).get("required", ()))
    for key, written in node.get("properties", {}).items():
        child, _ = _resolve(written, schema)
        where = f"{path}.{key}" if path else key
        need = "yes" if key in required else ""
        if key in then_required and condition:
            field, value = next(iter(condition.items()))
            need = f"when {field} is {json.dumps(value.get('const'))}"
        default = md_code(json.dumps(child["default"])) if "default" in child else ""
        description = written.get("description", "")  # the field's own, not its type's
        items_ref = child.get("items", {}).get("$ref") if child.get("type") == "array" else None
        items, _ = _resolve(child.get("items", {}), schema) if child.get("type") == "array" else ({}, None)
        if child.get("type") == "object" and child.get("properties"):
            sections.append((where, child))
        elif items.get("type") == "object" and items.get("properties"):
            shown = seen.setdefault(items_ref or where, where + "[]")
            if shown == where + "[]":
                sections.append((where + "[]", items))
            else:
                description += f" Each entry as in `{shown}`."
        rows.append((where, _type_text(written, schema), need, default, description))


def _schema_table(rows) -> list[str]:
    out = ["| field | type | required | default | meaning |", "|---|---|---|---|---|"]
    for where, kind, need, default, description in rows:
        out.append(f"| {md_code(where)} | {kind} | {need} | {default} | {md_text(description.replace('`', '``'))} |")
    return out + [""]


def schema_markdown(level: int = 2) -> str:
    """The design-file reference as Markdown, from :func:`fuzzyhinf.design.design_schema`."""
    from fuzzyhinf.design import design_schema

    schema = design_schema()
    lines = []
    real = schema["$defs"]["real"].get("description")
    if real:
        lines += [f"A *real* is: {md_escape(real)}", ""]
    rows, sections, seen = [], [], {}
    _schema_rows(schema, schema, "", rows, sections, seen)
    lines += [f"{'#' * level} The top level", ""] + _schema_table(rows)
    while sections:
        where, node = sections.pop(0)
        rows, more = [], []
        _schema_rows(node, schema, where, rows, more, seen)
        sections[0:0] = more
        lines += [f"{'#' * level} `{where}`", ""]
        if node.get("description"):
            lines += [md_text(node["description"]), ""]
        lines += _schema_table(rows)
    return "\n".join(lines) + "\n"


GENERATORS = {"cli": cli_markdown, "design-schema": schema_markdown}


def expand_markers(text: str) -> str:
    """``text`` with every ``<!-- generated: NAME -->`` line replaced by its generator's Markdown."""
    def sub(match):
        name = match.group(1)
        if name not in GENERATORS:
            raise ValueError(f"unknown generated block {name!r}; known: {', '.join(sorted(GENERATORS))}")
        return GENERATORS[name]()
    return MARKER.sub(sub, text)


# --- error messages, provoked ----------------------------------------------------------

def _merge(base, change):
    """``base`` with ``change`` merged in (objects recursively; other values replaced; None deletes)."""
    if not isinstance(base, dict) or not isinstance(change, dict):
        return change
    out = dict(base)
    for key, value in change.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = _merge(out.get(key), value)
    return out


def run_example(args: str, base: str | None = None, change: dict | None = None,
                plugin: str | None = None) -> tuple[int, str]:
    """Run ``fuzzyhinf ARGS`` in a fresh folder; its exit code and what it printed.

    Parameters
    ----------
    args : str
        The command line after ``fuzzyhinf``, split like a shell does;
        ``my_design.json`` and ``my_plants.py`` name the files written here.
    base : str, optional
        A design file of the repository (``design/trolley.json``) written to
        ``my_design.json`` with ``change`` merged in.
    change : dict, optional
        Fields to merge into ``base`` (objects recursively, ``null`` deletes).
    plugin : str, optional
        Python source written to ``my_plants.py``.

    Returns
    -------
    rc : int
        The exit code of :func:`fuzzyhinf.cli.main`.
    output : str
        What the command printed on stderr, after its stdout for exit code 1
        (a negative verdict is a report on stdout); for exit code 2 only the
        error line.
    """
    from fuzzyhinf.cli import main

    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-doc-") as folder:
        if base:
            doc = json.loads((ROOT / base).read_text(encoding="utf-8"))
            Path(folder, "my_design.json").write_text(json.dumps(_merge(doc, change or {}), indent=2),
                                                      encoding="utf-8")
        if plugin is not None:
            Path(folder, "my_plants.py").write_text(plugin, encoding="utf-8")
        out, err = io.StringIO(), io.StringIO()
        try:
            os.chdir(folder)
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(shlex.split(args))
        finally:
            os.chdir(here)
    text = out.getvalue() if rc == 1 else ""
    text += "\n".join(line for line in err.getvalue().splitlines() if "error" in line or rc != 2)
    text = text.replace(folder + os.sep, "").replace(str(ROOT) + os.sep, "")
    return rc, text.strip()


def example_blocks(text: str) -> list[dict]:
    """The ``fuzzyhinf-error`` directives of a Markdown page: their argument, options and change."""
    blocks = []
    pattern = re.compile(r"^```\{fuzzyhinf-error\}[ \t]*(.*?)\n(.*?)^```$", re.S | re.M)
    for match in pattern.finditer(text):
        options, body = {}, []
        for line in match.group(2).splitlines():
            m = re.match(r"^:([a-z-]+):\s*(.*)$", line)
            if m and not body:
                options[m.group(1)] = m.group(2)
            else:
                body.append(line)
        blocks.append({"args": match.group(1).strip(), "options": options, "body": "\n".join(body).strip()})
    return blocks


def run_block(block: dict) -> tuple[int, str, int]:
    """Run one block of :func:`example_blocks`: (exit code, stderr, expected exit code)."""
    options = block["options"]
    change = json.loads(block["body"]) if block["body"] else None
    plugin = options.get("plugin")
    if plugin is not None:
        plugin = plugin.encode().decode("unicode_escape")  # "\n" in the option is a new line
    rc, text = run_example(block["args"], options.get("base"), change, plugin)
    return rc, text, int(options.get("exit", 2))


# --- Sphinx ----------------------------------------------------------------------------

def _source_read(app, docname, source):
    source[0] = expand_markers(source[0])


#: Libraries a docstring may name (``:class:`numpy.ndarray```); without intersphinx (no network at
#: build time) their names are shown as code, unlinked.
EXTERNAL = ("numpy", "np", "pandas", "control", "casadi", "ca", "scipy", "sympy", "matplotlib", "optuna",
            "cvxpy", "dask", "distributed", "fmpy", "jsonschema", "os", "pathlib", "collections", "typing")


def _reference_candidates(node) -> list[str]:
    """Documented names a Python cross-reference may mean: a public name written with its module path
    (``fuzzyhinf.plants.register_plant`` is documented as ``fuzzyhinf.register_plant``), a member of a
    public class (``Design.with_changes``), a bare member name inside a class's docstring."""
    import fuzzyhinf

    target = node.get("reftarget", "").lstrip("~.")
    parts = target.split(".")
    out = []
    for i, part in enumerate(parts):
        if part in fuzzyhinf.__all__:
            out.append("fuzzyhinf." + ".".join(parts[i:]))
            break
    owner = node.get("py:class")
    if owner:
        out.append(f"fuzzyhinf.{owner.split('.')[-1]}.{target}")
    return out


def _missing_reference(app, env, node, contnode):
    """Resolve what :func:`_reference_candidates` finds; show the package's internals (modules not in
    the API reference, such as ``fuzzyhinf.closedloop``) and external libraries as unlinked code."""
    if node.get("refdomain") != "py":
        return None
    domain = env.get_domain("py")
    for candidate in _reference_candidates(node):
        for kind in (node["reftype"], "obj"):
            found = domain.resolve_xref(env, node["refdoc"], app.builder, kind, candidate, node, contnode)
            if found is not None:
                return found
    target = node.get("reftarget", "").lstrip("~.")
    if target.split(".")[0] in EXTERNAL or target.startswith("fuzzyhinf") \
            or node.get("py:module", "").startswith("fuzzyhinf"):
        return contnode
    return None


def setup(app):
    from docutils import nodes
    from docutils.parsers.rst import directives
    from sphinx.errors import ExtensionError
    from sphinx.util.docutils import SphinxDirective

    class ErrorExample(SphinxDirective):
        """``fuzzyhinf ARGS`` on a changed design; the message it prints, quoted."""

        has_content = True
        required_arguments = 1
        final_argument_whitespace = True
        option_spec = {"base": directives.unchanged, "exit": directives.nonnegative_int,
                       "plugin": directives.unchanged}

        def run(self):
            block = {"args": self.arguments[0], "options": dict(self.options),
                     "body": "\n".join(self.content).strip()}
            rc, text, expected = run_block(block)
            if rc != expected:
                raise ExtensionError(f"{self.get_location()}: 'fuzzyhinf {block['args']}' exited {rc}, "
                                     f"expected {expected}: {text}")
            shown = f"$ fuzzyhinf {block['args']}\n{text}\n$ echo $?\n{rc}"
            literal = nodes.literal_block(shown, shown, language="text", classes=["fuzzyhinf-message"])
            return [literal]

    app.add_directive("fuzzyhinf-error", ErrorExample)
    app.connect("source-read", _source_read)
    app.connect("missing-reference", _missing_reference)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
