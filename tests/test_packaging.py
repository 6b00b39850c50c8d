"""Every file the package reads at run time ships with it (``[tool.setuptools.package-data]``).

An editable install reads the source tree, so a data file missing from the
package data only shows after ``pip install .`` — the driver of the engine
(``engine/driver.c``) was once such a file.  This test matches every file
under ``fuzzyhinf/`` that is not Python source against the globs of
``pyproject.toml``, the way setuptools does (relative to the package named
by the key).
"""
import fnmatch
import tomllib
from pathlib import Path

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
    assert {"driver.c", "design-1.json"} <= names  # the C interface is generated (engine/abi.py)
