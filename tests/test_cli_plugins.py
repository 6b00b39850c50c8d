"""User plants on the command line: ``fuzzyhinf --plugin FILE`` and ``FUZZYHINF_PLUGINS``."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

from fuzzyhinf.design import load_design, parse_design, save_design

ROOT = Path(__file__).resolve().parents[1]

PLUGIN = '''
import casadi as ca
from fuzzyhinf.plants import Plant, register_plant

def pendulum(params):
    p = dict(params)
    return Plant(name="plugin_pendulum", n=2, m=1, params=p,
                 f=lambda x, ubar: -p["a"] * ca.sin(x[0]) - p["b"] * x[1] + ubar[0],
                 g=lambda x, ubar: p["c"] + 0 * x[0])

register_plant("plugin_pendulum", pendulum, defaults={"a": 9.81, "b": 0.1, "c": 1.0}, replace=True)
'''


def _cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "fuzzyhinf.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, **(env or {})}, timeout=600)


def _pendulum_design(tmp_path):
    """A plugin file and a design of the trolley's controller on the plugin's plant."""
    plugin = tmp_path / "my_plants.py"
    plugin.write_text(PLUGIN, encoding="utf-8")
    doc = load_design(ROOT / "design" / "trolley.json").to_document()
    doc["name"] = "pendulum"
    doc["plant"] = {"model": "plugin_pendulum", "params": {"c": 2}}
    path = tmp_path / "pendulum.json"
    save_design(parse_design(doc), path)
    return plugin, path


def test_plugin_file_registers_a_plant_for_simulate(tmp_path):
    plugin, design = _pendulum_design(tmp_path)
    p = _cli("simulate", str(design), "--case", "A", "--T", "0.02", "--json")
    assert p.returncode == 2 and "plant.model" in p.stderr and "plugin_pendulum" in p.stderr
    p = _cli("--plugin", str(plugin), "simulate", str(design), "--case", "A", "--T", "0.02", "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert math.isfinite(info["MSE"])
    p = _cli("simulate", str(design), "--case", "A", "--T", "0.02", "--json",
             env={"FUZZYHINF_PLUGINS": str(plugin)})
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["MSE"] == info["MSE"]


def test_bad_plugins_exit_2(tmp_path):
    p = _cli("--plugin", str(tmp_path / "missing.py"), "design", "validate", "design/trolley.json")
    assert p.returncode == 2 and "--plugin" in p.stderr and "missing.py" in p.stderr
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('plugin is broken')\n", encoding="utf-8")
    p = _cli("--plugin", str(broken), "design", "validate", "design/trolley.json")
    assert p.returncode == 2 and "RuntimeError: plugin is broken" in p.stderr
    p = _cli("--plugin", "no_such_module_xyz", "design", "validate", "design/trolley.json")
    assert p.returncode == 2 and "ModuleNotFoundError" in p.stderr


def test_bad_cache_limit_exits_2():
    p = _cli("simulate", "design/trolley.json", "--case", "A", "--T", "0.01",
             env={"FUZZYHINF_CACHE_MAX": "many"})
    assert p.returncode == 2 and "FUZZYHINF_CACHE_MAX" in p.stderr and "'many'" in p.stderr
