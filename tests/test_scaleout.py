"""fuzzyhinf.scaleout.map_chunks: chunks of work on a Dask cluster (issue 8, item 5).

The functions handed to the workers are module-level (the worker processes
import this module to unpickle them) and keep no global state; the expected
results are closed-form values or, for the fuzzyhinf run, the same function
called in this process.
"""
import copy
import logging
import os
import signal
import socket
import subprocess
import sys
import time

import distributed
import pytest

from fuzzyhinf.scaleout import map_chunks


def square_plus(i, offset):
    return i, i * i + offset


def later_is_quicker(i, offset):
    time.sleep(0.02 * (12 - i))  # so chunks finish out of their order
    return i, i * i + offset


def slow_square(i):
    time.sleep(0.3)
    return i * i + 1


def apply_to(f, x):
    return f(x)


def fails_on_three(i):
    if i == 3:
        raise ValueError(f"chunk {i} refused")
    return i


def trolley_run(document, lam):
    import fuzzyhinf
    doc = copy.deepcopy(document)
    doc["controller"]["lambda"] = lam
    r = fuzzyhinf.simulate(fuzzyhinf.parse_design(doc), "A", T=0.01)
    return r.MSE, float(r.y[-1])


@pytest.fixture(scope="module")
def client():
    """A 2-worker LocalCluster started by the test itself (its workers may be killed)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                  silence_logs=logging.WARNING) as cluster, \
            distributed.Client(cluster, set_as_default=False) as c:
        yield c


def test_local_cluster_returns_results_in_chunk_order():
    seen = []
    out = map_chunks(later_is_quicker, [(i, 5) for i in range(12)], workers=2, progress=lambda d, n: seen.append((d, n)))
    assert out == [(i, i * i + 5) for i in range(12)]
    assert seen == [(d, 12) for d in range(13)]


def test_killed_worker_costs_only_time(client):
    pids = client.run(os.getpid)  # {worker address: pid of its process}
    killed = {}

    def kill_one_busy_worker(done, total):
        if done == 1 and not killed:
            busy = [addr for addr, keys in client.processing().items() if keys and addr in pids]
            addr = busy[0]
            killed["keys"] = list(client.processing()[addr])
            killed["pid"] = pids[addr]
            os.kill(pids[addr], signal.SIGKILL)

    out = map_chunks(slow_square, [(i,) for i in range(12)], scheduler=client, progress=kill_one_busy_worker)
    assert killed["keys"], "the killed worker had a chunk in flight"
    assert out == [i * i + 1 for i in range(12)]  # every chunk once, in order, none lost
    assert killed["pid"] not in client.run(os.getpid).values()


def test_error_in_a_chunk_reaches_the_caller(client):
    with pytest.raises(ValueError, match="chunk 3 refused"):
        map_chunks(fails_on_three, [(i,) for i in range(6)], scheduler=client)
    assert map_chunks(fails_on_three, [(1,), (2,)], scheduler=client) == [1, 2]  # the client is still usable


def test_a_chunk_starting_with_a_function_is_arguments_not_a_dask_task(client):
    assert map_chunks(apply_to, [(len, [1, 2]), (sum, (1, 2, 3))], scheduler=client) == [2, 6]


def test_scheduler_address_string(client):
    address = client.scheduler.address
    assert map_chunks(square_plus, [(2, 1), (3, 0)], scheduler=address) == [(2, 5), (3, 9)]


def test_real_runs_on_two_workers_equal_in_process_runs(trolley_doc, tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    cache.chmod(0o700)  # the library cache refuses folders others can write
    monkeypatch.setenv("FUZZYHINF_CACHE", str(cache))  # before the cluster starts: workers inherit it
    chunks = [(trolley_doc, lam) for lam in (0.005, 0.01, 0.015, 0.02)]
    expected = [trolley_run(*chunk) for chunk in chunks]
    assert len(set(expected)) == 4  # λ changes the run, so a mixed-up order would show
    assert map_chunks(trolley_run, chunks, workers=2) == expected  # bitwise


@pytest.mark.parametrize("kwargs, option, match", [
    ({}, "scheduler", "give scheduler"),
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "workers", "not both"),
    ({"workers": 0}, "workers", "got 0; expected a positive integer"),
    ({"workers": True}, "workers", "got true; expected a positive integer"),
    ({"scheduler": 8786}, "scheduler", "got 8786; expected an address"),
    ({"scheduler": "localhost"}, "scheduler", "got 'localhost'; expected an address tcp://HOST:PORT"),
    ({"scheduler": "tcp://127.0.0.1:port"}, "scheduler", "got 'tcp://127.0.0.1:port'"),
])
def test_bad_options_are_refused_naming_them(kwargs, option, match):
    from fuzzyhinf.errors import OptionError

    with pytest.raises(OptionError, match=match) as info:
        map_chunks(square_plus, [(1, 2)], **kwargs)
    assert info.value.option == option


def test_no_scheduler_at_the_address_is_an_os_error_naming_it():
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(OSError, match=f"scheduler = 'tcp://127.0.0.1:{port}'"):
        map_chunks(square_plus, [(1, 2)], scheduler=f"tcp://127.0.0.1:{port}")


def test_chunks_must_be_tuples():
    with pytest.raises(TypeError, match=r"chunks\[1\] is a list"):
        map_chunks(square_plus, [(1, 2), [3, 4]], workers=1)
    assert map_chunks(square_plus, [], workers=1) == []  # nothing to do: no cluster started


def test_importing_scaleout_does_not_load_dask():
    code = "import sys, fuzzyhinf.scaleout; print('distributed' in sys.modules, 'dask' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert run.stdout.split() == ["False", "False"]
