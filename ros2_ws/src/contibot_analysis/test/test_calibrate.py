"""The committed calibration: what it promises holds, it is the nodes' default, it repeats."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from contibot_analysis.calibrate import Settings, calibrate, pd_margins, smc_gains
from contibot_analysis.metrics import startup_overshoot_pct
from contibot_control import registry
from contibot_control.closed_loop import simulate
from contibot_control.pd import PDLaw
from contibot_control.reference import Reference
from contibot_model.disturbance import DEFAULT_SIGMA

SRC = Path(__file__).resolve().parents[2]
CALIBRATED = SRC / "contibot_control" / "config" / "calibrated.yaml"


def stored(node: str) -> dict:
    return yaml.safe_load(CALIBRATED.read_text())[f"/**/{node}"]["ros__parameters"]


@pytest.mark.parametrize("law", ["pd", "smc", "pd_fsmc"])
def test_node_defaults_are_the_calibrated_values(law):
    defaults = registry.defaults(law)
    for name, value in stored(f"{law}_controller").items():
        assert defaults[name] == pytest.approx(value, rel=0, abs=0), name


def test_disturbance_reference_is_the_calibrated_one_everywhere():
    sigma = stored("plant")["disturbance_sigma"]
    assert list(DEFAULT_SIGMA) == sigma
    plant_yaml = yaml.safe_load((SRC / "contibot_sim" / "config" / "plant.yaml").read_text())
    assert plant_yaml["/**/plant"]["ros__parameters"]["disturbance_sigma"] == sigma


def test_calibrated_pd_overshoots_as_the_paper_with_margin():
    s = Settings()
    kp, kv = stored("pd_controller")["kp"], stored("pd_controller")["kv"]
    ref = Reference()
    trace = simulate(PDLaw(kp, kv), ref, duration=s.duration)
    overshoot = [startup_overshoot_pct(trace.q[:, j], ref.center[j], ref.amplitude[j]) for j in range(6)]
    np.testing.assert_allclose(overshoot, s.target_overshoot_pct, atol=s.tolerance_pct)
    m = pd_margins(kp, kv, s.period)
    assert m["radius"] < 1.0 and m["radius_delayed"] < 1.0 and m["gain_margin"] >= 2.0, m


def test_smc_gains_follow_from_the_stored_bound():
    s = Settings()
    k, phi, record = smc_gains(stored("plant")["disturbance_sigma"], stored("smc_controller")["lambda"], s)
    assert k == stored("smc_controller")["k"] and phi == stored("smc_controller")["phi"]
    # K dominates the disturbance's 3-sigma bound plus the model error bound, everywhere.
    assert np.all(np.array(k) > np.array(record["disturbance_bound"]) + np.array(record["model_error_bound"]))
    assert np.allclose(np.array(k) * s.period / np.array(phi), s.layer_ratio, rtol=1e-3)


def test_calibration_reproduces_the_committed_file():
    """The default loop (500 Hz, one period of delay: a ros2_control loop): the committed
    gains again, and the margin PD lacks at the paper's overshoot is said, not hidden."""
    params, record = calibrate(Settings())
    assert params == yaml.safe_load(CALIBRATED.read_text())
    assert record["result_hash"] in CALIBRATED.read_text()
    at = record["pd"]["margins"]["at_delay"]
    assert 1.0 < at["gain_margin"] < 2.0 and at["radius"] < 1.0, at
    assert any("short on gain margin 1.8" in line and "phase margin" not in line.split("short on")[1]
               for line in record["log"]), record["log"]


def test_calibration_for_the_idealised_loop_keeps_the_stiffness_with_its_margins():
    """Another loop, the paper's idealised one (no delay): the same stiffness, less damping
    for the paper's 7.8 % on that loop, the margins a calibration asks for (gain margin
    >= 2, stable with one period more), and PD+FSMC on the same loop beats PD."""
    s = Settings(delay=0)
    params, record = calibrate(s)
    pd = params["/**/pd_controller"]["ros__parameters"]
    assert pd["kp"] == stored("pd_controller")["kp"]                  # the paper's stiffness
    assert all(a < b for a, b in zip(pd["kv"], stored("pd_controller")["kv"]))
    ref = Reference()
    trace = simulate(PDLaw(pd["kp"], pd["kv"]), ref, duration=s.duration, delay_periods=0)
    overshoot = [startup_overshoot_pct(trace.q[:, j], ref.center[j], ref.amplitude[j]) for j in range(6)]
    np.testing.assert_allclose(overshoot, s.target_overshoot_pct, atol=s.tolerance_pct)
    m = record["pd"]["margins"]
    assert m["gain_margin"] >= 2.0 and m["radius_delayed"] < 1.0 and "at_delay" not in m, m
    fsmc = params["/**/pd_fsmc_controller"]["ros__parameters"]
    assert fsmc["kp"] == pd["kp"] and fsmc["kv"] == pd["kv"]
    fs = simulate(registry.build("pd_fsmc", {**registry.defaults("pd_fsmc"), **fsmc}), ref,
                  duration=s.duration, delay_periods=0)
    w = trace.t >= 2.0
    rms = [np.mean(np.sqrt(np.mean((t.q_ref - t.q)[w] ** 2, axis=0)) / ref.amplitude * 100) for t in (trace, fs)]
    assert rms[1] < 0.5 * rms[0], rms


def test_a_loop_the_papers_pd_cannot_hold_ends_with_one_line_and_exit_2(tmp_path, capsys):
    from contibot_analysis.calibrate import main
    assert main(["--out", str(tmp_path), "--rate", "200", "--delay", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("calibrate: cannot calibrate for 200 Hz with 1 period(s) of delay"), err
    assert "frontier" in err[0] and not list(tmp_path.iterdir())


@pytest.mark.parametrize("args, says", [
    (["--rate", "300"], "--rate must be a rate from 50 to 1000 Hz whose period is a whole number"),
    (["--rate", "0"], "--rate must be"),
    (["--rate", "0.001"], "--rate must be"),
    (["--rate", "1e3"], "--rate must be"),
    (["--delay", "0"], "--rate or --delay needs --out"),
    (["--delay", "-1"], "--delay must be a whole number of periods from 0 to 50"),
    (["--delay", "51"], "--delay must be"),
    (["--rate"], "--rate needs a rate"),
])
def test_calibrate_sh_refuses_a_bad_loop_before_it_sets_up(args, says):
    import subprocess
    script = SRC.parents[1] / "scripts" / "calibrate.sh"
    done = subprocess.run([str(script), *args], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and says in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_no_noise_hold_reaches_the_papers_22_percent_and_a_reachable_target_is_found():
    """PD's disturbed start-up overshoot (additive noise, level 0.4) grows with the hold
    time and levels off below the paper's 22 %: the default hold stays and the log says
    why. A target inside the curve is found by the bisection, within its tolerance."""
    from dataclasses import replace

    from contibot_analysis.calibrate import hold_search
    from contibot_control.pd import DEFAULT_KP, DEFAULT_KV
    from contibot_model.disturbance import DEFAULT_SAMPLE_TIME
    s = replace(Settings(), duration=2.5, noise_seeds=(1, 2), hold_times=(0.002, 0.02, 0.2, 0.5))
    log: list[str] = []
    hold, record = hold_search(np.array(DEFAULT_KP), np.array(DEFAULT_KV), list(DEFAULT_SIGMA), s, log)
    curve = [c["overshoot_pct"] for c in record["curve"]]
    assert hold == DEFAULT_SAMPLE_TIME and not record["reached"], record
    assert curve == sorted(curve) and 7.8 < curve[0] and curve[-1] < 22.0 - s.disturbed_tolerance_pct, curve
    assert "none reaches the paper's 22 %" in log[0] and "The plant's default 0.01 s stays" in log[0]
    middle = 0.5 * (curve[0] + curve[1])
    hold, record = hold_search(np.array(DEFAULT_KP), np.array(DEFAULT_KV), list(DEFAULT_SIGMA),
                               replace(s, disturbed_overshoot_pct=middle, disturbed_tolerance_pct=0.05), log)
    found = min(record["curve"], key=lambda c: abs(c["hold_time"] - hold))     # (hold: rounded to 1 us)
    assert record["reached"] and 0.002 < hold < 0.02 and abs(found["overshoot_pct"] - middle) <= 0.05, record


def test_a_hold_at_which_pd_faults_is_no_candidate_and_has_no_infinite_mean():
    """Noise strong enough to throw the arm out of its range: every hold is reported as
    faulted (no mean, strict JSON), none is chosen, and the log says so."""
    import json
    from dataclasses import replace

    from contibot_analysis.calibrate import hold_search
    from contibot_control.pd import DEFAULT_KP, DEFAULT_KV
    from contibot_model.disturbance import DEFAULT_SAMPLE_TIME
    s = replace(Settings(), duration=1.5, level=200.0, noise_seeds=(1,), hold_times=(0.05, 0.2))
    log: list[str] = []
    hold, record = hold_search(np.array(DEFAULT_KP), np.array(DEFAULT_KV), list(DEFAULT_SIGMA), s, log)
    assert hold == DEFAULT_SAMPLE_TIME and not record["reached"], record
    assert all(c["overshoot_pct"] is None and c["faulted_seeds"] == 1 for c in record["curve"]), record
    json.dumps(record, allow_nan=False)
    assert "faulted (1 seed(s))" in log[0] and "faults with this noise at every hold" in log[0], log
