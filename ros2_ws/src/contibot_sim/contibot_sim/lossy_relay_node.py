"""Node ``lossy_relay``: a faulty transport between two topics, for fault tests.

Subscribes ``input_topic`` and republishes every message on ``output_topic`` unchanged
(serialized bytes, never decoded, so any message type works), except that, drawn per
message from a seeded generator (two draws per message, so the decisions are a fixed
function of the message's position in the stream):

- with probability ``drop`` the message is dropped;
- otherwise, with probability ``delay_fraction``, it is held back ``delay`` seconds;
- otherwise it is forwarded at once.

By default the link keeps its order (``reorder`` false): a message behind a delayed one
waits for it, as on an ordered link; with ``reorder`` true later messages overtake the
delayed ones (a datagram link). Counts (received, dropped, delayed, forwarded, pending)
are published as JSON (std_msgs/String) on ``~/status`` every ``status_period`` and
logged when the node exits (received = dropped + forwarded + pending + unsent, unsent:
a delayed message whose publish failed because the node was shutting down). Put it in a
graph with remapping, e.g. between the plant
and the control side::

    lossy_relay --ros-args -r __node:=states_relay -p input_topic:=joint_states \\
        -p output_topic:=lossy/joint_states -p drop:=0.1
    pd_controller --ros-args -r joint_states:=lossy/joint_states
"""
from __future__ import annotations

import heapq
import importlib
import json
import random
import threading
import time

from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from contibot_common.node_util import spin
from contibot_common.ros_params import ParameterSet

from .parameters import LOSSY_RELAY


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type`` (or ``pkg/Type``); ValueError with the reason."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != "msg":
        raise ValueError(f"message_type must be pkg/msg/Type, got {type_name!r}")
    pkg, _, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"message_type {type_name!r}: no such message type is installed "
                         f"(is the package built and sourced?)") from None


def combination_reason(values: dict) -> str:
    if values["delay_fraction"] > 0.0 and values["delay"] <= 0.0:
        return (f"delay_fraction {values['delay_fraction']} needs delay > 0 "
                f"(delay is {values['delay']})")
    return ""


class LossyRelay(Node):
    def __init__(self) -> None:
        super().__init__("lossy_relay")
        self.params = ParameterSet(self, LOSSY_RELAY, self._validate)
        v = self.params.values
        reason = combination_reason(v)
        if reason:
            raise ValueError(reason)
        msg_type = message_class(v["message_type"])
        qos = QoSProfile(depth=v["depth"], reliability=ReliabilityPolicy.RELIABLE)
        try:
            self.pub = self.create_publisher(msg_type, v["output_topic"], qos)
            self.create_subscription(msg_type, v["input_topic"], self._on_message, qos, raw=True)
        except Exception as exc:   # rclpy's invalid-name errors name the topic
            text = " ".join(str(exc).split())
            raise ValueError(f"input_topic/output_topic: {text}") from None
        self.input_name = self.resolve_topic_name(v["input_topic"])
        self.output_name = self.resolve_topic_name(v["output_topic"])
        if self.input_name == self.output_name:
            raise ValueError(f"input_topic and output_topic are both {self.input_name}: "
                             "the relay would feed itself")
        self.rng = random.Random(v["seed"])
        # received = dropped + forwarded + pending (+ unsent: held back when the node
        # shut down under it)
        self.counts = dict(received=0, dropped=0, delayed=0, forwarded=0, unsent=0)
        self._queue: list[tuple[float, int, bytes]] = []   # (release time, order, data)
        self._order = 0
        self._last_release = 0.0
        self._cv = threading.Condition()
        self._pub_lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._release_loop, name="relay-delay",
                                        daemon=True)
        self._thread.start()
        self.pub_status = self.create_publisher(String, "~/status", 10)
        self.create_timer(v["status_period"], self._publish_status)
        self.get_logger().info(
            f"relaying {self.input_name} -> {self.output_name} [{v['message_type']}]: "
            f"drop {v['drop']}, delay {v['delay_fraction']} of the rest by {v['delay']} s, "
            f"{'reordering' if v['reorder'] else 'in order'}, seed {v['seed']}")

    def _validate(self, changes: dict) -> str:
        return combination_reason({**self.params.values, **changes})

    def _publish(self, data: bytes) -> None:
        with self._pub_lock:
            self.pub.publish(data)
            self.counts["forwarded"] += 1

    def _on_message(self, data: bytes) -> None:
        drop_draw, delay_draw = self.rng.random(), self.rng.random()
        self.counts["received"] += 1
        if drop_draw < self.params["drop"]:
            self.counts["dropped"] += 1
            return
        delayed = delay_draw < self.params["delay_fraction"]
        now = time.monotonic()
        release = now + (self.params["delay"] if delayed else 0.0)
        if delayed:
            self.counts["delayed"] += 1
        with self._cv:
            if not self.params["reorder"]:
                release = max(release, self._last_release)   # never before the one ahead
                self._last_release = release
            if release <= now and (self.params["reorder"] or not self._queue):
                direct = True
            else:
                direct = False
                self._order += 1
                heapq.heappush(self._queue, (release, self._order, data))
                self._cv.notify()
        if direct:
            self._publish(data)

    def _release_loop(self) -> None:
        while True:
            with self._cv:
                while not self._stop and (not self._queue or
                                          self._queue[0][0] > time.monotonic()):
                    timeout = None if not self._queue else self._queue[0][0] - time.monotonic()
                    self._cv.wait(timeout)
                if self._stop:
                    return
                _, _, data = heapq.heappop(self._queue)
            try:
                self._publish(data)
            except Exception:   # the context went away under a last publish: stopping
                self.counts["unsent"] += 1
                return

    def pending(self) -> int:
        with self._cv:
            return len(self._queue)

    def summary(self) -> dict:
        return {**self.counts, "pending": self.pending(), "input": self.input_name,
                "output": self.output_name}

    def _publish_status(self) -> None:
        self.pub_status.publish(String(data=json.dumps(self.summary())))

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=2.0)
        s = self.summary()
        share = s["dropped"] / s["received"] if s["received"] else 0.0
        self.get_logger().info(
            f"relay {s['input']} -> {s['output']} done: received {s['received']}, "
            f"dropped {s['dropped']} ({100 * share:.1f} %), delayed {s['delayed']}, "
            f"forwarded {s['forwarded']}, discarded at exit {s['pending'] + s['unsent']}; "
            f"counts {json.dumps(s)}")


def main(args=None) -> None:
    # Raw subscriptions: the SingleThreadedExecutor (the Jazzy EventsExecutor cannot
    # dispatch them).
    # (A start value outside a declared range raises InvalidParameterValueException in
    # declare_parameter: one line and exit code 2 as well.)
    spin(LossyRelay, "lossy_relay", args, stop=LossyRelay.close, executor="single",
         errors=(ValueError, InvalidParameterValueException))


if __name__ == "__main__":
    main()
