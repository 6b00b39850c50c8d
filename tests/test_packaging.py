"""Every file the package reads at run time ships with it (``[tool.setuptools.package-data]``).

An editable install reads the source tree, so a data file missing from the
package data only shows after ``pip install .`` — the driver of the engine
(``engine/driver.c``) was once such a file.  This test matches every file
under ``fuzzyhinf/`` that is not Python source against the globs of
``pyproject.toml``, the way setuptools does (relative to the package named
by the key).
"""
import fnmatch
import os
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _data_files() -> list[Path]:
    return sorted(p for p in (ROOT / "fuzzyhinf").rglob("*")
                  if p.is_file() and p.suffix not in (".py", ".pyc") and "__pycache__" not in p.parts)


def test_every_data_file_is_package_data():
    globs = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    missing = []
    for path in _data_files():
        rel = path.relative_to(ROOT)
        shipped = False
        for package, patterns in globs.items():
            base = Path(*package.split("."))
            if base in rel.parents:
                inner = rel.relative_to(base).as_posix()
                shipped |= any(fnmatch.fnmatchcase(inner, pat) for pat in patterns)
        if not shipped:
            missing.append(rel.as_posix())
    assert not missing, f"not in [tool.setuptools.package-data] of pyproject.toml: {missing}"


def test_the_engine_sources_are_among_them():
    names = {p.name for p in _data_files()}
    assert {"driver.c", "design-1.json"} <= names


# --- the distribution (issue 26, items 4 and 5) -------------------------------------------------------------
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]


def test_one_version_string():
    import importlib.metadata

    import fuzzyhinf
    from fuzzyhinf.cli import main

    assert fuzzyhinf.__version__ == PROJECT["version"]
    try:  # an install (editable or wheel) reads its metadata; a bare source tree reads pyproject.toml
        assert importlib.metadata.version("fuzzyhinf") == fuzzyhinf.__version__
    except importlib.metadata.PackageNotFoundError:
        pass
    run = subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "--version"], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert run.stdout.strip() == f"fuzzyhinf {fuzzyhinf.__version__}"
    assert main(["--version"]) == 0
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert f"\nversion: {PROJECT['version']}\n" in cff


def test_the_version_of_a_source_tree_without_metadata(tmp_path):
    # a copy of the package beside a pyproject.toml, on a path where no fuzzyhinf is installed
    shutil.copytree(ROOT / "fuzzyhinf", tmp_path / "fuzzyhinf", ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import importlib.metadata as m, sys\n"
            "m.version = lambda name: (_ for _ in ()).throw(m.PackageNotFoundError(name))\n"
            "import fuzzyhinf\nprint(fuzzyhinf.__version__)")
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    (tmp_path / "pyproject.toml").write_text('[project]\nname = "fuzzyhinf"\nversion = "9.8.7"\n')
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert run.stdout.strip() == "9.8.7", run.stderr
    (tmp_path / "pyproject.toml").unlink()
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert run.stdout.strip() == "0+unknown", run.stderr


def test_license_citation_and_changelog():
    assert PROJECT["license"] == "BSD-3-Clause" and PROJECT["license-files"] == ["LICENSE"]
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("BSD 3-Clause License") and "the fuzzyhinf developers" in text
    assert "Neither the name of the copyright holder nor the names of its" in text
    cff = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert cff.startswith("cff-version: 1.2.0\n") and "license: BSD-3-Clause" in cff
    assert "doi: 10.1007/s40815-022-01438-1" in cff and "start: 1400" in cff and "end: 1413" in cff
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## [Unreleased]" in changelog and f"## [{PROJECT['version']}]" in changelog
    assert "keepachangelog.com" in changelog


def _build(tmp_path):
    """``python -m build``: the sdist, then the wheel built from that sdist (as pip does from PyPI)."""
    if os.environ.get("FUZZYHINF_DIST"):  # .ci/run built them already
        dist = Path(os.environ["FUZZYHINF_DIST"])
    else:
        pytest.importorskip("build", reason="the 'build' package of the dev extra")
        dist = tmp_path / "dist"
        run = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                             capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    sdist = sorted(dist.glob("fuzzyhinf-*.tar.gz"))
    wheel = sorted(dist.glob("fuzzyhinf-*.whl"))
    assert len(sdist) == 1 and len(wheel) == 1, list(dist.iterdir())
    return sdist[0], wheel[0]


def test_the_sdist_holds_what_a_rebuild_needs_and_the_wheel_the_data(tmp_path):
    sdist, wheel = _build(tmp_path)
    with tarfile.open(sdist) as tar:
        top = f"fuzzyhinf-{PROJECT['version']}/"
        in_sdist = {m.name[len(top):] for m in tar.getmembers() if m.name.startswith(top)}
    with zipfile.ZipFile(wheel) as zf:
        in_wheel = set(zf.namelist())
    designs = {f"fuzzyhinf/designs/{p.name}" for p in (ROOT / "design").glob("*.json")}  # the link's files
    data = {p.relative_to(ROOT).as_posix() for p in _data_files()} | designs
    assert {"fuzzyhinf/schema/design-1.json", "fuzzyhinf/engine/driver.c",
            "fuzzyhinf/export/templates/controller.c.in"} <= data and len(designs) >= 10
    rebuild = {"pyproject.toml", "README.md", "LICENSE", "CHANGELOG.md", "CITATION.cff"} | data
    assert not rebuild - in_sdist, sorted(rebuild - in_sdist)
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fuzzyhinf").rglob("*.py")}
    assert not (sources | data) - in_wheel, sorted((sources | data) - in_wheel)
    dist_info = f"fuzzyhinf-{PROJECT['version']}.dist-info"
    assert f"{dist_info}/licenses/LICENSE" in in_wheel
    with zipfile.ZipFile(wheel) as zf:
        metadata = zf.read(f"{dist_info}/METADATA").decode()
    assert "License-Expression: BSD-3-Clause" in metadata and "License-File: LICENSE" in metadata
    assert "Provides-Extra: studio" in metadata and "Requires-Dist: optuna" in metadata
