"""Bad messages reach real controller, reference and manager processes over DDS.

The probe plays the plant: it publishes joint states (and, for the bad cases, references
and forces) and reads what comes out. Each bad input must be refused and counted
(ControllerState.refused_inputs), nothing non-finite may come out, and the nodes must
still answer good states afterwards.
"""
import math
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from contibot_common.conversions import (
    forces_from_msg,
    forces_msg,
    joint_state_msg,
    reference_msg,
    stamp_key,
    time_to_msg,
)
from contibot_model.dynamics import ContinuumParams, rest_state
from contibot_msgs.msg import ActuatorForces, ControllerState, Reference
from graph import call, wait_for

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
Q = (rest_state(ContinuumParams()) + np.array([0.01, -0.01, 0.005, 0.1, -0.05, 0.02])).tolist()
Q_DOT = [0.0] * 6
LAWS = ("pd", "smc", "pd_fsmc", "ctc")
NS = 1_000_000_000


def finite(values) -> bool:
    return all(math.isfinite(x) for x in values)


def state_finite(m: ControllerState) -> bool:
    return all(finite(x) for x in (m.error, m.error_rate, m.sliding_surface, m.tau, m.tau_pd,
                                   m.tau_model, m.tau_fuzzy, m.tau_sliding))


class Loop:
    """The probe as the plant: good states answered, bad inputs counted."""

    def __init__(self, probe) -> None:
        self.probe = probe
        self.pub_state = probe.node.create_publisher(JointState, "joint_states", QOS)
        self.pub_ref = probe.node.create_publisher(Reference, "reference", QOS)
        self.forces = {law: probe.collect(ActuatorForces, f"{law}_controller/actuator_forces", 1000)
                       for law in LAWS}
        self.states = {law: probe.collect(ControllerState, f"{law}_controller/state", 1000)
                       for law in LAWS}
        self.relayed = probe.collect(ActuatorForces, "actuator_forces", 1000)
        self.refs = probe.collect(Reference, "reference", 1000)
        self.active = probe.collect(String, "active_controller",
                                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                               durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.refused = {law: 0 for law in LAWS}
        self.cases = 0   # bad inputs counted
        self.sent = 0    # bad messages sent for them
        self.k = 0   # good states are stamped k * 2 ms

    def answers(self, law: str, key: int) -> list[ControllerState]:
        return [m for _, m in self.states[law] if stamp_key(m.header.stamp) == key]

    def good(self, t: float, timeout: float = 10.0) -> dict[str, ControllerState]:
        """Publish a good state at t (again every 0.5 s, as the plant re-sends) until
        every controller answered it; their ControllerState for it."""
        msg = joint_state_msg(t, Q, Q_DOT, [0.0] * 6)
        key = stamp_key(msg.header.stamp)
        seen = {law: len(self.answers(law, key)) for law in LAWS}   # t = 0 comes twice
        deadline = time.monotonic() + timeout
        while True:
            self.pub_state.publish(msg)
            try:
                wait_for(lambda: all(len(self.answers(law, key)) > seen[law] for law in LAWS),
                         min(0.5, max(deadline - time.monotonic(), 0.01)),
                         f"answers of {LAWS} to the good state at t={t}")
                return {law: self.answers(law, key)[-1] for law in LAWS}
            except AssertionError:
                if time.monotonic() >= deadline:
                    raise AssertionError(f"no answer of every controller to the good state at "
                                         f"t={t} within {timeout} s") from None

    def next_good(self) -> dict[str, ControllerState]:
        self.k += 1
        return self.good(self.k * 0.002)

    def expect_refused(self, what: str, send) -> None:
        """send() publishes one bad input; the next good state's answers must count it.
        A bad message overwritten before a controller took it (the loop's readers keep
        one sample) is not counted there: then it is sent again, at most 5 times; a
        controller never counts more than it was sent."""
        start = dict(self.refused)
        for attempt in range(1, 6):
            send()
            time.sleep(0.05)
            got = self.next_good()
            counts = {law: got[law].refused_inputs for law in LAWS}
            assert all(start[law] <= counts[law] <= start[law] + attempt for law in LAWS), \
                (what, attempt, counts, start)
            if all(counts[law] > start[law] for law in LAWS):
                self.refused = counts
                self.cases += 1
                self.sent += attempt
                return
        raise AssertionError(f"{what}: not counted as refused by every controller after 5 "
                             f"sends (counts {counts}, before {start})")


def bad_states(t: float) -> dict[str, JointState]:
    """Malformed joint states, each stamped t."""
    cases = {}

    def case(label, **change):
        m = joint_state_msg(t, Q, Q_DOT, [0.0] * 6)
        for field, value in change.items():
            setattr(m, field, value)
        cases[label] = m
    case("wrong names", name=["a", "b", "c", "d", "e", "f"])
    case("one name missing", name=["s1", "s2", "s3", "theta1", "theta2", "x"])
    case("no names", name=[])
    case("5 positions", position=Q[:5])
    case("7 positions", position=Q + [0.0])
    case("no velocities", velocity=[])
    case("7 names and 6 values", name=["s1", "s2", "s3", "theta1", "theta2", "theta3", "x"])
    case("NaN position", position=Q[:2] + [math.nan] + Q[3:])
    case("+Inf velocity", velocity=[0.0, 0.0, 0.0, 0.0, math.inf, 0.0])
    case("-Inf position", position=[-math.inf] + Q[1:])
    return cases


def test_bad_joint_states_and_references_are_refused_counted_and_survived(procs, probe):
    loop = Loop(probe)
    reference = procs.start("contibot_control", "reference")
    # Hot standby: every law answers (and so shows what it refused), not only the active one.
    controllers = {law: procs.start("contibot_control", f"{law}_controller", {"standby": "hot"})
                   for law in LAWS}
    manager = procs.start("contibot_control", "controller_manager",
                          {"active_controller": "pd_fsmc", "fallback_controller": "pd_fsmc"})
    probe.wait_discovered()
    wait_for(lambda: probe.node.count_subscribers("joint_states") >= len(LAWS) + 2
             and probe.node.count_subscribers("reference") >= len(LAWS), 30,
             "reference, controllers and manager subscribed to joint_states and reference")
    wait_for(lambda: loop.active and loop.active[-1][1].data == "pd_fsmc", 10,
             "the manager's latched active_controller")

    first = loop.good(0.0, timeout=30)      # the first good state at t = 0
    assert all(first[law].refused_inputs == 0 for law in LAWS)
    first_forces = forces_from_msg(loop.forces["pd_fsmc"][-1][1])
    for _ in range(20):
        loop.next_good()

    # Malformed joint states, stamped with the next good state's time (so that a state
    # taken for good would also be answered at that stamp, and seen).
    for name in bad_states(0.0):
        loop.expect_refused(name, lambda name=name: loop.pub_state.publish(
            bad_states((loop.k + 1) * 0.002)[name]))
    # Finite but absurd: the laws overflow (kp e with e ~ 1e308); their output is refused,
    # and a law whose internal state took it is started again.
    loop.expect_refused("positions of 1e308", lambda: loop.pub_state.publish(
        joint_state_msg((loop.k + 1) * 0.002, [1e308] * 6, Q_DOT, [0.0] * 6)))
    # The same, stamped with the newest answered state (a good state with that stamp is
    # a re-send, answered again from the cache): still refused, and not answered again.
    for name in ("wrong names", "5 positions", "NaN position", "+Inf velocity"):
        sent = []

        def send(name=name, sent=sent):
            key = loop.k * 2_000_000
            sent.append((key, {law: len(loop.answers(law, key)) for law in LAWS}))
            loop.pub_state.publish(bad_states(loop.k * 0.002)[name])
        loop.expect_refused(f"{name}, stamped as the last answer", send)
        for key, before in sent:
            assert {law: len(loop.answers(law, key)) for law in LAWS} == before, name

    # Out of order: older than the newest seen (not 0) is refused, once at a time.
    for back in (1, 5, loop.k - 1):
        loop.expect_refused(f"stamp {back} periods old",
                            lambda back=back: loop.pub_state.publish(
                                joint_state_msg((loop.k - back) * 0.002, Q, Q_DOT, [0.0] * 6)))

    bad_refs = []
    # References with a non-finite value, stamped with the next good state's time: refused
    # on arrival, and the good state is answered from the reference node's sample.
    for name, field, index, value in (("NaN position", "position", 0, math.nan),
                                      ("+Inf velocity", "velocity", 3, math.inf),
                                      ("-Inf acceleration", "acceleration", 5, -math.inf)):
        def send(field=field, index=index, value=value):
            ref = reference_msg((loop.k + 1) * 0.002, Q, Q_DOT, Q_DOT)
            values = list(getattr(ref, field))
            values[index] = value
            setattr(ref, field, values)
            loop.pub_ref.publish(ref)
            bad_refs.append(ref)
        loop.expect_refused(f"reference with {name}", send)
    # A reference of the wrong length does not exist on the wire: its arrays are
    # float64[6], which the type refuses to hold otherwise when its field checks are on
    # (a Python sender with ROS_PYTHON_CHECK_FIELDS unset sends six values anyway, the
    # missing ones read past its list: the controller can only judge them as values).
    for field in ("position", "velocity", "acceleration"):
        for n in (0, 5, 7):
            with pytest.raises(AssertionError):
                setattr(Reference(check_fields=True), field, [0.0] * n)

    # A re-sent good state (same stamp as the newest answer) is answered again, the same.
    key = loop.k * 2_000_000
    n = {law: len(loop.answers(law, key)) for law in LAWS}
    loop.pub_state.publish(joint_state_msg(loop.k * 0.002, Q, Q_DOT, [0.0] * 6))
    wait_for(lambda: all(len(loop.answers(law, key)) == n[law] + 1 for law in LAWS), 10,
             "the answers to the re-sent state")
    for law in LAWS:
        same = [forces_from_msg(m) for _, m in loop.forces[law] if stamp_key(m.header.stamp) == key]
        assert len(same) >= 2 and all(f == same[0] for f in same), (law, same)
        assert loop.answers(law, key)[-1].refused_inputs == loop.refused[law]

    # A state from the far future is a valid state (answered); the good states after it
    # look old: refused until STALE_RUN (3) of them in a row, none older than the one
    # before, say that time restarted (a plant reset whose state at 0 was not seen).
    future = joint_state_msg(0.0, Q, Q_DOT, [0.0] * 6)
    future.header.stamp.sec = 2**31 - 1
    loop.pub_state.publish(future)
    wait_for(lambda: all(loop.answers(law, stamp_key(future.header.stamp)) for law in LAWS), 10,
             "the answers to the far-future state")
    for _ in range(2):
        loop.k += 1
        loop.pub_state.publish(joint_state_msg(loop.k * 0.002, Q, Q_DOT, [0.0] * 6))
        time.sleep(0.1)
    after = loop.next_good()     # (re-sent until answered: a lost one is made up for)
    assert all(after[law].refused_inputs == loop.refused[law] + 2 for law in LAWS), after
    loop.refused = {law: after[law].refused_inputs for law in LAWS}
    loop.cases += 2
    loop.sent += 2
    for _ in range(10):
        loop.next_good()

    # A plant reset restarts time at stamp 0: answered, and pd_fsmc's law starts again:
    # its fuzzy part, adapted away from zero by now, is zero again, and the answer is the
    # same as to the first state.
    assert first["pd_fsmc"].tau_fuzzy.tolist() == [0.0] * 6
    assert any(x != 0.0 for x in loop.states["pd_fsmc"][-1][1].tau_fuzzy)
    reset = loop.good(0.0)
    assert all(reset[law].refused_inputs == loop.refused[law] for law in LAWS)
    assert reset["pd_fsmc"].tau_fuzzy.tolist() == [0.0] * 6
    zero_answers = [forces_from_msg(m) for _, m in loop.forces["pd_fsmc"]
                    if stamp_key(m.header.stamp) == 0]
    assert zero_answers[-1] == first_forces, (zero_answers, first_forces)
    for k in range(1, 4):
        loop.good(k * 0.002)

    total = loop.refused
    print(f"{loop.cases} bad inputs ({loop.sent} messages), refused: {total}")
    assert loop.cases == len(bad_states(0.0)) + 1 + 4 + 3 + 3 + 2
    assert all(loop.cases <= total[law] <= loop.sent for law in LAWS), total
    # Nothing non-finite came out of any node, and every node is still running.
    for law in LAWS:
        assert all(finite(forces_from_msg(m)) for _, m in loop.forces[law])
        assert all(state_finite(m) for _, m in loop.states[law])
    assert loop.relayed and all(finite(forces_from_msg(m)) for _, m in loop.relayed)
    # (the only non-finite references on the topic are the probe's own)
    assert sum(not finite(list(m.position) + list(m.velocity) + list(m.acceleration))
               for _, m in loop.refs) == len(bad_refs)
    for proc in (reference, manager, *controllers.values()):
        assert proc.poll() is None, procs.log(proc)
    for law in LAWS:
        log = procs.log(controllers[law])
        warnings = log.count("refused joint_states") + log.count("refused reference")
        # one warning line per second at most: far fewer lines than refusals
        assert 1 <= warnings < total[law], (warnings, total[law], log[-2000:])


def test_manager_never_relays_non_finite_forces(procs, probe):
    """The probe is the pd controller the manager relays, and sends NaN/Inf forces."""
    pub_state = probe.node.create_publisher(JointState, "joint_states", QOS)
    pub_forces = probe.node.create_publisher(ActuatorForces, "pd_controller/actuator_forces", QOS)
    relayed = probe.collect(ActuatorForces, "actuator_forces", 1000)
    manager = procs.start("contibot_control", "controller_manager",
                          {"active_controller": "pd", "fallback_controller": "pd"})
    probe.wait_discovered()
    wait_for(lambda: probe.node.count_subscribers("pd_controller/actuator_forces") >= 1
             and probe.node.count_subscribers("joint_states") >= 1, 30,
             "the manager subscribed to joint_states and pd_controller/actuator_forces")
    good = [1.0, -1.0, 2.0, -2.0, 3.0, -3.0]

    def answer(k: int, u: list[float]) -> None:
        stamp = time_to_msg(k * 0.002)
        pub_state.publish(joint_state_msg(k * 0.002, Q, Q_DOT, [0.0] * 6))
        time.sleep(0.02)
        pub_forces.publish(forces_msg(u, stamp))

    def relayed_at(k: int):
        return [m for _, m in relayed if stamp_key(m.header.stamp) == k * 2_000_000]

    # The first good answer is sent again until relayed: the probe's writers may match the
    # manager's readers a moment after the manager's subscriptions show in the graph.
    deadline = time.monotonic() + 10.0
    while not relayed_at(1) and time.monotonic() < deadline:
        answer(1, good)
        time.sleep(0.3)
    wait_for(lambda: relayed_at(1), 1, "the manager relaying a good command")
    bad = [[math.nan] + good[1:], good[:3] + [math.inf] + good[4:], good[:5] + [-math.inf]]
    k = 1
    for u in bad:
        k += 1
        answer(k, u)
        k += 1
        answer(k, good)     # a good command after each bad one: relayed, so the bad had its turn
        wait_for(lambda: relayed_at(k), 10, f"the good command at step {k}")
    assert manager.poll() is None, procs.log(manager)
    non_finite = [forces_from_msg(m) for _, m in relayed if not finite(forces_from_msg(m))]
    assert not non_finite, f"the manager relayed non-finite forces: {non_finite}"


def test_after_a_real_plant_reset_the_controller_follows_the_new_time(procs, probe):
    """A reset in a lockstep loop: the first state after it may be stamped one period
    (the plant steps once more with the answer in flight), not 0; the controller refuses
    at most STALE_RUN - 1 such older states, starts its law again, answers the new time."""
    probe.collect(JointState, "joint_states", 1000)
    pd_states = probe.collect(ControllerState, "pd_controller/state", 1000)
    pd = procs.start_robot(("pd",), {"plant": {"mode": "lockstep", "start_paused": True},
                                     "controller_manager": {"active_controller": "pd"}})["pd_controller"]
    probe.wait_discovered()
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
    wait_for(lambda: pd_states and stamp_key(pd_states[-1][1].header.stamp) > NS // 2, 60,
             "0.5 s of the lockstep loop")
    n = len(pd_states)
    assert call(probe, Trigger, "reset", Trigger.Request()).success
    wait_for(lambda: any(stamp_key(m.header.stamp) < NS // 10 for _, m in pd_states[n:]), 2,
             "pd answering a state of the new time line")
    first = next(m for _, m in pd_states[n:] if stamp_key(m.header.stamp) < NS // 10)
    print(f"first answer after the reset: t={stamp_key(first.header.stamp) * 1e-9:.3f} s, "
          f"{first.refused_inputs} older states refused on the way")
    assert first.refused_inputs <= 2
    assert "law reset" in procs.log(pd) and pd.poll() is None


def test_a_late_answer_from_before_a_reset_does_not_stall_the_lockstep_plant(procs, probe):
    states = probe.collect(JointState, "joint_states", 1000)
    pub = probe.node.create_publisher(ActuatorForces, "actuator_forces", QOS)
    procs.start("contibot_sim", "plant", {"mode": "lockstep", "start_paused": True})
    probe.wait_discovered()
    wait_for(lambda: probe.node.count_subscribers("actuator_forces") > 0, 30, "the plant")
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success

    def newest() -> int:
        return stamp_key(states[-1][1].header.stamp) if states else -1

    for _ in range(20):      # the probe answers as the controller, zero forces
        wait_for(lambda: states, 10, "a state")
        key = newest()
        pub.publish(forces_msg([0.0] * 6, states[-1][1].header.stamp))
        wait_for(lambda: newest() > key, 10, f"the state after {key * 1e-9:.3f} s")
    before_reset = states[-1][1].header.stamp       # left unanswered
    assert call(probe, Trigger, "reset", Trigger.Request()).success
    pub.publish(forces_msg([0.0] * 6, before_reset))  # its answer, late
    wait_for(lambda: newest() < stamp_key(before_reset), 10, "a state of the new time line")
    for _ in range(3):
        key = newest()
        pub.publish(forces_msg([0.0] * 6, states[-1][1].header.stamp))
        wait_for(lambda: newest() > key, 2, f"the plant advancing from {key * 1e-9:.3f} s "
                 "on its answer")
