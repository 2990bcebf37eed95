"""Node ``reference``: answers every joint state with the reference for its stamp.

Publishing the sample for exactly the state's time keeps controllers deterministic
(lockstep runs repeat bit for bit) and puts the reference in every bag.
"""
from __future__ import annotations

import math

from rclpy.node import Node
from sensor_msgs.msg import JointState

from contibot_common.conversions import time_from_msg
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin
from contibot_common.ros_params import ParameterSet, Spec
from contibot_msgs.msg import Reference as ReferenceMsg
from contibot_sim.dynamics import ContinuumParams, rest_state

from .reference import DEFAULT_AMPLITUDE, DEFAULT_PHASE, Reference

SPECS = [
    Spec("kind", "sine", "trajectory shape", choices=("sine", "step", "constant")),
    Spec("amplitude", list(DEFAULT_AMPLITUDE), "amplitude per coordinate [m | rad]", -1.0, 1.0, length=6),
    Spec("frequency", 0.5, "sine frequency [Hz]", 0.0, 100.0, open_lo=True),
    Spec("center", rest_state(ContinuumParams()).tolist(), "centre / constant value "
         "(default: the default robot's rest state)", -2.0, 2.0, length=6),
    Spec("step_time", 0.0, "time of the step [s]", 0.0, 1e6),
    Spec("phase", DEFAULT_PHASE, "sine phase at t = 0 [rad] (default pi/2: the reference starts "
         "at its maximum, a step away from the robot at rest)", -2.0 * math.pi, 2.0 * math.pi),
]


class ReferenceNode(Node):
    def __init__(self) -> None:
        super().__init__("reference")
        self.params = ParameterSet(self, SPECS, self._on_change)
        self.reference = self._make(self.params.values)
        self.pub = self.create_publisher(ReferenceMsg, "reference", LOOP_WRITE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOOP_READ_QOS)

    @staticmethod
    def _make(v: dict) -> Reference:
        return Reference(v["kind"], v["amplitude"], v["frequency"], v["center"], v["step_time"],
                         v["phase"])

    def _on_change(self, changes: dict) -> str:
        try:
            self.reference = self._make({**self.params.values, **changes})
        except ValueError as exc:
            return str(exc)
        return ""

    def _on_state(self, msg: JointState) -> None:
        sample = self.reference.sample(time_from_msg(msg.header.stamp))
        out = ReferenceMsg()
        out.header.stamp = msg.header.stamp
        out.position, out.velocity, out.acceleration = sample.q_ref, sample.q_ref_dot, sample.q_ref_ddot
        self.pub.publish(out)


def main(args=None) -> None:
    spin(ReferenceNode, "reference")
