"""Fuzzing every verb with mutated shipped designs (issue 12, item 2).

Hypothesis mutates ``design/trolley.json`` and ``design/third_order.json``
(type changes, deleted fields, duplicated keys in the JSON text, extreme and
non-finite numbers, wrong vector lengths, unicode strings) and runs the verbs
in-process through :func:`fuzzyhinf.cli.main`.  Allowed: exit 0, 1 or 2, a
message on stderr for 2, no exception escaping ``main``, no "internal error"
(an exception the input checks missed), no partial or temporary output file,
the input file unchanged.  The number of bad inputs tried is shown at the end
of the module (``fuzz: N mutated designs ...``).
"""
import json
import math
import os
from pathlib import Path

import pytest
from conftest import DESIGNS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzyhinf.cli import main

BASES = {name: json.loads((DESIGNS / f"{name}.json").read_text()) for name in ("trolley", "third_order")}
JUNK = [None, True, False, 0, -1, -0.0, 1e308, -1e308, 5e-324, 10**30, math.nan, math.inf, -math.inf,
        "", "x", "é∞✓", "\u202e\u0000", "\ud800", [], [1e308], {}, {"é": 1}, [[1, 2], [3]]]
NUMBERS = [0, -0.0, 1e308, -1e308, 5e-324, 1e-308, 10**30, -(10**30), math.nan, math.inf, -math.inf, 0.5, 3]
TRIED = {"designs": 0, "runs": 0, "exit": {0: 0, 1: 0, 2: 0}}


@pytest.fixture(scope="module", autouse=True)
def fuzz_environment(tmp_path_factory, request):
    """A private library cache for the module; the count of bad inputs printed at the end."""
    saved = os.environ.get("FUZZYHINF_CACHE")
    if saved is None:
        os.environ["FUZZYHINF_CACHE"] = str(tmp_path_factory.mktemp("fuzz-cache"))
    yield
    if saved is None:
        os.environ.pop("FUZZYHINF_CACHE", None)
    line = (f"fuzz: {TRIED['designs']} mutated designs, {TRIED['runs']} verb runs, "
            f"exit codes {TRIED['exit']}")
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    with capture.global_and_fixture_disabled():  # visible with -q, without -s
        print("\n" + line)


def paths(value, prefix=()):
    """Every path into a JSON document (dict keys and list indexes), the document itself excluded."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in items:
        yield prefix + (key,)
        yield from paths(child, prefix + (key,))


def parent_of(doc, path):
    for key in path[:-1]:
        doc = doc[key]
    return doc


def numeric_paths(doc) -> list:
    return [p for p in paths(doc) if isinstance(parent_of(doc, p)[p[-1]], (int, float))
            and not isinstance(parent_of(doc, p)[p[-1]], bool)]


def mutate_once(draw, doc) -> None:
    """Apply one mutation: a number made extreme (most often), junk of another type, a deletion,
    a vector one entry too short or too long, or a unicode string."""
    kind = draw(st.sampled_from(["number", "number", "junk", "delete", "length", "unicode"]))
    options = numeric_paths(doc) if kind == "number" else list(paths(doc))
    if kind == "length":
        options = [p for p in options if isinstance(parent_of(doc, p)[p[-1]], list)]
    if not options:
        return
    path = draw(st.sampled_from(options))
    parent, key = parent_of(doc, path), path[-1]
    if kind == "number":
        parent[key] = draw(st.sampled_from(NUMBERS))
    elif kind == "junk":
        parent[key] = draw(st.sampled_from(JUNK))
    elif kind == "delete":
        del parent[key]
    elif kind == "length":
        value = parent[key]
        parent[key] = value[:-1] if value and draw(st.booleans()) else value + value[-1:] + [1]
    else:
        parent[key] = draw(st.text(min_size=0, max_size=8))


@st.composite
def mutations(draw, most=3):
    """``(base name, document, duplicated (path, key, junk) or None)`` with 1..``most`` mutations."""
    name = draw(st.sampled_from(sorted(BASES)))
    doc = json.loads(json.dumps(BASES[name]))
    for _ in range(draw(st.integers(1, most))):
        mutate_once(draw, doc)
    duplicate = None
    keys = [p for p in paths(doc) if isinstance(parent_of(doc, p), dict)]
    if keys and draw(st.integers(0, 3)) == 0:  # a key written twice in the text, junk first
        path = draw(st.sampled_from(keys))
        duplicate = (path[:-1], path[-1], draw(st.sampled_from(JUNK)))
    return name, doc, duplicate


def dump(value, duplicate=None, here=()) -> str:
    """JSON text with NaN/Infinity literals and, optionally, one key written twice (junk value first)."""
    if isinstance(value, dict):
        pairs = []
        for k, v in value.items():
            if duplicate is not None and duplicate[0] == here and duplicate[1] == k:
                pairs.append(f"{json.dumps(k)}: {dump(duplicate[2])}")
            pairs.append(f"{json.dumps(k)}: {dump(v, duplicate, here + (k,))}")
        return "{" + ", ".join(pairs) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(dump(v, duplicate, here + (i,)) for i, v in enumerate(value)) + "]"
    return json.dumps(value)


def write_mutant(folder: Path, mutant) -> Path:
    name, doc, duplicate = mutant
    path = folder / f"{name}-mutant.json"
    path.write_text(dump(doc, duplicate), encoding="utf-8")
    TRIED["designs"] += 1
    return path


def run(argv, capsys) -> int:
    """``main(argv)``: must return 0/1/2; exit 2 must say why, in one message, without a traceback."""
    rc = main(argv)
    out, err = capsys.readouterr()
    TRIED["runs"] += 1
    assert rc in (0, 1, 2), (argv, rc, err)
    TRIED["exit"][rc] += 1
    assert "Traceback" not in err and "Traceback" not in out
    assert "internal error" not in err, (argv, err)
    if rc == 2:
        assert "error:" in err, (argv, err)
    return rc


def no_temporary_files(folder: Path) -> None:
    left = [p.name for p in folder.rglob("*") if p.name.endswith(".tmp") or "fuzzyhinf-probe" in p.name]
    assert left == []


def poles_for(doc) -> list:
    n = doc.get("n") if isinstance(doc.get("n"), int) and 1 <= doc.get("n") <= 6 else 2
    return [str(-10 - i) for i in range(n)]


# examples per test; FUZZYHINF_FUZZ_SCALE=10 tries ten times as many (a longer hunt, not for CI)
SCALE = int(os.environ.get("FUZZYHINF_FUZZ_SCALE", "1"))
FUZZ = settings(max_examples=60 * SCALE, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
RUNS = settings(max_examples=20 * SCALE, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@FUZZ
@given(mutant=mutations())
def test_fuzz_checking_verbs(mutant, tmp_path_factory, capsys):
    """check-spr, design validate and design place on a mutated design."""
    folder = tmp_path_factory.mktemp("fuzz")
    design = write_mutant(folder, mutant)
    before = design.read_bytes()
    run(["check-spr", str(design), "--no-kyp"], capsys)
    run(["design", "validate", str(design), "--json"], capsys)
    placed = folder / "placed.json"
    rc = run(["design", "place", str(design), "--poles", *poles_for(mutant[1]), "--spr-observer", "40",
              "-o", str(placed)], capsys)
    assert design.read_bytes() == before
    assert placed.exists() == (rc == 0)
    if rc == 0:
        json.loads(placed.read_text(encoding="utf-8"))  # complete, valid JSON
    no_temporary_files(folder)


@RUNS
@given(mutant=mutations(most=1))
def test_fuzz_running_verbs(mutant, tmp_path_factory, capsys):
    """simulate, compare with one case and report with one case on a mutated design (short horizon)."""
    folder = tmp_path_factory.mktemp("fuzz")
    design = write_mutant(folder, mutant)
    before = design.read_bytes()
    result = folder / "run.npz"
    rc = run(["simulate", str(design), "--T", "0.005", "--out", str(result), "--json"], capsys)
    assert result.exists() == (rc == 0)
    if rc != 2:  # the design loads: the other verbs are worth their run
        rc = run(["compare", str(design), "--cases", "A", "--T", "0.005", "--no-progress",
                  "--out", str(folder / "cmp")], capsys)
        if rc != 2:
            json.loads((folder / "cmp" / "comparison.json").read_text(encoding="utf-8"))
        rc = run(["report", str(design), "--cases", "A", "--T", "0.005", "--no-progress", "--no-sample-sweep",
                  "-o", str(folder / "rep")], capsys)
        if rc != 2:
            assert (folder / "rep" / "report.html").read_text(encoding="utf-8").rstrip().endswith("</html>")
    assert design.read_bytes() == before
    no_temporary_files(folder)


NEW_VERBS = settings(max_examples=30 * SCALE, deadline=None, derandomize=True, database=None,
                     suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@NEW_VERBS
@given(mutant=mutations(most=1))
def test_fuzz_export_repair_and_sampling(mutant, tmp_path_factory, capsys):
    """export c, check-spr --repair and a sampled-data simulate on a mutated design: an exit code, never a
    traceback; outputs complete or absent; the input unchanged."""
    folder = tmp_path_factory.mktemp("fuzz")
    design = write_mutant(folder, mutant)
    before = design.read_bytes()
    rc = run(["simulate", str(design), "--T", "0.005", "--dt", "0.0001", "--sample-time", "0.0002", "--json"], capsys)
    if rc != 2:
        out = folder / "c"
        rc = run(["export", "c", str(design), "-o", str(out)], capsys)
        assert out.exists() == (rc == 0)
        if rc == 0:
            assert {"Makefile", "README.md", "example_main.c"} <= {p.name for p in out.iterdir()}
        fixed = folder / "fixed.json"
        rc = run(["check-spr", str(design), "--no-kyp", "--repair", "-o", str(fixed)], capsys)
        if fixed.exists():
            json.loads(fixed.read_text(encoding="utf-8"))
    assert design.read_bytes() == before
    no_temporary_files(folder)
