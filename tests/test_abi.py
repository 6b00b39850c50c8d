"""The engine's C interface from one table (fuzzyhinf.engine.abi): the C layout equals the ctypes layout.

A small C program includes the generated header and prints ``sizeof`` and
``offsetof`` of every struct and field as the compiler lays them out; the
ctypes classes of :mod:`fuzzyhinf.engine.native` must agree field for field.
``fzh_run`` must refuse a descriptor of another interface version or lane width.
"""
from __future__ import annotations

import ctypes
import json
import subprocess

import numpy as np
import pytest

from fuzzyhinf.engine import abi, find_compiler, native

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

CLASSES = {"fzh_job": native.Job, "fzh_model": native.ModelDescriptor,
           "fzh_step_io": abi.ctypes_struct("fzh_step_io", "StepIO")}


def _layout_program() -> str:
    lines = [abi.header(), "#include <stddef.h>", "#include <stdio.h>", "int main(void) {", '  printf("{");']
    first = True
    for s in abi.STRUCTS:
        entries = ['\\"sizeof\\": %zu'] + [f'\\"{f.name}\\": %zu' for f in s.fields]
        values = [f"sizeof(struct {s.name})"] + [f"offsetof(struct {s.name}, {f.name})" for f in s.fields]
        sep = "" if first else ", "
        first = False
        lines.append(f'  printf("{sep}\\"{s.name}\\": {{{", ".join(entries)}}}", {", ".join(values)});')
    lines += ['  printf("}\\n");', "  return 0;", "}"]
    return "\n".join(lines) + "\n"


@needs_cc
def test_every_struct_has_the_c_layout_in_ctypes(tmp_path):
    source, exe = tmp_path / "layout.c", tmp_path / "layout"
    source.write_text(_layout_program())
    subprocess.run([find_compiler(), "-std=c99", "-Wall", "-Werror", str(source), "-o", str(exe)], check=True)
    compiled = json.loads(subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout)
    assert set(compiled) == {s.name for s in abi.STRUCTS} == set(CLASSES)
    for name, cls in CLASSES.items():
        c = compiled[name]
        assert ctypes.sizeof(cls) == c["sizeof"], name
        fields = [f.name for f in abi.struct(name).fields]
        assert [f[0] for f in cls._fields_] == fields
        for field in fields:
            assert getattr(cls, field).offset == c[field], f"{name}.{field}"


def test_the_version_is_a_hash_of_the_table_and_changes_with_it(monkeypatch):
    version = abi.ABI
    assert 0 < version < 2 ** 31 and f"#define FZH_ABI {version:#010x}" in abi.header()
    assert f"#define FZH_LANES {abi.LANES}" in abi.header()
    text = abi._table_text()
    monkeypatch.setattr(abi, "LANES", abi.LANES * 2)
    assert abi._table_text() != text  # the lane width is part of what the version hashes


def test_an_initialiser_names_every_field_and_only_those():
    values = {f.name: "0" for f in abi.struct("fzh_model").fields}
    text = abi.initialiser("fzh_model", values)
    assert text.startswith("{.abi = 0, .lanes = 0, .lane_width = 0,") and text.count("=") == len(values)
    with pytest.raises(ValueError, match="missing \\['abi'\\]"):
        abi.initialiser("fzh_model", {k: v for k, v in values.items() if k != "abi"})
    with pytest.raises(ValueError, match="unknown \\['extra'\\]"):
        abi.initialiser("fzh_model", dict(values, extra="1"))


@needs_cc
@pytest.mark.parametrize("field, value, status", [("abi", abi.ABI ^ 1, -1), ("lane_width", abi.LANES + 4, -4)])
def test_fzh_run_refuses_a_model_of_another_version_or_lane_width(tmp_path, field, value, status):
    handle = native.driver(find_compiler(), tmp_path)
    model = native.ModelDescriptor(abi=abi.ABI, lanes=0, lane_width=abi.LANES)
    setattr(model, field, value)
    status_array = np.zeros(1, np.intc)
    job = native.Job(model=ctypes.addressof(model), runs=1, steps=1, threads=1,
                     status=native.address(status_array))
    assert handle.fzh_run(ctypes.byref(job)) == status
