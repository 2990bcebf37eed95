"""Controller nodes: one process per law (pd, smc, pd_fsmc, ctc).

Subscribes ``joint_states`` and ``reference``; for each joint state whose reference
(same stamp) has arrived, computes the law and publishes ``~/actuator_forces``
(stamped with that joint state) and ``~/state`` (contibot_msgs/ControllerState).
Uses only the joint states, the reference and its own parameters.
"""
from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from contibot_msgs.msg import ActuatorForces, ControllerState, Reference
from contibot_sim.conversions import (forces_msg, joint_state_arrays, reference_arrays, stamp_key,
                                      time_from_msg)
from contibot_sim.ros_params import ParameterSet

from . import laws
from .law import ReferenceSample
from contibot_sim.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
KEEP = 50   # unmatched messages kept while waiting for their partner


class ControllerNode(Node):
    def __init__(self, law_name: str) -> None:
        super().__init__(f"{law_name}_controller")
        self.law_name = law_name
        self.params = ParameterSet(self, laws.SPECS[law_name], self._on_change)
        self.law = laws.build(law_name, self.params.values)
        self._states: OrderedDict[int, JointState] = OrderedDict()
        self._refs: OrderedDict[int, Reference] = OrderedDict()
        self._last_t: float | None = None
        # The answer to the newest state, sent again unchanged when that state comes
        # again (the plant re-sends a state nobody answered): answering twice is harmless.
        self._last_answer: tuple[int, ActuatorForces, ControllerState] | None = None
        self.pub_forces = self.create_publisher(ActuatorForces, "~/actuator_forces", LOOP_WRITE_QOS)
        self.pub_state = self.create_publisher(ControllerState, "~/state", LOOP_WRITE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOOP_READ_QOS)
        self.create_subscription(Reference, "reference", self._on_reference, LOOP_READ_QOS)
        # Which controller the manager relays (latched). A standby law keeps computing
        # from every state but freezes its adaptation (anti-windup, see pd_fsmc); with
        # no manager in the graph a controller counts as active.
        self.active = True
        self._first_active_msg = True
        self.create_subscription(String, "active_controller", self._on_active, LATCHED)
        self.get_logger().info(f"{law_name} controller ready")

    def _on_active(self, msg: String) -> None:
        active = msg.data == self.law_name
        if self._first_active_msg and not active:
            # What it adapted before it heard from the manager came from another law's
            # errors (or from none): start the standby clean.
            self.law.reset()
        self._first_active_msg = False
        if active != self.active:
            self.get_logger().info("active: forces reach the plant" if active else
                                   "standby: tracking, adaptation frozen")
        self.active = active
        self.law.adapting = active

    def _on_change(self, changes: dict) -> str:
        try:
            new = laws.build(self.law_name, {**self.params.values, **changes})
        except ValueError as exc:
            return str(exc)
        laws.carry_state(self.law, new)
        new.adapting = self.active
        self.law = new
        return ""

    @staticmethod
    def _remember(box: OrderedDict, key: int, msg) -> None:
        box[key] = msg
        while len(box) > KEEP:
            box.popitem(last=False)

    def _on_state(self, msg: JointState) -> None:
        key = stamp_key(msg.header.stamp)
        if self._last_answer is not None and key == self._last_answer[0]:
            self.pub_forces.publish(self._last_answer[1])
            self.pub_state.publish(self._last_answer[2])
            return
        ref = self._refs.pop(key, None)
        if ref is None:
            self._remember(self._states, key, msg)
        else:
            self._compute(msg, ref)

    def _on_reference(self, msg: Reference) -> None:
        key = stamp_key(msg.header.stamp)
        state = self._states.pop(key, None)
        if state is None:
            self._remember(self._refs, key, msg)
        else:
            self._compute(state, msg)

    def _compute(self, state: JointState, ref_msg: Reference) -> None:
        try:
            q, qd = joint_state_arrays(state)
            r = [np.array(x) for x in reference_arrays(ref_msg)]
            if not all(np.all(np.isfinite(x)) and x.shape == (6,) for x in r):
                raise ValueError("reference needs six finite positions, velocities, accelerations")
        except ValueError as exc:
            self.get_logger().warn(f"ignored input: {exc}", throttle_duration_sec=1.0)
            return
        t = time_from_msg(state.header.stamp)
        if self._last_t is not None and t < self._last_t:
            self.law.reset()   # the plant was reset: time went back
            self._last_t = None
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        start = time.perf_counter()
        out = self.law.update(t, dt, np.array(q), np.array(qd), ReferenceSample(*r))
        elapsed = time.perf_counter() - start
        if not np.all(np.isfinite(out.u)):
            self.get_logger().error("law produced non-finite forces; not published",
                                    throttle_duration_sec=1.0)
            return
        forces = forces_msg(out.u, state.header.stamp)
        self.pub_forces.publish(forces)
        msg = ControllerState()
        msg.header.stamp = state.header.stamp
        msg.controller = self.law_name
        msg.error, msg.error_rate, msg.sliding_surface = out.error, out.error_rate, out.surface
        msg.tau, msg.tau_pd, msg.tau_model = out.tau, out.tau_pd, out.tau_model
        msg.tau_fuzzy, msg.tau_sliding = out.tau_fuzzy, out.tau_sliding
        msg.compute_time = elapsed
        self.pub_state.publish(msg)
        self._last_answer = (stamp_key(state.header.stamp), forces, msg)


def main_pd(args=None) -> None:
    spin(lambda: ControllerNode("pd"), "pd_controller", args)


def main_smc(args=None) -> None:
    spin(lambda: ControllerNode("smc"), "smc_controller", args)


def main_pd_fsmc(args=None) -> None:
    spin(lambda: ControllerNode("pd_fsmc"), "pd_fsmc_controller", args)


def main_ctc(args=None) -> None:
    spin(lambda: ControllerNode("ctc"), "ctc_controller", args)
