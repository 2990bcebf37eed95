"""Node ``reference``: answers every joint state with the reference for its stamp.

Publishing the sample for exactly the state's time keeps controllers deterministic
(lockstep runs repeat bit for bit) and puts the reference in every bag.
"""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState

from contibot_common.conversions import time_from_msg
from contibot_common.node_util import LOOP_READ_QOS, LOOP_WRITE_QOS, spin
from contibot_common.ros_params import ParameterSet
from contibot_msgs.msg import Reference as ReferenceMsg

from .parameters import REFERENCE
from .reference import Reference


class ReferenceNode(Node):
    def __init__(self) -> None:
        super().__init__("reference")
        self.params = ParameterSet(self, REFERENCE, self._validate, self._apply)
        self.reference = self._make(self.params.values)
        self.pub = self.create_publisher(ReferenceMsg, "reference", LOOP_WRITE_QOS)
        self.create_subscription(JointState, "joint_states", self._on_state, LOOP_READ_QOS)

    @staticmethod
    def _make(v: dict) -> Reference:
        return Reference(v["kind"], v["amplitude"], v["frequency"], v["center"], v["step_time"],
                         v["phase"])

    def _validate(self, changes: dict) -> str:
        """On-set: would these values make a reference? (Nothing changes.)"""
        try:
            self._make({**self.params.values, **changes})
        except ValueError as exc:
            return str(exc)
        return ""

    def _apply(self, changes: dict) -> None:
        """Post-set: the new reference, from the next joint state on."""
        self.reference = self._make(self.params.values)

    def _on_state(self, msg: JointState) -> None:
        sample = self.reference.sample(time_from_msg(msg.header.stamp))
        out = ReferenceMsg()
        out.header.stamp = msg.header.stamp
        out.position, out.velocity, out.acceleration = sample.q_ref, sample.q_ref_dot, sample.q_ref_ddot
        self.pub.publish(out)


def main(args=None) -> None:
    spin(ReferenceNode, "reference")
