"""Node ``controller_manager``: exactly one controller's forces reach the plant.

Subscribes ``<name>_controller/actuator_forces`` of every controller and relays only the
active one's to ``actuator_forces`` (a multiplexer, so that two controllers can never
drive the plant at once). ``active_controller`` is a parameter, set at runtime through
the standard SetParameters service (``ros2 param set /controller_manager
active_controller smc``). A switch takes effect with the next message of the new
controller; every switch is published on ``controller_switch`` with the force jump.
If the active controller falls silent for ``fallback_timeout``, the manager switches to
``fallback_controller``.
"""
from __future__ import annotations

import math
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from contibot_msgs.msg import ActuatorForces, ControllerSwitch
from contibot_sim.conversions import forces_from_msg, time_to_msg
from contibot_sim.ros_params import ParameterSet, Spec

from .laws import LAW_NAMES
from contibot_sim.node_util import spin

QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SPECS = [
    Spec("active_controller", "pd", "controller whose forces reach the plant", choices=LAW_NAMES),
    Spec("fallback_controller", "pd", "taken over when the active one falls silent",
         choices=LAW_NAMES),
    Spec("fallback_timeout", 0.25, "silence of the active controller before fallback [s]",
         0.0, 10.0, open_lo=True),
]


class ControllerManager(Node):
    def __init__(self) -> None:
        super().__init__("controller_manager")
        self._last_seen: dict[str, float] = {}
        self._last_stamp: dict[str, float] = {}
        self.params = ParameterSet(self, SPECS, self._on_change)
        self.active = self.params["active_controller"]
        self._last_relayed: list[float] | None = None
        self._pending_jump: tuple[str, str, str, float] | None = None
        self.pub = self.create_publisher(ActuatorForces, "actuator_forces", QOS)
        self.pub_switch = self.create_publisher(ControllerSwitch, "controller_switch", LATCHED)
        for name in LAW_NAMES:
            self.create_subscription(ActuatorForces, f"{name}_controller/actuator_forces",
                                     lambda msg, n=name: self._on_forces(n, msg), QOS)
        self.create_timer(0.01, self._watchdog)
        self._announce("", self.active, "startup")

    def _alive(self, name: str) -> bool:
        seen = self._last_seen.get(name)
        return seen is not None and time.monotonic() - seen < self.params["fallback_timeout"] * 4 + 0.5

    def _on_change(self, changes: dict) -> str:
        name = changes.get("active_controller")
        if name is None or name == self.active:
            return ""
        if not self._alive(name):
            return (f"controller {name!r} is not running (no forces from "
                    f"{name}_controller/actuator_forces); active stays {self.active!r}")
        self._switch(name, "parameter")
        return ""

    def _switch(self, name: str, reason: str) -> None:
        previous, self.active = self.active, name
        self._pending_jump = (previous, name, reason, time.monotonic())
        self.get_logger().info(f"active controller: {previous} -> {name} ({reason})")

    def _announce(self, previous: str, active: str, reason: str, jump: float = math.nan) -> None:
        msg = ControllerSwitch()
        msg.header.stamp = time_to_msg(self._last_stamp.get(active, 0.0)) if active else msg.header.stamp
        msg.previous, msg.active, msg.reason, msg.force_jump = previous, active, reason, jump
        self.pub_switch.publish(msg)

    def _on_forces(self, name: str, msg: ActuatorForces) -> None:
        self._last_seen[name] = time.monotonic()
        self._last_stamp[name] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if name != self.active:
            return
        u = forces_from_msg(msg)
        self.pub.publish(msg)
        if self._pending_jump is not None:
            previous, active, reason, _ = self._pending_jump
            jump = (max(abs(a - b) for a, b in zip(u, self._last_relayed))
                    if self._last_relayed is not None else math.nan)
            self._pending_jump = None
            self._announce(previous, active, reason, jump)
            self.get_logger().info(f"switch {previous} -> {active}: force jump {jump:.3f} N")
        self._last_relayed = u

    def _watchdog(self) -> None:
        seen = self._last_seen.get(self.active)
        if seen is None or time.monotonic() - seen < self.params["fallback_timeout"]:
            return
        fallback = self.params["fallback_controller"]
        if fallback == self.active or not self._alive(fallback):
            self.get_logger().error(f"active controller {self.active!r} is silent and fallback "
                                    f"{fallback!r} is not available", throttle_duration_sec=1.0)
            return
        self.get_logger().warn(f"{self.active!r} silent for {self.params['fallback_timeout']} s: "
                               f"falling back to {fallback!r}")
        self._switch(fallback, "fallback")
        # keep the parameter truthful for `ros2 param get`
        self.params.values["active_controller"] = fallback


def main(args=None) -> None:
    spin(ControllerManager, "controller_manager")
