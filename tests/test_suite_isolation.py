"""The suite keeps to itself: what the tools would write into the user's home goes to the session's folder.

``conftest.py`` points the compiled-library cache (``FUZZYHINF_CACHE``),
Matplotlib's, IPython's, Jupyter's and JupyterLab's folders, the XDG cache and
configuration and Selenium's cache at one temporary folder of the session
(shared by the pytest-xdist workers).  These tests check that each tool
resolves its folder there, and that a command run with an empty ``HOME``
leaves that ``HOME`` empty.
"""
import os
import subprocess
import sys
from pathlib import Path

from conftest import HOME_VARIABLES, SESSION_HOME


def _inside(path, folder=SESSION_HOME) -> bool:
    return Path(os.path.realpath(path)).is_relative_to(os.path.realpath(folder))


def test_every_variable_points_into_the_session_folder():
    home = os.path.realpath(os.path.expanduser("~"))
    assert not _inside(SESSION_HOME, home) or home == "/", (SESSION_HOME, home)  # a temporary folder, not ~/...
    for variable in HOME_VARIABLES:
        assert _inside(os.environ[variable]), (variable, os.environ[variable])
        assert Path(os.environ[variable]).is_dir(), variable


def test_the_tools_resolve_their_folders_there():
    import jupyter_core.paths
    import matplotlib
    from IPython.paths import get_ipython_dir

    from fuzzyhinf.engine.libcache import cache_dir

    folders = {"fuzzyhinf cache": cache_dir(), "matplotlib config": matplotlib.get_configdir(),
               "matplotlib cache": matplotlib.get_cachedir(), "ipython": get_ipython_dir(),
               "jupyter config": jupyter_core.paths.jupyter_config_dir(),
               "jupyter data": jupyter_core.paths.jupyter_data_dir(),
               "jupyter runtime": jupyter_core.paths.jupyter_runtime_dir()}
    outside = {k: v for k, v in folders.items() if not _inside(v)}
    assert not outside, outside


def test_the_xdist_workers_share_the_session_folder():
    # a worker inherits $FUZZYHINF_TEST_HOME from the process that made the folder (conftest._session_home)
    assert os.environ["FUZZYHINF_TEST_HOME"] == str(SESSION_HOME)
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is not None:
        assert os.environ["FUZZYHINF_TEST_HOME_OWNER"] != str(os.getpid()), "a worker must not own the folder"


def test_a_simulation_writes_nothing_into_home(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    env = dict(os.environ, HOME=str(home))
    code = ("import fuzzyhinf as fh, matplotlib.pyplot as plt\n"
            "r = fh.simulate(fh.load_design('trolley'), T=0.02)\n"
            "from fuzzyhinf.plotting import run_figures\n"
            "run_figures(r)\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path, env=env, timeout=600)
    assert sorted(p.relative_to(home).as_posix() for p in home.rglob("*")) == []
