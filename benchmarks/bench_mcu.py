"""Benchmark: the exported controller on a Cortex-M4F (QEMU mps2-an386) and on x86 — footprint, stack,
instructions and time per step, and the closed loop's agreement with the simulator (issue #21).

For each design (``export c --with-plant --sample-time TS``, double and ``--float32``; by default one
shipped design of each plant, :data:`PLANTS`):

- **footprint**: ``arm-none-eabi-size`` of the controller's object ``m4/PREFIX.o`` (text, data, bss) and of
  the whole firmware ``firmware.elf`` (controller, plant model, closed loop, start-up, newlib-nano, libm);
- **stack**: the deepest call path of ``PREFIX_step`` and of the firmware (``Reset_Handler``), adding up
  the frames GCC reports (``-fstack-usage``) along its call graph (``-fcallgraph-info=su``;
  :func:`fuzzyhinf.export.firmware.worst_stack` — library routines such as soft-float, ``exp`` or ``memcpy``
  have no report and count 0), and the high-water mark of the painted stack measured under QEMU;
- **instructions per controller step** under ``qemu-system-arm -icount shift=6`` (one instruction = 64 ns
  of virtual time, the board's 25 MHz timer read around ``PREFIX_step``: one tick = 0.625 instructions).
  QEMU counts instructions, not cycles: it models no pipeline, flash wait states or FPU latencies;
- **x86 step time**: a C harness (``cc -std=c99 -O2``) closes the loop with the exported plant (case A,
  restarted from x(0) every T/T_s samples) for 10⁵ steps and times every ``PREFIX_step`` call, after a
  warm-up pass, once with ``CLOCK_MONOTONIC`` (wall clock: a step the operating system preempts counts
  its time off the CPU) and once with ``CLOCK_THREAD_CPUTIME_ID`` (the thread's CPU time): median and
  99.9th percentile of each, µs (``--x86-only``: only these);
- **agreement** (``--accuracy`` designs): the firmware's y at the samples against
  ``simulate(design, case, sample_time=TS)`` over the design's horizon T, cases A B C F H I J (those the
  design can run: not I for the pendulum, m = 0): the largest
  |Δy| (double), the largest |Δy| / max|y| (float32), how many samples are bitwise equal, and the
  controller's output: the largest |Δu| / max(1, |u|);
- **libm**: newlib's and glibc's results for the functions the exports call, on 2 × 10⁴ arguments in the
  ranges the controllers meet (a probe built with the export's start-up file).

Run from the repository root (with the default four designs 20 min on the 2 shared cores of the project
machine, 14 min of CPU; the agreement runs dominate)::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_mcu.py [--designs trolley ...] [--accuracy trolley ...]
    PYTHONPATH=. .venv/bin/python benchmarks/bench_mcu.py --x86-only [--designs trolley ...]
"""
from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path

import numpy as np

from fuzzyhinf.design import load_design
from fuzzyhinf.export import export_c
from fuzzyhinf.export import firmware as fw
from fuzzyhinf.export.native import compile_c
from fuzzyhinf.simulation import simulate

TS = 1e-3
ICOUNT_SHIFT = 6
PREFIX = "fuzzyhinf_ctrl"
#: One shipped design of each plant: the trolley, the rate actuator (m = 2), the pendulum (m = 0), the
#: third-order plant.  ``--designs`` takes any design of ``design/`` (the tuned, competitor and IT2 twins).
PLANTS = ("trolley", "rate_actuator", "pendulum", "third_order")
CASES = ("A", "B", "C", "F", "H", "I", "J")

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fuzzyhinf_ctrl.h"
#include "fuzzyhinf_ctrl_plant.h"

static fuzzyhinf_ctrl_state s;
static fuzzyhinf_ctrl_plant_state p;

static int compare(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Pass 0 warms the caches up; pass 1 times each step with CLOCK_MONOTONIC (wall clock: a preempted step
 * counts its time off the CPU), pass 2 with CLOCK_THREAD_CPUTIME_ID (the thread's own CPU time).  Prints
 * the median and the 99.9th percentile of each, µs. */
int main(int argc, char **argv)
{
    long n, period, k, pass;
    double *dt, r[fuzzyhinf_ctrl_NR], ubar[fuzzyhinf_ctrl_M + 1], u, v;
    struct timespec t0, t1;
    int i;
    if (argc != 3) return 2;
    n = atol(argv[1]);
    period = atol(argv[2]);
    dt = malloc(sizeof(double) * (size_t)n);
    if (!dt || n < 1 || period < 1) return 2;
    for (pass = 0; pass < 3; ++pass) {
        clockid_t clock = pass == 2 ? CLOCK_THREAD_CPUTIME_ID : CLOCK_MONOTONIC;
        for (k = 0; k < n; ++k) {
            if (k % period == 0) {
                fuzzyhinf_ctrl_init(&s);
                if (fuzzyhinf_ctrl_plant_init(&p, "A") != 0) return 2;
            }
            fuzzyhinf_ctrl_plant_reference(fuzzyhinf_ctrl_plant_time(&p), r);
            for (i = 0; i < fuzzyhinf_ctrl_M; ++i) ubar[i] = (double)s.xc[fuzzyhinf_ctrl_UBAR_OFFSET + i];
            clock_gettime(clock, &t0);
            if (fuzzyhinf_ctrl_step(&s, fuzzyhinf_ctrl_plant_output(&p), r, &u, &v) != 0) return 1;
            clock_gettime(clock, &t1);
            dt[k] = (double)(t1.tv_sec - t0.tv_sec) * 1e6 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-3;
            if (fuzzyhinf_ctrl_plant_step(&p, ubar, v) != 0) return 1;
        }
        if (pass > 0) {
            qsort(dt, (size_t)n, sizeof(double), compare);
            printf("%.3f %.3f ", dt[n / 2], dt[(long)(0.999 * (double)(n - 1))]);
        }
    }
    printf("\n");
    free(dt);
    return 0;
}
"""

PROBE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "sil_io.h"
#include "probe_args.h"

/* Each result's bits as 16 hex digits, one line per call, in the order of probe_args.h. */
static void hex(uint64_t bits)
{
    char line[18];
    int i;
    for (i = 15; i >= 0; --i, bits >>= 4) line[i] = "0123456789abcdef"[bits & 15u];
    line[16] = '\n';
    line[17] = '\0';
    sil_write(line);
}

int main(int argc, char **argv)
{
    size_t i;
    (void)argc;
    (void)argv;
    for (i = 0; i < sizeof ARGS / sizeof ARGS[0]; ++i) {
        volatile double x = ARGS[i];
        volatile float xf = (float)ARGS[i];
        int f = FUNCTION[i];
        double y = f == 0 ? exp(x) : f == 1 ? sin(x) : f == 2 ? cos(x) : f == 3 ? tanh(x) : sqrt(x);
        uint64_t bits;
        if (f == 5) {
            float yf = expf(xf);
            uint32_t b32;
            memcpy(&b32, &yf, sizeof b32);
            bits = b32;
        } else {
            memcpy(&bits, &y, sizeof bits);
        }
        hex(bits);
    }
    return 0;
}
"""
def probe_arguments(design_name: str) -> list:
    """``(label, function, arguments)``: a grid for each function, and exp at the design's membership arguments."""
    grid = lambda lo, hi: lo + (hi - lo) * (np.arange(4000) + 0.5) / 4000  # noqa: E731
    groups = [("exp on [-12, 0]", 0, grid(-12.0, 0.0)), ("sin on [-3.2, 3.2]", 1, grid(-3.2, 3.2)),
              ("cos on [-3.2, 3.2]", 2, grid(-3.2, 3.2)), ("tanh on [-4, 4]", 3, grid(-4.0, 4.0)),
              ("sqrt on [0, 2000]", 4, grid(0.0, 2000.0)), ("expf on [-12, 0]", 5, grid(-12.0, 0.0))]
    args = membership_arguments(design_name)
    groups.append((f"exp at {len(args)} membership arguments of the {design_name} run (case A)", 0, args))
    return groups


def membership_arguments(design_name: str, count: int = 4000) -> np.ndarray:
    """The arguments ``a_k − max a`` the controller passes to exp (fuzzy.basis_sx) along a case-A run at TS."""
    from fuzzyhinf.fuzzy import set_centres
    design = load_design(f"design/{design_name}.json")
    run = simulate(design, "A", sample_time=TS)
    q = int(round(TS / design.dt))
    z = np.column_stack([run.xhat[::q], run.u[::q]])
    args = []
    for j, fi in enumerate(design.fuzzy_inputs):
        a = -((z[:, j:j + 1] - set_centres(fi)[None, :]) / float(fi.width)) ** 2
        args.append((a - a.max(axis=1, keepdims=True)).ravel())
    args = np.concatenate(args)
    return args[args < 0][:count]


def export(design, folder: Path, float32: bool) -> None:
    export_c(design, folder, prefix=PREFIX, sample_time=TS, float32=float32, with_plant=True)
    fw.make(folder, "example")
    fw.make(folder, "cortex-m4")


def sizes(path: Path) -> tuple[int, int, int]:
    """(text, data, bss) of an object or ELF file, bytes (arm-none-eabi-size, Berkeley format)."""
    out = fw.run_tool(["arm-none-eabi-size", str(path)], timeout=60).stdout.splitlines()[1]
    text, data, bss = (int(x) for x in out.split()[:3])
    return text, data, bss


def instruction_counts(folder: Path, samples: int) -> tuple[np.ndarray, int]:
    """Instructions of each of ``samples`` controller steps (case A) and the stack high-water mark, bytes."""
    status, table = fw.run_firmware(folder, "A", samples, count=True, icount_shift=ICOUNT_SHIFT, timeout=3600)
    if status != 0:
        raise RuntimeError(f"firmware in {folder} exited {status}: {table['notes']}")
    stack = next(int(re.search(r"\d+", n).group()) for n in table["notes"] if n.startswith("# stack"))
    return fw.instructions(table["ticks"], ICOUNT_SHIFT), stack


def x86_step_time(folder: Path, samples: int, steps: int = 100_000) -> tuple[float, float, float, float]:
    """Median and 99.9th percentile of the x86 step time over ``steps`` steps, µs: wall clock, then CPU time."""
    (folder / "harness.c").write_text(HARNESS)
    exe = compile_c([folder / "harness.c", folder / f"{PREFIX}.c", folder / f"{PREFIX}_plant.c"],
                    folder / "harness", shared=False, flags=("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic"),
                    include=[folder])
    out = fw.run_tool([str(exe), str(steps), str(samples)], timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"harness failed ({out.returncode}): {out.stderr}")
    wall, wall999, cpu, cpu999 = (float(x) for x in out.stdout.split())
    return wall, wall999, cpu, cpu999


def footprint_row(name: str, design, folder: Path, float32: bool, samples_count: int) -> str:
    ctl_text, ctl_data, ctl_bss = sizes(folder / "m4" / f"{PREFIX}.o")
    fw_text, fw_data, fw_bss = sizes(folder / "firmware.elf")
    step_stack = fw.worst_stack(folder, f"{PREFIX}_step")[0]
    firmware_stack = fw.worst_stack(folder, "Reset_Handler")[0]
    counts, measured = instruction_counts(folder, samples_count)
    real = "float32" if float32 else "double"
    q = int(round(TS / design.dt))
    return (f"| {name} | {real} | {q} | {ctl_text} | {ctl_data} | {ctl_bss} | {fw_text} | {fw_data} | {fw_bss} | "
            f"{step_stack} | {firmware_stack} | {measured} | {np.median(counts):,.0f} | {np.max(counts):,.0f} | "
            f"{x86_row(design, folder)}")


def x86_row(design, folder: Path) -> str:
    """The x86 columns: median and 99.9 % of the wall-clock and of the CPU time per step, µs."""
    wall, wall999, cpu, cpu999 = x86_step_time(folder, int(round(design.T / TS)))
    return f"{wall:.2f} | {wall999:.2f} | {cpu:.2f} | {cpu999:.2f} |"


def agreement_row(name: str, design, folder: Path, float32: bool, case: str) -> str:
    samples = int(round(design.T / TS))
    status, table = fw.run_firmware(folder, case, samples, timeout=7200)
    run = simulate(design, case, sample_time=TS, T=samples * TS)
    q = int(round(TS / design.dt))
    y, u = run.y[::q][:samples], np.asarray(run.signals["u"])[::q][:samples]
    if status != 0 or len(table["y"]) != samples:
        return f"| {name} | {'float32' if float32 else 'double'} | {case} | firmware exit {status} | | | |"
    dy = np.abs(table["y"] - y)
    du = np.abs(table["u"] - u) / np.maximum(1.0, np.abs(u))
    equal = int(np.sum(table["y"] == y))
    return (f"| {name} | {'float32' if float32 else 'double'} | {case} | {np.max(dy):.3g} | "
            f"{np.max(dy) / np.max(np.abs(y)):.3g} | {equal}/{samples} | {np.max(du):.3g} |")


def libm_comparison(folder: Path, design_name: str) -> list:
    """Rows of the libm table: for each function, in how many results newlib and glibc differ, and by how much."""
    probe_dir = folder / "probe"
    probe_dir.mkdir()
    for name in ("sil_io.h", "sil_io.c", "startup_mps2_an386.c", "mps2_an386.ld"):
        (probe_dir / name).write_bytes((folder / name).read_bytes())
    groups = probe_arguments(design_name)
    args = np.concatenate([g[2] for g in groups])
    functions = np.concatenate([np.full(len(g[2]), g[1]) for g in groups])
    (probe_dir / "probe_args.h").write_text(
        f"static const double ARGS[{args.size}] = {{{', '.join(repr(float(a)) for a in args)}}};\n"
        f"static const int FUNCTION[{args.size}] = {{{', '.join(str(int(f)) for f in functions)}}};\n")
    (probe_dir / "probe.c").write_text(PROBE)
    host = compile_c([probe_dir / "probe.c", probe_dir / "sil_io.c"], probe_dir / "probe_host", shared=False,
                     flags=("-std=c99", "-O2"), include=[probe_dir])
    cmd = ["arm-none-eabi-gcc", *fw.M4_ARCH, "-std=c99", "-O2", "-DSIL_FIRMWARE", "--specs=nano.specs",
           "-nostartfiles", "-T", str(probe_dir / "mps2_an386.ld"), "-o", str(probe_dir / "firmware.elf"),
           *[str(probe_dir / n) for n in ("probe.c", "sil_io.c", "startup_mps2_an386.c")], "-lm"]
    if fw.run_tool(cmd, timeout=600).returncode != 0:
        raise RuntimeError("the libm probe firmware did not build")
    ours = fw.run_tool([str(host)], timeout=600).stdout.split()
    theirs = fw.run_tool(fw.qemu_command(probe_dir), timeout=600).stdout.split()
    rows, start = [], 0
    for label, function, values in groups:
        glibc, newlib = ours[start:start + len(values)], theirs[start:start + len(values)]
        start += len(values)
        ulps = [abs(int(x, 16) - int(y, 16)) for x, y in zip(glibc, newlib)]
        differ = [i for i, u in enumerate(ulps) if u]
        right = [correctly_rounded_bits(function, values[i]) for i in differ]
        rows.append(f"| {label} | {len(differ)} of {len(values)} | {max(ulps)} | "
                    f"{sum(int(glibc[i], 16) == r for i, r in zip(differ, right))} | "
                    f"{sum(int(newlib[i], 16) == r for i, r in zip(differ, right))} |")
    return rows


def correctly_rounded_bits(function: int, x: float) -> int:
    """The bits of f(x) rounded to nearest (double; single for expf), from mpmath at 120 bits."""
    import mpmath
    with mpmath.workprec(120):
        arg = mpmath.mpf(float(np.float32(x)) if function == 5 else x)
        exact = [mpmath.exp, mpmath.sin, mpmath.cos, mpmath.tanh, mpmath.sqrt, mpmath.exp][function](arg)
    if function == 5:
        with mpmath.workprec(24):
            rounded = +exact
        return int(np.float32(float(rounded)).view(np.uint32))
    return int(np.float64(float(exact)).view(np.uint64))


X86_HEADER = "x86 wall µs / step, median | 99.9 % | x86 CPU µs / step, median | 99.9 %"


def x86_only(designs) -> None:
    """Print the x86 columns for each design and precision (export, ``make example``, the harness)."""
    print(f"| design | real | {X86_HEADER} |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-bench-x86-") as tmp:
        for name in designs:
            design = load_design(f"design/{name}.json")
            for float32 in (False, True):
                folder = Path(tmp) / f"{name}-{'float' if float32 else 'double'}"
                export_c(design, folder, prefix=PREFIX, sample_time=TS, float32=float32, with_plant=True)
                print(f"| {name} | {'float32' if float32 else 'double'} | {x86_row(design, folder)}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", nargs="+", default=list(PLANTS))
    ap.add_argument("--accuracy", nargs="*", default=list(PLANTS))
    ap.add_argument("--count-samples", type=int, default=100, help="controller steps counted under QEMU")
    ap.add_argument("--x86-only", action="store_true", help="only the x86 step times (no firmware, no QEMU)")
    args = ap.parse_args()
    if args.x86_only:
        return x86_only(args.designs)
    missing = fw.missing_tools()
    if missing:
        raise SystemExit("needs " + ", ".join(missing))
    footprint, agreement = [], []
    with tempfile.TemporaryDirectory(prefix="fuzzyhinf-bench-mcu-") as tmp:
        for name in dict.fromkeys(list(args.designs) + list(args.accuracy)):
            design = load_design(f"design/{name}.json")
            for float32 in (False, True):
                folder = Path(tmp) / f"{name}-{'float' if float32 else 'double'}"
                export(design, folder, float32)
                if name in args.designs:
                    footprint.append(footprint_row(name, design, folder, float32, args.count_samples))
                    print(footprint[-1], flush=True)
                if name in args.accuracy:
                    left_out = fw.left_out_cases(design, TS)   # e.g. I for the pendulum (m = 0)
                    for case in (c for c in CASES if c not in left_out):
                        agreement.append(agreement_row(name, design, folder, float32, case))
                        print(agreement[-1], flush=True)
        first = list(dict.fromkeys(list(args.designs) + list(args.accuracy)))[0]
        libm = libm_comparison(Path(tmp) / f"{first}-double", first)
    print("\n| design | real | RK4 steps / period | controller text B | data B | bss B | firmware text B | data B | "
          "bss B | stack of step B | stack of firmware B | measured stack B | instructions / step, median | max | "
          f"{X86_HEADER} |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(footprint))
    print("\n| design | real | case | max abs Δy | max abs Δy / max abs y | bitwise equal samples | "
          "max abs Δu / max(1, abs u) |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(agreement))
    print("\n| function (arguments) | results where newlib ≠ glibc | largest difference, ulp | of those, glibc "
          "correctly rounded | newlib correctly rounded |")
    print("|---|---|---|---|---|")
    print("\n".join(libm))


if __name__ == "__main__":
    main()
