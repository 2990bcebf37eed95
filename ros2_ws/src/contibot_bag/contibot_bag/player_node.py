"""Node ``player``: publishes a bag's messages with their recorded timing, like ``ros2 bag play``.

Messages go out serialized, as recorded, each ``(log_time - first) / rate`` after the
start, on publishers with the QoS the bag recorded (``offered_qos_profiles``). Options:
rate factor, loop, topic selection, start offset, remapping, ``/clock`` from the bag
time at ``clock_rate``, start paused, and services ``~/pause``, ``~/resume``,
``~/toggle_paused`` and ``~/play_next`` (std_srvs/Trigger; while paused, publishes the next
message at once, its topic and log time in the answer, like ``ros2 bag play``'s
play_next). Without ``loop`` the node exits at the end (code 0) and logs how late its
messages went out (p50/p99).

Delivery, for replays that must not lose a message whatever the load:
``wait_for_subscribers`` N holds the first message until every played topic has N
subscribers matched (after ``start_paused``'s resume); ``wait_for_all_acked`` T (seconds,
like ``ros2 bag play --wait-for-all-acked``) waits after each publish until every
reliable subscriber has acknowledged the message, at most T: on expiry a warning names
the topic and playback goes on (a subscriber that died must not stop a replay). Fast DDS
readers acknowledge on the writer's heartbeat (every 3 s by default), so on Fast DDS the
player gives its writers a 5 ms heartbeat (contibot_common.dds.fast_acks; a profiles file of
your own in FASTRTPS_DEFAULT_PROFILES_FILE takes its place): acks then come within milliseconds. Acked
means in the subscriber's history, not yet taken: a depth-1 reader can still be
overwritten by the next message, so a replay into such a node steps with ``~/play_next``
and waits for the node's answer (tests/test_bags_graph.py does).

A bag that is not intact is refused at start (code 2, one line); one that fails while
playing (changed or removed meanwhile) ends the node with ``player: playback failed: ...``
and code 1.

    ros2 run contibot_bag player --ros-args -p bag:=results/.../pd_dist0.0 -p rate:=2.0

Topics, types and the time range come from the bag's summary (mcap's get_summary); the
messages are read as a stream (memory stays flat for long bags), split files in order.
"""
from __future__ import annotations

import importlib
import threading
import time
from typing import Iterator

import numpy as np
import yaml
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from contibot_common.conversions import time_to_msg
from contibot_common.dds import fast_acks
from contibot_common.node_util import spin
from contibot_common.ros_params import ParameterSet

from .bag import BagError, bag_files, iter_records, one_line, summarize
from .parameters import PLAYER

_NO_WAIT = Duration(nanoseconds=0)     # wait_for_all_acked: check, do not block


def parse_remap(text: str) -> dict[str, str]:
    rules = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"remap: expected 'from:=to' items separated by commas, got {item!r}")
        rules[src] = dst
    return rules


def _policy(enum, value, allowed, default):
    """A recorded policy: rmw's name (version 9, "best_effort") or its number (older bags)."""
    try:
        policy = enum(value) if isinstance(value, int) and not isinstance(value, bool) \
            else enum(enum.get_from_short_key(str(value)))
    except (KeyError, ValueError):
        return default
    return policy if policy in allowed else default


def qos_from_yaml(text: str) -> QoSProfile:
    """Reliability and durability as recorded (the first publisher's offer), KEEP_LAST 1000.

    DDS discovery does not carry history and depth, so a recorded offer holds no usable
    values for them (rosbag2's player does the same: it takes depth from its own setting).
    A policy that is not reliable/best effort, volatile/transient local, or no policy at
    all, plays as reliable and volatile.
    """
    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    try:
        profiles = yaml.safe_load(text) if text else None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError):
        profiles = None        # a hint only: defaults
    if profiles and isinstance(profiles, list) and isinstance(profiles[0], dict):
        reliability = _policy(ReliabilityPolicy, profiles[0].get("reliability"),
                              (ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT), reliability)
        durability = _policy(DurabilityPolicy, profiles[0].get("durability"),
                             (DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL), durability)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=reliability,
                      durability=durability)


def message_class(type_name: str):
    """The installed Python class of ``pkg/msg/Type``; BagError when there is none."""
    parts = type_name.split("/")
    if len(parts) != 3 or not all(p.isidentifier() for p in parts):
        raise BagError(f"{type_name!r} is not a ROS 2 message type name (pkg/msg/Type)")
    pkg, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {type_name} is not installed here (source its workspace)") from None


class Player(Node):
    def __init__(self) -> None:
        super().__init__("player")
        self.params = ParameterSet(self, PLAYER)
        v = self.params.values
        if not v["bag"]:
            raise ValueError("bag: give the bag folder or .mcap file to play (-p bag:=PATH)")
        bag_files(v["bag"])                      # missing/empty: a clear error now
        self.remap = parse_remap(v["remap"])
        self.rate = v["rate"]
        self._topics_wanted = None if v["topics"] == ["all"] else set(v["topics"])
        self._scan()
        classes = {topic: message_class(type_name) for topic, (type_name, _) in self.bag_topics.items()
                   if self._topics_wanted is None or topic in self._topics_wanted}
        self._outputs = {}
        for topic, cls in classes.items():
            name = self.remap.get(topic, topic)
            try:
                self._outputs[topic] = self.create_publisher(cls, name, qos_from_yaml(self.bag_topics[topic][1]))
            except NameValidationException as exc:
                raise ValueError(f"{name!r} is not a valid topic name "
                                 f"({'remap' if topic in self.remap else 'in the bag'}: {one_line(exc)})") from None
        self._lock = threading.Lock()
        self._resumed = threading.Event()
        if not v["start_paused"]:
            self._resumed.set()
        self._stop = threading.Event()
        self._anchor: tuple[float, int] | None = None     # (wall, bag log time ns)
        self.lateness: list[float] = []
        self.published = 0
        # play_next: requests and what the playback thread did with them
        self._step_cond = threading.Condition()
        self._steps_asked = 0
        self._steps_done = 0
        self._last_step = ""
        self.outcome: str | None = None        # None: playing; "": done; else why it failed
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)
        self.create_service(Trigger, "~/toggle_paused", self._toggle)
        self.create_service(Trigger, "~/play_next", self._play_next)
        if v["clock_rate"] > 0:
            # (not self._clock: that is rclpy's Node clock, which create_timer needs)
            self._clock_pub = self.create_publisher(Clock, "/clock", 10)
            self.create_timer(1.0 / v["clock_rate"], self._publish_clock)
        self._thread = threading.Thread(target=self._play, name="player", daemon=True)
        self.get_logger().info(
            f"playing {v['bag']}: {len(self._outputs)} topic(s) at rate {self.rate}"
            f"{', loop' if v['loop'] else ''}{', paused' if v['start_paused'] else ''}")

    def _scan(self) -> None:
        """Topics, types and time range of the bag, from its summary (no message is read);
        checks the selection against them."""
        summary = summarize(self.params["bag"])
        if summary.start_ns is None:
            raise BagError(f"{self.params['bag']}: the bag holds no messages")
        for topic, info in summary.topics.items():
            if info.type_name is None:
                raise BagError(f"{topic}: no schema in the bag")
            if info.message_encoding != "cdr":
                raise BagError(f"{topic}: message encoding {info.message_encoding!r}, only cdr can be published")
        self.bag_topics: dict[str, tuple[str, str]] = {t: (i.type_name, i.qos) for t, i in summary.topics.items()}
        self.first_ns: int = summary.start_ns
        self.last_ns: int = summary.end_ns
        if self._topics_wanted is not None:
            unknown = sorted(self._topics_wanted - set(self.bag_topics))
            if unknown:
                raise ValueError(f"topics: {unknown} not in the bag; it has {sorted(self.bag_topics)}")
        for src in self.remap:
            if src not in self.bag_topics:
                raise ValueError(f"remap: {src!r} is not a topic of the bag; it has {sorted(self.bag_topics)}")

    # -- services ---------------------------------------------------------------------
    def _pause(self, request, response):
        with self._step_cond:
            self._resumed.clear()
        response.success, response.message = True, "playback paused"
        return response

    def _resume(self, request, response):
        with self._lock:
            self._anchor = None        # re-anchor: the rest keeps its spacing
        with self._step_cond:
            self._resumed.set()
            self._step_cond.notify_all()
        response.success, response.message = True, "playback resumed"
        return response

    def _toggle(self, request, response):
        return (self._resume if not self._resumed.is_set() else self._pause)(request, response)

    def _play_next(self, request, response):
        """While paused: the next message now (and its acks, with wait_for_all_acked)."""
        if self._resumed.is_set():
            response.success, response.message = False, "not paused: play_next steps a paused playback"
            return response
        with self._step_cond:
            if self.outcome is not None:
                response.success, response.message = False, "playback has ended"
                return response
            self._steps_asked += 1
            ticket = self._steps_asked
            self._step_cond.notify_all()
            bound = 10.0 + self.params["wait_for_all_acked"]
            self._step_cond.wait_for(
                lambda: self._steps_done >= ticket or self.outcome is not None or self._stop.is_set(), bound)
            if self._steps_done >= ticket:
                response.success, response.message = True, self._last_step
            else:
                self._steps_asked = self._steps_done      # the request is withdrawn
                response.success = False
                response.message = ("playback has ended" if self.outcome is not None or self._stop.is_set()
                                    else f"no message went out within {bound:g} s")
        return response

    def _publish_clock(self) -> None:
        with self._lock:
            anchor = self._anchor
        if anchor is None or not self._resumed.is_set():
            return
        wall, log_ns = anchor
        # bag time, never past the bag's end (a late player does not run the clock beyond it)
        t = min(log_ns * 1e-9 + (time.monotonic() - wall) * self.rate, self.last_ns * 1e-9)
        self._clock_pub.publish(Clock(clock=time_to_msg(t)))

    # -- playback ---------------------------------------------------------------------
    def _messages(self) -> Iterator[tuple[str, int, bytes]]:
        start = self.first_ns + int(self.params["start_offset"] * 1e9)
        for _, channel, message in iter_records(self.params["bag"], set(self._outputs), start):
            yield channel.topic, message.log_time, message.data

    def _play(self) -> None:
        failure = ""
        try:
            while not self._stop.is_set():
                self._play_once()
                if not self.params["loop"] or self._stop.is_set():
                    break
                with self._lock:
                    self._anchor = None
        except (BagError, OSError) as exc:
            failure = f"playback failed: {one_line(exc)}"
        except Exception as exc:  # noqa: BLE001 - the thread must say why it ended, in one line
            failure = f"playback failed: {type(exc).__name__}: {one_line(exc)}"
        with self._lock:
            self._anchor = None                # the clock stops with the playback
        if not self._stop.is_set() and not failure:
            self._report()
        with self._step_cond:
            self.outcome = failure            # main's spin loop ends on it (node_util.spin)
            self._step_cond.notify_all()

    def _hold(self) -> bool | None:
        """Until resumed (True: timed) or a play_next request (False); None: stopping."""
        with self._step_cond:
            while True:
                if self._stop.is_set():
                    return None
                if self._resumed.is_set():
                    return True
                if self._steps_asked > self._steps_done:
                    return False
                self._step_cond.wait(0.05)

    def _wait_for_subscribers(self) -> bool:
        want = self.params["wait_for_subscribers"]
        logged = time.monotonic()
        while True:
            short = [pub.topic_name for pub in self._outputs.values() if pub.get_subscription_count() < want]
            if not short:
                return True
            if time.monotonic() - logged > 5.0:
                self.get_logger().info(f"waiting for {want} subscriber(s) on {', '.join(short)}")
                logged = time.monotonic()
            if self._stop.wait(0.02):
                return False

    def _publish(self, topic: str, data: bytes) -> None:
        publisher = self._outputs[topic]
        publisher.publish(data)
        wait = self.params["wait_for_all_acked"]
        if wait > 0 and not self._all_acked(publisher, wait):
            self.get_logger().warn(f"{publisher.topic_name}: not every subscriber acknowledged within "
                                   f"{wait:g} s (wait_for_all_acked); going on")

    def _all_acked(self, publisher, timeout: float) -> bool:
        """Publisher.wait_for_all_acked, polled: rclpy holds the GIL for the whole of one
        call, which would freeze the executor (services, /clock) for the timeout."""
        deadline = time.monotonic() + timeout
        while not publisher.wait_for_all_acked(_NO_WAIT):
            if time.monotonic() >= deadline or self._stop.is_set():
                return False
            time.sleep(0.0002)
        return True

    def _play_once(self) -> None:
        last_ns = None
        for topic, log_ns, data in self._messages():
            timed = self._hold()
            if timed is None:
                return
            if not self._subscribers_ready:
                if not self._wait_for_subscribers():
                    return
                self._subscribers_ready = True
                timed = self._hold()               # (it may have been paused meanwhile)
                if timed is None:
                    return
            if not timed:                          # play_next: now, and the rest re-anchors
                self._publish(topic, data)
                self.published += 1
                with self._lock:
                    self._anchor = None
                with self._step_cond:
                    self._steps_done += 1
                    self._last_step = f"{topic} {log_ns}"
                    self._step_cond.notify_all()
                last_ns = log_ns
                continue
            with self._lock:
                if self._anchor is None or (last_ns is not None and log_ns < last_ns):
                    # (re)start, resume, or bag time going back (a plant reset): anchor here
                    self._anchor = (time.monotonic(), log_ns)
                wall, anchor_ns = self._anchor
            due = wall + (log_ns - anchor_ns) * 1e-9 / self.rate
            delay = due - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            sent = time.monotonic()
            self._publish(topic, data)
            self.lateness.append(sent - due)
            if len(self.lateness) > 200000:
                del self.lateness[:100000]
            self.published += 1
            last_ns = log_ns

    def _report(self) -> None:
        late = np.array(self.lateness) * 1e3 if self.lateness else np.zeros(1)
        self.get_logger().info(
            f"played {self.published} messages; publish time after due p50 "
            f"{np.percentile(late, 50):.3f} ms, p99 {np.percentile(late, 99):.3f} ms")

    def start(self) -> None:
        self._subscribers_ready = self.params["wait_for_subscribers"] == 0
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        with self._step_cond:
            self._step_cond.notify_all()
        if self._thread.is_alive():
            self._thread.join(timeout=3.0)       # every wait of the thread watches _stop


def main(args=None) -> None:
    with fast_acks("player", heartbeat=0.005):
        spin(Player, "player", args, start=Player.start, stop=Player.stop,
             errors=(ValueError, BagError, OSError),
             finished=lambda node: node.outcome is not None, failure=lambda node: node.outcome)
