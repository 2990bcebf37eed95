"""Node ``arm_markers``: the arm and its reference pose as ``visualization_msgs/MarkerArray``.

Subscribes ``joint_states`` (sensor_msgs/JointState, names s1..theta3) and ``reference``
(contibot_msgs/Reference) and publishes ``arm_markers`` in frame ``base`` (topic names
relative, so a namespace moves them all). The shape comes from ``contibot_viz.geometry``
(the arm in the x-z plane, hanging along -z); marker namespaces:

- ``backbone`` (LINE_STRIP), ``module_ends`` (SPHERE_LIST, base and module ends),
  ``actuators`` (LINE_LIST, actuator 1 red, actuator 2 blue), ``discs`` (LINE_LIST);
- ``reference/backbone``, ``reference/module_ends``, ``reference/actuators``: the reference
  pose as a translucent ghost, once a reference has arrived.

With ``publish_tf`` (default), each array comes with the frames ``module_1..3`` at the
module ends on ``tf`` (tf2_msgs/TFMessage, parent ``base``, stamped as the joint state:
the frames the Foxglove bridge sends, ``scene.module_frames``), and ``world_frame`` ->
``base`` (identity, the arm's mount) is on ``tf_static`` (latched), so RViz, Foxglove and
any tf2 listener show the arm through the standard frames.

At most ``publish_rate`` arrays per second, and only when a joint state or reference
arrived since the last one (a paused plant costs nothing). The topic is latched
(transient local, depth 1), so a viewer that connects late still gets the last pose.
Subscriptions are best effort, depth 1: a viewer never makes the plant resend.

Bad input is refused on arrival with a throttled warning and counted (``refused``):
joint states with wrong names or lengths or a non-finite value (the rule every contibot
node applies, ``conversions.joint_state_arrays``), references with a non-finite position.
Nothing from a refused message is drawn. A ``world_frame`` that is not a frame name, or
is one of the arm's own, ends the node at start-up with the reason (exit 2).
"""
from __future__ import annotations

import math
import re

import numpy as np
from geometry_msgs.msg import Point, TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray

from contibot_common.conversions import joint_state_arrays
from contibot_common.node_util import spin
from contibot_common.ros_params import ParameterSet
from contibot_msgs.msg import Reference

from .geometry import ArmShape, arm_shape
from .parameters import MARKERS
from .scene import module_frames

FRAME = "base"
VIEWER_READ_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
FRAME_ID = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

# (r, g, b) of each part; the ghost draws the same parts at GHOST_ALPHA
COLORS = {"backbone": (0.15, 0.15, 0.2), "module_ends": (1.0, 0.55, 0.0),
          "actuator1": (0.85, 0.15, 0.15), "actuator2": (0.15, 0.35, 0.85), "discs": (0.4, 0.4, 0.4)}
GHOST = (0.1, 0.75, 0.3)
GHOST_ALPHA = 0.35
LINE_WIDTH = 0.006   # [m]
SPHERE = 0.025       # [m]


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in xyz.reshape(-1, 3)]


def _color(rgb: tuple[float, float, float], alpha: float) -> ColorRGBA:
    return ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _marker(ns: str, kind: int, points: np.ndarray, size: float, header) -> Marker:
    m = Marker(ns=ns, id=0, type=kind, action=Marker.ADD, frame_locked=False)
    m.header = header
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = size
    m.points = _points(points)
    return m


def transform(parent: str, child: str, stamp, origin=(0.0, 0.0, 0.0),
              rotation=(0.0, 0.0, 0.0, 1.0)) -> TransformStamped:
    """``child`` in ``parent`` at ``stamp``: origin [m], rotation (x, y, z, w)."""
    t = TransformStamped(child_frame_id=child)
    t.header.stamp, t.header.frame_id = stamp, parent
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, origin)
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = map(float, rotation)
    return t


def frames_message(q, stamp, l: float) -> TFMessage:
    """The module frames of pose ``q`` (``scene.module_frames``) from ``base``, at ``stamp``."""
    return TFMessage(transforms=[transform(FRAME, name, stamp, origin, rotation)
                                 for name, origin, rotation in module_frames(q, l)])


def shape_markers(shape: ArmShape, header, prefix: str = "", ghost: bool = False) -> list[Marker]:
    """One pose's markers (``prefix`` before each namespace; ``ghost``: translucent, one colour)."""
    alpha = GHOST_ALPHA if ghost else 1.0

    def paint(marker: Marker, part: str) -> Marker:
        marker.color = _color(GHOST if ghost else COLORS[part], alpha)
        return marker

    markers = [
        paint(_marker(prefix + "backbone", Marker.LINE_STRIP, shape.backbone, 2 * LINE_WIDTH, header),
              "backbone"),
        paint(_marker(prefix + "module_ends", Marker.SPHERE_LIST,
                      np.concatenate([shape.base[None], shape.module_ends]), SPHERE, header), "module_ends"),
    ]
    # LINE_LIST: one segment per pair of points; actuators keep their own colour per point
    segments = np.stack([shape.actuators[..., :-1, :], shape.actuators[..., 1:, :]], axis=-2)  # (3,2,K-1,2,3)
    actuators = _marker(prefix + "actuators", Marker.LINE_LIST, segments, LINE_WIDTH, header)
    actuators.color = _color(GHOST, alpha) if ghost else _color(COLORS["actuator1"], alpha)
    if not ghost:
        per_point = [COLORS["actuator1"] if j == 0 else COLORS["actuator2"]
                     for _ in range(3) for j in range(2) for _ in range(segments.shape[2] * 2)]
        actuators.colors = [_color(c, alpha) for c in per_point]
    markers.append(actuators)
    if not ghost:
        markers.append(paint(_marker(prefix + "discs", Marker.LINE_LIST, shape.discs, LINE_WIDTH, header),
                             "discs"))
    return markers


class ArmMarkersNode(Node):
    def __init__(self) -> None:
        super().__init__("arm_markers")
        self.params = ParameterSet(self, MARKERS, apply=self._apply)
        self.refused = 0
        self._state: JointState | None = None      # newest accepted joint state
        self._q: list[float] | None = None
        self._q_ref: list[float] | None = None
        self._fresh = False                         # something arrived since the last publish
        self.pub = self.create_publisher(MarkerArray, "arm_markers", LATCHED_QOS)
        self.pub_tf = None
        world = self.params["world_frame"]
        own = (FRAME, *(f"module_{i}" for i in (1, 2, 3)))
        if not FRAME_ID.fullmatch(world) or world in own:
            raise ValueError(f"world_frame must be a frame name (letters, digits and _, not starting "
                             f"with a digit) other than the arm's own {list(own)}; got {world!r}")
        if self.params["publish_tf"]:
            # tf2's own QoS: tf reliable, depth 100; tf_static reliable, transient local, depth 1.
            self.pub_tf = self.create_publisher(TFMessage, "tf", TF_QOS)
            self.pub_tf_static = self.create_publisher(TFMessage, "tf_static", LATCHED_QOS)
            mount = transform(self.params["world_frame"], FRAME, self.get_clock().now().to_msg())
            self.pub_tf_static.publish(TFMessage(transforms=[mount]))
        self.create_subscription(JointState, "joint_states", self._on_state, VIEWER_READ_QOS)
        self.create_subscription(Reference, "reference", self._on_reference, VIEWER_READ_QOS)
        self._timer = self.create_timer(1.0 / self.params["publish_rate"], self._publish)
        self.get_logger().info(f"arm_markers: up to {self.params['publish_rate']} Hz in frame '{FRAME}'")

    def _apply(self, changes: dict) -> None:
        """Post-set: a new publish_rate replaces the timer."""
        if "publish_rate" in changes:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / changes["publish_rate"], self._publish)

    def _refuse(self, what: str, reason: str) -> None:
        self.refused += 1
        self.get_logger().warn(f"refused {what}: {reason} ({self.refused} inputs refused so far)",
                               throttle_duration_sec=1.0)

    def _on_state(self, msg: JointState) -> None:
        try:
            q, _ = joint_state_arrays(msg)
        except ValueError as exc:
            self._refuse("joint_states", str(exc))
            return
        self._state, self._q, self._fresh = msg, q, True

    def _on_reference(self, msg: Reference) -> None:
        q_ref = list(msg.position)
        if len(q_ref) != 6 or not all(math.isfinite(x) for x in q_ref):
            self._refuse("reference", f"position must be 6 finite values, got {q_ref}")
            return
        self._q_ref, self._fresh = q_ref, True

    def _publish(self) -> None:
        if not self._fresh or self._state is None:
            return
        self._fresh = False
        header = self._state.header
        header.frame_id = FRAME
        l = self.params["l"]
        out = MarkerArray()
        out.markers = shape_markers(arm_shape(self._q, l), header)
        if self._q_ref is not None:
            out.markers += shape_markers(arm_shape(self._q_ref, l), header, "reference/", ghost=True)
        self.pub.publish(out)
        if self.pub_tf is not None:
            self.pub_tf.publish(frames_message(self._q, header.stamp, l))


def main(args=None) -> None:
    spin(ArmMarkersNode, "arm_markers", args)


if __name__ == "__main__":
    main()
