"""Controllers and the controller manager closing the loop with the plant over DDS."""
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rcl_interfaces.srv import GetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from contibot_bringup.robot_graph import controller_name
from contibot_common.conversions import (
    forces_from_msg,
    forces_msg,
    joint_state_arrays,
    joint_state_msg,
    stamp_key,
    time_from_msg,
    time_to_msg,
)
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from contibot_model.actuators import ActuatorSettings
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_msgs.msg import ActuatorForces, ControllerSwitch, PlantStatus
from contibot_msgs.msg import Reference as Reference_msg
from graph import call, set_parameters, wait_for

PERIOD = 0.002
PERIOD_NS = 2_000_000


def latest_key(box) -> int:
    return stamp_key(box[-1][1].header.stamp) if box else -1


def start_graph(procs, probe, active="pd", laws=("pd", "smc", "pd_fsmc"), fallback="pd",
                plant=None, blend_time=0.05, manager=None, standby="cold"):
    """Lockstep plant, reference, the given controllers (``standby`` cold: as ros2_control,
    a controller not active does no work; hot: it answers every state) and the manager;
    the plant is resumed once the probe knows the publishers of every topic it collects."""
    started = procs.start_robot(laws, {
        "plant": {"mode": "lockstep", "start_paused": True, **(plant or {})},
        "controller": {"standby": standby},
        "controller_manager": {"active_controller": active, "fallback_controller": fallback,
                               "blend_time": blend_time, **(manager or {})}})
    controllers = {law: started[controller_name(law)] for law in laws}
    probe.wait_discovered()
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
    return controllers


def by_stamp(box):
    return {stamp_key(m.header.stamp): m for _, m in box}


def assert_from(relayed, box):
    """Each relayed command equals the source's for its stamp (the probe, matched late
    or briefly stalled, may have missed a few of the source's messages)."""
    last = max(stamp_key(m.header.stamp) for m in relayed)
    wait_for(lambda: latest_key(box) >= last, 30, "the source's messages")
    source = by_stamp(box)
    found = [m for m in relayed if stamp_key(m.header.stamp) in source]
    assert len(found) >= 0.8 * len(relayed), (len(found), len(relayed))
    for m in found:
        assert forces_from_msg(m) == forces_from_msg(source[stamp_key(m.header.stamp)])


def assert_equals_offline(states, trace) -> None:
    """The lockstep states the probe saw equal the offline trace's at the same stamps, to
    1e-9, for at least 90 % of the trace (the probe may match the plant a few states after
    the controllers do)."""
    got = {stamp_key(m.header.stamp): joint_state_arrays(m) for _, m in states}
    compared = 0
    for t, q, q_dot in zip(trace.t, trace.q, trace.q_dot):
        if round(t * 1e9) in got:
            np.testing.assert_allclose(got[round(t * 1e9)][0], q, rtol=0, atol=1e-9)
            np.testing.assert_allclose(got[round(t * 1e9)][1], q_dot, rtol=0, atol=1e-9)
            compared += 1
    assert compared > 0.9 * len(trace.t), compared


@pytest.mark.parametrize("max_force", [200.0, 4.0])
def test_closed_loop_tracks_and_matches_the_offline_loop(procs, probe, max_force):
    """max_force 4 N: most commands are clamped, and offline still equals lockstep."""
    states = probe.collect(JointState, "joint_states", qos=1000)
    status = probe.collect(PlantStatus, "status")
    start_graph(procs, probe, active="pd_fsmc", laws=("pd_fsmc",), fallback="pd_fsmc",
                plant={"max_force": max_force})
    wait_for(lambda: len(states) > 751, 60, "1.5 s of lockstep states")
    # The same law and reference offline: lockstep over DDS must give the same states.
    trace = simulate(build("pd_fsmc", defaults("pd_fsmc")), Reference(), duration=1.5,
                     max_force=max_force)
    assert_equals_offline(states, trace)
    clamped = np.any(np.abs(trace.u) > max_force, axis=1).sum()
    wait_for(lambda: status and status[-1][1].sim_time > 1.0, 10, "plant status")
    assert status[-1][1].lockstep_timeouts == 0
    if max_force < 200.0:
        assert clamped > 100 and status[-1][1].clamped_commands > 100, clamped
        return
    assert clamped == 0
    late = trace.t >= 0.75
    rms = np.sqrt(np.mean((trace.q_ref[late] - trace.q[late]) ** 2, axis=0))
    amplitude = np.ptp(trace.q_ref, axis=0)
    print(f"pd_fsmc RMS error over 0.75..1.5 s: {rms}")
    assert np.all(rms < 0.1 * amplitude + 1e-4), rms


def test_lockstep_actuation_delay_equals_the_offline_loop_and_is_measured(procs, probe):
    """actuation_delay 2: the lockstep states equal the offline loop's with delay_periods 2
    (to 1e-9, as without delay), PlantStatus says every applied command was 2 periods old, and a delay that
    is negative, not whole or beyond the bound is refused naming the parameter."""
    states = probe.collect(JointState, "joint_states", qos=1000)
    status = probe.collect(PlantStatus, "status")
    start_graph(procs, probe, active="smc", laws=("smc",), fallback="smc",
                plant={"actuation_delay": 2})
    wait_for(lambda: len(states) > 501, 60, "1 s of lockstep states")
    trace = simulate(build("smc", defaults("smc")), Reference(), duration=1.0, delay_periods=2)
    assert_equals_offline(states, trace)
    # ... and not the undelayed loop's
    undelayed = simulate(build("smc", defaults("smc")), Reference(), duration=1.0, delay_periods=0)
    assert np.max(np.abs(undelayed.q[-1] - trace.q[-1])) > 1e-6
    wait_for(lambda: status and status[-1][1].sim_time > 0.5, 10, "plant status")
    last = status[-1][1]
    assert last.actuation_delay == 2
    assert last.command_age_p50 == last.command_age_p99 == last.command_age_max == 2.0, last
    for bad in (-1, 1.5, 51, "one"):
        result = set_parameters(probe, "plant", actuation_delay=bad)[0]
        assert not result.successful and "actuation_delay" in result.reason, (bad, result.reason)
    assert probe.get_parameters("plant", ["actuation_delay"]) == {"actuation_delay": 2}


ACTUATORS = {"actuator_time_constant": 0.01, "actuator_rate_limit": 4000.0, "actuator_saturation": 60.0,
             "actuator_dead_band": 0.05}


def test_lockstep_with_the_actuator_model_equals_the_offline_loop(procs, probe):
    """The actuators on (lag, rate limit, saturation, dead band): the lockstep states equal
    the offline loop's with the same settings to 1e-9, and not the ideal loop's; the
    plant publishes the forces it applied, as the offline model computes them."""
    states = probe.collect(JointState, "joint_states", qos=1000)
    applied = probe.collect(ActuatorForces, "applied_forces", qos=1000)
    start_graph(procs, probe, active="smc", laws=("smc",), fallback="smc", plant=ACTUATORS)
    wait_for(lambda: len(states) > 501, 60, "1 s of lockstep states")
    settings = ActuatorSettings(**{k.removeprefix("actuator_"): v for k, v in ACTUATORS.items()})
    trace = simulate(build("smc", defaults("smc")), Reference(), duration=1.0, actuators=settings)
    assert_equals_offline(states, trace)
    ideal = simulate(build("smc", defaults("smc")), Reference(), duration=1.0)
    assert np.max(np.abs(ideal.q[-1] - trace.q[-1])) > 1e-6
    # The applied forces: never beyond the saturation, and lagging (not the command's steps).
    forces = np.array([forces_from_msg(m) for _, m in applied])
    assert len(forces) > 400 and np.max(np.abs(forces)) <= 60.0
    assert np.max(np.abs(np.diff(forces, axis=0))) <= 4000.0 * 0.002 + 1e-9


@pytest.mark.parametrize("params, words", [
    ({"actuator_dead_band": 5.0, "actuator_saturation": 5.0}, "actuator_dead_band (5 N) must be below"),
    ({"actuator_time_constant": -1.0}, "actuator_time_constant"),
])
def test_actuator_settings_that_make_no_actuator_end_the_plant_at_start_up(procs, params, words):
    plant = procs.start("contibot_sim", "plant", {"mode": "lockstep", **params})
    assert plant.wait(30) == 2
    assert words in procs.log(plant), procs.log(plant)[-800:]


def test_runtime_switch_through_set_parameters(procs, probe):
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    smc = probe.collect(ActuatorForces, "smc_controller/actuator_forces", qos=1000)
    pd = probe.collect(ActuatorForces, "pd_controller/actuator_forces", qos=1000)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    start_graph(procs, probe, active="pd", laws=("pd", "smc"), blend_time=0.0)   # a hard switch
    wait_for(lambda: len(relayed) > 200 and len(pd) > 200, 60, "the loop under pd")
    assert not smc, "a cold standby published"
    result = set_parameters(probe, "controller_manager", active_controller="smc")[0]
    assert result.successful, result.reason
    wait_for(lambda: any(m.active == "smc" for _, m in switches), 10, "the switch message")
    switch = next(m for _, m in switches if m.active == "smc")
    t_switch = stamp_key(switch.header.stamp)
    # (The probe may lag the loop: wait for the stamps, not for a count.)
    wait_for(lambda: latest_key(relayed) > t_switch + 100 * PERIOD_NS, 30, "the loop under smc")
    after = [m for _, m in relayed if stamp_key(m.header.stamp) >= t_switch + 2 * PERIOD_NS]
    before = [m for _, m in relayed if stamp_key(m.header.stamp) < t_switch]
    assert after and before, (t_switch, [stamp_key(m.header.stamp) for _, m in relayed][-5:])
    # Every relayed message from the switch on is smc's, before it pd's: the cold standby,
    # activated, answered from the newest state the manager had seen (lockstep waited for
    # it; an answer to a state pd had answered already is not relayed).
    first = stamp_key(smc[0][1].header.stamp)
    assert t_switch - 2 * PERIOD_NS <= first <= t_switch, (first, t_switch)
    assert_from([m for _, m in relayed if stamp_key(m.header.stamp) >= t_switch], smc)
    keys = sorted({stamp_key(m.header.stamp) for _, m in relayed})
    around = [k for k in keys if t_switch - 20 * PERIOD_NS <= k <= t_switch + 20 * PERIOD_NS]
    assert around == list(range(around[0], around[-1] + 1, PERIOD_NS)), "a period without a command"
    # pd, deactivated, stops answering (at most the states it took before it heard).
    wait_for(lambda: latest_key(relayed) > t_switch + 200 * PERIOD_NS, 30, "the loop under smc")
    assert latest_key(pd) < t_switch + 20 * PERIOD_NS, (latest_key(pd), t_switch)
    assert_from(before[-50:], pd)
    # One command per state: one controller in charge at a time. (A state the plant sent
    # again gets the same command again: the same forces, never a second controller's.)
    per_key = {}
    for _, m in relayed:
        per_key.setdefault(stamp_key(m.header.stamp), set()).add(tuple(forces_from_msg(m)))
    assert all(len(v) == 1 for v in per_key.values())
    print(f"hard switch pd -> smc at t={time_from_msg(switch.header.stamp):.3f} s, "
          f"force jump {switch.force_jump:.3f} N")
    assert switch.blend_time == 0.0 and np.isfinite(switch.force_gap) and np.isfinite(switch.force_jump)


def test_scheduled_switch_lands_on_the_state_of_its_time(procs, probe):
    """A switch scheduled at robot time T (at start, from a parameters file's values, and at
    runtime) lands on the state stamped T, every core kept busy; a time already passed is
    refused and nothing is scheduled."""
    from test_launch_graph import Hogs
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    smc = probe.collect(ActuatorForces, "smc_controller/actuator_forces", qos=1000)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    hogs = Hogs(seconds=120)
    try:
        start_graph(procs, probe, active="pd", laws=("pd", "smc"), blend_time=0.0,
                    manager={"scheduled_controller": "smc", "scheduled_time": 0.5})
        wait_for(lambda: any(m.reason == "scheduled" for _, m in switches), 60, "the scheduled switch")
        first = next(m for _, m in switches if m.reason == "scheduled")
        assert (first.previous, first.active) == ("pd", "smc")
        assert stamp_key(first.header.stamp) == 500_000_000, time_from_msg(first.header.stamp)
        wait_for(lambda: latest_key(relayed) > 600_000_000, 60, "the loop under smc")
        # From the scheduled state on, every relayed command is smc's (a hard switch).
        assert_from([m for _, m in relayed if stamp_key(m.header.stamp) >= 500_000_000][:50], smc)
        values = probe.get_parameters("controller_manager", ["active_controller", "scheduled_controller"])
        assert values == {"active_controller": "smc", "scheduled_controller": ""}, values
        # The past is refused, naming the parameter and the robot's time.
        result = set_parameters(probe, "controller_manager", scheduled_time=0.1)[0]
        assert result.successful        # no controller scheduled: a time alone schedules nothing
        result = set_parameters(probe, "controller_manager", scheduled_controller="pd")[0]
        assert not result.successful and "scheduled_time 0.1 s has passed" in result.reason, result.reason
        # At runtime, as the README shows: the time first, then the controller (ros_cli
        # param-set, as `ros2 param set` twice), here while the plant is paused.
        assert call(probe, Trigger, "plant/pause", Trigger.Request()).success
        at = 3.0
        assert latest_key(relayed) < 2_000_000_000, latest_key(relayed)
        cli = [sys.executable, "-m", "contibot_common.ros_cli", "--timeout", "30", "param-set",
               "/controller_manager"]
        for name, value in (("scheduled_time", "3.0"), ("scheduled_controller", "pd")):
            done = subprocess.run([*cli, name, value], capture_output=True, text=True, timeout=60)
            assert done.returncode == 0, done.stdout + done.stderr
        assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
        wait_for(lambda: sum(m.reason == "scheduled" for _, m in switches) == 2, 60, "the second switch")
        second = [m for _, m in switches if m.reason == "scheduled"][1]
        assert (second.previous, second.active) == ("smc", "pd")
        assert stamp_key(second.header.stamp) == round(at * 1e9), (at, time_from_msg(second.header.stamp))
    finally:
        hogs.stop()


def test_bad_names_and_gains_are_refused_with_reasons(procs, probe):
    states = probe.collect(JointState, "joint_states")
    start_graph(procs, probe, active="pd", laws=("pd", "smc"))
    wait_for(lambda: len(states) > 20, 60, "the loop")
    for name, words in (("foo", "pd"), ("ctc", "not running")):
        result = set_parameters(probe, "controller_manager", active_controller=name)[0]
        assert not result.successful
        assert words in result.reason, result.reason
    result = set_parameters(probe, "pd_controller", kp=[-1.0] * 6)[0]
    assert not result.successful and "kp" in result.reason, result.reason
    result = set_parameters(probe, "smc_controller", phi=[0.0] * 6)[0]
    assert not result.successful and "phi" in result.reason, result.reason
    request = GetParameters.Request(names=["active_controller"])
    value = call(probe, GetParameters, "controller_manager/get_parameters", request).values[0]
    assert value.string_value == "pd"
    request = GetParameters.Request(names=["kp"])
    value = call(probe, GetParameters, "pd_controller/get_parameters", request).values[0]
    assert list(value.double_array_value) == defaults("pd")["kp"]


def test_killing_the_active_controller_falls_back(procs, probe):
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    pd = probe.collect(ActuatorForces, "pd_controller/actuator_forces", qos=1000)
    status = probe.collect(PlantStatus, "status")
    controllers = start_graph(procs, probe, active="smc", laws=("pd", "smc"), fallback="pd")
    wait_for(lambda: len(relayed) > 200, 60, "the loop under smc")
    procs.stop(controllers["smc"], signal.SIGKILL)
    wait_for(lambda: any(m.reason == "fallback" and m.active == "pd" for _, m in switches), 10,
             "the fallback switch")
    switch = next(m for _, m in switches if m.reason == "fallback")
    t_switch = stamp_key(switch.header.stamp)
    wait_for(lambda: latest_key(relayed) > t_switch + 100 * PERIOD_NS, 30, "the loop under pd")
    after = [m for _, m in relayed if stamp_key(m.header.stamp) > t_switch + 30 * PERIOD_NS]
    assert_from(after, pd)
    print(f"fallback smc -> pd at t={t_switch * 1e-9:.3f} s: outputs {switch.force_gap:.3f} N apart, "
          f"largest step {switch.force_jump:.3f} N")
    wait_for(lambda: len(status) > 1, 10, "plant status")
    assert status[-1][1].running
    # The parameter tells the truth after the fallback (what `ros2 param get` reads).
    request = GetParameters.Request(names=["active_controller"])
    value = call(probe, GetParameters, "controller_manager/get_parameters", request).values[0]
    assert value.string_value == "pd"
    assert status[-1][1].lockstep_timeouts == 0


def test_fallback_within_its_bound_in_realtime(procs, probe):
    """From the last command of the dead controller to the first relayed command of the
    fallback: at most fallback_timeout + 2 periods, measured on the plant's clock (the
    stamps of the relayed commands; realtime, so stamps are wall time)."""
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    smc = probe.collect(ActuatorForces, "smc_controller/actuator_forces", qos=1000)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    period, timeout = 0.01, 0.25
    # Hot standby: what is measured is the manager's decision (relayed at once from the
    # fallback's latest answer); a cold fallback adds its activation, one hop and one update.
    controllers = start_graph(procs, probe, active="smc", laws=("pd", "smc"), fallback="pd",
                              plant={"mode": "realtime", "publish_rate": 1 / period}, standby="hot")
    wait_for(lambda: len(relayed) > 200, 60, "the loop under smc")
    # A realtime start on a loaded machine can leave smc's first states unanswered for the
    # fallback timeout (a fallback then, correctly): put smc back before the kill.
    request = GetParameters.Request(names=["active_controller"])
    if call(probe, GetParameters, "controller_manager/get_parameters", request).values[0].string_value != "smc":
        [result] = set_parameters(probe, "controller_manager", active_controller="smc")
        assert result.successful, result.reason
        t_back = time.monotonic()
        wait_for(lambda: len([m for t, m in relayed if t > t_back + 0.5]) > 50, 30, "the loop under smc again")
    t_kill = time.monotonic()
    procs.stop(controllers["smc"], signal.SIGKILL)
    after_kill = lambda: [m for t, m in switches if t > t_kill and m.reason == "fallback"]  # noqa: E731
    wait_for(after_kill, 10, "the fallback switch")
    t_switch = stamp_key(after_kill()[0].header.stamp)
    wait_for(lambda: latest_key(relayed) > t_switch + 20 * 10_000_000, 10, "the loop under pd")
    # The switch is stamped with the first command of the fallback; the relayed command
    # before it is the dead controller's last (the manager relays nothing in between).
    keys = sorted({stamp_key(m.header.stamp) for _, m in relayed})
    last_smc = max(k for k in keys if k < t_switch)
    assert last_smc in {stamp_key(m.header.stamp) for _, m in smc}
    assert t_switch in keys
    gap = (t_switch - last_smc) * 1e-9
    print(f"fallback gap {gap * 1e3:.1f} ms (bound {(timeout + 2 * period) * 1e3:.0f} ms)")
    assert gap <= timeout + 2 * period + 1e-9, gap


def test_fallback_timeout_counts_on_the_plants_clock(procs, probe):
    """States stamped faster than the wall clock (as a manager sees them when they reach
    it late, in a burst): the active controller (smc, never started) leaves
    fallback_timeout of plant time unanswered long before that much wall time passes, and
    the manager falls back then, not after fallback_timeout of its own wall time. The
    probe is the plant and the fallback controller pd."""
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub_state = probe.node.create_publisher(JointState, "joint_states", qos)
    pub_pd = probe.node.create_publisher(ActuatorForces, "pd_controller/actuator_forces", qos)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    timeout = 2.0
    procs.start("contibot_control", "controller_manager",
                          {"active_controller": "smc", "fallback_controller": "pd",
                           "fallback_timeout": timeout})
    probe.wait_discovered()
    # Matched by the probe's own writers (a state sent before that is lost), and spinning.
    wait_for(lambda: pub_state.get_subscription_count() >= 1 and pub_pd.get_subscription_count() >= 1, 30,
             "the probe's joint_states and pd_controller/actuator_forces writers matching the manager")
    request = GetParameters.Request(names=["active_controller"])
    assert call(probe, GetParameters, "controller_manager/get_parameters", request).values[0].string_value == "smc"
    q = rest_state(ContinuumParams()).tolist()
    # 3 s of plant time (every 10 ms) in about 0.6 s of wall time; pd answers each state.
    for k in range(301):
        pub_state.publish(joint_state_msg(k * 0.01, q, [0.0] * 6, [0.0] * 6))
        pub_pd.publish(forces_msg([0.0] * 6, time_to_msg(k * 0.01)))
        time.sleep(0.002)
    found = wait_for(lambda: [m for _, m in switches if m.reason == "fallback"], 10,
                     "the manager's fallback on controller_switch")
    wall, plant, to = found[0].waited_wall, found[0].waited_plant, found[0].active
    assert to == "pd", found
    # Decided on the plant's clock: the plant time between the states either side of it.
    assert math.isfinite(found[0].crossing) and found[0].crossing >= 0.01 - 1e-9, found
    print(f"fell back after {wall:.3f} s of wall time, {plant:.3f} s of plant time")
    # (plant time past the timeout: states a busy manager did not take in time)
    assert timeout <= plant < timeout + 0.5 and wall < timeout, (wall, plant)
    value = call(probe, GetParameters, "controller_manager/get_parameters", request).values[0]
    assert value.string_value == "pd"


def test_pausing_the_plant_is_not_a_controller_fault(procs, probe, tmp_path):
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    start_graph(procs, probe, active="smc", laws=("pd", "smc"), fallback="pd")
    wait_for(lambda: len(relayed) > 100, 60, "the loop under smc")
    manager = next(p for p in procs.procs if p.label == "controller_manager")
    before_pause = len(procs.log(manager))      # (start-up, before the loop ran, may complain)
    assert call(probe, Trigger, "plant/pause", Trigger.Request()).success
    import time
    time.sleep(1.5)                       # six times the fallback timeout
    paused_at = latest_key(relayed)
    # A switch during the pause is accepted: the controllers answered the newest state.
    assert set_parameters(probe, "controller_manager", active_controller="pd")[0].successful
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
    wait_for(lambda: latest_key(relayed) > paused_at + 50 * PERIOD_NS, 30, "the loop after resume")
    reasons = [m.reason for _, m in switches if m.previous]
    assert "fallback" not in reasons, reasons
    request = GetParameters.Request(names=["active_controller"])
    value = call(probe, GetParameters, "controller_manager/get_parameters", request).values[0]
    assert value.string_value == "pd"
    manager_log = procs.log(manager)[before_pause:]
    assert "ERROR" not in manager_log and "unanswered" not in manager_log, manager_log


def test_bumpless_switch_to_a_standby_pd_fsmc(procs, probe):
    """Lockstep (the same answer on any machine): the PD+FSMC standby tracked without
    winding up (a wound-up standby was 50-60 N off), and the blend leaves no kick."""
    relayed = probe.collect(ActuatorForces, "actuator_forces", qos=1000)
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    start_graph(procs, probe, active="pd", laws=("pd", "pd_fsmc"), blend_time=0.1)
    wait_for(lambda: latest_key(relayed) > 500 * PERIOD_NS, 60, "1 s of the loop under pd")
    assert set_parameters(probe, "controller_manager", active_controller="pd_fsmc")[0].successful
    wait_for(lambda: any(m.active == "pd_fsmc" for _, m in switches), 30, "the switch")
    switch = next(m for _, m in switches if m.active == "pd_fsmc")
    print(f"switch pd -> pd_fsmc at t={time_from_msg(switch.header.stamp):.3f} s: outputs "
          f"{switch.force_gap:.3f} N apart, largest step of the relayed forces "
          f"{switch.force_jump:.3f} N over {switch.blend_time} s")
    # No step of the relayed forces beyond 10 % of the 200 N force limit.
    assert switch.blend_time == 0.1 and switch.force_gap < 30.0 and switch.force_jump < 20.0


def test_realtime_loop_latency_and_bumpless_switch(procs, probe):
    status = probe.collect(PlantStatus, "status")
    switches = probe.collect(ControllerSwitch, "controller_switch", qos=100)
    # (No 500 Hz topic collected here: a Python reader that lags a reliable writer makes
    # it resend, which would load the loop being measured. 200 Hz and SMC: on a busy
    # two-core machine the state-to-force delay reaches two or three periods, which SMC
    # holds and PD+FSMC with these gains does not; scripts/bench.sh measures 500 Hz and
    # 1 kHz.)
    # SMC first, which holds realtime's delay here, then CTC, which holds it too (PD with the
    # paper's gains does not: its arm can leave the range within seconds, and a faulted plant
    # sends no more states for the blend to end on), activated cold, and back.
    start_graph(procs, probe, active="smc", laws=("ctc", "smc"), blend_time=0.1,
                plant={"mode": "realtime", "publish_rate": 200.0, "status_rate": 1.0})
    wait_for(lambda: any(m.steps > 400 for _, m in status), 60, "2 s of realtime")
    assert set_parameters(probe, "controller_manager", active_controller="ctc")[0].successful
    wait_for(lambda: any(m.active == "ctc" and m.previous == "smc" for _, m in switches), 10, "the switch to ctc")
    assert set_parameters(probe, "controller_manager", active_controller="smc")[0].successful
    wait_for(lambda: any(m.active == "smc" and m.previous == "ctc" for _, m in switches), 10,
             "the switch back to smc")
    n = len(status)
    wait_for(lambda: len(status) > n + 2, 10, "fresh status")
    last = status[-1][1]
    switch = next(m for _, m in switches if m.active == "ctc" and m.previous == "smc")
    print(f"realtime 200 Hz: state-to-force latency p50 {last.latency_p50 * 1e3:.2f} ms, "
          f"p99 {last.latency_p99 * 1e3:.2f} ms; late cycles {last.late_cycles}/{last.steps}; "
          f"command timeouts {last.command_timeouts}; "
          f"switch smc -> ctc: outputs {switch.force_gap:.3f} N apart, largest step of the "
          f"relayed forces {switch.force_jump:.3f} N over {switch.blend_time} s")
    print(f"applied command age p50 {last.command_age_p50:.1f}, p99 {last.command_age_p99:.1f}, "
          f"max {last.command_age_max:.1f} periods")
    # (command_timeouts is not asserted: a busy machine may stall a controller 0.1 s.)
    assert last.running
    assert 0.0 < last.latency_p50 < last.latency_p99 < 0.1
    # Realtime's step starts at the state it publishes: every command acts a period late at least.
    assert 1.0 <= last.command_age_p50 <= last.command_age_p99 <= last.command_age_max, last
    # (The size of the gap is not asserted here: it depends on how far the delays of this
    # machine push the arm off the reference; test_bumpless_switch_to_a_standby_pd_fsmc
    # checks the blend where the answer cannot depend on the load.)
    assert switch.blend_time == 0.1 and np.isfinite(switch.force_gap) and np.isfinite(switch.force_jump)


def test_the_reference_is_sent_one_state_ahead(procs, probe):
    """The reference node answers a state with the sample for the next state's stamp (this
    one's plus the last step), so the reference is at the controllers before its state and
    the node is off the path from state to forces. A state it did not foresee (the first,
    a changed step, time going back) gets its own sample at once; a parameter change
    re-sends the sample sent ahead with the new reference. The probe plays the plant."""
    refs = probe.collect(Reference_msg, "reference", qos=1000)
    pub = probe.node.create_publisher(JointState, "joint_states",
                                      QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    procs.start("contibot_control", "reference")
    probe.wait_discovered()
    wait_for(lambda: probe.node.count_subscribers("joint_states") >= 1, 30, "the reference node's subscription")
    q0 = rest_state(ContinuumParams())
    ref = Reference()

    def newest(key):
        return next((m for _, m in reversed(refs) if stamp_key(m.header.stamp) == key), None)

    def send(key, wanted, what):
        # (re-sent until answered: the first messages may go out before the match is complete)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            pub.publish(joint_state_msg(key * 1e-9, q0, [0.0] * 6, [0.0] * 6))
            try:
                return wait_for(lambda: all(newest(k) is not None for k in wanted), 1.0, what)
            except AssertionError:
                continue
        raise AssertionError(f"timed out after 30 s waiting for {what}")

    send(0, [0], "the sample for the first state (not foreseen)")
    send(PERIOD_NS, [PERIOD_NS, 2 * PERIOD_NS], "the samples for 2 ms and, ahead, 4 ms")
    time.sleep(0.3)         # (the answer to a re-send may still be on its way)
    n = len(refs)
    pub.publish(joint_state_msg(2 * PERIOD_NS * 1e-9, q0, [0.0] * 6, [0.0] * 6))
    wait_for(lambda: newest(3 * PERIOD_NS) is not None, 10, "the sample for 6 ms, ahead")
    time.sleep(0.3)
    # the foreseen state got no sample of its own: only the one for the state after it
    assert [stamp_key(m.header.stamp) for _, m in refs[n:]] == [3 * PERIOD_NS]
    for key in (0, PERIOD_NS, 2 * PERIOD_NS, 3 * PERIOD_NS):
        sample = ref.sample(time_from_msg(time_to_msg(key * 1e-9)))
        assert list(newest(key).position) == list(sample.q_ref) and list(newest(key).velocity) == list(sample.q_ref_dot)
    send(7 * PERIOD_NS, [7 * PERIOD_NS, 12 * PERIOD_NS], "a changed step: its own sample, and 14 + 10 ms ahead")
    amplitude = [float(2 * a) for a in ref.amplitude]
    assert set_parameters(probe, "reference", amplitude=amplitude)[0].successful
    doubled = Reference(amplitude=amplitude).sample(time_from_msg(time_to_msg(12 * PERIOD_NS * 1e-9)))
    wait_for(lambda: list(newest(12 * PERIOD_NS).position) == list(doubled.q_ref), 10,
             "the sample sent ahead, re-sent with the new amplitude")
    send(5 * PERIOD_NS, [5 * PERIOD_NS], "time going back: its own sample at once")


def test_the_states_the_reference_did_not_foresee_are_answered_without_a_re_send(procs, probe):
    """At the second state of a run (and after a reset) the reference node sends two samples
    back to back, the state's own and the next one's: the controller keeps both (it pairs
    them by stamp), so that state is answered at once, not only when the lockstep plant
    sends it again (here after 2 s, which no answer takes)."""
    status = probe.collect(PlantStatus, "status")
    states = probe.collect(JointState, "joint_states", qos=1000)
    start_graph(procs, probe, active="pd", laws=("pd",), fallback="pd",
                plant={"lockstep_resend": 2.0, "status_rate": 20.0})
    wait_for(lambda: status and status[-1][1].sim_time > 0.2, 60, "0.2 s of lockstep")
    before = status[-1][1].lockstep_resends        # (the first state waits for the graph)
    assert call(probe, Trigger, "reset", Trigger.Request()).success
    n = len(states)
    wait_for(lambda: any(time_from_msg(m.header.stamp) > 0.2 for _, m in states[n:]), 60,
             "0.2 s of lockstep after the reset")
    wait_for(lambda: status[-1][1].sim_time > 0.2 and status[-1][0] > states[-1][0], 10, "a fresh status")
    assert status[-1][1].lockstep_resends == before, (before, status[-1][1].lockstep_resends)
