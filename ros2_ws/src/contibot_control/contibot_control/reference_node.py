"""Node ``reference``: the reference for every joint state's stamp, one period ahead.

Publishing the sample for exactly a state's time keeps controllers deterministic (they
pair a state with the reference of its stamp: lockstep runs repeat bit for bit) and puts
the reference in every bag. Each state is answered with the sample for the next state's
stamp (this one's plus the last step between stamps), so that the reference is already
at the controllers when that state arrives and this node is not on the loop's path from
state to forces. A state whose stamp was not foreseen (the first, a re-send, a reset, a
changed rate) gets its own sample on arrival as well. A parameter change re-publishes
the sample already sent ahead with the new reference (a controller keeps the newest
message for a stamp), so it applies from the next state on. ``send_ahead`` false is the
old way (each state's own sample on arrival), the baseline the bench compares with.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from rclpy.node import Node
from sensor_msgs.msg import JointState

from contibot_common.conversions import stamp_key, time_from_msg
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
        self._last: int | None = None     # the newest state's stamp [ns]
        self._ahead: int | None = None    # the stamp whose sample was sent ahead [ns]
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
        if self._ahead is not None:
            self._publish(self._ahead)

    def _publish(self, key: int) -> None:
        stamp = Time(sec=key // 1_000_000_000, nanosec=key % 1_000_000_000)
        sample = self.reference.sample(time_from_msg(stamp))
        out = ReferenceMsg()
        out.header.stamp = stamp
        out.position, out.velocity, out.acceleration = sample.q_ref, sample.q_ref_dot, sample.q_ref_ddot
        self.pub.publish(out)

    def _on_state(self, msg: JointState) -> None:
        key = stamp_key(msg.header.stamp)
        if key != self._ahead:
            self._publish(key)       # not foreseen (or a re-send: answered again, harmlessly)
        last, self._last = self._last, key
        if not self.params["send_ahead"]:
            self._ahead = None
        elif last is not None and key > last:
            self._ahead = 2 * key - last
            self._publish(self._ahead)
        elif last is None or key < last:
            self._ahead = None       # the first state, or time went back (a reset)


def main(args=None) -> None:
    spin(ReferenceNode, "reference")
