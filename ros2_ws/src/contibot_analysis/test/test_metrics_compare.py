"""The comparison end to end on bags written as the recorder writes them; bad bags."""
import json
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from contibot_analysis.compare import main as compare_main
from contibot_bag.bag import BagWriter
from contibot_common.conversions import forces_msg, joint_state_msg, reference_msg, time_to_msg
from contibot_model.dynamics import JOINT_NAMES, ContinuumParams, rest_state
from contibot_msgs.msg import ControllerSwitch

AMP = np.array([0.02] * 3 + [0.2] * 3)


def write_run(folder, controller, offset, disturbance=0.0, amp=AMP, namespaces=("",), forces=None):
    """A bag as the recorder writes it: q = reference + offset (per joint), known forces.

    The reference is c + amp cos(pi t) (0.5 Hz, starting at its maximum), with its
    acceleration; every namespace gets the same run."""
    writer = BagWriter(folder)
    for ns in namespaces:
        for topic, kind in (("/joint_states", "sensor_msgs/msg/JointState"),
                            ("/reference", "contibot_msgs/msg/Reference"),
                            ("/actuator_forces", "contibot_msgs/msg/ActuatorForces"),
                            ("/controller_switch", "contibot_msgs/msg/ControllerSwitch")):
            writer.add_topic(ns + topic, kind, "")
    center = rest_state(ContinuumParams())
    switch = ControllerSwitch(active=controller, previous="", reason="startup")
    for ns in namespaces:
        writer.write(ns + "/controller_switch", serialize_message(switch), 1, 1)
    u = [1.0] * 6 if forces is None else list(forces)
    for k in range(2000):                      # 4 s at 500 Hz
        tk = k * 0.002
        r = center + amp * np.cos(np.pi * tk)
        acc = -np.pi ** 2 * amp * np.cos(np.pi * tk)
        ns_time = int(round(tk * 1e9)) + 10
        for ns in namespaces:
            writer.write(ns + "/joint_states", serialize_message(
                joint_state_msg(tk, r + offset * amp, [0.0] * 6, [0.0] * 6)), ns_time, ns_time)
            writer.write(ns + "/reference", serialize_message(reference_msg(tk, r, [0.0] * 6, acc)),
                         ns_time, ns_time)
            writer.write(ns + "/actuator_forces", serialize_message(forces_msg(u, time_to_msg(tk))),
                         ns_time, ns_time)
    writer.close()
    (folder / "run.yaml").write_text(f"controller: {controller}\ndisturbance: {disturbance}\n")


def test_comparison_end_to_end(tmp_path):
    write_run(tmp_path / "a", "pd", 0.1)
    write_run(tmp_path / "b", "pd_fsmc", 0.02, forces=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    out = tmp_path / "out"
    assert compare_main(["--out", str(out), str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    cases = json.loads((out / "metrics.json").read_text())
    assert [c["controller"] for c in cases] == ["pd", "pd_fsmc"]
    for case in cases:
        offset = 0.1 if case["controller"] == "pd" else 0.02
        assert case["fit"]["frequency"] == pytest.approx(0.5, rel=1e-9)
        np.testing.assert_allclose(case["fit"]["amplitude"], AMP, rtol=1e-9)
        assert len(case["joints"]) == 6 and len(case["actuators"]) == 6
        for row in case["joints"]:
            amp = 0.02 if row["joint"].startswith("s") else 0.2
            assert row["rms_error"] == pytest.approx(offset * amp, rel=1e-6)
            assert row["rms_error_pct"] == pytest.approx(100 * offset, rel=1e-6)
            assert row["overshoot_startup_pct"] == pytest.approx(100 * offset, rel=1e-6)
            # W = [2, 4) holds one whole half period, around the minimum at t = 3, where a
            # response offset upwards stays inside: no steady overshoot.
            assert row["overshoot_steady_pct"] == pytest.approx(0.0, abs=1e-9)
        assert case["summary"]["window"] == pytest.approx([2.0, 3.998])
    # Forces per actuator, each from its own column (F11 F21 F12 F22 F13 F23), none repeated.
    assert [r["effort"] for r in cases[1]["actuators"]] == pytest.approx([1, 2, 3, 4, 5, 6])
    assert all(r["chattering_tv"] == 0.0 for r in cases[1]["actuators"])
    text = (out / "report.md").read_text()
    for section in ("## Claims of the paper", "## Runs: analysed window", "## Definitions",
                    "fig6_no_disturbance.png", "start-up overshoot"):
        assert section in text
    assert (out / "fig6_no_disturbance.png").stat().st_size > 1000


def test_amplitude_comes_from_the_run_not_from_code_defaults(tmp_path):
    amp = np.array([0.01, 0.03, 0.02, 0.1, 0.05, 0.3])
    write_run(tmp_path / "a", "pd", 0.1, amp=amp)
    assert compare_main(["--out", str(tmp_path / "out"), str(tmp_path / "a")]) == 0
    case = json.loads((tmp_path / "out" / "metrics.json").read_text())[0]
    np.testing.assert_allclose(case["fit"]["amplitude"], amp, rtol=1e-9)
    assert case["summary"]["rms_error_pct"] == pytest.approx(10.0, rel=1e-6)
    assert case["summary"]["overshoot_startup_pct"] == pytest.approx(10.0, rel=1e-6)


def test_one_run_per_robot_namespace(tmp_path):
    write_run(tmp_path / "k", "pd", 0.05, namespaces=("/robot1", "/robot2"))
    assert compare_main(["--out", str(tmp_path / "out"), str(tmp_path / "k")]) == 0
    cases = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert [c["namespace"] for c in cases] == ["/robot1", "/robot2"]
    for case in cases:   # each robot's samples once: not both robots' messages mixed
        assert case["span"] == pytest.approx([0.0, 3.998])
        assert case["summary"]["rms_error_pct"] == pytest.approx(5.0, rel=1e-6)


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
    assert rows and rows[0]["joints"][0]["rms_error"] == pytest.approx(0.1 * 0.02, rel=1e-6)
    assert JOINT_NAMES[0] == rows[0]["joints"][0]["joint"]
    assert not rows[0]["complete"]       # no metadata.yaml: the report says which part it covers
    assert "recovered bag" in (tmp_path / "out" / "report.md").read_text()


def test_figures_drawn_side_by_side_are_the_same_files(tmp_path):
    """--jobs 2 (run.sh) draws the figures in two processes: the same bytes as one."""
    write_run(tmp_path / "a", "smc", 0.1)
    write_run(tmp_path / "b", "pd_fsmc", 0.02, forces=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    outs = {}
    for jobs in (1, 2):
        out = outs[jobs] = tmp_path / f"out{jobs}"
        assert compare_main(["--jobs", str(jobs), "--out", str(out), str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    pngs = sorted(p.name for p in outs[1].glob("*.png"))
    assert len(pngs) >= 4 and pngs == sorted(p.name for p in outs[2].glob("*.png"))
    for name in pngs:
        assert (outs[1] / name).read_bytes() == (outs[2] / name).read_bytes(), name
    assert (outs[1] / "report.md").read_text() == (outs[2] / "report.md").read_text().replace("out2", "out1")
    with pytest.raises(SystemExit):
        compare_main(["--jobs", "0", "--out", str(tmp_path / "x"), str(tmp_path / "a")])


def test_tables_read_none_for_an_undisturbed_run_and_the_seed_as_an_integer(tmp_path):
    """As run.sh writes them: every run says its mode and seed, an undisturbed one too."""
    for name, dist in (("calm", 0.0), ("noisy", 0.4)):
        write_run(tmp_path / name, "pd", 0.1, disturbance=dist)
        (tmp_path / name / "run.yaml").write_text(
            f"controller: pd\ndisturbance: {dist}\ndisturbance_mode: additive\nseed: 1\n")
    out = tmp_path / "out"
    assert compare_main(["--out", str(out), str(tmp_path / "calm"), str(tmp_path / "noisy")]) == 0
    rows = [line.split(" | ") for line in (out / "report.md").read_text().splitlines()]
    runs = {r[0].lstrip("| "): r for r in rows if r[0] in ("| calm", "| noisy")}
    assert runs["calm"][2:4] == ["none", "-"]
    assert runs["noisy"][2:4] == ["0.4 additive", "1"]
    headline = [r for r in rows if r[0] == "| pd" and len(r) == 11]
    assert [r[1] for r in headline] == ["none", "0.4 additive"]
    assert json.loads((out / "metrics.json").read_text())[1]["seed"] == 1
