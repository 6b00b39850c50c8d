"""The compiled §9 metrics (``fzh_metrics`` in engine/driver.c) against NumPy's, bit for bit.

The reference is :func:`fuzzyhinf.metrics.grid_metrics` (NumPy's pairwise sums) and, for the
settling time and a few small cases, values computed by hand.
"""
import numpy as np
import pytest

from fuzzyhinf.engine import RK4Integrator, find_compiler
from fuzzyhinf.metrics import GRID_METRICS, GRID_SIGNALS, grid_metrics

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
DT = 1e-4


@pytest.fixture(scope="module")
def loop(short_trolley):
    return short_trolley


@pytest.fixture(scope="module")
def compiled(loop):
    if find_compiler() is None:
        pytest.skip("no C compiler")
    return RK4Integrator(loop[0], loop[1].dt, compile=True)


def numpy_metrics(signals, dt):
    """grid_metrics of one run as an array in the order of GRID_METRICS."""
    n = signals["y"].size
    values = grid_metrics(dt * np.arange(n), {k: np.asarray(signals[k])[np.newaxis] for k in GRID_SIGNALS}, dt)
    return np.array([values[k][0] for k in GRID_METRICS])


def same(a, b):
    """Equal bit for bit (NaN equal to NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def random_signals(rng, n, settle_at=None):
    """Six signals of n points with magnitudes over many decades (the sums' rounding matters)."""
    scale = 10.0 ** rng.integers(-6, 6, size=6)
    out = {k: rng.standard_normal(n) * s for k, s in zip(GRID_SIGNALS, scale)}
    out["yd"] = np.full(n, 1.0) + rng.standard_normal(n) * 1e-3
    if settle_at is not None:  # y inside the 2 % band from index settle_at on, outside just before
        out["y"] = out["yd"] * (1.0 + rng.uniform(-0.015, 0.015, n))
        out["y"][:settle_at] = out["yd"][:settle_at] * 1.5
    return out


@needs_cc
@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 15, 16, 17, 127, 128, 129, 255, 256, 257, 1000, 1001, 8192, 8193,
                               10001, 20001, 100001])
def test_the_kernel_equals_numpy_bit_for_bit(compiled, n):
    rng = np.random.default_rng(n)
    for settle_at in (None, 0, n // 3, n - 1):
        signals = random_signals(rng, n, settle_at)
        assert same(compiled.grid_metrics(signals), numpy_metrics(signals, DT)), (n, settle_at)


@needs_cc
def test_many_rows_in_one_call_equal_each_row(compiled):
    rng = np.random.default_rng(7)
    R, n = 5, 3001
    rows = [random_signals(rng, n, settle_at=int(rng.integers(0, n))) for _ in range(R)]
    stacked = {k: np.stack([r[k] for r in rows]) for k in GRID_SIGNALS}
    ref = grid_metrics(DT * np.arange(n), stacked, DT)
    for r in range(R):
        assert same(compiled.grid_metrics(rows[r]), [ref[k][r] for k in GRID_METRICS])


@needs_cc
@pytest.mark.parametrize("backend", ["compiled", "vm"])
def test_hand_computed_values(compiled, loop, backend):
    integ = compiled if backend == "compiled" else RK4Integrator(loop[0], loop[1].dt, compile=False)
    dt = integ.dt
    signals = {"y": np.array([0.0, 0.5, 0.99, 1.01]), "yd": np.ones(4), "ehat1": np.array([1.0, -1.0, 2.0, 0.0]),
               "etilde1_true": np.array([0.5, 0.5, 0.5, 0.5]), "u": np.array([3.0, -4.0, 0.0, 0.0]),
               "v": np.array([0.0, 0.0, -2.0, 1.0])}
    mse = (1.0 + 0.25 + 0.0001 + 0.0001) / 4
    expected = [mse, 6.0 / 4, 0.25, dt * 25.0, dt * 5.0, 2 * dt, 4.0, 2.0]
    np.testing.assert_allclose(integ.grid_metrics(signals), expected, rtol=1e-15, atol=0)
    signals["y"] = np.ones(4)  # inside the band from the first point: Ts = t_0 = 0
    assert integ.grid_metrics(signals)[5] == 0.0
    signals["y"] = np.array([1.0, 1.0, 1.0, 1.5])  # outside at the last point: not settled
    assert np.isnan(integ.grid_metrics(signals)[5])
    signals["y"] = np.array([1.0, np.nan, 1.0, 1.0])  # NaN is outside the band
    assert integ.grid_metrics(signals)[5] == 2 * dt


@needs_cc
def test_bad_signals_are_refused(compiled):
    signals = {k: np.zeros(5) for k in GRID_SIGNALS}
    signals["v"] = np.zeros(4)
    with pytest.raises(ValueError, match="one shape"):
        compiled.grid_metrics(signals)
    del signals["v"]
    with pytest.raises(KeyError):
        compiled.grid_metrics(signals)


def batch_inputs(cl, design, R=6, seed=5):
    rng = np.random.default_rng(seed)
    N = design.steps
    s0 = np.tile(cl.initial_state(design), (R, 1))
    s0[:, :4] += rng.uniform(-0.2, 0.2, (R, 4))
    q = np.tile(cl.parameter_values(design), (R, 1))
    q[1, [cl.parameter_names.index(n) for n in ("gamma[0]", "gamma[1]")]] = 1e9  # ĝ <= 0 within a few steps
    noise = rng.normal(0.0, 1e-3, (R, N + 1))
    arrival = (rng.random((R, N + 1)) < 0.8).astype(float)
    s0[3, 1] = 1e7  # beyond the bound at t = 0: skipped
    return s0, noise, arrival, s0[:, 0].copy(), q


@pytest.mark.parametrize("backend", [pytest.param("compiled", marks=needs_cc), "vm"])
def test_batch_metrics_are_each_run_s_own(loop, request, backend):
    cl, design = loop
    integ = request.getfixturevalue("compiled") if backend == "compiled" else \
        RK4Integrator(cl, design.dt, chunk=128, compile=False)
    s0, noise, arrival, held0, q = batch_inputs(cl, design)
    kwargs = dict(bound=1e6, parameters=q, threads=2)
    with_signals = integ.run_batch(s0, 0.0, design.steps, noise, arrival, held0, signals=GRID_SIGNALS,
                                   metrics=True, **kwargs)
    alone = integ.run_batch(s0, 0.0, design.steps, noise, arrival, held0, signals=(), metrics=True, **kwargs)
    assert alone.signals == {} and with_signals.metrics.shape == (6, len(GRID_METRICS))
    assert same(alone.metrics, with_signals.metrics)
    assert list(with_signals.diverged) == [False, True, False, True, False, False]
    for r in range(6):
        if with_signals.diverged[r]:
            assert np.isnan(with_signals.metrics[r]).all()
            continue
        run = integ.run(s0[r], 0.0, design.steps, noise[r], arrival[r], held0[r], bound=1e6, parameters=q[r],
                        signals=True)
        assert same(with_signals.metrics[r], numpy_metrics(run.signals, design.dt))
    assert integ.run_batch(s0, 0.0, design.steps, noise, arrival, held0, signals=("y",), **kwargs).metrics is None
