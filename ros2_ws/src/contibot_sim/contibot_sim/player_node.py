"""Node ``player``: publishes a bag's messages with their recorded timing, like ``ros2 bag play``.

Messages go out serialized, as recorded, each ``(log_time - first) / rate`` after the
start, on publishers with the QoS the bag recorded (``offered_qos_profiles``). Options:
rate factor, loop, topic selection, start offset, remapping, ``/clock`` from the bag
time at ``clock_rate``, start paused, and services ``~/pause``, ``~/resume``,
``~/toggle_paused`` (std_srvs/Trigger). Without ``loop`` the node exits at the end and
logs how late its messages went out (p50/p99).

    ros2 run contibot_sim player --ros-args -p bag:=results/.../pd_dist0.0 -p rate:=2.0

The bag is read as a stream (memory stays flat for long bags), split files in order.
"""
from __future__ import annotations

import importlib
import os
import signal
import threading
import time
from typing import Iterator

import numpy as np
import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from .bag import BagError, bag_files, iter_records
from .conversions import time_to_msg
from .node_util import spin
from .ros_params import ParameterSet, Spec

SPECS = [
    Spec("bag", "", "bag folder (or .mcap file) to play", runtime=False),
    Spec("rate", 1.0, "playback speed factor", 0.01, 100.0, open_lo=True, runtime=False),
    Spec("loop", False, "start again at the end", runtime=False),
    Spec("topics", ["all"], "topics to play; 'all' plays every topic", runtime=False),
    Spec("start_offset", 0.0, "skip this much bag time at the start [s]", 0.0, 1e9, runtime=False),
    Spec("remap", "", "topic renames 'from:=to', comma separated (e.g. "
         "'/joint_states:=/replay/joint_states')", runtime=False),
    Spec("clock_rate", 0.0, "publish /clock from the bag time at this rate (0: off) [Hz]",
         0.0, 1000.0, runtime=False),
    Spec("start_paused", False, "wait for ~/resume before the first message", runtime=False),
]


def parse_remap(text: str) -> dict[str, str]:
    rules = {}
    for item in filter(None, (x.strip() for x in text.split(","))):
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"remap: expected 'from:=to' items separated by commas, got {item!r}")
        rules[src] = dst
    return rules


def qos_from_yaml(text: str) -> QoSProfile:
    """Reliability and durability as recorded (the first publisher's offer), KEEP_LAST 1000.

    DDS discovery does not carry history and depth, so a recorded offer holds no usable
    values for them (rosbag2's player does the same: it takes depth from its own setting).
    """
    reliability, durability = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
    try:
        profiles = yaml.safe_load(text) if text else None
    except yaml.YAMLError:
        profiles = None
    if profiles and isinstance(profiles, list) and isinstance(profiles[0], dict):
        # version 9 writes strings ("reliable"), older bags integers (1)
        r = str(profiles[0].get("reliability", "")).lower()
        d = str(profiles[0].get("durability", "")).lower()
        if r in ("best_effort", "2"):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if d in ("transient_local", "1"):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=reliability,
                      durability=durability)


def message_class(type_name: str):
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


class Player(Node):
    def __init__(self) -> None:
        super().__init__("player")
        self.params = ParameterSet(self, SPECS)
        v = self.params.values
        if not v["bag"]:
            raise ValueError("bag: give the bag folder or .mcap file to play (-p bag:=PATH)")
        bag_files(v["bag"])                      # missing/empty: a clear error now
        self.remap = parse_remap(v["remap"])
        self.rate = v["rate"]
        self._topics_wanted = None if v["topics"] == ["all"] else set(v["topics"])
        self._scan()
        self._outputs = {}
        for topic, (type_name, qos) in self.bag_topics.items():
            if self._topics_wanted is None or topic in self._topics_wanted:
                self._outputs[topic] = self.create_publisher(
                    message_class(type_name), self.remap.get(topic, topic), qos_from_yaml(qos))
        self._lock = threading.Lock()
        self._resumed = threading.Event()
        if not v["start_paused"]:
            self._resumed.set()
        self._stop = threading.Event()
        self._anchor: tuple[float, int] | None = None     # (wall, bag log time ns)
        self.lateness: list[float] = []
        self.published = 0
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)
        self.create_service(Trigger, "~/toggle_paused", self._toggle)
        if v["clock_rate"] > 0:
            self._clock = self.create_publisher(Clock, "/clock", 10)
            self.create_timer(1.0 / v["clock_rate"], self._publish_clock)
        self._thread = threading.Thread(target=self._play, name="player", daemon=True)
        self.get_logger().info(
            f"playing {v['bag']}: {len(self._outputs)} topic(s) at rate {self.rate}"
            f"{', loop' if v['loop'] else ''}{', paused' if v['start_paused'] else ''}")

    def _scan(self) -> None:
        """Topics and types of the bag; checks the selection against them."""
        self.bag_topics: dict[str, tuple[str, str]] = {}
        self.first_ns: int | None = None
        for schema, channel, message in iter_records(self.params["bag"]):
            if channel.topic not in self.bag_topics:
                if schema is None:
                    raise BagError(f"{channel.topic}: no schema in the bag")
                self.bag_topics[channel.topic] = (schema.name, channel.metadata.get("offered_qos_profiles", ""))
            if self.first_ns is None or message.log_time < self.first_ns:
                self.first_ns = message.log_time
        if self.first_ns is None:
            raise BagError(f"{self.params['bag']}: the bag holds no messages")
        if self._topics_wanted is not None:
            unknown = sorted(self._topics_wanted - set(self.bag_topics))
            if unknown:
                raise ValueError(f"topics: {unknown} not in the bag; it has {sorted(self.bag_topics)}")
        for src in self.remap:
            if src not in self.bag_topics:
                raise ValueError(f"remap: {src!r} is not a topic of the bag; it has {sorted(self.bag_topics)}")

    # -- services ---------------------------------------------------------------------
    def _pause(self, request, response):
        self._resumed.clear()
        response.success, response.message = True, "playback paused"
        return response

    def _resume(self, request, response):
        with self._lock:
            self._anchor = None        # re-anchor: the rest keeps its spacing
        self._resumed.set()
        response.success, response.message = True, "playback resumed"
        return response

    def _toggle(self, request, response):
        return (self._resume if not self._resumed.is_set() else self._pause)(request, response)

    def _publish_clock(self) -> None:
        with self._lock:
            anchor = self._anchor
        if anchor is None or not self._resumed.is_set():
            return
        wall, log_ns = anchor
        t = log_ns * 1e-9 + (time.monotonic() - wall) * self.rate
        self._clock.publish(Clock(clock=time_to_msg(t)))

    # -- playback ---------------------------------------------------------------------
    def _messages(self) -> Iterator[tuple[str, int, bytes]]:
        start = self.first_ns + int(self.params["start_offset"] * 1e9)
        for _, channel, message in iter_records(self.params["bag"]):
            if channel.topic in self._outputs and message.log_time >= start:
                yield channel.topic, message.log_time, message.data

    def _play(self) -> None:
        try:
            while not self._stop.is_set():
                self._play_once()
                if not self.params["loop"] or self._stop.is_set():
                    break
                with self._lock:
                    self._anchor = None
        except Exception as exc:
            if not self._stop.is_set():
                self.get_logger().error(f"playback failed: {exc}")
        if not self._stop.is_set():
            self._report()
            os.kill(os.getpid(), signal.SIGINT)      # the usual clean shutdown path

    def _play_once(self) -> None:
        last_ns = None
        for topic, log_ns, data in self._messages():
            while not self._resumed.is_set():
                if self._stop.wait(0.05):
                    return
            with self._lock:
                if self._anchor is None or (last_ns is not None and log_ns < last_ns):
                    # (re)start, resume, or bag time going back (a plant reset): anchor here
                    self._anchor = (time.monotonic(), log_ns)
                wall, anchor_ns = self._anchor
            due = wall + (log_ns - anchor_ns) * 1e-9 / self.rate
            delay = due - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            self._outputs[topic].publish(data)
            self.lateness.append(time.monotonic() - due)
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
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._resumed.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)


def main(args=None) -> None:
    spin(Player, "player", args, start=Player.start, stop=Player.stop,
         errors=(ValueError, BagError, OSError))
