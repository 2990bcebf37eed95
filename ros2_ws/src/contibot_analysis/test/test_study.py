"""The offline study's pieces against the closed loop they run (no DDS)."""
import numpy as np
import pytest

from contibot_analysis.study import gains, lambda_job, level_job, seeds_job
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from contibot_sim.disturbance import DEFAULT_SIGMA

SIGMA = list(DEFAULT_SIGMA)


def test_gains_come_from_the_parameters_file():
    params = {"/**/pd_controller": {"ros__parameters": {"kp": [1.0] * 6}}}
    assert gains(params, "pd")["kp"] == [1.0] * 6
    assert gains(params, "pd")["kv"] == defaults("pd")["kv"]


def test_seed_cases_are_the_closed_loop_runs():
    values = defaults("pd")
    out = seeds_job("pd", "pd", values, 0.4, [3], "additive", SIGMA, 3.0, keep_traces=True)
    nominal, noisy = out["cases"]
    assert nominal["seed"] is None and nominal["disturbance"] == 0.0 and noisy["seed"] == 3
    trace = simulate(build("pd", values), Reference(), duration=3.0, disturbance=0.4, seed=3)
    np.testing.assert_array_equal(out["traces"]["pd/3"], trace.q)
    e = trace.q_ref - trace.q
    w = trace.t >= 2.0
    rms = np.mean(np.sqrt(np.mean(e[w] ** 2, axis=0)) / Reference().amplitude * 100)
    assert noisy["summary"]["rms_error_pct"] == pytest.approx(rms, rel=1e-12)
    assert noisy["summary"]["fluctuation_pct"] > 0 and "fluctuation_pct" not in nominal["summary"]


def test_level_and_lambda_curves_cover_their_grids():
    lv = level_job("pd", defaults("pd"), 0.4, [1], "additive", SIGMA, 3.0)
    assert lv["levels"][0] == 0.0 and lv["levels"][-1] == 0.8
    rows = {r["level"]: r for r in lv["rows"]}
    assert rows[0.0]["rms_error_pct"] < rows[0.8]["rms_error_pct"]       # more noise, more error
    lam = lambda_job(defaults("pd_fsmc"), 0.4, [1], "additive", SIGMA, 3.0)
    assert len(lam["rows"]) == 2 * len(lam["lambdas"])
    assert not any(r["diverged"] for r in lam["rows"])
