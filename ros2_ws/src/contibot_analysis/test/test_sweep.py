"""The batched loop against the single closed loop it batches, and the compiled sweep laws
against the numpy laws (no DDS)."""
import numpy as np
import pytest

from contibot_analysis import sweep_kernels
from contibot_analysis.batch_loop import simulate_batch
from contibot_analysis.sweep import chunk_metrics, draw_params
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from contibot_model import compiled
from contibot_model.disturbance import BandLimitedNoise
from contibot_model.dynamics import ContinuumParams, rest_state


def test_sweep_chunk_equals_single_runs():
    params = draw_params(3, 0.2, seed=5)
    noises = [BandLimitedNoise(0.4, seed=11 + i) for i in range(3)]
    run = simulate_batch(build("pd_fsmc", defaults("pd_fsmc"), batch=3), params, Reference(), 0.3, noises)
    for i, p in enumerate(params):
        trace = simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=0.3,
                         plant_params=p, disturbance=0.4, seed=11 + i)
        np.testing.assert_allclose(run["q"][:, i, :], trace.q, rtol=0, atol=1e-12)


@pytest.mark.parametrize("delay", [1, 3])
def test_delayed_batch_equals_single_delayed_runs(delay):
    """With the plant's actuation_delay the batched loop is still each plant's single run
    (clamp, delay, then each plant's noise where the command acts)."""
    params = draw_params(3, 0.2, seed=5)
    noises = [BandLimitedNoise(0.4, seed=11), None, BandLimitedNoise(0.4, seed=13)]
    run = simulate_batch(build("pd_fsmc", defaults("pd_fsmc"), batch=3), params, Reference(), 0.3, noises,
                         max_force=20.0, delay_periods=delay)
    for i, p in enumerate(params):
        trace = simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=0.3, plant_params=p,
                         disturbance=0.4 if noises[i] else 0.0, seed=11 + i, max_force=20.0,
                         delay_periods=delay)
        np.testing.assert_allclose(run["q"][:, i, :], trace.q, rtol=0, atol=1e-12)
    undelayed = simulate_batch(build("pd_fsmc", defaults("pd_fsmc"), batch=3), params, Reference(), 0.3, noises,
                               max_force=20.0, delay_periods=0)
    assert not np.allclose(undelayed["q"], run["q"])
    with pytest.raises(ValueError, match="actuation_delay must be a whole number"):
        simulate_batch(build("pd", defaults("pd"), batch=1), params[:1], Reference(), 0.1, delay_periods=-1)


def test_per_plant_gains_equal_single_runs_with_those_gains():
    """A batch whose plants run PD+FSMC with different lambda, gamma and span, one of them
    disturbed (multiplicative), a force limit that clamps: each plant is its single run."""
    base = defaults("pd_fsmc")
    rows = [dict(base, **{"lambda": [lam] * 6, "gamma": [g * x for x in base["gamma"]],
                          "span": [s * x for x in base["span"]]})
            for lam, g, s in ((2.0, 1.0, 1.0), (5.0, 0.3, 0.1), (12.0, 3.0, 0.5))]
    values = dict(base, **{k: np.array([r[k] for r in rows]) for k in ("lambda", "gamma", "span")})
    params = [draw_params(1, 0.0, 1)[0]] * 3
    noises = [None, BandLimitedNoise(0.4, seed=3, mode="multiplicative"), None]
    run = simulate_batch(build("pd_fsmc", values, batch=3), params, Reference(), 0.4, noises, max_force=20.0)
    for i, r in enumerate(rows):
        trace = simulate(build("pd_fsmc", r), Reference(), duration=0.4, max_force=20.0,
                         disturbance=0.4 if noises[i] else 0.0, seed=3, disturbance_mode="multiplicative")
        np.testing.assert_allclose(run["q"][:, i, :], trace.q, rtol=0, atol=1e-12)
    assert np.any(np.abs(run["u"]) > 20.0)          # the clamp acted
    assert np.all(np.isinf(run["fault_time"]))


needs_numba = pytest.mark.skipif(compiled.kernels() is None, reason="numba unavailable")


def per_plant(name: str, n: int) -> dict:
    """PD+FSMC values whose lambda, gamma and span differ from plant to plant."""
    base, rng = defaults(name), np.random.default_rng(8)
    return dict(base, **{k: np.array(base[k]) * rng.uniform(0.5, 2.0, (n, 6)) for k in ("lambda", "gamma", "span")})


@needs_numba
@pytest.mark.parametrize("name, extra", [("pd", {}), ("smc", {}), ("pd_fsmc", {}),
                                         ("pd_fsmc", {"shape": "triangular", "n_rules": 4}),
                                         ("pd_fsmc", "per plant")])
def test_compiled_laws_equal_the_numpy_laws(name, extra):
    n, rng, ref = 9, np.random.default_rng(4), Reference()
    values = per_plant(name, n) if extra == "per plant" else {**defaults(name), **extra}
    fast = sweep_kernels.BatchLaw.make(name, values, n)
    slow = build(name, values, batch=n)
    fast.reset()
    slow.reset()
    for k in range(400):           # random states: the adaptive states see every input range
        q = rest_state(ContinuumParams()) + rng.uniform(-0.05, 0.05, (n, 6))
        q_dot = rng.uniform(-0.5, 0.5, (n, 6))
        r = ref.sample(k * 0.002)
        u = fast.update(k * 0.002, 0.002 if k else 0.0, q, q_dot, r).u
        expected = slow.update(k * 0.002, 0.002 if k else 0.0, q, q_dot, r).u
        np.testing.assert_allclose(u, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    if name == "pd_fsmc":
        assert np.abs(slow.fuzzy.theta).max() > 1.0          # the weights did adapt
        np.testing.assert_allclose(fast.theta, slow.fuzzy.theta, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.v, slow.v, rtol=1e-12, atol=1e-12)


@needs_numba
def test_compiled_sweep_rows_equal_the_numpy_rows():
    params, seeds = draw_params(3, 0.2, seed=9), [5, 6, 7]
    fast = chunk_metrics("pd_fsmc", params, 2.6, 0.4, seeds)
    previous = compiled.use_compiled(False)
    try:
        slow = chunk_metrics("pd_fsmc", params, 2.6, 0.4, seeds)
    finally:
        compiled.use_compiled(previous)
    assert [r["diverged"] for r in fast] == [r["diverged"] for r in slow] == [False] * 3
    for a, b in zip(fast, slow):
        for joint in a["joints"]:
            for key in ("rms_error", "overshoot_pct"):
                assert a["joints"][joint][key] == pytest.approx(b["joints"][joint][key], rel=1e-9, abs=1e-12)
