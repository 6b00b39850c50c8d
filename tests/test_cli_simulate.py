"""The ``simulate`` verb: handler directly, and the real command line via subprocess."""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fuzzyhinf.commands import simulate as cmd
from fuzzyhinf.errors import OptionError

ROOT = Path(__file__).resolve().parents[1]


def ns(**kw):
    base = dict(design="design/trolley.json", case="A", seed=0, out=None, json=True, observer_form=None,
                on_loss=None, T=0.01, dt=None, no_compile=False)
    base.update(kw)
    return argparse.Namespace(**base)


def test_handler_json(capsys, tmp_path):
    """--json prints the run's metrics and --out writes its signals: those of simulate(), bit for bit."""
    from fuzzyhinf import simulate

    out = tmp_path / "r.npz"
    assert cmd.handler(ns(out=str(out), case="D+E", seed=4)) == 0
    info = json.loads(capsys.readouterr().out)
    run = simulate("design/trolley.json", "D+E", seed=4, T=0.01)
    assert info["case"] == "D+E" and info["seed"] == 4 and info["diverged"] is False and info["design"] == "trolley"
    assert (info["T"], info["dt"], info["steps"]) == (0.01, 1e-4, 100)
    for key in ("MSE", "MSEhat", "MSEtilde", "J1", "J2"):
        assert info[key] == getattr(run, key), key  # JSON keeps a float exactly
    assert info["Ts"] is None and info["settled"] is False  # 10 ms is far too short to settle
    assert info["final_error"] == float(run.yd[-1] - run.y[-1]) and info["out"] == str(out)
    with np.load(out) as data:
        assert np.array_equal(data["t"], 1e-4 * np.arange(101))  # t_i = i·dt, i = 0..N
        for name in ("y", "yd", "u", "v", "x", "xhat", "theta_f", "theta_g"):
            assert np.array_equal(data[name], getattr(run, name)), name
        assert float(data["MSE"]) == run.MSE and str(data["case"]) == "D+E"


def test_handler_text_and_divergence(capsys):
    assert cmd.handler(ns(json=False)) == 0
    assert "MSE" in capsys.readouterr().out
    rc = cmd.handler(ns(design="design/third_order.json", observer_form="error", T=None, json=False))
    assert rc == 1
    assert "diverged at t =" in capsys.readouterr().out


def test_handler_bad_case_is_an_option_error():
    with pytest.raises(OptionError) as exc:
        cmd.handler(ns(case="K"))
    assert exc.value.field == "case"


def _run(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", "simulate", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True)


def test_cli_exit_codes():
    p = _run("design/trolley.json", "--case", "B", "--T", "0.01", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["case"] == "B"
    p = _run("design/trolley.json", "--case", "X")
    assert p.returncode == 2 and "case" in p.stderr
    p = _run("design/third_order.json", "--observer-form", "error", "--json")
    assert p.returncode == 1
    info = json.loads(p.stdout)
    assert info["diverged"] is True and info["time"] > 0
    p = _run("no/such/design.json")
    assert p.returncode == 2
