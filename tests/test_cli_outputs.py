"""Output paths of every verb that writes (issue 12, item 2): refused before any work, never over an input.

Each refusal is exit 2 with a message naming the option, the value and what was expected,
and leaves no file behind; an input file is never changed.
"""
import ast
import hashlib
import json
import os
import zipfile
from pathlib import Path

import pytest
from conftest import DESIGNS, ROOT, refused

from fuzzyhinf.cli import main
from fuzzyhinf.files import MANIFEST

TROLLEY = DESIGNS / "trolley.json"
FAST = ["--T", "0.01"]  # 100 RK4 steps: enough to write a result
REPORT_FAST = [*FAST, "--no-sample-sweep"]  # the sweep is tested in test_sampled_data


@pytest.fixture
def design(tmp_path):
    """A private copy of the trolley design (the input file of the command)."""
    p = tmp_path / "in" / "trolley.json"
    p.parent.mkdir()
    p.write_bytes(TROLLEY.read_bytes())
    return p


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()




def listing(folder) -> list:
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))


# --- simulate --out ---------------------------------------------------------------------------------------

def test_simulate_out_is_a_folder(design, tmp_path, capsys):
    before = listing(tmp_path)
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(tmp_path)], "'--out'", str(tmp_path),
            "not the existing folder")
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(tmp_path / "new") + "/"], "a file name")
    assert listing(tmp_path) == before


def test_simulate_out_in_proc_and_under_a_file(design, tmp_path, capsys):
    refused(capsys, ["simulate", str(design), *FAST, "--out", "/proc/fuzzyhinf-result.npz"], "'--out'",
            "/proc/fuzzyhinf-result.npz", "a writable place")
    refused(capsys, ["simulate", str(design), *FAST, "--out", "/proc/no/such/dir/r.npz"], "a writable place")
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(plain / "sub" / "r.npz")],
            "is a file, not a folder")
    assert plain.read_text() == "x"


def test_simulate_out_in_read_only_folder(design, tmp_path):
    """A folder on a read-only mount (a bind mount in a private mount namespace, so that root too cannot
    write there): refused before any work, exit 2, nothing written."""
    import shutil
    import subprocess
    import sys
    locked = tmp_path / "locked"
    locked.mkdir()
    unshare = shutil.which("unshare")
    assert unshare, "util-linux's unshare is needed for a read-only mount"
    cli = f"{sys.executable} -m fuzzyhinf.cli simulate {design} --T 0.01 --out {locked / 'r.npz'}"
    script = f"mount --bind {locked} {locked} && mount -o remount,bind,ro {locked} && exec {cli}"
    run = subprocess.run([unshare, "--user", "--map-root-user", "--mount", "sh", "-c", script],
                         capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 2, run.stderr
    assert "a writable place" in run.stderr and "Traceback" not in run.stderr
    assert list(locked.iterdir()) == []


def test_simulate_out_a_pipe_is_refused(design, tmp_path, capsys):
    # a named pipe in the test's own folder (a device such as /dev/null would be replaced by a regular
    # file when the refusal is missing, and the process may be root)
    pipe = tmp_path / "pipe.npz"
    os.mkfifo(pipe)
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(pipe)], "a regular file")
    assert pipe.is_fifo()


def test_simulate_never_overwrites_its_design(design, tmp_path, capsys):
    before = digest(design)
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(design)], "the input file")
    link = tmp_path / "link.npz"
    link.symlink_to(design)
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(link)], "the input file")
    hard = tmp_path / "hard.npz"
    os.link(design, hard)
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(hard), "--force"], "the input file")
    relative = os.path.relpath(design, Path.cwd())
    refused(capsys, ["simulate", relative, *FAST, "--out", str(design.parent / ".." / "in" / design.name)],
            "the input file")
    assert digest(design) == before and link.is_symlink()


def test_simulate_replaces_its_own_result_but_not_other_files(design, tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["simulate", str(design), *FAST, "--out", str(out)]) == 0
    first = digest(out)
    assert main(["simulate", str(design), *FAST, "--seed", "3", "--case", "D", "--out", str(out)]) == 0
    assert digest(out) != first  # a result fuzzyhinf wrote is replaced without --force
    other = tmp_path / "notes.npz"
    other.write_bytes(b"user data")
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(other)], "--force", "not a file fuzzyhinf wrote")
    assert other.read_bytes() == b"user data"
    foreign_zip = tmp_path / "arrays.npz"
    with zipfile.ZipFile(foreign_zip, "w") as z:
        z.writestr("t.npy", b"not ours")
    refused(capsys, ["simulate", str(design), *FAST, "--out", str(foreign_zip)], "--force")
    capsys.readouterr()
    assert main(["simulate", str(design), *FAST, "--out", str(other), "--force"]) == 0
    assert zipfile.is_zipfile(other)


def test_simulate_symlinked_output_keeps_its_link(design, tmp_path):
    real = tmp_path / "store" / "run.npz"
    real.parent.mkdir()
    link = tmp_path / "latest.npz"
    link.symlink_to(real)  # dangling: the first run creates the target
    assert main(["simulate", str(design), *FAST, "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real) and zipfile.is_zipfile(real)
    first = digest(real)
    assert main(["simulate", str(design), *FAST, "--case", "B", "--out", str(link)]) == 0
    assert link.is_symlink() and os.readlink(link) == str(real) and digest(real) != first


# --- design place -o ---------------------------------------------------------------------------------------

PLACE = ["--poles", "-20", "-50", "--spr-observer", "60"]


def test_design_place_never_overwrites_base(design, tmp_path, capsys):
    before = digest(design)
    refused(capsys, ["design", "place", str(design), *PLACE, "-o", str(design), "--force"], "'--output'",
            "the input file")
    hard = tmp_path / "hard.json"
    os.link(design, hard)
    refused(capsys, ["design", "place", str(design), *PLACE, "-o", str(hard), "--force"], "the input file")
    assert digest(design) == before


def test_design_place_existing_output_needs_force(design, tmp_path, capsys):
    out = tmp_path / "placed.json"
    assert main(["design", "place", str(design), *PLACE, "-o", str(out)]) == 0
    text = out.read_text()
    # a design carries no mark of its writer (the schema has none), so any existing file needs --force
    refused(capsys, ["design", "place", str(design), "--poles", "-30", "-40", "--spr-observer", "60",
                     "-o", str(out)], "--force")
    assert out.read_text() == text
    assert main(["design", "place", str(design), "--poles", "-30", "-40", "--spr-observer", "60",
                 "-o", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["controller"]["K"] == [1200, 70]  # (s+30)(s+40) = s^2 + 70 s + 1200


def test_design_place_output_is_a_folder(design, tmp_path, capsys):
    refused(capsys, ["design", "place", str(design), *PLACE, "-o", str(tmp_path)], "not the existing folder")


# --- folders: compare --out, report -o, demo --out ---------------------------------------------------------

def test_compare_out_folder_policy(design, tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", str(design), "--cases", "A", *FAST, "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    assert {"comparison.json", "comparison.md", "comparison.txt", MANIFEST} <= set(listing(out))
    assert main(argv) == 0  # the files it wrote are replaced without --force
    (out / "comparison.md").write_text("my notes")
    refused(capsys, argv, "'--out'", "comparison.md", "--force")
    assert (out / "comparison.md").read_text() == "my notes"
    assert main(argv + ["--force"]) == 0
    assert (out / "comparison.md").read_text() != "my notes"
    assert main(argv) == 0  # after --force the new file is recorded as fuzzyhinf's


def test_compare_out_is_a_file_or_holds_the_input(design, tmp_path, capsys):
    plain = tmp_path / "plain"
    plain.write_text("x")
    refused(capsys, ["compare", str(design), "--cases", "A", *FAST, "--out", str(plain)], "a folder",
            "not the existing file")
    inside = tmp_path / "cmp" / "comparison.json"
    inside.parent.mkdir()
    inside.write_bytes(design.read_bytes())
    refused(capsys, ["compare", str(inside), "--cases", "A", *FAST, "--out", str(inside.parent), "--force"],
            "the input file")
    assert inside.read_bytes() == design.read_bytes()


def test_report_output_folder_policy(design, tmp_path, capsys):
    plain = tmp_path / "plain"
    plain.write_text("x")
    refused(capsys, ["report", str(design), *FAST, "-o", str(plain)], "'--output'", "not the existing file")
    refused(capsys, ["report", str(design), *FAST, "-o", "/proc/fuzzyhinf-report"], "a writable place")
    out = tmp_path / "rep"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "poles.png").write_bytes(b"my picture")
    refused(capsys, ["report", str(design), *FAST, "-o", str(out)], "figures/poles.png", "--force")
    assert (out / "figures" / "poles.png").read_bytes() == b"my picture"
    (out / "figures" / "poles.png").unlink()
    assert main(["report", str(design), *REPORT_FAST, "-o", str(out), "--no-progress"]) == 0
    assert main(["report", str(design), *REPORT_FAST, "-o", str(out), "--no-progress"]) == 0


def test_demo_out_is_a_file(tmp_path, capsys):
    plain = tmp_path / "plain"
    plain.write_text("x")
    refused(capsys, ["demo", "--designs", str(TROLLEY), "--out", str(plain)], "'--out'", "not the existing file")
    refused(capsys, ["demo", "--designs", str(TROLLEY), "--out", "/proc/fuzzyhinf-demo"], "a writable place")


def test_demo_figure_names_stay_in_the_folder(tmp_path):
    from fuzzyhinf.commands.demo import file_stem
    assert file_stem("../../etc/x") == "_.._etc_x"
    assert "/" not in file_stem("a/b") and file_stem("..") == "design"


# --- the library never imports the command line ------------------------------------------------------------

def test_library_never_imports_the_cli():
    bad = []
    for path in sorted((ROOT / "fuzzyhinf").glob("*.py")):
        if path.name == "cli.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                module = ("." * node.level) + (node.module or "")
                names = [a.name for a in node.names]
                if (module.lstrip(".").startswith(("commands", "cli", "fuzzyhinf.commands", "fuzzyhinf.cli"))
                        or (module in (".", "fuzzyhinf") and {"commands", "cli"} & set(names))):
                    bad.append(f"{path.name}: from {module} import {', '.join(names)}")
            elif isinstance(node, ast.Import):
                bad += [f"{path.name}: import {a.name}" for a in node.names
                        if a.name.startswith(("fuzzyhinf.commands", "fuzzyhinf.cli"))]
    assert bad == []


def test_format_report_lives_in_the_library():
    from fuzzyhinf.check_report import format_report
    from fuzzyhinf.commands import check_spr
    assert check_spr.format_report is format_report
