"""Metrics against answers worked out by hand; the comparison end to end; bad bags."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from contibot_msgs.msg import ControllerSwitch
from contibot_bag.bag import BagWriter
from contibot_analysis.compare import main as compare_main
from contibot_common.conversions import forces_msg, joint_state_msg, reference_msg, time_to_msg
from contibot_sim.dynamics import JOINT_NAMES, ContinuumParams, rest_state
from contibot_analysis.metrics import joint_metrics, overshoot_pct, settling_time

A, C, T = 0.2, 0.1, 2.0          # amplitude, centre, period of the test sine
t = np.arange(0.0, 4.0005, 0.001)   # through t = 4 s: two whole half periods after 2 s
ref = C + A * np.sin(2 * np.pi * t / T)


def test_constant_offset_by_hand():
    q = ref + 0.1 * A                       # 10 % of the amplitude above the reference
    u = np.where(np.arange(len(t)) % 2, -1.0, 1.0)   # alternates: |du| = 2 every sample
    m = joint_metrics(t, q, ref, u, C, A, T, start=2.0)
    assert m["overshoot_pct"] == pytest.approx(10.0, abs=1e-6)
    assert m["rms_error"] == pytest.approx(0.1 * A)
    assert m["max_abs_error"] == pytest.approx(0.1 * A)
    assert m["iae"] == pytest.approx(0.1 * A * (t[-1] - 2.0), rel=1e-9)
    assert m["effort"] == pytest.approx(1.0)
    assert m["chattering"] == pytest.approx(2.0 * (len(t) - 1) / (t[-1] - t[0]))


def test_lagging_and_undershooting_responses_have_no_overshoot():
    lagging = C + A * np.sin(2 * np.pi * (t - 0.1) / T)
    assert overshoot_pct(t, lagging, ref, C, A, T, 2.0) == pytest.approx(0.0, abs=1e-9)
    assert overshoot_pct(t, C + 0.8 * (ref - C), ref, C, A, T, 2.0) == 0.0
    # 5 % beyond the negative peaks only: counted on that side as well.
    dip = ref - 0.05 * A * (ref < C)
    assert overshoot_pct(t, dip, ref, C, A, T, 2.0) == pytest.approx(5.0, abs=1e-6)


def test_settling_time_by_hand():
    e = A * np.exp(-t)
    # |e| <= 5 % of A from t = ln 20 on
    assert settling_time(t, e, 0.05 * A) == pytest.approx(math.log(20.0), abs=1e-3)
    assert settling_time(t, np.full_like(t, A), 0.05 * A) == math.inf


def write_run(folder, controller, offset, disturbance=0.0):
    """A bag as the recorder writes it: q = reference + offset (per joint), known forces."""
    writer = BagWriter(folder)
    for topic, kind in (("/joint_states", "sensor_msgs/msg/JointState"), ("/reference", "contibot_msgs/msg/Reference"),
                        ("/actuator_forces", "contibot_msgs/msg/ActuatorForces"),
                        ("/controller_switch", "contibot_msgs/msg/ControllerSwitch")):
        writer.add_topic(topic, kind, "")
    center = rest_state(ContinuumParams())
    amp = np.array([0.02] * 3 + [0.2] * 3)
    switch = ControllerSwitch(active=controller, previous="", reason="startup")
    writer.write("/controller_switch", serialize_message(switch), 1, 1)
    for k in range(0, 2000):                      # 4 s at 500 Hz
        tk = k * 0.002
        r = center + amp * np.sin(np.pi * tk)
        ns = int(round(tk * 1e9)) + 10
        writer.write("/joint_states", serialize_message(joint_state_msg(tk, r + offset * amp, [0.0] * 6, [0.0] * 6)), ns, ns)
        writer.write("/reference", serialize_message(reference_msg(tk, r, [0.0] * 6, [0.0] * 6)), ns, ns)
        writer.write("/actuator_forces", serialize_message(forces_msg([1.0] * 6, time_to_msg(tk))), ns, ns)
    writer.close()
    (folder / "run.yaml").write_text(f"controller: {controller}\ndisturbance: {disturbance}\n")


def test_comparison_end_to_end(tmp_path):
    write_run(tmp_path / "a", "pd", 0.1)
    write_run(tmp_path / "b", "pd_fsmc", 0.02)
    out = tmp_path / "out"
    assert compare_main(["--out", str(out), str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    rows = json.loads((out / "metrics.json").read_text())
    assert len(rows) == 12
    for row in rows:
        assert {"controller", "disturbance", "joint", "overshoot_pct", "rms_error", "max_abs_error",
                "chattering"} <= set(row)
        offset = 0.1 if row["controller"] == "pd" else 0.02
        amp = 0.02 if row["joint"].startswith("s") else 0.2
        assert row["rms_error"] == pytest.approx(offset * amp, rel=1e-6)
        assert row["overshoot_pct"] == pytest.approx(100 * offset, abs=0.5)
        assert row["chattering"] == 0.0
    text = (out / "report.md").read_text()
    for section in ("## Paper vs contibot", "## Findings", "## Definitions", "fig6_no_disturbance.png"):
        assert section in text
    assert (out / "fig6_no_disturbance.png").stat().st_size > 1000


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "contibot_analysis.compare", *map(str, args)],
                          capture_output=True, text=True)


@pytest.mark.parametrize("case", ["missing", "empty", "corrupt", "no_forces", "truncated"])
def test_bad_bags_give_one_line_and_exit_1(tmp_path, case):
    bag = tmp_path / "bag"
    if case == "empty":
        bag.mkdir()
        (bag / "bag_0.mcap").write_bytes(b"")
    elif case == "corrupt":
        bag.mkdir()
        (bag / "bag_0.mcap").write_bytes(np.random.default_rng(1).bytes(5000))
    elif case == "no_forces":
        writer = BagWriter(bag)
        writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
        writer.write("/joint_states", serialize_message(joint_state_msg(0.0, [0.3] * 6, [0] * 6, [0] * 6)), 1, 1)
        writer.close()
    elif case == "truncated":
        write_run(tmp_path / "full", "pd", 0.1)
        data = (tmp_path / "full" / "full_0.mcap").read_bytes()
        bag.mkdir()
        (bag / "bag_0.mcap").write_bytes(data[:40])
    done = run_cli("--out", tmp_path / "out", bag)
    assert done.returncode == 1, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("compare: ") and "Traceback" not in done.stderr, done.stderr


def test_half_written_bag_still_yields_its_data(tmp_path):
    write_run(tmp_path / "full", "pd", 0.1)
    data = (tmp_path / "full" / "full_0.mcap").read_bytes()
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "cut_0.mcap").write_bytes(data[: len(data) * 2 // 3])   # a killed recorder
    (tmp_path / "cut" / "run.yaml").write_text("controller: pd\ndisturbance: 0.0\n")
    done = run_cli("--out", tmp_path / "out", tmp_path / "cut")
    assert done.returncode == 0, done.stderr
    rows = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rows and rows[0]["rms_error"] == pytest.approx(0.1 * 0.02, rel=1e-6)
    assert JOINT_NAMES[0] == rows[0]["joint"]
