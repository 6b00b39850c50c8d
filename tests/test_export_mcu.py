"""``fuzzyhinf export c --with-plant`` (issue 21): the controller in a closed loop on the host and on an
emulated Cortex-M4F (QEMU ``mps2-an386``), and the export-prefix rule of CasADi (issue 18).

The reference of every closed loop is the simulator's sampled-data run (``simulate(design, case,
sample_time=TS)``, the numbers ``fuzzyhinf simulate DESIGN --sample-time TS`` prints), read at the
samples: the host program must equal it bit for bit (same expressions, same RK4, same libm), the
double firmware to 1e-9 (newlib's libm is not glibc's), the float32 firmware to 1e-3 of max|y|.
Short horizons keep the QEMU runs to a few seconds; the full horizons are the benchmark's
(``benchmarks/bench_mcu.py``, docs/deployment.md).
"""
import math
import os
import re
import shutil
import subprocess

import numpy as np
import pytest
from conftest import DESIGNS, refused

from fuzzyhinf.design import load_design

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler (cc) and make")

#: The sample time of the issue's example (1 ms: 10 RK4 steps of the trolley's dt, 1 of the rate actuator's).
TS = 1e-3
#: Plant cases of the issue's accuracy requirement (and I, backlash, which the plant holds as well).
CASES = ("A", "B", "C", "F", "H", "I", "J")


def firmware_tools():
    """Skip (or, under CI, fail) when the ARM toolchain or QEMU is missing."""
    from fuzzyhinf.export.firmware import missing_tools
    missing = missing_tools()
    if missing:
        why = ("needs " + ", ".join(missing) + ": apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
               "qemu-system-arm")
        if os.environ.get("FUZZYHINF_REQUIRE_FIRMWARE_TOOLS"):
            pytest.fail(why)
        pytest.skip(why)


_EXPORTS = {}


def exported(tmp_path_factory, name, float32=False, firmware=True):
    """Export ``design/NAME.json`` with the plant at TS and build ./example (and firmware.elf), once per session."""
    from fuzzyhinf.export import export_c
    from fuzzyhinf.export.firmware import make
    key = (name, float32)
    if key not in _EXPORTS:
        folder = tmp_path_factory.mktemp(f"mcu_{name}_{'float' if float32 else 'double'}")
        design = load_design(DESIGNS / f"{name}.json")
        written = export_c(design, folder, sample_time=TS, float32=float32, with_plant=True)
        # built with gcc where there is one: the build is also test_exported_sources_compile_without_warnings[gcc]
        example = make(folder, "example", *(("CC=gcc",) if shutil.which("gcc") else ()))
        _EXPORTS[key] = {"design": design, "folder": folder, "written": written, "firmware": False,
                         "example": example}
    exp = _EXPORTS[key]
    if firmware and not exp["firmware"]:
        firmware_tools()
        exp["build"] = make(exp["folder"], "cortex-m4")
        exp["firmware"] = True
    return exp


_SIMULATED = {}


def simulated(design, case, samples):
    """y and u of ``simulate(design, case, sample_time=TS)`` at the samples t_k = k TS, k < samples.

    u is the signal ``u`` (the input chain's first state, or v itself for m = 0).  One run per (design
    file, case, samples) in this process (the host and the QEMU tests ask for some of the same ones).
    """
    from fuzzyhinf.simulation import simulate
    key = (design.source, case, samples)
    if key not in _SIMULATED:
        run = simulate(design, case, sample_time=TS, T=samples * TS, compile=False)
        q = int(round(TS / design.dt))
        _SIMULATED[key] = (run.y[::q][:samples], np.asarray(run.signals["u"])[::q][:samples])
    y, u = _SIMULATED[key]
    return y.copy(), u.copy()


def loop_table(exp, case, samples, where):
    from fuzzyhinf.export.firmware import run_firmware, run_host
    status, table = (run_host if where == "host" else run_firmware)(exp["folder"], case, samples, timeout=600)
    assert status == 0, table["notes"]
    assert len(table["y"]) == samples and np.array_equal(table["k"], np.arange(samples))
    return table


# -- issue 18: the prefix rule ---------------------------------------------------------------------

def test_prefix_rule_is_casadis_function_name_rule():
    """check_prefix accepts a name exactly when CasADi accepts the names made from it (and C does)."""
    import casadi as ca

    from fuzzyhinf.errors import OptionError
    from fuzzyhinf.export.ccode import check_prefix
    rng = np.random.default_rng(18)
    alphabet = list("ab_Z09")
    names = ["ctrl_", "a__b", "_x", "x_", "ctrl", "c_1", "A_b_c", "9lives", "int", "a", "ab__", "é", "a-b", ""]
    names += ["".join(rng.choice(alphabet, size=rng.integers(1, 7))) for _ in range(300)]
    for name in names:
        casadi_ok = all(ca.Function.check_name(name + suffix) for suffix in ("_cg", "_cg_period", "_plant_cg"))
        c_ok = re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name) is not None and name not in ("int",)
        try:
            check_prefix(name)
            accepted = True
        except OptionError:
            accepted = False
        assert accepted == (casadi_ok and c_ok), name


@pytest.mark.parametrize("argv", [["c", "--prefix", "ctrl_"], ["c", "--prefix", "a__b"], ["c", "--prefix", "_ab"]])
def test_prefixes_casadi_refuses_exit_2_naming_the_option(tmp_path, capsys, argv):
    kind, *rest = argv
    err = refused(capsys, ["export", kind, str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "out"), *rest],
                  "--prefix", "'__'")
    assert "internal error" not in err
    assert not (tmp_path / "out").exists()


def test_fmu_name_casadi_refuses_exits_2(tmp_path, capsys):
    err = refused(capsys, ["export", "fmu", str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "ctrl_.fmu")],
                  "-o", "model identifier")
    assert "internal error" not in err and not (tmp_path / "ctrl_.fmu").exists()


# -- the exported files -----------------------------------------------------------------------------

def test_with_plant_writes_the_plant_and_the_firmware_files(tmp_path_factory):
    exp = exported(tmp_path_factory, "trolley", firmware=False)
    names = sorted(p.name for p in exp["written"].values())
    assert names == sorted(["Makefile", "README.md", "example_main.c", "fuzzyhinf_ctrl.c", "fuzzyhinf_ctrl.h",
                            "fuzzyhinf_ctrl_plant.c", "fuzzyhinf_ctrl_plant.h", "mps2_an386.ld", "sil_io.c",
                            "sil_io.h", "startup_mps2_an386.c"])
    header = exp["written"]["plant_header"].read_text()
    assert "SOFTWARE-IN-THE-LOOP TESTS" in header and "not part of the controller" in header
    assert re.search(r"#define fuzzyhinf_ctrl_PLANT_CASES 7\b", header)
    assert re.search(r"#define fuzzyhinf_ctrl_PLANT_SAMPLES 1000L", header)   # T / TS = 1 s / 1 ms
    makefile = exp["written"]["makefile"].read_text()
    for needle in ("cortex-m4:", "qemu:", "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard",
                   "--specs=nano.specs", "-nostartfiles", "-M mps2-an386", "-nographic", "-semihosting-config"):
        assert needle in makefile, needle


def test_host_closed_loop_equals_the_simulator_bit_for_bit(tmp_path_factory):
    """Every plant case of the trolley, through the pulse of case C (t in [0.3, 0.6] s)."""
    exp = exported(tmp_path_factory, "trolley", firmware=False)
    for case in CASES:
        samples = 330 if case == "C" else 120
        table = loop_table(exp, case, samples, "host")
        y, u = simulated(exp["design"], case, samples)
        assert np.array_equal(table["y"], y) and np.array_equal(table["u"], u), case
        assert np.array_equal(table["t"], np.round(np.arange(samples) * TS, 12))


def test_host_closed_loop_of_the_rate_actuator_m2(tmp_path_factory):
    """m = 2: the plant takes the controller's (u, u') at each sample; backlash and delay act on u''."""
    exp = exported(tmp_path_factory, "rate_actuator", firmware=False)
    for case in ("A", "F", "I", "J"):
        table = loop_table(exp, case, 150, "host")
        y, u = simulated(exp["design"], case, 150)
        assert np.array_equal(table["y"], y) and np.array_equal(table["u"], u), case


def test_host_closed_loop_of_the_pendulum_m0(tmp_path_factory):
    """m = 0: no input chain, the plant takes u = v_k held over the period; case I is left out.

    Case C through the start of the pendulum's pulse (t in [1, 2] s).
    """
    exp = exported(tmp_path_factory, "pendulum", firmware=False)
    header = exp["written"]["plant_header"].read_text()
    assert re.search(r"#define fuzzyhinf_ctrl_PLANT_CASES 6\b", header)
    assert re.search(r"#define fuzzyhinf_ctrl_PLANT_M 0\b", header)
    assert "Left out of the default cases" in exp["written"]["readme"].read_text()
    for case in ("A", "B", "C", "F", "H", "J"):
        samples = 1100 if case == "C" else 150
        table = loop_table(exp, case, samples, "host")
        y, u = simulated(exp["design"], case, samples)
        assert np.array_equal(table["y"], y) and np.array_equal(table["u"], u), case
    from fuzzyhinf.export.firmware import run_host
    status, table = run_host(exp["folder"], "I", 5)   # not a case of this plant: bad argument
    assert status == 2 and "y" not in table


def test_pendulum_case_i_is_left_out_or_refused(tmp_path, capsys):
    """The default case list says why I is left out; asking for it exits 2 naming --plant-cases."""
    from fuzzyhinf.cli import main
    out = tmp_path / "out"
    argv = ["export", "c", str(DESIGNS / "pendulum.json"), "-o", str(out), "--with-plant"]
    refused(capsys, argv + ["--plant-cases", "A", "I"], "--plant-cases", "m = 0", "input rate")
    assert not out.exists()
    assert main(argv + ["--plant-cases", "A"]) == 0
    assert "left out" not in capsys.readouterr().out
    assert main(argv + ["--force"]) == 0
    printed = capsys.readouterr().out
    assert "plant case I left out" in printed and "m = 0" in printed


@pytest.mark.parametrize("name", ["trolley", "rate_actuator", "pendulum"])
def test_double_firmware_equals_the_simulator_under_qemu(tmp_path_factory, name, record_property):
    """≤ 1e-9 at the samples (measured: 0 for the trolley and the rate actuator, ≤ 4e-16 for the
    pendulum, whose sin and cos come from newlib's libm)."""
    exp = exported(tmp_path_factory, name)
    worst = 0.0
    runs = {"trolley": (("A", 120), ("C", 330), ("F", 120), ("J", 120)),
            "rate_actuator": (("A", 200), ("H", 200), ("I", 200)),
            "pendulum": (("A", 200), ("B", 200), ("C", 1100), ("F", 200), ("H", 200), ("J", 200))}
    for case, samples in runs[name]:
        table = loop_table(exp, case, samples, "qemu")
        y, _ = simulated(exp["design"], case, samples)
        worst = max(worst, float(np.max(np.abs(table["y"] - y))))
    record_property("double_firmware_max_abs_dy", worst)
    assert worst <= 1e-9


@pytest.mark.parametrize("name", ["trolley", "rate_actuator", "pendulum"])
def test_float32_firmware_within_1e_3_of_max_y(tmp_path_factory, name, record_property):
    """Under QEMU over a short horizon; on the host build (the same C, float32) over the design's horizon."""
    exp = exported(tmp_path_factory, name, float32=True)
    design = exp["design"]
    table = loop_table(exp, "F", 300, "qemu")
    y, _ = simulated(design, "F", 300)
    assert np.max(np.abs(table["y"] - y)) <= 1e-3 * np.max(np.abs(y))
    samples = int(round(design.T / TS))
    for case in ("A", "B", "C", "F", "H", "J"):
        table = loop_table(exp, case, samples, "host")
        y, _ = simulated(design, case, samples)
        error = float(np.max(np.abs(table["y"] - y)) / np.max(np.abs(y)))
        record_property(f"float32_relative_error_{case}", error)
        assert 0 < error <= 1e-3, case


def test_make_qemu_prints_the_closed_loop(tmp_path_factory):
    """The issue's command: ``make -C out qemu`` prints k,t,y,u per sample (here 25 samples), exit 0."""
    exp = exported(tmp_path_factory, "trolley")
    run = subprocess.run(["make", "-s", "-C", str(exp["folder"]), "qemu", "STEPS=25"], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0] == "k,t,y,u" and len(lines) == 26
    assert lines[1] == "0,0,2,0"    # x1(0) = 2, u(0) = 0
    assert re.fullmatch(r"24,0\.024,[-0-9.e]+,[-0-9.e]+", lines[-1])


def test_firmware_exit_status_and_arguments(tmp_path_factory):
    from fuzzyhinf.export.firmware import run_firmware
    exp = exported(tmp_path_factory, "trolley")
    status, table = run_firmware(exp["folder"], "Q", 5)
    assert status == 2 and any("unknown CASE" in n for n in table["notes"])
    status, table = run_firmware(exp["folder"], "A", 0)
    assert status == 0 and len(table["y"]) == 0


def test_host_program_reports_a_diverged_plant_with_status_1(tmp_path):
    """A divergence bound the trolley leaves at once: the plant step fails, a '#' line says when, exit 1."""
    from fuzzyhinf.export import export_c
    from fuzzyhinf.export.firmware import make, run_host
    design = load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"divergence_bound": 2.0005}})
    export_c(design, tmp_path, sample_time=TS, with_plant=True, plant_cases=["A"])
    make(tmp_path, "example", "CFLAGS=-std=c99 -O0 -Wall -Wextra -Werror -pedantic")
    status, table = run_host(tmp_path, "A", 10)
    assert status == 1 and len(table["y"]) == 1
    assert table["notes"] == ["# fuzzyhinf_ctrl_plant_step failed at sample 0, t = 0: code -2"]


def test_no_heap_is_linked(tmp_path_factory):
    exp = exported(tmp_path_factory, "trolley")
    nm = subprocess.run(["arm-none-eabi-nm", str(exp["folder"] / "firmware.elf")], capture_output=True, text=True,
                        check=True, timeout=60).stdout
    symbols = {line.split()[-1] for line in nm.splitlines() if line.strip()}
    assert "fuzzyhinf_ctrl_step" in symbols and "Reset_Handler" in symbols
    assert not symbols & {"malloc", "free", "calloc", "realloc", "_malloc_r", "_free_r", "_sbrk", "_sbrk_r"}
    size = exp["build"].stdout
    assert re.search(r"text\s+data\s+bss", size)  # `make cortex-m4` prints arm-none-eabi-size


def test_instruction_count_under_icount(tmp_path_factory):
    """``count``: ticks per step; with -icount shift=S a tick is 40/2^S instructions, whatever S."""
    from fuzzyhinf.export.firmware import instructions, run_firmware
    exp = exported(tmp_path_factory, "trolley")
    counts = {}
    for shift in (5, 7):
        status, table = run_firmware(exp["folder"], "A", 6, count=True, icount_shift=shift)
        assert status == 0 and table["ticks"].size == 6
        counts[shift] = instructions(table["ticks"], shift)
        assert any(re.fullmatch(r"# stack \d+ bytes", n) for n in table["notes"])
    assert np.all(counts[5] > 1e4)     # a period of 10 RK4 steps of 27 rules in software double precision
    assert np.allclose(counts[5], counts[7], rtol=0.01)
    # GCC's frames along its call graph (library routines count 0) cannot exceed the measured high-water mark
    from fuzzyhinf.export.firmware import worst_stack
    measured = int(re.search(r"\d+", next(n for n in table["notes"] if n.startswith("# stack"))).group())
    step, path, library = worst_stack(exp["folder"], "fuzzyhinf_ctrl_step")
    firmware, _, _ = worst_stack(exp["folder"], "Reset_Handler")
    assert path[0] == "fuzzyhinf_ctrl_step" and "exp" in library and "__aeabi_dmul" in library
    assert 0 < step < firmware <= measured < 32768


def test_worst_stack_adds_frames_along_the_deepest_path(tmp_path):
    (tmp_path / "m4").mkdir()
    (tmp_path / "m4" / "a.ci").write_text("\n".join([
        'node: { title: "main" label: "main\\na.c:1:5\\n16 bytes (static)" }',
        'node: { title: "a.c:f" label: "f\\na.c:2:12\\n100 bytes (static)" }',
        'node: { title: "g" label: "g\\na.c:3:5\\n40 bytes (bounded)" }',
        'node: { title: "memcpy" label: "memcpy\\n<built-in>" shape : ellipse }',
        'edge: { sourcename: "main" targetname: "a.c:f" }', 'edge: { sourcename: "main" targetname: "g" }',
        'edge: { sourcename: "g" targetname: "memcpy" }', 'edge: { sourcename: "a.c:f" targetname: "g" }']))
    from fuzzyhinf.export.firmware import worst_stack
    assert worst_stack(tmp_path, "main") == (156, ["main", "f", "g", "memcpy"], ["memcpy"])
    assert worst_stack(tmp_path, "g") == (40, ["g", "memcpy"], ["memcpy"])
    (tmp_path / "m4" / "b.ci").write_text('edge: { sourcename: "g" targetname: "main" }')
    with pytest.raises(ValueError, match="recursion"):
        worst_stack(tmp_path, "main")


# -- warnings, static analysis, number printing ----------------------------------------------------------

def _compile(cc, folder, name, extra=()):
    """``cc -std=c99 -O2 -Wall -Wextra -Wpedantic -Werror -c folder/name``: no message at all."""
    run = subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", *extra, "-c",
                          str(folder / name), "-o", os.devnull], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and not run.stderr, run.stderr


#: The flags of _compile, as the exported Makefile writes them (``-pedantic`` is GCC's and clang's other
#: name of ``-Wpedantic``).
STRICT = "CFLAGS = -std=c99 -O2 -Wall -Wextra -Werror -pedantic"


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_exported_sources_compile_without_warnings(tmp_path_factory, cc):
    if shutil.which(cc) is None:
        if os.environ.get("FUZZYHINF_REQUIRE_FIRMWARE_TOOLS"):
            pytest.fail(f"{cc} missing (apt-get install {cc})")
        pytest.skip(f"needs {cc}")
    exp = exported(tmp_path_factory, "trolley", firmware=False)
    single = exported(tmp_path_factory, "trolley", float32=True, firmware=False)
    sources = ("fuzzyhinf_ctrl.c", "fuzzyhinf_ctrl_plant.c", "example_main.c", "sil_io.c")
    for folder, built in ((exp["folder"], exp), (single["folder"], single)):
        if cc == "gcc":  # `make CC=gcc example` (exported) compiled each source with these flags: no message
            assert STRICT in (folder / "Makefile").read_text().splitlines()
            assert built["example"].args[-1] == "CC=gcc"
            assert built["example"].stderr == "" and built["example"].stdout == "", built["example"].stderr
            assert all((folder / name).with_suffix(".o").is_file() for name in sources)
            continue
        for name in sources:
            _compile(cc, folder, name)
    if cc == "clang":  # the firmware's own files for the Cortex-M4F (clang's ARM target, newlib's headers)
        arm = ["--target=thumbv7em-none-eabihf", "-mcpu=cortex-m4", "-mfloat-abi=hard", "-DSIL_FIRMWARE",
               "-isystem", "/usr/lib/arm-none-eabi/include"]
        for name in ("startup_mps2_an386.c", "sil_io.c", "example_main.c"):
            _compile(cc, exp["folder"], name, arm)


def test_cppcheck_finds_nothing_in_the_hand_written_code(tmp_path_factory, tmp_path):
    if shutil.which("cppcheck") is None:
        if os.environ.get("FUZZYHINF_REQUIRE_FIRMWARE_TOOLS"):
            pytest.fail("cppcheck missing (apt-get install cppcheck)")
        pytest.skip("needs cppcheck")
    from fuzzyhinf.export.ctext import hand_written
    exp = exported(tmp_path_factory, "trolley", firmware=False)
    folder = exp["folder"]
    for name in ("fuzzyhinf_ctrl.c", "fuzzyhinf_ctrl_plant.c"):   # CasADi's part replaced by its prototypes
        whole = (folder / name).read_text()
        text = hand_written(whole)
        assert "casadi_f0" not in text and len(text) < len(whole) / 3
        (tmp_path / name).write_text(text)
    for name in ("example_main.c", "sil_io.c", "startup_mps2_an386.c", "fuzzyhinf_ctrl.h", "fuzzyhinf_ctrl_plant.h",
                 "sil_io.h"):
        shutil.copy(folder / name, tmp_path / name)
    for defines in ([], ["-DSIL_FIRMWARE"]):
        sources = ["fuzzyhinf_ctrl.c", "fuzzyhinf_ctrl_plant.c", "example_main.c", "sil_io.c"]
        sources += ["startup_mps2_an386.c"] if defines else []
        run = subprocess.run(["cppcheck", "--enable=warning,portability", "--std=c99", "--quiet",
                              "--error-exitcode=1", "-I", str(tmp_path), *defines,
                              *[str(tmp_path / s) for s in sources]], capture_output=True, text=True, timeout=600)
        assert run.returncode == 0 and not run.stderr.strip(), run.stderr


def test_sil_format_prints_as_printf_g(tmp_path):
    """sil_format (big-integer decimal conversion) against Python's %.*g, correctly rounded, at 1..17 digits."""
    from fuzzyhinf.export.ctext import render
    from fuzzyhinf.export.native import compile_c
    for name in ("sil_io.h", "sil_io.c"):
        (tmp_path / name).write_text(render(f"{name}.in", {"VERSION": "test"}))
    (tmp_path / "probe.c").write_text(r"""
#include <stdio.h>
#include "sil_io.h"
int main(void) { double x; char out[40]; int d;
  while (fread(&x, sizeof x, 1, stdin) == 1)
    for (d = 1; d <= 17; ++d) { if (sil_format(out, sizeof out, x, d) < 0) return 1; puts(out); }
  return 0; }
""")
    exe = compile_c([tmp_path / "probe.c", tmp_path / "sil_io.c"], tmp_path / "probe", shared=False,
                    include=[tmp_path])
    rng = np.random.default_rng(21)
    bits = rng.integers(0, 2 ** 63, 3000, dtype=np.int64).view(np.float64)
    values = np.concatenate([bits[np.isfinite(bits)], -rng.standard_normal(1000), rng.uniform(0, 1e-3, 500),
                             [0.0, -0.0, 0.5, 9.5, 99.5, 0.95, 1e16, 1e17, 5e-324, 2.2250738585072014e-308,
                              1.7976931348623157e308, math.inf, -math.inf, 0.001, 0.3, 1e-5, 123456.5]])
    run = subprocess.run([str(exe)], input=values.astype("<f8").tobytes(), capture_output=True, timeout=120)
    assert run.returncode == 0
    got = run.stdout.decode().split()
    want = [("%.*g" % (d, x)) for x in values for d in range(1, 18)]  # noqa: UP031 (C printf's %.*g, the reference)
    assert got == want


def test_float32_code_is_single_precision_throughout(tmp_path_factory):
    from fuzzyhinf.export.ctext import GENERATED_BEGIN, GENERATED_END, single_precision
    assert single_precision("a=(2.*b); c=exp(d)+casadi_exp(e); f=1.5e-01; g=111; h=1e-300; k=x1.5;") == \
        "a=(2.f*b); c=expf(d)+casadi_exp(e); f=1.5e-01f; g=111; h=1.17549435e-38f; k=x1.5;"
    single = exported(tmp_path_factory, "trolley", float32=True, firmware=False)
    text = single["written"]["source"].read_text()
    code = text[text.index(GENERATED_BEGIN):text.index(GENERATED_END)]
    literals = re.findall(r"(?<![\w.])(?:\d+\.\d*|\.\d+)(?:[eE][+-]?\d+)?(?![\w.])", code)
    assert literals == [] and "expf(" in code and not re.search(r"\b(exp|sqrt|fmax)\(", code)


# -- bad input -----------------------------------------------------------------------------------------

PLUGIN = '''
import math
from fuzzyhinf.plants import Plant, register_plant

def lookup(params):
    p = dict(params)
    return Plant(name="mcu_lookup", n=2, m=1, params=p,
                 f=lambda x, ub: -p["a"] * math.sin(x[0]) - p["b"] * x[1] + ub[0],
                 g=lambda x, ub: p["c"] + 0 * x[0])

register_plant("mcu_lookup", lookup, defaults={"a": 9.81, "b": 0.1, "c": 1.0}, replace=True)
'''


def test_with_plant_on_a_plugin_plant_casadi_cannot_write_exits_2(tmp_path, capsys):
    from fuzzyhinf.design import parse_design, save_design
    plugin = tmp_path / "my_plants.py"
    plugin.write_text(PLUGIN)
    from fuzzyhinf.cli import load_plugin
    load_plugin(str(plugin))
    doc = load_design(DESIGNS / "trolley.json").to_document()
    doc["plant"] = {"model": "mcu_lookup", "params": {}}
    save_design(parse_design(doc), tmp_path / "lookup.json")
    argv = ["--plugin", str(plugin), "export", "c", str(tmp_path / "lookup.json"), "-o", str(tmp_path / "out")]
    refused(capsys, argv + ["--with-plant"], "--with-plant", "mcu_lookup", "CasADi")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv,needle", [
    (["export", "cortex-m4"], "KIND"),                          # an unknown target
    (["export", "c", "--target", "stm32"], "--target"),         # an unknown option
    (["export", "c", "--plant-cases", "F"], "--plant-cases"),   # without --with-plant
    (["export", "c", "--with-plant", "--plant-cases", "D"], "case D is measurement noise"),
    (["export", "c", "--with-plant", "--plant-cases", "G"], "export the controller of the lowered design"),
    (["export", "c", "--with-plant", "--plant-cases", "B+Q"], "--plant-cases"),
])
def test_bad_input_exits_2_naming_the_option(tmp_path, capsys, argv, needle):
    from fuzzyhinf.cli import main
    kind = argv[1]
    full = argv[:2] + ([str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "out")] if kind == "c" else []) + argv[2:]
    assert main(full) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_unwritable_output_folder_exits_2(capsys):
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", "/proc/fuzzyhinf-mcu", "--with-plant"],
            "-o", "a writable place")


def test_delay_that_is_no_multiple_of_the_plant_step(tmp_path, capsys):
    """T_s = 3 dt with 2 substeps: h = 1.5 dt, so case J's 10 dt is no whole number of plant steps."""
    refused(capsys, ["export", "c", str(DESIGNS / "trolley.json"), "-o", str(tmp_path / "out"), "--with-plant",
                     "--sample-time", "3e-4", "--substeps", "2", "--plant-cases", "J"],
            "--plant-cases", "multiple of the plant's RK4 step")
    assert not (tmp_path / "out").exists()
    from fuzzyhinf.export.plantcode import plant_cases
    cases, skipped = plant_cases(load_design(DESIGNS / "trolley.json"), 1.5e-4)
    assert [c.label for c in cases] == ["A", "B", "C", "F", "H", "I"] and list(skipped) == ["J"]
