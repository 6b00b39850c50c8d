"""Per-test CPU seconds, opt-in: ``FUZZYHINF_TEST_CPU=path.json pytest -q``.

Wall-clock time per test says little on a shared machine; CPU time does.  For each test this records the
CPU seconds (user + system) of the test process **and of its waited-for children** (gcc, notebook kernels,
QEMU, the browser, the CLIs run as subprocesses: ``resource.RUSAGE_CHILDREN``) spent in its setup, call and
teardown together, so that a module-scoped fixture counts in the test that builds or tears it down.  Each
pytest-xdist worker sends its records to the controller (``workeroutput``), which writes one JSON file:

``tests``
    ``{nodeid: {"cpu": s, "self": s, "children": s, "wall": s, "start": s, "worker": id,
    "compiles": [[output, s], ...]}}`` (``compiles``: the compiler calls made in this process through
    :func:`fuzzyhinf.engine.compiler.run_compiler`, each with its CPU seconds; not those of subprocesses;
    ``wall``: its elapsed seconds, ``start``: when it started, seconds after its worker's plugin was made; a
    test whose ``wall`` is well above its ``cpu`` waits: for a subprocess, a server, a timeout)
``modules``
    ``{file: total CPU seconds of its tests}``, largest first
``workers``
    ``{id: {"cpu": the whole process since it started, children included, "tests": sum over its tests,
    "other": the rest, "wall": seconds from the plugin's start to the worker's end}}`` (``other`` is start-up, collection and the session-scoped teardown; the
    controller's own CPU only, since its children are the workers)
``total``
    the CPU seconds of every worker and of the controller, children included

Without the variable the plugin is not registered and costs nothing (tests/conftest.py).
"""
import json
import os
import resource
import time
from pathlib import Path

import pytest

VARIABLE = "FUZZYHINF_TEST_CPU"


def cpu_seconds():
    """CPU seconds (user + system) of this process and of its terminated, waited-for children.

    Returns
    -------
    tuple of float
        ``(self, children)`` in seconds.
    """
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


class CpuRecord:
    """The pytest plugin: one record per test, merged by the controller."""

    def __init__(self, config, path):
        self.config = config
        self.path = Path(path)
        self.worker = getattr(config, "workerinput", {}).get("workerid", "main")
        self.tests = {}
        self.workers = {}
        self.compiles = []
        self.started = time.perf_counter()
        self._count_compiles()

    def _count_compiles(self):
        """Wrap run_compiler where the package calls it, to list each test's compiler calls."""
        from fuzzyhinf.engine import compiler, libcache
        from fuzzyhinf.export import native
        original = compiler.run_compiler

        def counted(command, *args, **kwargs):
            before = cpu_seconds()[1]
            try:
                return original(command, *args, **kwargs)
            finally:
                out = command[command.index("-o") + 1] if "-o" in command else " ".join(map(str, command[:3]))
                self.compiles.append([Path(str(out)).name, round(cpu_seconds()[1] - before, 3)])

        for module in (compiler, libcache, native):
            module.run_compiler = counted

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item, nextitem):
        self.compiles = []
        before, start = cpu_seconds(), time.perf_counter()
        yield
        after, end = cpu_seconds(), time.perf_counter()
        own, kids = after[0] - before[0], after[1] - before[1]
        self.tests[item.nodeid] = {"cpu": round(own + kids, 3), "self": round(own, 3),
                                   "children": round(kids, 3), "wall": round(end - start, 3),
                                   "start": round(start - self.started, 3), "worker": self.worker,
                                   "compiles": self.compiles}

    def _worker_summary(self):
        whole = sum(cpu_seconds())  # since the process started: start-up and collection included
        tests = sum(record["cpu"] for record in self.tests.values())
        return {"cpu": round(whole, 3), "tests": round(tests, 3), "other": round(whole - tests, 3),
                "wall": round(time.perf_counter() - self.started, 3)}

    @pytest.hookimpl(trylast=True)
    def pytest_sessionfinish(self, session):
        if hasattr(self.config, "workerinput"):
            self.config.workeroutput["fuzzyhinf_cpu"] = json.dumps(
                {"tests": self.tests, "summary": self._worker_summary()})
            return
        if not self.tests and not self.workers:
            return
        if self.tests and not self.workers:  # no xdist (-n 0 or -p no:xdist): this process ran the tests
            self.workers[self.worker] = self._worker_summary()
        else:  # the xdist controller: its own CPU only (its children are the workers, counted already)
            own = round(cpu_seconds()[0], 3)
            self.workers["controller"] = {"cpu": own, "tests": 0.0, "other": own,
                                          "wall": round(time.perf_counter() - self.started, 3)}
        self.write()

    def pytest_testnodedown(self, node, error):
        """A worker finished: take its records (the controller only)."""
        data = getattr(node, "workeroutput", {}).get("fuzzyhinf_cpu")
        if data:
            data = json.loads(data)
            self.tests.update(data["tests"])
            self.workers[node.gateway.id] = data["summary"]

    def write(self):
        modules = {}
        for nodeid, record in self.tests.items():
            name = nodeid.split("::", 1)[0]
            modules[name] = modules.get(name, 0.0) + record["cpu"]
        modules = {name: round(cpu, 2) for name, cpu in sorted(modules.items(), key=lambda kv: -kv[1])}
        total = round(sum(worker["cpu"] for worker in self.workers.values()), 2)
        doc = {"total": total, "tests_total": round(sum(modules.values()), 2), "workers": self.workers,
               "modules": modules, "tests": dict(sorted(self.tests.items(), key=lambda kv: -kv[1]["cpu"]))}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(doc, indent=1) + "\n")

    def pytest_terminal_summary(self, terminalreporter):
        if hasattr(self.config, "workerinput") or not self.tests:
            return
        terminalreporter.write_line(f"CPU seconds per test and module written to {self.path} "
                                    f"(total {sum(r['cpu'] for r in self.tests.values()):.0f} s in tests)")


def register(config):
    """Register the plugin when ``$FUZZYHINF_TEST_CPU`` names a file (called from tests/conftest.py)."""
    path = os.environ.get(VARIABLE)
    if path:
        config.pluginmanager.register(CpuRecord(config, path), "fuzzyhinf-cpu-record")
