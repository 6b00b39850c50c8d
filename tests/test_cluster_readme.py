"""README "Running on a cluster": its ``dask scheduler`` / ``dask worker`` commands, started on loopback,
serve ``fuzzyhinf robustness --scheduler`` and ``fuzzyhinf tune --scheduler`` with the in-process results."""
import json
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import DESIGNS, ROOT

import fuzzyhinf as fh
from fuzzyhinf.cli import main


def readme_cluster_commands() -> list:
    """The ``dask scheduler`` and ``dask worker`` lines of the README's section."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Running on a cluster", 1)[1].split("\n## ", 1)[0]
    lines = [ln.strip() for block in re.findall(r"```bash\n(.*?)```", section, re.S) for ln in block.splitlines()]
    return [ln for ln in lines if re.search(r"\bdask (scheduler|worker)\b", ln)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(line: str, port: int) -> subprocess.Popen:
    """Start one README command with SCHEDULER = 127.0.0.1 and the port replaced, in its own process group."""
    words = shlex.split(line.replace("SCHEDULER", "127.0.0.1").replace("8786", str(port)))
    env = dict(os.environ)
    while words and re.fullmatch(r"[A-Z_]+=.*", words[0]):  # leading VAR=value assignments
        key, _, value = words.pop(0).partition("=")
        env[key] = value
    dask = Path(sys.executable).with_name("dask")
    assert words[0] == "dask" and dask.exists()
    return subprocess.Popen([str(dask), *words[1:]], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


@pytest.fixture
def cluster():
    lines = readme_cluster_commands()
    assert [ln.split("dask ")[1].split()[0] for ln in lines] == ["scheduler", "worker"]
    port = _free_port()
    started = []
    try:
        started.append(_start(lines[0], port))
        address = f"tcp://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:  # the scheduler listens
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline and started[0].poll() is None, "no scheduler"
                time.sleep(0.2)
        started.append(_start(lines[1], port))
        import distributed
        with distributed.Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)  # --nworkers 2
        yield address
    finally:
        for child in reversed(started):  # only the processes this test started, each by its own group
            if child.poll() is None:
                os.killpg(child.pid, signal.SIGTERM)
        for child in reversed(started):
            try:
                child.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(child.pid, signal.SIGKILL)
                child.wait(timeout=30)


def test_readme_cluster_serves_robustness_and_tune(cluster, tmp_path, capsys):
    design = tmp_path / "trolley.json"
    fh.save_design(fh.load_design(DESIGNS / "trolley.json").with_changes({"simulation": {"T": 0.05}}), design)
    rob = ["robustness", str(design), "--vary", "plant.params.m=uniform(0.8,1.2)", "--vary",
           "plant.params.f=uniform(160,240)", "--runs", "24", "--require", "MSE<=0.8", "--worst-case-trials", "8",
           "--chunk-size", "8", "--no-progress"]
    assert main([*rob, "-o", str(tmp_path / "here")]) == main([*rob, "--scheduler", cluster, "-o",
                                                               str(tmp_path / "there")])
    here, there = (json.loads((tmp_path / d / "robustness.json").read_text()) for d in ("here", "there"))
    assert here == there and here["cases"]["A"]["runs"] == 24
    space = tmp_path / "space.json"
    space.write_text(json.dumps({"alpha": 20}))
    tune = ["tune", str(design), "--cases", "A", "--trials", "8", "--space", str(space), "--no-progress"]
    main([*tune, "-o", str(tmp_path / "here.json")])
    main([*tune, "--scheduler", cluster, "-o", str(tmp_path / "there.json")])
    assert (tmp_path / "there.json").read_bytes() == (tmp_path / "here.json").read_bytes()
