"""Benchmark: ``fuzzyhinf benchmark`` of the five controllers from an empty library cache (issue #28, item 5).

Runs, in a child process with ``FUZZYHINF_CACHE`` set to a new empty folder (every closed loop compiled
by this run), the command

    fuzzyhinf benchmark design/trolley.json --trials 32 -o DIR

(all five controllers, cases A–G, 32 trials each: the target is ≤ 3 min on the project's 2-core
machine), reads its progress lines on stderr as they come and prints the wall time of each controller
(from its first progress line to its last: the tuning with its compilations, the case runs), the time
before the first controller (imports, the checks of every input, the starting designs) and after the
last (the reference runs of the design as given, the report, the files), the total, and the load
average of the machine at the start and the end (the machine is shared: read the total against it).

Run from the repository root::

    python benchmarks/bench_benchmark.py [--trials 32] [--design design/trolley.json] [--keep DIR]
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^fuzzyhinf benchmark: \[(\d+)/(\d+)\] (\w+): (.*)$")


def run(design: str, trials: int, out: Path, cache: Path) -> tuple:
    """``(per-controller [first, last] times, start, end, exit code)`` of one command, in seconds from its start."""
    env = {**os.environ, "FUZZYHINF_CACHE": str(cache), "PYTHONPATH": str(ROOT)}
    argv = [sys.executable, "-m", "fuzzyhinf.cli", "benchmark", design, "--trials", str(trials), "-o", str(out)]
    start = time.perf_counter()
    child = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    spans: dict = {}
    for line in child.stderr:  # the tuning's bar is redrawn with \r only on a terminal: here one line each
        match = LINE.match(line.strip())
        if match:
            now = time.perf_counter() - start
            spans.setdefault(match.group(3), [now, now])[1] = now
    code = child.wait()
    return spans, time.perf_counter() - start, code


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=32)
    ap.add_argument("--design", default="design/trolley.json")
    ap.add_argument("--keep", default=None, metavar="DIR", help="write the benchmark's folder here (default: a "
                                                                 "temporary folder, removed)")
    args = ap.parse_args()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="fzh-bench-") as tmp:
        cache = Path(tmp) / "cache"
        cache.mkdir(mode=0o700)
        out = Path(args.keep) if args.keep else Path(tmp) / "out"
        spans, total, code = run(args.design, args.trials, out, cache)
        built = len([p for p in cache.rglob("*") if p.suffix in (".so", ".dylib", ".dll")])
    load1 = os.getloadavg()
    print(f"fuzzyhinf benchmark {args.design} --trials {args.trials} (all five controllers, cases A-G), empty "
          f"library cache; exit {code}; {built} libraries compiled into the cache by the run")
    print(f"load average at the start {load0[0]:.2f}, at the end {load1[0]:.2f} (1 min; {os.cpu_count()} cores)")
    print()
    print("| stage | wall time |")
    print("|---|---|")
    first = min(s[0] for s in spans.values()) if spans else total
    last = max(s[1] for s in spans.values()) if spans else total
    print(f"| before the first controller (imports, input checks, starting designs) | {first:.1f} s |")
    for kind, (a, b) in spans.items():
        print(f"| {kind} (tuning with its compilations, the case runs) | {b - a:.1f} s |")
    print(f"| after the last (reference runs, report, files) | {total - last:.1f} s |")
    print(f"| **total** | **{total:.1f} s** (target <= 180 s) |")


if __name__ == "__main__":
    main()
