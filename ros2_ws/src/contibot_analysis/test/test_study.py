"""The offline study's pieces against the closed loop they run (no DDS)."""
import numpy as np
import pytest

from contibot_analysis.report import claims_section, runs_delay, runs_timing, timing_cases
from contibot_analysis.study import DELAYS, SLOW_RATE, gains, lambda_job, level_job, seeds_job, timing_job
from contibot_analysis.study_report import timing_lines
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from contibot_model.disturbance import DEFAULT_SIGMA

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
        assert [(r["delay"], r["disturbance"], r.get("rate")) for r in t["rows"]] == \
            [(d, lv, None) for d in DELAYS for lv in (0.0, 0.4)] + [(d, 0.0, SLOW_RATE) for d in DELAYS]
    pd = {(r["delay"], r["disturbance"]): r for r in timing[0]["rows"] if "rate" not in r}
    slow = {r["delay"]: r for r in timing[0]["rows"] if "rate" in r}
    trace = simulate(build("pd", values["pd"]), Reference(), duration=3.0, period=1 / SLOW_RATE, delay_periods=0)
    e = trace.q_ref - trace.q
    w = trace.t >= 2.0
    rms = np.mean(np.sqrt(np.mean(e[w] ** 2, axis=0)) / Reference().amplitude * 100)
    assert slow[0]["rms_error_pct"] == pytest.approx(rms, rel=1e-12) and slow[1]["diverged"]
    from contibot_analysis.margins import law_margins
    assert timing[0]["margins"]["500"] == law_margins(build("pd", values["pd"]), 0.002, 1).as_dict()
    assert timing[1]["margins"] == {}          # PD+FSMC adapts: no fixed linear part
    trace = simulate(build("pd", values["pd"]), Reference(), duration=3.0, delay_periods=1)
    e = trace.q_ref - trace.q
    w = trace.t >= 2.0
    rms = np.mean(np.sqrt(np.mean(e[w] ** 2, axis=0)) / Reference().amplitude * 100)
    assert pd[(1, 0.0)]["rms_error_pct"] == pytest.approx(rms, rel=1e-12)
    assert not pd[(2, 0.0)]["diverged"] and pd[(3, 0.0)]["diverged"]   # at 500 Hz it holds one more period
    lines = timing_lines({"timing": timing, "level": 0.4})
    assert lines[0].startswith("| controller | delay 0 (idealised), undisturbed | delay 0, level 0.4 |")
    assert "| PD | " in lines[2] and "diverged" in lines[2]
    claim = next(x for x in lines if x.startswith("The paper's claim that PD+FSMC tracks better"))
    assert "delay 0: holds: RMS error" in claim, claim
    assert "delay 1: holds: RMS error" in claim and "PD's 2.18 times" in claim, claim
    assert "delay 2: does not hold: RMS error" in claim, claim
    assert "delay 3: does not hold (PD+FSMC diverges)" in claim, claim
    margins = lines[lines.index(next(x for x in lines if x.startswith("Margins of each"))):]
    assert margins[4].startswith("| PD | 1.89, 33 deg, 1.14 periods (2.3 ms); stable with delay 0, 1, 2 of "
                                 "0, 1, 2, 3 | unstable; stable with delay 0 of 0, 1, 2, 3 |"), margins
    assert "adaptive: no fixed linear part" in margins[5], margins


def test_the_claims_table_shows_the_runs_timing_beside_the_idealised_loop():
    """The report's claims table: the runs' figures (here the offline loop at the plant's
    default delay, which equals lockstep) and, beside them, the timing runs without delay,
    with the delay read from the runs' own plant status."""
    values = {law: defaults(law) for law in ("pd", "pd_fsmc")}
    study = {"mode": "additive", "timing": [timing_job(law, values[law], 0.4, 1, "additive", SIGMA, 3.0)
                                            for law in values]}
    runs = [dict(c, status={"actuation_delay": 1}) for c in timing_cases(study, 1)]
    ideal = timing_cases(study, 0)
    assert {(c["controller"], c["disturbance"], c["seed"]) for c in ideal} == {
        (law, lv, 1 if lv else None) for law in values for lv in (0.0, 0.4)}
    assert runs_delay(runs) == 1 and runs_delay(runs + [dict(runs[0], status={})]) is None
    text = "\n".join(claims_section(runs, 0.4, None, None, ideal, runs_timing(runs)))
    header = next(x for x in text.splitlines() if x.startswith("| claim |"))
    assert header == ("| claim | our figure (1 period(s) of actuation delay) | verdict | "
                      "idealised loop (no delay) | verdict | reason |")
    row = next(x for x in text.splitlines() if x.startswith("| PD+FSMC tracks better than PD |"))
    cells = [c.strip() for c in row.strip("|").split(" | ")]
    pd0 = next(r for r in study["timing"][0]["rows"] if r["delay"] == 0 and r["disturbance"] == 0)
    assert f"vs {pd0['rms_error_pct']:.2f} %" in cells[3] and cells[4] == "**holds**", cells
    # Realtime runs say so, with how old their commands were (the plants' own status).
    realtime = [dict(c, status={"actuation_delay": 1, "mode": "realtime", "command_age_p99": 2.0 + k})
                for k, c in enumerate(runs)]
    assert runs_timing(runs) == "1 period(s) of actuation delay"
    assert runs_timing(realtime) == ("realtime, at least 1 period(s) of actuation delay, commands up to "
                                     f"{1.0 + len(runs):.1f} periods old at p99")
    header = next(x for x in claims_section(realtime, 0.4, None, None, ideal, runs_timing(realtime))
                  if x.startswith("| claim |"))
    assert header.startswith("| claim | our figure (realtime, at least 1 period(s)"), header
    # Without the idealised runs (the runs are that loop themselves): the one column.
    assert "| claim | our figure | verdict | reason |" in claims_section(ideal, 0.4, None, None, None)
