"""The CasADi closed loop against an independent plain-NumPy transcription of spec §3–§6.

The NumPy right-hand side lives in benchmarks/bench_simulate.py (it is the
benchmark's baseline); it is written out by hand from the spec, not generated
from the CasADi expressions, so agreement to rounding checks the symbolic
closed loop (trolley, error-form observer, case A)."""
import importlib.util
from pathlib import Path

import numpy as np

import fuzzyhinf as fh
from fuzzyhinf.closedloop import ClosedLoop
from conftest import DESIGNS

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_simulate.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_simulate", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_closed_loop_matches_numpy_transcription():
    bench = _bench()
    d = fh.load_design(DESIGNS / "trolley.json")
    N = 400
    r = fh.simulate(d, case="A", T=N * d.dt)
    cl = ClosedLoop(d)
    s0 = cl.initial_state()
    traj = bench.numpy_rk4(bench.numpy_rhs_factory(d), s0, d.dt, N)
    ours = np.column_stack([r.x, r.xhat, r.u, r.theta_f, r.theta_g])
    np.testing.assert_allclose(traj[:, : ours.shape[1]], ours, rtol=1e-12, atol=1e-12)
    assert np.abs(traj[-1, 5:32] - traj[0, 5:32]).max() > 1e-6  # θ_f did adapt: the comparison is not trivial
