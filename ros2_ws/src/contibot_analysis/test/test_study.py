"""The offline study's pieces against the closed loop they run (no DDS)."""
import numpy as np
import pytest

from contibot_analysis.study import DELAYS, gains, lambda_job, level_job, seeds_job, timing_job
from contibot_analysis.study_report import timing_lines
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


def test_timing_runs_are_the_delayed_closed_loop_and_the_report_says_per_delay():
    """Each row is the offline loop with the plant's actuation_delay (equal to lockstep at
    that delay); the report's verdict on the tracking claim is computed per delay."""
    values = {law: defaults(law) for law in ("pd", "pd_fsmc")}
    timing = [timing_job(law, values[law], 0.4, 1, "additive", SIGMA, 3.0) for law in values]
    for t in timing:
        assert [(r["delay"], r["disturbance"]) for r in t["rows"]] == [(d, lv) for d in DELAYS for lv in (0.0, 0.4)]
    pd = {(r["delay"], r["disturbance"]): r for r in timing[0]["rows"]}
    trace = simulate(build("pd", values["pd"]), Reference(), duration=3.0, delay_periods=1)
    e = trace.q_ref - trace.q
    w = trace.t >= 2.0
    rms = np.mean(np.sqrt(np.mean(e[w] ** 2, axis=0)) / Reference().amplitude * 100)
    assert pd[(1, 0.0)]["rms_error_pct"] == pytest.approx(rms, rel=1e-12)
    assert pd[(2, 0.0)]["diverged"]              # the calibrated PD holds no two periods at 500 Hz
    lines = timing_lines({"timing": timing, "level": 0.4})
    assert lines[0].startswith("| controller | delay 0 (idealised), undisturbed | delay 0, level 0.4 |")
    assert "| PD | " in lines[2] and "diverged" in lines[2]
    claim = lines[-1]
    assert "delay 0: holds: RMS error" in claim, claim
    assert "delay 1: holds: RMS error" in claim and "PD's 1.1" in claim, claim
    assert "delay 2: holds only in that PD diverges" in claim, claim
