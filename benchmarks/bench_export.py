"""Benchmark: the exported C controller (``fuzzyhinf export c``, spec §14) — step time, size, float32 deviation.

For each shipped design (sample time = dt, one RK4 step per period) and for
double and float arithmetic:

- the step time of ``PREFIX_step``: a small C harness (below) feeds the
  measured-output sequence of a case-D simulation (the design's horizon T)
  to the controller and times every call with ``clock_gettime``
  (CLOCK_MONOTONIC); printed are the median, the 99th percentile and the
  worst call, in µs, after one warm-up pass;
- the code and data size of the compiled object ``PREFIX.o`` (``size``:
  text, data, bss; ``-O2``);
- the float build's largest deviation from the double build over that run
  (u, and the controller state, relative to max(1, |value|)), both called
  through ctypes.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_export.py [--designs trolley third_order] [--case D]
"""
from __future__ import annotations

import argparse
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from fuzzyhinf.controller_part import ControllerPart
from fuzzyhinf.design import load_design
from fuzzyhinf.export import export_c
from fuzzyhinf.export.native import STRICT_FLAGS, CController, build_shared, compile_c
from fuzzyhinf.simulation import simulate

HARNESS = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "fuzzyhinf_ctrl.h"

static fuzzyhinf_ctrl_state s;

static int compare(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    FILE *f;
    long n, k, pass;
    double *y, *dt, r[fuzzyhinf_ctrl_NR] = {0}, u, v;
    struct timespec t0, t1;
    if (argc != 3) return 2;
    f = fopen(argv[1], "rb");
    if (!f) return 2;
    n = atol(argv[2]);
    y = malloc(sizeof(double) * (size_t)n);
    dt = malloc(sizeof(double) * (size_t)n);
    if (!y || !dt || fread(y, sizeof(double), (size_t)n, f) != (size_t)n) return 2;
    fclose(f);
    r[0] = 1.0;
    for (pass = 0; pass < 2; ++pass) {  /* pass 0 warms the caches up */
        fuzzyhinf_ctrl_init(&s);
        for (k = 0; k < n; ++k) {
            clock_gettime(CLOCK_MONOTONIC, &t0);
            if (fuzzyhinf_ctrl_step(&s, y[k], r, &u, &v) != 0) return 1;
            clock_gettime(CLOCK_MONOTONIC, &t1);
            dt[k] = (double)(t1.tv_sec - t0.tv_sec) * 1e6 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-3;
        }
    }
    qsort(dt, (size_t)n, sizeof(double), compare);
    printf("%.3f %.3f %.3f\n", dt[n / 2], dt[(long)(0.99 * (double)(n - 1))], dt[n - 1]);
    return 0;
}
"""


def object_size(folder: Path) -> tuple[int, int, int]:
    """``size`` of ``fuzzyhinf_ctrl.o`` compiled with the strict flags: (text, data, bss) bytes."""
    obj = folder / "fuzzyhinf_ctrl.o"
    cmd = ["cc", *STRICT_FLAGS, "-c", "-o", str(obj), str(folder / "fuzzyhinf_ctrl.c")]
    subprocess.run(cmd, check=True)
    line = subprocess.run(["size", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()[1]
    text, data, bss = (int(x) for x in line.split()[:3])
    return text, data, bss


def step_times(folder: Path, ym: np.ndarray) -> tuple[float, float, float]:
    """Median, 99th percentile and worst ``fuzzyhinf_ctrl_step`` time (µs) over ``ym``."""
    (folder / "harness.c").write_text(HARNESS)
    exe = compile_c([folder / "harness.c", folder / "fuzzyhinf_ctrl.c"], folder / "harness", shared=False,
                    flags=("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic"), include=[folder])
    ym.astype("<f8").tofile(folder / "y.bin")
    out = subprocess.run([str(exe), str(folder / "y.bin"), str(len(ym))], capture_output=True, text=True,
                         check=True).stdout
    median, p99, worst = (float(x) for x in out.split())
    return median, p99, worst


def float32_deviation(folders: dict, part: ControllerPart, ym: np.ndarray) -> tuple[float, float]:
    """Largest relative deviation of the float build from the double build: (u, state)."""
    c64 = CController(build_shared(folders[False]), "fuzzyhinf_ctrl", part.state_size)
    c32 = CController(build_shared(folders[True]), "fuzzyhinf_ctrl", part.state_size, float32=True)
    r = np.r_[1.0, np.zeros(part.n)]
    du = dx = 0.0
    for y in ym:
        _, u64, _ = c64.step(y, r)
        code, u32, _ = c32.step(y, r)
        if code != 0:
            return float("inf"), float("inf")
        du = max(du, abs(u32 - u64) / max(1.0, abs(u64)))
        dx = max(dx, float(np.max(np.abs(c32.xc - c64.xc) / np.maximum(1.0, np.abs(c64.xc)))))
    return du, dx


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", nargs="+", default=["trolley", "third_order"])
    ap.add_argument("--case", default="D")
    args = ap.parse_args()
    print(f"{'design':12} {'real':6} {'NX':>4} {'median µs':>10} {'p99 µs':>8} {'worst µs':>9} "
          f"{'text B':>8} {'data B':>7} {'bss B':>6}")
    for name in args.designs:
        design = load_design(f"design/{name}.json")
        assert design.reference["kind"] == "step" and design.reference["value"] == 1.0
        part = ControllerPart(design)
        ym = simulate(design, args.case).y_m[:-1]
        with tempfile.TemporaryDirectory() as tmp:
            folders = {}
            for single in (False, True):
                folders[single] = Path(tmp) / ("float" if single else "double")
                export_c(design, folders[single], float32=single)
                median, p99, worst = step_times(folders[single], ym)
                text, data, bss = object_size(folders[single])
                print(f"{name:12} {'float' if single else 'double':6} {part.state_size:4d} {median:10.2f} "
                      f"{p99:8.2f} {worst:9.2f} {text:8d} {data:7d} {bss:6d}")
            du, dx = float32_deviation(folders, part, ym)
            print(f"{name:12} float vs double over {len(ym)} periods (case {args.case}): max relative deviation "
                  f"u {du:.3g}, state {dx:.3g}")


if __name__ == "__main__":
    main()
