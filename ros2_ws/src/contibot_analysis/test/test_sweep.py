"""The batched sweep against the single closed loop it batches (no DDS)."""
import numpy as np

from contibot_analysis.sweep import draw_params, simulate_batch
from contibot_control.closed_loop import simulate
from contibot_control.laws import build, defaults
from contibot_control.reference import Reference


def test_sweep_chunk_equals_single_runs():
    params = draw_params(3, 0.2, seed=5)
    run = simulate_batch("pd_fsmc", params, duration=0.3, disturbance=0.4, seeds=[11, 12, 13])
    for i, p in enumerate(params):
        trace = simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=0.3,
                         plant_params=p, disturbance=0.4, seed=11 + i)
        np.testing.assert_allclose(run["q"][:, i, :], trace.q, rtol=0, atol=1e-12)
