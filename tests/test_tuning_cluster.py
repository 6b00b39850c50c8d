"""``tune`` on a Dask cluster (issue 20, item 2): the same tuned design as in-process for the same seed,
and a worker killed while it runs a batch costs only time."""
import json
import logging
import os
import signal
import threading
import time

import distributed
import pytest
from conftest import DESIGNS

import fuzzyhinf as fh
from fuzzyhinf import tuning
from fuzzyhinf.cli import main

CASES = ("A", "D")
FIXED_ALPHA = {"alpha": 20}


@pytest.fixture(scope="module")
def short():
    """The trolley over 0.2 s (2000 RK4 steps: a batch takes long enough to be killed in flight)."""
    return fh.load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.2}})


def _key(r):
    return r.value, r.best_trial, r.design.document, r.counts, [t.params for t in r.study.trials]


class _Killer(threading.Thread):
    """Kill (SIGKILL) the first worker seen running a task, once."""

    def __init__(self, client):
        super().__init__(daemon=True)
        self.client, self.killed, self.stop = client, {}, threading.Event()
        self.pids = client.run(os.getpid)

    def run(self):
        while not self.stop.is_set() and not self.killed:
            busy = [a for a, keys in self.client.processing().items() if keys and a in self.pids]
            if busy:
                self.killed = {"pid": self.pids[busy[0]], "keys": list(self.client.processing()[busy[0]])}
                os.kill(self.killed["pid"], signal.SIGKILL)
            time.sleep(0.001)


def test_the_tuned_design_on_dask_is_the_in_process_one_and_a_killed_worker_costs_only_time(short):
    here = tuning.tune(short, cases=CASES, trials=16, batch=8, seed=4, space=FIXED_ALPHA)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                  silence_logs=logging.WARNING) as cluster, \
            distributed.Client(cluster, set_as_default=False) as client:
        killer = _Killer(client)
        killer.start()
        try:
            there = tuning.tune(short, cases=CASES, trials=16, batch=8, seed=4, space=FIXED_ALPHA, scheduler=client)
        finally:
            killer.stop.set()
            killer.join()
        assert killer.killed.get("keys"), "a worker was killed while it ran a batch"
        assert killer.killed["pid"] not in client.run(os.getpid).values()
    assert _key(there) == _key(here)
    assert there.timings["simulation"] > 0


def test_cli_tune_dask_workers_writes_the_in_process_design(short, tmp_path, capsys):
    start = tmp_path / "start.json"
    fh.save_design(short.with_changes({"simulation": {"T": 0.05}}), start)
    space = tmp_path / "space.json"
    space.write_text(json.dumps(FIXED_ALPHA))
    base = ["tune", str(start), "--cases", "A", "--trials", "8", "--space", str(space), "--no-progress"]
    main([*base, "-o", str(tmp_path / "here.json")])
    main([*base, "--dask-workers", "1", "-o", str(tmp_path / "there.json")])
    assert (tmp_path / "there.json").read_bytes() == (tmp_path / "here.json").read_bytes()
    assert main([*base, "--dask-workers", "1", "--scheduler", "tcp://127.0.0.1:1", "-o",
                 str(tmp_path / "x.json")]) == 2
    assert "not allowed with" in capsys.readouterr().err
