"""Node ``controller_manager``: exactly one controller's forces reach the plant.

Subscribes ``<name>_controller/actuator_forces`` of every controller and relays only the
active one's to ``actuator_forces`` (a multiplexer, so that two controllers can never
drive the plant at once). ``active_controller`` is a parameter, set at runtime through
the standard SetParameters service (``ros2 param set /controller_manager
active_controller smc``). A switch takes effect with the next message of the new
controller (or with the answer it already sent to the newest state). The transfer is
bumpless: over ``blend_time`` the relayed forces move linearly from the forces last
relayed (what the plant applies) to the new controller's, the way a bumpless transfer
between two regulators is done in process control; ``blend_time = 0`` switches hard.
Standby controllers do no work by default (``standby`` cold, see controller_node): the
manager activates one by naming it on ``active_controller``.
Every switch is published on ``controller_switch`` when its blend ends, stamped with the
state at which it began, with the gap between the two outputs and the largest step of
the relayed forces. The name of the relayed controller is also on the latched topic
``active_controller`` (std_msgs/String), published at once: the controllers activate and
deactivate from it.
If the active controller leaves the plant's states unanswered for ``fallback_timeout``,
the manager switches to ``fallback_controller`` and sets its own ``active_controller``
parameter to it. The timeout counts on two clocks, whichever passes it first: the wall
time since the first unanswered state arrived (a one-shot timer; the only clock while a
lockstep plant re-sends one state), and the plant's own time, from that state's stamp to
the newest state's (so that states reaching the manager late, on a busy machine, do not
lengthen the plant's time without commands). Silence
while no state arrives (the plant paused or not started) is not a controller fault.
A state the plant sends again (lockstep re-sends a state nobody answered) gets the same
relayed command again: relaying is idempotent per stamp. An answer to a state the plant
has already moved on from is never relayed again.

A switch at a given robot time is kept by the graph, not by a client racing the clock:
``scheduled_controller`` and ``scheduled_time`` (set together, or in a parameters file)
make the manager switch at the first state stamped at or after that time, whichever of
that state and an answer to it reaches the manager first. In lockstep the plant waits for
that state's answer, so the switch lands on exactly that state whatever the load; in
realtime on the first state the manager sees from that time on. A time the robot has
already passed is refused. Every switch blends from the forces last relayed (what the
plant applies), so that a scheduled one is the same in every lockstep run.
"""
from __future__ import annotations

import math
import time

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Header, String

from contibot_common.conversions import forces_from_msg, forces_msg, stamp_key, time_to_msg
from contibot_common.diagnostics import ERROR, OK, WARN, Diagnostics
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin
from contibot_common.ros_params import ParameterSet
from contibot_msgs.msg import ActuatorForces, ControllerSwitch

from .blend import Blend
from .fallback import Watch
from .parameters import MANAGER
from .registry import LAW_NAMES

LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
ACTIVE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ControllerManager(Node):
    def __init__(self) -> None:
        super().__init__("controller_manager")
        # Controllers that fell silent while active: not selectable until they publish again
        # or their process leaves the graph (a restarted one is new).
        self._failed: set[str] = set()
        self._last_seen: dict[str, float] = {}
        # The states the active controller owes an answer to, on two clocks (fallback.py).
        self.watch = Watch()
        self._relayed_msg: ActuatorForces | None = None
        self.refused = 0                        # non-finite commands dropped
        self.params = ParameterSet(self, MANAGER, self._validate, self._apply)
        self.active = self.params["active_controller"]
        self._last_relayed: list[float] | None = None
        self._latest: dict[str, ActuatorForces] = {}
        self._relayed_key = -1
        self._blend: Blend | None = None
        self.pub = self.create_publisher(ActuatorForces, "actuator_forces", LOOP_WRITE_QOS)
        self.pub_switch = self.create_publisher(ControllerSwitch, "controller_switch", LATCHED)
        self.pub_active = self.create_publisher(String, "active_controller", ACTIVE_QOS)
        self.pub_active.publish(String(data=self.active))
        # What the controllers activate and deactivate from: the active one's name and the
        # state it takes over at (a cold standby answers nothing older).
        self.pub_activation = self.create_publisher(Header, "activation", ACTIVE_QOS)
        self._switch_from = -1          # stamp key the active controller took over at
        self.pub_activation.publish(Header(frame_id=self.active))
        for name in LAW_NAMES:
            self.create_subscription(ActuatorForces, f"{name}_controller/actuator_forces",
                                     lambda msg, n=name: self._on_forces(n, msg), LOOP_READ_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOOP_READ_QOS)
        # The fallback fires fallback_timeout after the first unanswered state, to the
        # millisecond (a one-shot timer armed when that state arrives), not on a coarse tick;
        # the slow timer only repeats the complaint while no fallback is possible.
        self._fallback_timer = None
        self.create_timer(0.1, self._watchdog)
        self._last_switch = "none"
        self._fallbacks = 0
        self._schedule: tuple[str, int] | None = None    # (controller, stamp key [ns])
        self._set_schedule()
        Diagnostics(self, self._diagnose)
        self._announce(0.0, "", self.active, "startup", math.nan, math.nan)

    def _alive(self, name: str, operator: bool = False) -> bool:
        """Running. A standby: its publisher is in the graph (a cold standby computes and
        publishes nothing until activated, as an inactive ros2_control controller). The
        active one: also, it answered recently or answered the newest state (so that it
        stays selectable while the plant is paused)."""
        if self.count_publishers(f"{name}_controller/actuator_forces") == 0:
            return False
        if name in self._failed and not operator:
            return False      # not for a fallback or a schedule; a user may try it again
        if name != self.active:
            return True
        seen = self._last_seen.get(name)
        if seen is None:
            return False
        latest = self._latest.get(name)
        up_to_date = latest is not None and stamp_key(latest.header.stamp) >= self.watch.state_key
        return up_to_date or time.monotonic() - seen < self.params["fallback_timeout"] * 4 + 0.5

    def _on_state(self, msg: JointState) -> None:
        key = stamp_key(msg.header.stamp)
        now = time.monotonic()
        arrival = self.watch.arrived(key, now)
        if arrival == "old":
            return
        if arrival == "reset":
            self._on_time_reset()
        previous = self.watch.newest(key)
        self._scheduled_switch(key)
        timeout = self.params["fallback_timeout"]
        delay, crossed = self.watch.owe(key, previous, now, timeout)
        if delay is not None and self._fallback_timer is None:   # else it re-arms itself
            self._arm(delay)
        if crossed:
            # The newest state crossed the plant-time deadline: decided by the one-shot
            # timer at once, so that answers already queued behind this state are taken
            # first (the 0.1 s watchdog repeats it while no fallback is possible).
            self._arm(0.0)

    def _on_time_reset(self) -> None:
        self.get_logger().info("joint_states went back in time: the plant was reset")
        if self._blend is not None:
            self._finish_blend()
        self._relayed_key, self._relayed_msg = -1, None
        self._last_relayed, self._switch_from = None, -1
        self.watch.reset()
        self._latest.clear()

    def _arm(self, delay: float) -> None:
        if self._fallback_timer is not None:
            self.destroy_timer(self._fallback_timer)
        self._fallback_timer = self.create_timer(max(delay, 1e-4), self._on_fallback_timer)

    def _on_fallback_timer(self) -> None:
        if self._fallback_timer is not None:
            self.destroy_timer(self._fallback_timer)
            self._fallback_timer = None
        left = self.watch.rearm(time.monotonic(), self.params["fallback_timeout"])
        if left is not None:
            self._arm(left)        # answered and unanswered again since it was armed
            return
        self._watchdog()

    def _validate(self, changes: dict) -> str:
        """On-set: a switch only to a running controller, a schedule only for a time still
        to come (nothing changes here)."""
        name = changes.get("active_controller")
        if name is not None and name != self.active and not self._alive(name, operator=True):
            return (f"controller {name!r} is not running (no forces from "
                    f"{name}_controller/actuator_forces); active stays {self.active!r}")
        merged = {**self.params.values, **changes}
        scheduled = merged["scheduled_controller"]
        if scheduled and ({"scheduled_controller", "scheduled_time"} & changes.keys()):
            at = merged["scheduled_time"]
            now = max(self.watch.state_key, self._relayed_key)
            if round(at * 1e9) <= now:
                return (f"scheduled_time {at} s has passed: the robot is at t = "
                        f"{now * 1e-9:.3f} s (ask for a later time, or set "
                        f"active_controller to switch now); nothing scheduled")
        return ""

    def _apply(self, changes: dict) -> None:
        """Post-set: switch (a fallback or a scheduled switch has switched already and then
        set the parameter), or keep the new schedule."""
        name = changes.get("active_controller")
        if name is not None and name != self.active:
            self._switch(name, "parameter")
        if {"scheduled_controller", "scheduled_time"} & changes.keys():
            self._set_schedule()

    def _set_schedule(self) -> None:
        name, at = self.params["scheduled_controller"], self.params["scheduled_time"]
        previous, self._schedule = self._schedule, (name, round(at * 1e9)) if name else None
        if self._schedule is not None:
            self.get_logger().info(f"switch to {name!r} scheduled at robot time {at} s")
        elif previous is not None:
            self.get_logger().info(f"scheduled switch to {previous[0]!r} cleared")

    def _scheduled_switch(self, key: int) -> bool:
        """Switch as scheduled once a state (or an answer) stamped ``key`` [ns] reaches the
        scheduled time; the parameters then say what happened (active_controller set,
        scheduled_controller cleared). True when it switched."""
        if self._schedule is None or key < self._schedule[1]:
            return False
        name, at = self._schedule
        self._schedule = None
        switched = False
        if name != self.active:
            if not self._alive(name):
                self.get_logger().error(
                    f"scheduled switch to {name!r} at t = {at * 1e-9:.3f} s not done: it is not "
                    f"running (no forces from {name}_controller/actuator_forces); active stays "
                    f"{self.active!r}")
            else:
                self._switch(name, "scheduled", key)
                switched = True
        updates = [Parameter("scheduled_controller", value="")]
        if self.active == name:
            updates.append(Parameter("active_controller", value=name))
        for result in self.set_parameters(updates):
            if not result.successful:
                self.get_logger().error(f"after the scheduled switch: {result.reason}")
        return switched

    def _switch(self, name: str, reason: str, from_key: int | None = None,
                waited: tuple[float, float, float] = (math.nan, math.nan, math.nan)) -> None:
        """Make ``name`` active: from the state ``from_key`` [ns] on (a scheduled switch: its
        answers to older states are not relayed), or from its newest answer (None; a cold
        standby answers from the newest state the manager has seen)."""
        mid_blend = self._blend is not None
        if mid_blend:                     # switching again mid-blend: finish that one
            self._finish_blend()
        previous, self.active = self.active, name
        # From what the plant gets now, the forces last relayed (held): a cold standby's
        # old output stops with the switch, and held forces make every lockstep run blend
        # the same way.
        self._blend = Blend(previous, reason, self._last_relayed, waited=waited)
        # What the new one has answered already no longer waits.
        self.watch.switched()
        latest = self._latest.get(name)
        if latest is not None:
            self.watch.answered(stamp_key(latest.header.stamp))
        # A scheduled switch relays nothing of the new controller older than its state (the
        # same run every time); any other relays its newest answer at once (a hot standby's
        # answer to the state before is better than one more period without commands).
        self._switch_from = -1 if from_key is None else from_key
        activation = self.watch.state_key if from_key is None else from_key
        self.pub_activation.publish(Header(stamp=time_to_msg(max(activation, 0) * 1e-9), frame_id=name))
        self.pub_active.publish(String(data=name))
        self.get_logger().info(f"active controller: {previous} -> {name} ({reason})")
        # The new controller may already have answered the newest state (a hot standby
        # answers every state): relay that answer now instead of waiting for the next one.
        if latest is not None and stamp_key(latest.header.stamp) > self._relayed_key \
                and stamp_key(latest.header.stamp) >= self._switch_from:
            self._relay(latest)

    def _diagnose(self):
        """ERROR when the active controller is silent, WARN when another one is or a
        fallback happened, else OK."""
        silent = [n for n in LAW_NAMES if not self._alive(n)]
        values = {"active_controller": self.active, "silent_controllers": ", ".join(silent) or "none",
                  "fallbacks": self._fallbacks, "last_switch": self._last_switch}
        if self.active in silent:
            return ERROR, f"active controller {self.active!r} is silent", values
        if silent or self._fallbacks:
            what = [f"silent: {', '.join(silent)}"] if silent else []
            what += [f"{self._fallbacks} fallback(s)"] if self._fallbacks else []
            return WARN, "; ".join(what), values
        return OK, f"relaying {self.active}", values

    def _announce(self, stamp: float, previous: str, active: str, reason: str, gap: float,
                  jump: float, waited: tuple[float, float, float] = (math.nan, math.nan, math.nan)) -> None:
        if previous:
            self._last_switch = (f"{previous} -> {active} ({reason}) at t={stamp:.3f} s, "
                                 f"force gap {gap:.3g} N, largest step {jump:.3g} N")
            self._fallbacks += reason == "fallback"
        msg = ControllerSwitch()
        msg.header.stamp = time_to_msg(stamp)
        msg.previous, msg.active, msg.reason = previous, active, reason
        msg.force_gap, msg.force_jump = gap, jump
        msg.waited_wall, msg.waited_plant, msg.crossing = waited
        msg.blend_time = self.params["blend_time"] if previous else 0.0
        self.pub_switch.publish(msg)

    def _finish_blend(self) -> None:
        b, self._blend = self._blend, None
        if b is not None and b.start is not None:
            self._announce(b.start, b.previous, self.active, b.reason, b.gap, b.jump, b.waited)
            self.get_logger().info(
                f"switch {b.previous} -> {self.active} done: outputs differed by {b.gap:.3f} N, "
                f"largest step of the relayed forces {b.jump:.3f} N")

    def _on_forces(self, name: str, msg: ActuatorForces) -> None:
        if not all(math.isfinite(x) for x in forces_from_msg(msg)):
            # Never relayed; a controller sending only these counts as silent.
            self.refused += 1
            self.get_logger().warn(f"refused non-finite forces from {name}_controller "
                                   f"({self.refused} so far)", throttle_duration_sec=1.0)
            return
        self._last_seen[name] = time.monotonic()
        self._latest[name] = msg
        self._failed.discard(name)
        key = stamp_key(msg.header.stamp)
        switched = key >= self._relayed_key and self._scheduled_switch(key)
        if name != self.active or key < self._switch_from:
            return
        if key < self._relayed_key:
            if key != 0:
                return            # older than what the plant has: never relayed again
            self._on_time_reset()  # the first answer of a new time line came first
        self.watch.answered(key)
        if key != self._relayed_key:
            self._relay(msg)
        elif self._relayed_msg is not None and not switched and key >= self.watch.state_key:
            # A second answer to the same stamp while it is still the plant's newest state,
            # or newer than any the manager has seen (the answer came first): lockstep sent
            # that state again because the first command did not reach it, so send the same
            # command again. Once the plant has moved on it is an old answer
            # (a fallback taking over from a state already answered, while the reference
            # is gone): sending it again would restart the plant's command_timeout with a
            # command about a state long past.
            self.pub.publish(self._relayed_msg)

    def _relay(self, msg: ActuatorForces) -> None:
        key = stamp_key(msg.header.stamp)
        u = forces_from_msg(msg)
        b = self._blend
        done = False
        if b is not None:
            old = b.held
            if old is None and b.previous in self._latest:
                old = forces_from_msg(self._latest[b.previous])
            blended, done = b.apply(key * 1e-9, u, u if old is None else old, self.params["blend_time"],
                                    self._relayed_key * 1e-9 if self._relayed_key >= 0 else None,
                                    self._last_relayed)
            if blended != u:
                u, msg = blended, forces_msg(blended, msg.header.stamp)
        self._relayed_key = key
        self._relayed_msg = msg
        self.pub.publish(msg)
        self._last_relayed = u
        if done:
            self._finish_blend()

    def _watchdog(self) -> None:
        """Fall back once the oldest unanswered state has waited ``fallback_timeout``, of
        wall time or of plant time (its stamp to the newest state's), whichever is first."""
        for name in [n for n in self._failed if self.count_publishers(f"{n}_controller/actuator_forces") == 0]:
            self._failed.discard(name)
        timeout = self.params["fallback_timeout"]
        due = self.watch.due(time.monotonic(), timeout)
        if due is None:
            return
        waited = f"{due.wall:.3f} s of wall time, {due.plant:.3f} s of plant time"
        if math.isfinite(due.crossing):
            # how far the manager's view jumped as it crossed (> 1 period: states it never
            # saw, because it ran late)
            waited += f", crossed by a state {due.crossing * 1e3:.0f} ms after the one before"
        fallback = self.params["fallback_controller"]
        if fallback == self.active or not self._alive(fallback):
            self.get_logger().error(
                f"active controller {self.active!r} has left the plant's states unanswered for "
                f"{waited} and fallback {fallback!r} is not available", throttle_duration_sec=1.0)
            return
        self.get_logger().warn(f"{self.active!r} left the plant's states unanswered for {waited} "
                               f"(fallback_timeout {timeout} s): falling back to {fallback!r}")
        self._failed.add(self.active)
        self._switch(fallback, "fallback", waited=tuple(due))
        # The parameter itself, so that `ros2 param get` (GetParameters) tells the truth;
        # validation and apply see the new value already active: accepted, no second switch.
        result = self.set_parameters([Parameter("active_controller", value=fallback)])[0]
        if not result.successful:
            self.get_logger().error(f"could not set active_controller to {fallback!r}: "
                                    f"{result.reason}")


def main(args=None) -> None:
    spin(ControllerManager, "controller_manager")
