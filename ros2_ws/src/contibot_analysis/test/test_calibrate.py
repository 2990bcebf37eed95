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
from contibot_sim.disturbance import DEFAULT_SIGMA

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
    params, record = calibrate(Settings())
    assert params == yaml.safe_load(CALIBRATED.read_text())
    assert record["result_hash"] in CALIBRATED.read_text()
