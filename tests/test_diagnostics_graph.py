"""/diagnostics from the plant, the manager and the recorder, as robot monitors read it."""
from __future__ import annotations

import signal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from graph import wait_for


def latest(box, name):
    for _, msg in reversed(box):
        for status in msg.status:
            if status.name == name:
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


def test_plant_manager_and_recorder_report_their_health(procs, probe, tmp_path):
    box = probe.collect(DiagnosticArray, "/diagnostics", qos=100)
    # Lockstep: in realtime a busy machine can delay the forces until the arm leaves its
    # range (a plant fault, which stops the states the manager's fallback is driven by).
    pd = procs.start_robot(("pd", "smc"), {
        "plant": {"publish_rate": 200.0, "mode": "lockstep", "start_paused": True},
        "controller_manager": {"active_controller": "pd", "fallback_controller": "smc"}})["pd_controller"]
    procs.start("contibot_bag", "recorder", {"output": str(tmp_path / "bag")})
    # Time starts once both controllers listen (as launch.sh does): a state the active
    # controller cannot answer yet would make the manager fall back, which is not this test.
    listeners = {"pd_controller", "smc_controller", "controller_manager"}
    wait_for(lambda: listeners <= set(probe.subscriber_nodes("/joint_states")), 60,
             "the controllers and the manager to subscribe to /joint_states")
    assert probe.trigger("/plant/resume").success
    wait_for(lambda: all(latest(box, n)[0] is not None for n in ("/plant", "/controller_manager", "/recorder")),
             60, "a diagnostic status from the plant, the manager and the recorder")
    wait_for(lambda: int(latest(box, "/recorder")[1].get("messages_written", "0")) > 100, 30,
             "the recorder to report written messages")
    plant, values = latest(box, "/plant")
    assert plant.hardware_id == "contibot", plant
    assert plant.level == DiagnosticStatus.OK, plant
    assert values["mode"] == "lockstep" and float(values["rate_target_hz"]) == 200.0
    assert {"late_cycles", "refused_commands", "clamped_commands", "command_timeouts", "fault"} <= set(values)
    # two of the four controllers were never started: degraded, not failed
    wait_for(lambda: latest(box, "/controller_manager")[1].get("silent_controllers") == "pd_fsmc, ctc", 30,
             "the manager to report exactly the two controllers never started as silent")
    manager, values = latest(box, "/controller_manager")
    assert manager.level == DiagnosticStatus.WARN, manager
    assert values["active_controller"] == "pd" and values["silent_controllers"] == "pd_fsmc, ctc"
    recorder, values = latest(box, "/recorder")
    assert recorder.level == DiagnosticStatus.OK and values["messages_lost"] == "0", recorder
    assert values["current_file"] == "bag_0.mcap"

    # The active controller dies: the manager falls back and says so.
    procs.stop(pd, sig=signal.SIGKILL)

    def fell_back():
        status, v = latest(box, "/controller_manager")
        return v.get("active_controller") == "smc" and v.get("fallbacks") == "1"
    wait_for(fell_back, 30, "the manager's diagnostics to report the fallback to smc")
    manager, values = latest(box, "/controller_manager")
    assert manager.level == DiagnosticStatus.WARN and "1 fallback(s)" in manager.message
    assert values["last_switch"].startswith("pd -> smc (fallback)")
    wait_for(lambda: "pd" in latest(box, "/controller_manager")[1]["silent_controllers"].split(", "), 15,
             "the killed controller to be reported silent")
