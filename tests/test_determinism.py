"""Lockstep runs repeat bit for bit, also on a busy machine."""
import os
import subprocess
import sys

from contibot_bag.bag import iter_records
from graph import ROOT

HOG = "import time\nend = time.monotonic() + 60\nwhile time.monotonic() < end: pass\n"


def run(bag, logs, *extra):
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--mode", "lockstep", "--controller", "pd_fsmc",
                           "--disturbance", "0.4", "--sim-duration", "1.0", "--record", str(bag),
                           "--logs", str(logs), *extra], capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stdout + done.stderr
    # No silent fallback to timeouts: every period was answered.
    assert ", lockstep timeouts 0," in done.stdout, done.stdout
    # A state the plant sent again (no answer within lockstep_resend: a busy machine) is
    # in the bag twice, byte for byte: one sample, as compare counts it.
    return list(dict.fromkeys(m.data for _, c, m in iter_records(bag) if c.topic == "/joint_states"))


def test_same_lockstep_run_twice_gives_identical_joint_states(tmp_path):
    quiet = run(tmp_path / "quiet", tmp_path / "logs-quiet")
    # The second time with every core kept busy by processes of this test.
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(os.cpu_count() or 2)]
    try:
        busy = run(tmp_path / "busy", tmp_path / "logs-busy")
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert len(quiet) == len(busy) == 501      # t = 0 .. 1 s at 500 Hz, from t = 0 on
    assert quiet == busy                       # serialized payloads, byte for byte


def test_composed_robot_gives_the_same_run_as_separate_processes(tmp_path):
    """launch.sh --composed: the robot's seven nodes in one process, same names and topics,
    the same lockstep run byte for byte."""
    separate = run(tmp_path / "separate", tmp_path / "logs-separate")
    composed = run(tmp_path / "composed", tmp_path / "logs-composed", "--composed")
    assert (tmp_path / "logs-composed" / "robot.log").exists()
    assert not (tmp_path / "logs-composed" / "plant.log").exists()     # no separate plant process
    assert len(separate) == len(composed) == 501
    assert separate == composed


def test_composed_robot_with_only_its_controller_gives_the_same_run(tmp_path):
    """launch.sh --composed --controllers pd_fsmc (how run.sh runs the paper's cases): the
    standby controllers do not change the active one's run, byte for byte; the bag has only
    the started controller's topics."""
    full = run(tmp_path / "full", tmp_path / "logs-full")
    alone = run(tmp_path / "alone", tmp_path / "logs-alone", "--composed", "--controllers", "pd_fsmc")
    assert len(full) == len(alone) == 501
    assert full == alone
    topics = {c.topic for _, c, _ in iter_records(tmp_path / "alone")}
    assert "/pd_fsmc_controller/actuator_forces" in topics
    assert not any(t.startswith(("/pd_controller", "/smc_controller", "/ctc_controller")) for t in topics), topics


def test_robot_executable_checks_its_controllers_argument():
    exe = ROOT / "ros2_ws" / "install" / "contibot_bringup" / "lib" / "contibot_bringup" / "robot"
    for bad in (["--controllers", "pd,nope"], ["--controllers"], ["--other", "pd"]):
        done = subprocess.run([str(exe), *bad, "--ros-args"], capture_output=True, text=True, timeout=60)
        assert done.returncode == 2, (bad, done.stdout, done.stderr)
        assert "expected '--controllers NAMES'" in done.stderr and done.stderr.count("\n") == 1, done.stderr
