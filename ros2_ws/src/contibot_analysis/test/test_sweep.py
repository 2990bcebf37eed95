"""The batched loop against the single closed loop it batches (no DDS)."""
import numpy as np

from contibot_analysis.batch_loop import simulate_batch
from contibot_analysis.sweep import draw_params
from contibot_control.closed_loop import simulate
from contibot_control.laws import build, defaults
from contibot_control.reference import Reference
from contibot_sim.disturbance import BandLimitedNoise


def test_sweep_chunk_equals_single_runs():
    params = draw_params(3, 0.2, seed=5)
    noises = [BandLimitedNoise(0.4, seed=11 + i) for i in range(3)]
    run = simulate_batch(build("pd_fsmc", defaults("pd_fsmc"), batch=3), params, Reference(), 0.3, noises)
    for i, p in enumerate(params):
        trace = simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=0.3,
                         plant_params=p, disturbance=0.4, seed=11 + i)
        np.testing.assert_allclose(run["q"][:, i, :], trace.q, rtol=0, atol=1e-12)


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
