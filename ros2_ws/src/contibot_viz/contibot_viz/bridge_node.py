"""Node ``foxglove_bridge``: the running graph, live in Foxglove and in the browser panel.

A Foxglove WebSocket server (``foxglove-sdk``; subprotocol ``foxglove.sdk.v1``) on
``host:port`` (127.0.0.1:8765 by default; another interface needs ``allow_remote``):

- channels: the graph's topics as JSON (``joint_states``, ``actuator_forces``,
  ``reference``, ``<law>_controller/state``, ``status``, ``controller_switch``,
  ``active_controller``, ``/diagnostics``), the arm as ``foxglove.SceneUpdate`` on
  ``arm_scene`` with ``foxglove.FrameTransforms`` on ``tf`` (frame ``base``), and
  ``panel/scene``, the same scene as JSON for the browser panel. Names are relative: the
  node's namespace (``-r __ns:=/robot1``) selects the robot. High-rate topics are
  subscribed only while a client subscribes to them (or to the scene), and forwarded
  at most ``topic_rate`` times per second; scenes go out at ``scene_rate``, each stamped
  (log time) with the joint state it shows.
- parameter ``<namespace>/controller_manager.active_controller`` (Parameters
  capability) and services ``pause``, ``resume``, ``reset``, ``switch_controller``: what a
  client may do, done over the graph's ROS services (``bridge.Actions``).

The panel (``web/``) is served over HTTP on ``host:panel_port`` and speaks the same
protocol to this server. Every client input is checked; a refusal is one status line
to the clients and a warning in the log, and the server keeps serving. ROS callbacks
never wait for the WebSocket side: they hand messages to a bounded outbox that a worker
thread encodes and sends (the oldest is dropped, and counted, when it is full).
"""
from __future__ import annotations

import sys
import threading
import time
from collections import OrderedDict, deque

import foxglove
from foxglove import Channel, Parameter, Schema
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from foxglove.websocket import Capability
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from contibot_common.conversions import joint_state_arrays, stamp_key
from contibot_common.node_util import spin
from contibot_common.ros_params import ParameterSet
from contibot_control.registry import LAW_NAMES
from contibot_msgs.msg import ActuatorForces, ControllerState, ControllerSwitch, PlantStatus, Reference

from . import msg_json, scene
from .bridge import Actions, Listener
from .bridge_protocol import RateGate, check_bind
from .panel_server import PanelServer
from .parameters import BRIDGE

try:
    from diagnostic_msgs.msg import DiagnosticArray
except ImportError:             # diagnostics are optional
    DiagnosticArray = None


# Best effort never slows the loop's writers; the depth rides out a moment of a busy executor.
FAST = QoSProfile(depth=20, reliability=ReliabilityPolicy.BEST_EFFORT)
SLOW = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
OUTBOX_SIZE = 256


class Forward:
    """One ROS topic forwarded to a JSON channel."""

    def __init__(self, name: str, msg_type: type, qos: QoSProfile, fast: bool = False,
                 keep_last: bool = False) -> None:
        self.name, self.msg_type, self.qos = name, msg_type, qos
        self.fast = fast               # high rate: subscribed on demand, rate-limited
        self.keep_last = keep_last     # the last message goes again to each new subscriber
        self.channel: Channel | None = None
        self.gate: RateGate | None = None
        self.subscription = None
        self.last: bytes | None = None       # latched topics: sent again to a new subscriber


def forwards() -> list[Forward]:
    topics = [Forward("joint_states", JointState, FAST, True),
              Forward("actuator_forces", ActuatorForces, FAST, True),
              Forward("reference", Reference, FAST, True)]
    topics += [Forward(f"{law}_controller/state", ControllerState, FAST, True) for law in LAW_NAMES]
    topics += [Forward("status", PlantStatus, SLOW, keep_last=True),
               Forward("controller_switch", ControllerSwitch, LATCHED, keep_last=True),
               Forward("active_controller", String, LATCHED, keep_last=True)]
    if DiagnosticArray is not None:
        topics.append(Forward("/diagnostics", DiagnosticArray, SLOW))
    return topics


class BridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("foxglove_bridge")
        self.params = ParameterSet(self, BRIDGE)
        v = self.params.values
        warning = check_bind(v["host"], v["allow_remote"])
        if warning:
            self.get_logger().warn(warning)
        ns = self.get_namespace().rstrip("/")
        self.actions = Actions(self, lambda: self.params["call_timeout"])
        self.fox_context = foxglove.Context()
        self.outbox: deque = deque()
        self.dropped = 0
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._refs: OrderedDict[int, list[float]] = OrderedDict()   # stamp -> q_ref
        self._newest_ref: list[float] | None = None
        self._stamp = 0                      # newest joint state stamp [ns]: log time of the rest
        self._scene_gate = RateGate(v["scene_rate"])
        self.forwards = {f.name: f for f in forwards()}
        for f in self.forwards.values():
            topic = self.resolve_topic_name(f.name)
            f.channel = Channel(topic, message_encoding="json", context=self.fox_context,
                                schema=Schema(name=msg_json.type_name(f.msg_type), encoding="jsonschema",
                                              data=msg_json.dumps(msg_json.json_schema(f.msg_type))))
            f.gate = RateGate(v["topic_rate"]) if f.fast else None
        self.scene_channel = SceneUpdateChannel(self.resolve_topic_name("arm_scene"), context=self.fox_context)
        self.tf_channel = FrameTransformsChannel(self.resolve_topic_name("tf"), context=self.fox_context)
        self.panel_channel = Channel(self.resolve_topic_name("panel/scene"), message_encoding="json",
                                     context=self.fox_context,
                                     schema=Schema(name="contibot/PanelScene", encoding="jsonschema",
                                                   data=msg_json.dumps(scene.PANEL_SCHEMA)))
        for f in self.forwards.values():
            if not f.fast:
                self._subscribe(f)
        self.create_timer(0.2, self._update_subscriptions)
        self._worker = threading.Thread(target=self._work, name="bridge-out", daemon=True)
        self._worker.start()
        try:
            self.server = foxglove.start_server(
                name=f"contibot {ns or '/'}", host=v["host"], port=v["port"], context=self.fox_context,
                capabilities=[Capability.Parameters, Capability.Services, Capability.Time],
                server_listener=Listener(self.actions, self._on_subscribed), supported_encodings=["json"],
                services=self.actions.services())
        except RuntimeError as exc:
            self._stop_worker()
            raise ValueError(f"cannot listen on {v['host']}:{v['port']}: {exc}") from None
        self.actions.server = self.server
        self.panel = None
        if v["panel"]:
            try:
                self.panel = PanelServer(v["host"], v["panel_port"], self.server.port)
            except ValueError:
                # The WebSocket server already runs a thread of its own: stopped before the
                # process exits, or the interpreter's teardown races it (a crash, not code 2).
                self._stop_worker()
                self.server.stop()
                raise
            self.panel.start()
        where = f"; panel at http://{v['host']}:{self.panel.port}/" if self.panel else ""
        self.get_logger().info(f"Foxglove WebSocket at ws://{v['host']}:{self.server.port}{where}")

    # -- ROS side: never waits for a client ------------------------------------------
    def _subscribe(self, f: Forward) -> None:
        handler = {"joint_states": self._on_state, "reference": self._on_reference,
                   "active_controller": self._on_active}.get(f.name, self._on_message)
        f.subscription = self.create_subscription(f.msg_type, f.name, lambda m, f=f: handler(f, m), f.qos)

    def _update_subscriptions(self) -> None:
        """High-rate topics are subscribed only while someone needs them."""
        scene_wanted = any(c.has_sinks() for c in (self.scene_channel, self.tf_channel, self.panel_channel))
        for f in self.forwards.values():
            if not f.fast:
                continue
            wanted = f.channel.has_sinks() or (scene_wanted and f.name in ("joint_states", "reference"))
            if wanted and f.subscription is None:
                self._subscribe(f)
            elif not wanted and f.subscription is not None:
                self.destroy_subscription(f.subscription)
                f.subscription = None

    def _on_subscribed(self, channel_id: int) -> None:
        """A client subscribed (server thread): a latched topic's last message goes again."""
        for f in self.forwards.values():
            if f.channel.id() == channel_id and f.last is not None:
                self._post(("again", f))

    def _post(self, item: tuple) -> None:
        if len(self.outbox) >= OUTBOX_SIZE:
            self.outbox.popleft()
            self.dropped += 1
        self.outbox.append(item)
        self._wake.set()

    def _on_message(self, f: Forward, msg) -> None:
        if f.gate is None or f.gate.due(time.monotonic()):
            header = getattr(msg, "header", None)
            self._post(("topic", f, msg, stamp_key(header.stamp) if header is not None else self._stamp))

    def _on_state(self, f: Forward, msg: JointState) -> None:
        self._stamp = stamp_key(msg.header.stamp)
        if self._scene_gate.due(time.monotonic()):
            self._post(("scene", msg))
        if f.channel.has_sinks():
            self._on_message(f, msg)

    def _on_reference(self, f: Forward, msg: Reference) -> None:
        self._newest_ref = list(msg.position)
        self._refs[stamp_key(msg.header.stamp)] = self._newest_ref
        while len(self._refs) > 64:
            self._refs.popitem(last=False)
        if f.channel.has_sinks():
            self._on_message(f, msg)

    def _on_active(self, f: Forward, msg: String) -> None:
        self.actions.active = msg.data
        self._on_message(f, msg)
        self._post(("parameter", msg.data))

    # -- the worker: encodes and sends ------------------------------------------------
    def _work(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(0.5)
            self._wake.clear()
            while self.outbox:
                item = self.outbox.popleft()
                try:
                    self._send(item)
                except Exception as exc:  # noqa: BLE001 - one bad message must not end the bridge
                    self.get_logger().error(f"could not send {item[0]}: {exc!r}", throttle_duration_sec=5.0)

    def _send(self, item: tuple) -> None:
        kind = item[0]
        if kind == "topic":
            _, f, msg, log_time = item
            data = msg_json.to_json(msg)
            if f.keep_last:
                f.last = data
            f.channel.log(data, log_time=log_time)
        elif kind == "scene":
            self._send_scene(item[1])
        elif kind == "parameter":
            self.server.publish_parameter_values([Parameter(self.actions.param_name, value=item[1])])
        elif kind == "again":          # a new subscriber of a latched topic gets its last message
            f = item[1]
            if f.last is not None:
                f.channel.log(f.last, log_time=self._stamp)

    def _send_scene(self, msg: JointState) -> None:
        try:
            q, _ = joint_state_arrays(msg)
        except ValueError as exc:
            self.get_logger().warn(f"no scene for a bad joint state: {exc}", throttle_duration_sec=5.0)
            return
        key = stamp_key(msg.header.stamp)
        # The reference for this state's time (it answers the state, so it may be a moment
        # late: then the newest one there is).
        ref = self._refs.get(key) or self._newest_ref
        entities = scene.arm_entities(q, ref, self.params["actuator_spacing"])
        if self.scene_channel.has_sinks():
            self.scene_channel.log(scene.scene_update(entities, key), log_time=key)
        if self.tf_channel.has_sinks():
            self.tf_channel.log(scene.frame_transforms(q, key, self.params["actuator_spacing"]), log_time=key)
        if self.panel_channel.has_sinks():
            data = scene.scene_json(entities, key)
            data["q"] = q
            data["reference"] = ref
            data["error"] = None if ref is None else [r - x for r, x in zip(ref, q)]
            self.panel_channel.log(msg_json.dumps(data), log_time=key)
        self.server.broadcast_time(key)

    def _stop_worker(self) -> None:
        self._stop.set()
        self._wake.set()
        self._worker.join(timeout=2.0)

    def stop(self) -> None:
        self._stop_worker()
        if self.panel is not None:
            self.panel.stop()
        self.server.stop()
        if self.dropped:
            self.get_logger().info(f"{self.dropped} messages dropped by the full outbox")


def main(args=None) -> None:
    # The worker must get the GIL soon after a scene is posted, not after the default 5 ms
    # switch interval of the executor thread (the scene's latency tail).
    sys.setswitchinterval(1e-3)
    spin(BridgeNode, "foxglove_bridge", args, stop=BridgeNode.stop)


if __name__ == "__main__":
    main()
