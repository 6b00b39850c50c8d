"""The shipped examples (issue 26, item 1): package data, names for paths, ``fuzzyhinf examples``."""
import json
import os

import pytest
from conftest import DESIGNS, ROOT, refused

from fuzzyhinf.cli import main
from fuzzyhinf.design import DesignError, load_design
from fuzzyhinf.examples import EXAMPLES, copy_examples, example_names, example_path, resolve_design

NAMES = sorted(p.stem for p in DESIGNS.glob("*.json"))


def test_the_checkout_design_folder_is_the_package_folder():
    # one copy of each example: fuzzyhinf/designs is a relative link to design/ (setuptools copies its files
    # into the sdist and the wheel, tests/test_packaging.py), so the paths design/NAME.json stay as they were
    link = ROOT / "fuzzyhinf" / "designs"
    assert link.is_symlink() and os.readlink(link) == "../design"
    assert (ROOT / "design").is_dir() and not (ROOT / "design").is_symlink()
    assert link.resolve() == EXAMPLES.resolve() == (ROOT / "design").resolve()
    assert example_names() == NAMES and len(NAMES) >= 10
    assert {"trolley", "third_order", "rate_actuator", "pendulum"} <= set(NAMES)


@pytest.mark.parametrize("name", ["trolley", "trolley.json"])
def test_a_name_reads_the_shipped_file(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file of that name here
    d = load_design(name)
    assert d.document == json.loads((DESIGNS / "trolley.json").read_text(encoding="utf-8"))
    assert d.source == str(EXAMPLES / "trolley.json")
    assert resolve_design(name) == example_path("trolley") == EXAMPLES / "trolley.json"


def test_a_path_that_exists_wins(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    doc = json.loads((DESIGNS / "trolley.json").read_text(encoding="utf-8"))
    doc["name"] = "my trolley"
    for given in ("trolley", "trolley.json"):
        (tmp_path / given).write_text(json.dumps(doc), encoding="utf-8")
        assert resolve_design(given).resolve() == (tmp_path / given).resolve()
        assert load_design(given).name == "my trolley"
    (tmp_path / "third_order").mkdir()  # a folder is something that exists, too: refused as a file
    with pytest.raises(DesignError, match="readable UTF-8 JSON file"):
        load_design("third_order")


@pytest.mark.parametrize("given", ["trolly", "design/no_such.json", "../trolley", "sub/trolley.json", "TROLLEY"])
def test_an_unknown_name_lists_the_shipped_ones(given, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(DesignError) as info:
        load_design(given)
    text = str(info.value)
    assert "an existing design file, or the name of a shipped example" in text
    assert all(name in text for name in NAMES), text
    assert "fuzzyhinf examples" in text


def test_the_verb_lists_one_line_each(capsys):
    assert main(["examples"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == NAMES
    assert all(len(line) <= 120 for line in lines), lines
    trolley = next(line for line in lines if line.startswith("trolley "))
    assert "n=2 m=1 ohinf" in trolley and "Spring-mass-damper trolley" in trolley
    assert main(["examples", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["examples"]
    assert listed == {n: str(EXAMPLES / f"{n}.json") for n in NAMES}


def test_copy_writes_every_example_and_never_replaces_an_edit(tmp_path, capsys):
    out = tmp_path / "mine"
    assert main(["examples", "--copy", str(out)]) == 0
    assert f"copied {len(NAMES)} example designs to {out}/" in capsys.readouterr().out
    for name in NAMES:
        assert (out / f"{name}.json").read_bytes() == (DESIGNS / f"{name}.json").read_bytes()
    (out / "notes.json").write_text("{}")  # a file of the user's, not an example: never touched
    assert main(["examples", "--copy", str(out)]) == 0  # unchanged copies fuzzyhinf wrote: replaced
    edited = (out / "trolley.json").read_text() + "\n"
    (out / "trolley.json").write_text(edited)
    refused(capsys, ["examples", "--copy", str(out)], "'--copy'", "trolley.json", "--force")
    assert (out / "trolley.json").read_text() == edited  # checked before anything is written
    assert main(["examples", "--copy", str(out), "--force"]) == 0
    assert (out / "trolley.json").read_bytes() == (DESIGNS / "trolley.json").read_bytes()
    assert (out / "notes.json").read_text() == "{}"
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def test_copy_refuses_a_file_and_the_library_call_returns_the_files(tmp_path, capsys):
    plain = tmp_path / "plain"
    plain.write_text("x")
    refused(capsys, ["examples", "--copy", str(plain)], "'--copy'", "a folder, not the existing file")
    written = copy_examples(tmp_path / "lib")
    assert [p.name for p in written] == [f"{n}.json" for n in NAMES]
    assert all(load_design(p).name for p in written[:2])


@pytest.mark.parametrize("argv", [
    ["check-spr", "trolley", "--no-kyp"],
    ["design", "validate", "rate_actuator"],
    ["simulate", "pendulum", "--case", "A", "--T", "0.01", "--json"],
    ["design", "place", "trolley", "--poles", "-10", "-12", "--spr-observer", "60", "-o", "{tmp}/placed.json"],
    ["export", "c", "third_order", "-o", "{tmp}/c"],
    ["compare", "trolley", "--cases", "A", "--T", "0.01", "--rival", "trolley_competitor_tuned", "--no-progress"],
])
def test_every_verb_takes_a_name(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # an empty folder: the names are the shipped examples
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 0, capsys.readouterr().err


def test_a_shipped_name_given_as_input_is_never_overwritten(capsys):
    """``check-spr trolley --repair -o <the package's trolley.json>``: the output is the input the name stands for."""
    from fuzzyhinf.cli import main
    from fuzzyhinf.examples import example_path

    target = example_path("trolley")
    before = target.read_bytes()
    code = main(["check-spr", "trolley", "--convention", "realizable", "--repair", "-o", str(target), "--force"])
    assert code == 2
    assert "never overwrites a file it was given" in capsys.readouterr().err
    assert target.read_bytes() == before
