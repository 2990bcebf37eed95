"""The claims' verdicts against the numbers they are computed from (no DDS).

The chattering claim is fed short offline runs of the calibrated laws (``study.seeds_job``);
the robustness claim metric dicts shaped as the study writes them, with a sweep whose
numbers are chosen to be clean, to have a tail, or to lose to PD.
"""
import copy

import pytest

from contibot_analysis.claims import claims
from contibot_analysis.study import seeds_job
from contibot_control.registry import defaults
from contibot_model.disturbance import DEFAULT_SIGMA

LEVEL = 0.4
JOINTS = ("s1", "s2", "s3", "theta1", "theta2", "theta3")


@pytest.fixture(scope="module")
def offline_cases():
    """PD, PD+FSMC and SMC with the sign function, undisturbed and seeds 1, 2: 4 s runs
    (W = one whole reference period, so that the spectrum of a smooth force has no leakage)."""
    smc = defaults("smc")
    laws = (("pd", "pd", defaults("pd")), ("pd_fsmc", "pd_fsmc", defaults("pd_fsmc")),
            ("smc", "smc_sign", dict(smc, phi=[k * 0.002 / 10.0 for k in smc["k"]])))
    cases = []
    for law, variant, values in laws:
        cases += seeds_job(law, variant, values, LEVEL, [1, 2], "additive", list(DEFAULT_SIGMA), 4.0)["cases"]
    return cases


def one(found, title):
    [claim] = [c for c in found if title in c.claim]
    return claim


def disturbed(cases, controller):
    return [c["summary"] for c in cases if c["controller"] == controller and c["disturbance"] == LEVEL]


def test_chattering_holds_against_smc_and_not_against_pd_under_the_disturbance(offline_cases):
    fs, pd = disturbed(offline_cases, "pd_fsmc"), disturbed(offline_cases, "pd")
    # What these runs show: under the noise PD+FSMC's force has more content above the
    # cut-off and more variation than PD's, in every seed.
    assert all(a["chattering_hf"] > b["chattering_hf"] and a["chattering_tv"] > b["chattering_tv"]
               for a, b in zip(fs, pd))
    claim = one(claims(offline_cases, LEVEL), "chattering")
    assert claim.verdict == "partly"
    assert "Holds against SMC (sign function)" in claim.reason
    assert "Does not hold against PD under the disturbance" in claim.reason
    assert "less high-frequency force than PD in 0 of 2 seeds" in claim.reason
    mean_fs = sum(s["chattering_hf"] for s in fs) / 2
    mean_pd = sum(s["chattering_hf"] for s in pd) / 2
    assert f"mean {mean_fs:.3g} against {mean_pd:.3g} N" in claim.reason
    assert f"PD {mean_pd:.3g} [" in claim.ours and "force variation disturbed PD+FSMC" in claim.ours


def test_chattering_holds_when_pd_fsmc_is_the_quietest(offline_cases):
    quieter = copy.deepcopy(offline_cases)
    for c in quieter:                    # the same runs, PD's disturbed force made rougher
        if c["controller"] == "pd" and c["disturbance"] == LEVEL:
            c["summary"]["chattering_hf"] *= 10.0
            c["summary"]["chattering_tv"] *= 10.0
    claim = one(claims(quieter, LEVEL), "chattering")
    assert claim.verdict == "holds", claim.reason
    assert "Holds against PD" in claim.reason


def model_cases(rms_fs=1.0, rms_pd=13.0):
    """The model-error runs as the study writes them: PD once, PD+FSMC per model error."""
    out = [{"controller": "pd", "disturbance": d, "seed": s, "model_error": True,
            "model_error_label": "any (PD uses no model)",
            "summary": {"diverged": False, "rms_error_pct": rms_pd, "overshoot_startup_pct": 8.0}}
           for d, s in ((0.0, None), (LEVEL, 1))]
    for label in ("mass +20 %", "all -50 %"):
        out += [{"controller": "pd_fsmc", "disturbance": d, "seed": s, "model_error": True,
                 "model_error_label": label,
                 "summary": {"diverged": False, "rms_error_pct": rms_fs, "overshoot_startup_pct": 4.0}}
                for d, s in ((0.0, None), (LEVEL, 1))]
    return out


def sweep_rows(law, rms_per_plant):
    """One sweep job: plant i has this RMS error [%] on every joint."""
    return {"law": law, "level": LEVEL, "spread": 0.2, "duration": 4.0, "rows": [
        {"controller": law, "seed": 100000 + i, "diverged": False,
         "summary": {"overshoot_startup_pct": 5.0, "rms_error_pct": rms},
         "joints": {j: {"overshoot_pct": 5.0, "rms_error": rms * 1e-4, "rms_error_pct": rms} for j in JOINTS}}
        for i, rms in enumerate(rms_per_plant)]}


def robustness(sweep):
    return one(claims([], LEVEL, model_cases(), sweep), "robust")


def test_robustness_holds_on_a_clean_sweep():
    claim = robustness([sweep_rows("pd", [13.0] * 10), sweep_rows("pd_fsmc", [1.0] * 10)])
    assert claim.verdict == "holds", claim.reason
    assert "lower than PD's on every joint for 10 of 10 plants" in claim.ours


def test_robustness_takes_the_sweep_tail_into_account():
    """Stable everywhere and better than PD on every plant, but two plants of ten with six
    times the median plant's error: not 'holds', and the spread is stated."""
    fs = [1.0] * 8 + [6.0, 6.6]
    claim = robustness([sweep_rows("pd", [13.0] * 10), sweep_rows("pd_fsmc", fs)])
    assert claim.verdict == "partly", claim.reason
    assert "median / p90 / max 1.00 / 6.06 / 6.60 %" in claim.ours
    assert "2 with more than 2 times the median plant's RMS error" in claim.reason
    assert "up to 6.60 %" in claim.reason


def test_robustness_counts_the_plants_where_pd_is_better():
    pd = [13.0] * 10
    fs = [1.0] * 7 + [14.0] * 3           # three plants where PD+FSMC loses to PD
    claim = robustness([sweep_rows("pd", pd), sweep_rows("pd_fsmc", fs)])
    assert claim.verdict == "partly"
    assert "lower than PD's on every joint for 7 of 10 plants" in claim.ours
    assert "3 not better than PD on every joint" in claim.reason


def test_robustness_without_a_sweep_is_the_model_error_cases():
    assert robustness(None).verdict == "holds"
    assert one(claims([], LEVEL, model_cases(rms_fs=20.0), None), "robust").verdict == "partly"
