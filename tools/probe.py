"""The probe of the tests and tools: a node in the harness's own process.

:class:`Probe` is spun in a background thread, with decoded collectors
(:meth:`Probe.collect`: receive time and message), raw (serialized, undecoded) collectors
(:meth:`Probe.stream`) that keep the receive time, the CDR bytes, the publisher's sequence
number and source timestamp of every message, service calls (a new client per attempt)
and the standard parameter services. Used by tools/faults.py, tools/soak.py and, through
``tests/graph.py``, the graph tests; rclpy is imported when a probe is made.
"""
from __future__ import annotations

import struct
import sys
import threading
import time
from typing import Any

from harness import WaitTimeout, signals_held, wait_for

# -- CDR helpers ----------------------------------------------------------------------

def cdr_stamp(data: bytes) -> int:
    """header.stamp [ns] of a serialized message whose first field is std_msgs/Header."""
    fmt = "<iI" if data[1] == 1 else ">iI"
    sec, nanosec = struct.unpack_from(fmt, data, 4)
    return sec * 1_000_000_000 + nanosec


# -- the probe --------------------------------------------------------------------------

class Stream:
    """Every message of one topic as the probe received it."""

    def __init__(self, topic: str) -> None:
        self.topic = topic
        # (receive time [monotonic s], CDR bytes, publication sequence number, source ts [ns])
        self.items: list[tuple[float, bytes, int, int]] = []

    def on_message(self, data: bytes, info) -> None:
        self.items.append((time.monotonic(), data, int(info.get("publication_sequence_number") or 0),
                           int(info.get("source_timestamp") or 0)))

    def since(self, t: float) -> list[tuple[float, bytes, int, int]]:
        items = self.items
        lo, hi = 0, len(items)
        while lo < hi:              # receive times are increasing: bisect
            mid = (lo + hi) // 2
            if items[mid][0] < t:
                lo = mid + 1
            else:
                hi = mid
        return items[lo:]

    def between(self, t0: float, t1: float):
        return [m for m in self.since(t0) if m[0] < t1]

    def last(self):
        return self.items[-1] if self.items else None


class Probe:
    """A node in this process, spun in a background thread (``name``: its node name)."""

    def __init__(self, name: str = "probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.topics: list[str] = []
        self._stop = False
        self._thread = threading.Thread(target=self._spin, name="probe-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and self.rclpy.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception as exc:   # never die silently: say it and go on
                if self._stop or not self.rclpy.ok():
                    return
                print(f"probe: callback failed: {exc!r}", file=sys.stderr, flush=True)

    def collect(self, msg_type, topic: str, qos: int = 10) -> list:
        """Subscribe; the list the decoded messages land in, as (receive time, message)."""
        box: list = []
        self.node.create_subscription(msg_type, topic, lambda m: box.append((time.monotonic(), m)), qos)
        self.topics.append(topic)
        return box

    def wait_discovered(self, timeout: float = 30.0) -> None:
        """Until every collected topic has a publisher known to this node (so that a
        paused plant can be resumed without the probe missing the start)."""
        wait_for(lambda: all(self.node.count_publishers(t) > 0 for t in self.topics), timeout,
                 f"publishers of {self.topics}")

    def stream(self, msg_type, topic: str, depth: int = 1000, latched: bool = False) -> Stream:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
        s = Stream(topic)
        s.subscription = self.node.create_subscription(msg_type, topic, s.on_message, qos, raw=True)
        return s

    def drop(self, stream: Stream) -> None:
        self.node.destroy_subscription(stream.subscription)

    def subscriber_nodes(self, topic: str) -> list[str]:
        return [i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)]

    def wait_recording(self, topics, timeout: float = 60.0, grace: float = 0.5) -> None:
        """Until the node named ``recorder`` subscribes to every topic, then ``grace`` s for
        the publishers to match it (what launch.sh does before time starts). A subscriber
        count alone can be met by the graph's other nodes before the recorder is there."""
        wait_for(lambda: all("recorder" in self.subscriber_nodes(t) for t in topics), timeout,
                 "the recorder to subscribe to " + ", ".join(topics))
        time.sleep(grace)

    def publisher_nodes(self, topic: str) -> list[str]:
        return [i.node_name for i in self.node.get_publishers_info_by_topic(topic)]

    def call(self, srv_type, name: str, request, timeout: float = 10.0, attempts: int = 3):
        """A service call; each attempt with a new client (a client made before the server
        was discovered, or matched to a killed server's leftover, may never be answered)."""
        last = ""
        for _ in range(attempts):
            client = self.node.create_client(srv_type, name)
            try:
                if not client.wait_for_service(timeout_sec=timeout):
                    last = f"service {name} not available within {timeout} s"
                    continue
                from contibot_common import service_call
                # once per attempt: a test's reset or play_next must not be served twice
                answer = service_call.call(client, request, timeout, time.sleep, resend=None)
                if answer is not None:
                    return answer
                last = f"no answer from {name} within {timeout} s"
            finally:
                self.node.destroy_client(client)
        raise WaitTimeout(f"{last} ({attempts} attempts)")

    def get_parameters(self, node: str, names: list[str], timeout: float = 10.0,
                       attempts: int = 3) -> dict[str, Any]:
        """Values by name, through the standard rcl_interfaces/srv/GetParameters service
        (arrays as lists); ``attempts`` calls of at most ``timeout`` s each."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        answer = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names), timeout,
                           attempts)
        values = {}
        for name, value in zip(names, answer.values):
            v = parameter_value_to_python(value)
            values[name] = v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, (list, tuple)) else v
        return values

    def set_parameters(self, node: str, values: dict[str, Any], timeout: float = 10.0) -> list:
        """Through the standard rcl_interfaces/srv/SetParameters service, as `ros2 param set`;
        one SetParametersResult per value."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
        return self.call(SetParameters, f"{node}/set_parameters", request, timeout).results

    def trigger(self, name: str, timeout: float = 10.0):
        from std_srvs.srv import Trigger
        return self.call(Trigger, name, Trigger.Request(), timeout)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        except Exception:
            pass


def decode(data: bytes, msg_type):
    """The message of CDR bytes (stop signals held meanwhile: :func:`harness.signals_held`)."""
    from rclpy.serialization import deserialize_message
    with signals_held():
        return deserialize_message(data, msg_type)
