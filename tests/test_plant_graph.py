"""The plant node in its own process over DDS."""
import math
import time

import numpy as np
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from contibot_common.conversions import forces_msg, joint_state_arrays, time_from_msg
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_model.plant import Plant
from contibot_msgs.msg import ActuatorForces, PlantStatus
from graph import call, get_parameters, set_parameters, wait_for

U = [3.0, 1.0, -2.0, 2.5, 0.5, 1.5]


def test_publishes_at_its_rate(procs, probe):
    """Every period's state, stamped on the period grid, names in order. The rate the
    machine achieves is a figure of the bench (and of PlantStatus), not asserted here:
    a busy machine slows the probe, not the plant's grid."""
    states = probe.collect(JointState, "joint_states", qos=1000)     # reliable, deep: nothing lost
    status = probe.collect(PlantStatus, "status")
    procs.start("contibot_sim", "plant", {"publish_rate": 500.0})
    wait_for(lambda: len(states) > 50, 15, "joint_states")
    n0, t0 = len(states), time.monotonic()
    time.sleep(2.0)
    rate = (len(states) - n0) / (time.monotonic() - t0)
    print(f"measured joint_states rate at the probe: {rate:.1f} Hz (target 500)")
    wait_for(lambda: time_from_msg(states[-1][1].header.stamp) - time_from_msg(states[n0][1].header.stamp) > 1.0,
             30, "1 s of sim time")
    msgs = [m for _, m in states[n0:]]
    assert list(msgs[0].name) == ["s1", "s2", "s3", "theta1", "theta2", "theta3"]
    periods = np.diff([time_from_msg(m.header.stamp) for m in msgs]) / 0.002
    np.testing.assert_allclose(periods, np.round(periods), atol=1e-6)      # on the grid
    assert np.all(np.round(periods) >= 1)                                    # never back, never twice
    # the plant skips periods only when it fell 10 periods behind (counted as late cycles)
    wait_for(lambda: status, 10, "plant status")
    assert status[-1][1].publish_rate_target == 500.0
    skipped = int(np.sum(np.round(periods) - 1))
    assert skipped <= status[-1][1].late_cycles, (skipped, status[-1][1].late_cycles)


def test_lockstep_responds_as_the_dynamics_predicts(procs, probe):
    pub = probe.node.create_publisher(ActuatorForces, "actuator_forces", 10)
    states = []

    def answer(msg):
        states.append(msg)
        pub.publish(forces_msg(U, msg.header.stamp))

    probe.node.create_subscription(JointState, "joint_states", answer, 10)
    procs.start("contibot_sim", "plant", {"mode": "lockstep", "initial_offset": [0.0, 0.0, 0.0, 0.2, 0.0, 0.0]})
    wait_for(lambda: len(states) > 300, 30, "300 lockstep states")
    p = ContinuumParams()
    q0 = rest_state(p) + np.array([0, 0, 0, 0.2, 0, 0])
    ref = Plant(p, q0, [0.0] * 6)
    by_time = {round(time_from_msg(m.header.stamp), 6): m for m in states}
    for k in range(1, 300):
        # actuation_delay 1 (the default): the forces answering the state of period k act
        # over period k + 1, so the first period runs with none.
        ref.advance(U if k > 1 else [0.0] * 6, 0.002)
        q, q_dot = joint_state_arrays(by_time[round(ref.t, 6)])
        np.testing.assert_allclose(q, ref.q, atol=1e-12)
        np.testing.assert_allclose(q_dot, ref.q_dot, atol=1e-12)
    assert abs(ref.q[3] - 0.2) > 1e-3   # it moved


def test_refuses_nan_forces_and_keeps_publishing_finite_states(procs, probe):
    pub = probe.node.create_publisher(ActuatorForces, "actuator_forces", 10)
    states = probe.collect(JointState, "joint_states")
    status = probe.collect(PlantStatus, "status")
    proc = procs.start("contibot_sim", "plant", {"status_rate": 10.0})
    wait_for(lambda: len(states) > 10, 15, "joint_states")
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the plant to match actuator_forces")
    time.sleep(0.5)
    stamp = states[-1][1].header.stamp
    for _ in range(20):
        pub.publish(forces_msg([float("nan"), 1, 1, 1, float("inf"), 1], stamp))
        time.sleep(0.01)
    wait_for(lambda: status and status[-1][1].refused_commands >= 20, 10, "refused count")
    n = len(states)
    wait_for(lambda: len(states) > n + 50, 10, "more states")
    for _, m in states[-50:]:
        assert all(math.isfinite(x) for x in list(m.position) + list(m.velocity) + list(m.effort))
    assert status[-1][1].running
    assert "refused actuator_forces" in procs.log(proc)


def test_command_timeout_zeroes_the_forces(procs, probe):
    pub = probe.node.create_publisher(ActuatorForces, "actuator_forces", 10)
    states = probe.collect(JointState, "joint_states")
    status = probe.collect(PlantStatus, "status")
    proc = procs.start("contibot_sim", "plant", {"status_rate": 10.0, "command_timeout": 0.1})
    wait_for(lambda: len(states) > 10, 15, "joint_states")
    wait_for(lambda: pub.get_subscription_count() > 0, 10, "the plant to match actuator_forces")
    time.sleep(0.5)
    for _ in range(50):
        pub.publish(forces_msg([20.0] * 6, states[-1][1].header.stamp))
        time.sleep(0.004)
    pushed = states[-1][1].position[0]
    assert pushed > rest_state(ContinuumParams())[0] + 0.01   # 120 N stretched module 1
    wait_for(lambda: status and status[-1][1].command_timeouts >= 1, 10, "a command timeout")
    time.sleep(1.0)
    effort = np.array(states[-1][1].effort)
    np.testing.assert_allclose(effort, 0.0, atol=1e-12)
    assert abs(states[-1][1].position[0] - rest_state(ContinuumParams())[0]) < 2e-3
    assert "forces set to zero" in procs.log(proc)


def test_invalid_parameters_are_refused_with_a_reason(procs, probe):
    states = probe.collect(JointState, "joint_states")
    procs.start("contibot_sim", "plant")
    wait_for(lambda: len(states) > 10, 15, "joint_states")
    bad = [dict(max_force=-1.0), dict(mass=[0.5, 0.0, 0.2]), dict(mass=[0.5, 0.2]),
           dict(disturbance_level=float("nan")), dict(publish_rate=100.0)]
    before = get_parameters(probe, "plant", ["max_force", "mass", "disturbance_level", "publish_rate"])
    for values in bad:
        (result,) = set_parameters(probe, "plant", **values)
        assert not result.successful, values
        # the reason names the parameter, whoever refused it (rclpy's range check or ours)
        (name,) = values
        assert name in result.reason, (values, result.reason)
        print(values, "->", result.reason)
    assert get_parameters(probe, "plant", list(before)) == before      # every old value stays
    (ok,) = set_parameters(probe, "plant", max_force=50.0)
    assert ok.successful
    assert get_parameters(probe, "plant", ["max_force"]) == {"max_force": 50.0}


def test_reset_returns_to_the_initial_state(procs, probe):
    """Back to q0 at rest: q0 is the rest state plus initial_offset, 0.05 rad off the gravity
    rest state in theta1, so a reset to anything else (the rest state, the state before
    the reset) fails."""
    pub = probe.node.create_publisher(ActuatorForces, "actuator_forces", 10)
    states = probe.collect(JointState, "joint_states", qos=1000)
    offset = np.array([0.0, 0.0, 0.0, 0.05, 0.0, 0.0])
    q0 = rest_state(ContinuumParams()) + offset
    procs.start("contibot_sim", "plant", {"command_timeout": 5.0, "initial_offset": offset.tolist()})
    wait_for(lambda: len(states) > 10, 15, "joint_states")
    pub.publish(forces_msg([0.0, 0.0, 0.0, 0.0, 10.0, -10.0], states[-1][1].header.stamp))
    time.sleep(0.5)
    assert abs(states[-1][1].position[5]) > 0.05
    result = call(probe, Trigger, "reset", Trigger.Request())
    assert result.success
    n = len(states)
    # (the probe may still be reading states from before the reset: wait for time to restart)
    wait_for(lambda: any(time_from_msg(m.header.stamp) < 0.05 for _, m in states[n:]), 10,
             "a state near t = 0 after the reset")
    after = [m for _, m in states[n:]]
    first = min(after, key=lambda m: time_from_msg(m.header.stamp))
    if time_from_msg(first.header.stamp) == 0.0:       # the t = 0 state itself: exactly q0, at rest
        np.testing.assert_allclose(first.position, q0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(first.velocity, np.zeros(6), rtol=0, atol=0)
    else:       # a busy probe missed it: within 0.05 s of q0 the arm moves about 0.01 (offline)
        np.testing.assert_allclose(first.position, q0, rtol=0, atol=0.02)
