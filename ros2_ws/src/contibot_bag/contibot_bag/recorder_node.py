"""Node ``recorder``: every topic of the graph (or a chosen list) into an MCAP bag.

Subscriptions are raw (serialized CDR, never decoded); log_time is the time the recorder
takes the message, on this node's clock, publish_time the publisher's source timestamp
(wall time). With ``use_sim_time:=true`` (rclpy's own parameter, as ``ros2 bag record
--use-sim-time``) the log times are the graph's sim time from ``/clock``, so that a
lockstep run replays in robot time; launch.sh sets it in lockstep. Messages taken before
the first ``/clock`` are logged at 0, and a message is logged at the newest ``/clock`` the
recorder has received when it takes it (as rosbag2 does: several messages may share a
log time). Topic discovery runs on steady time, so that it works before sim time starts.

The receiving thread only takes messages: it wakes at most every ``take_interval`` and
then takes everything every subscription has waiting (one executor wake-up for many
messages, not one per message: at a robot's rates the wake-ups, not the messages, are
the cost; a log time is therefore up to ``take_interval`` after the arrival) and queues
it; a writer thread (``writer_thread``) serializes, compresses and splits, behind a queue
bounded by ``max_queue_bytes`` (what does not fit is dropped and counted as lost).
New topics are picked up as they appear. SIGINT/SIGTERM close the file
complete and indexed; after SIGKILL, ``python -m contibot_bag.bag_cli recover`` gets
back everything up to the last written chunk. Services ``~/pause`` and ``~/resume``.
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration, Infinite
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from contibot_common.diagnostics import ERROR, OK, WARN, Diagnostics
from contibot_common.node_util import spin
from contibot_common.ros_params import ParameterSet

from .bag import BagError, BagWriter, parse_custom_data
from .parameters import RECORDER
from .summary import SUMMARY_FILE, write_summary
from .writer_thread import InlineBagWriter, ThreadedBagWriter

IGNORED = {"/rosout", "/parameter_events"}

def _policy(enum, value) -> str:
    """A QoS policy as rosbag2 (metadata version 9) writes it: rmw's name (rmw_qos_*_to_str),
    which is the rclpy enum's short key ("keep_last", "best_effort", ...)."""
    try:
        return enum(int(value)).short_key
    except (ValueError, AttributeError):
        return "unknown"


def _duration(d: Duration) -> dict:
    """rmw's {sec, nsec}; unset (0) and infinite durations are written as RMW_DURATION_INFINITE."""
    ns = int(getattr(d, "nanoseconds", 0) or 0)
    if ns <= 0 or ns >= Infinite.nanoseconds:
        ns = Infinite.nanoseconds
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_yaml(infos) -> str:
    """offered_qos_profiles as rosbag2 (metadata version 9) writes it: one entry per publisher."""
    out = []
    for info in infos:
        q = info.qos_profile
        out.append({"history": _policy(HistoryPolicy, q.history), "depth": int(q.depth),
                    "reliability": _policy(ReliabilityPolicy, q.reliability),
                    "durability": _policy(DurabilityPolicy, q.durability),
                    "deadline": _duration(q.deadline), "lifespan": _duration(q.lifespan),
                    "liveliness": _policy(LivelinessPolicy, q.liveliness),
                    "liveliness_lease_duration": _duration(q.liveliness_lease_duration),
                    "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions)})
    return yaml.safe_dump(out, sort_keys=False)


def offered_type_hash(infos) -> str | None:
    """The type hash the publishers announce (RIHS01_...), as rosbag2 records it; None when
    none announces a valid one (then the bag takes the installed type's)."""
    for info in infos:
        text = str(getattr(info, "topic_type_hash", ""))
        if text.startswith("RIHS"):
            return text
    return None


class Recorder(Node):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.params = ParameterSet(self, RECORDER)
        v = self.params.values
        custom = parse_custom_data(v["custom_data"])     # before the bag folder is made
        self.bag = BagWriter(Path(v["output"]), compression=v["compression"], chunk_size=v["chunk_size"],
                             max_bag_size=v["max_bag_size"], max_bag_duration=v["max_bag_duration"],
                             custom_data=custom or None)
        self.writer = (ThreadedBagWriter(self.bag, v["max_queue_bytes"], on_error=self._write_failed)
                       if v["writer_thread"] else InlineBagWriter(self.bag, on_error=self._write_failed))
        self._take_batch = v["take_batch"]
        self._take_interval = v["take_interval"]
        self._last_sweep = 0.0
        # Loss detection: gaps in the publisher's sequence numbers (topics with one publisher).
        # Sequence numbers are per publisher and the message info does not say which
        # publisher sent a message: gaps count only on topics seen with one publisher
        # throughout (checked at every discovery, and a sequence number going back shows
        # a second one between two checks).
        self._single_publisher: dict[str, bool] = {}
        self._last_seq: dict[str, int] = {}
        self.lost: dict[str, int] = {}
        self.paused = False
        self._subs = {}
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)
        self.create_timer(v["discovery_period"], self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        Diagnostics(self, self._diagnose)
        self._discover()
        self.get_logger().info(f"recording into {v['output']}")

    def _wanted(self, topic: str) -> bool:
        if topic in IGNORED or topic.endswith("/_action/status"):
            return False
        chosen = self.params["topics"]
        if chosen != ["all"]:
            return topic in chosen
        ns = self.params["namespace"].rstrip("/")
        return topic == "/clock" or not ns or topic.startswith(ns + "/")

    def _discover(self) -> None:
        for topic, sub in self._subs.items():
            if sub is not None and self._single_publisher.get(topic) and self.count_publishers(topic) > 1:
                self._several_publishers(topic)
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not self._wanted(topic):
                continue
            type_name = types[0]
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            latched = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
            qos = QoSProfile(depth=self.params["depth"], reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            try:
                self.writer.add_topic(topic, type_name, qos_yaml(infos),
                                       type_hash_text=offered_type_hash(infos))
                pkg, kind, name = type_name.split("/")
                msg_type = getattr(importlib.import_module(f"{pkg}.{kind}"), name)
            except Exception as exc:
                self.get_logger().warn(f"cannot record {topic} ({type_name}): {exc}")
                self._subs[topic] = None
                continue
            self._single_publisher[topic] = len(infos) == 1
            self._subs[topic] = self.create_subscription(
                msg_type, topic, lambda data, info, t=topic: self._on_message(t, data, info), qos, raw=True)
            self.get_logger().info(f"recording {topic} [{type_name}]")

    def _on_message(self, topic: str, data: bytes, info) -> None:
        """The executor took one message. With ``take_interval``: wait until that long has
        passed since the last sweep, so that what arrives meanwhile on every topic comes in
        this one wake-up, then take everything every subscription holds (0: only this
        subscription's, at once). Log times are read as each message is taken, so the
        file's order is log-time order."""
        topics = [topic]
        if self._take_interval > 0:
            wait = self._last_sweep + self._take_interval - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            self._last_sweep = time.monotonic()
            topics += [t for t in self._subs if t != topic]
        clock = self.get_clock()
        taken = {topic: [(data, info, clock.now().nanoseconds)]}
        try:
            for name in topics:
                sub = self._subs[name]
                if sub is None:
                    continue
                batch = taken.setdefault(name, [])
                with sub.handle:
                    while len(batch) < self._take_batch:
                        more = sub.handle.take_message(sub.msg_type, True)
                        if more is None:
                            break
                        batch.append((more[0], more[1], clock.now().nanoseconds))
        finally:        # (SIGINT mid-sweep: what was taken is still written)
            if not self.paused:
                records = []
                for name, batch in taken.items():
                    records += self._records(name, batch)
                self.writer.put_many(records)

    def _records(self, topic: str, batch: list) -> list:
        """(topic, payload, log time, publish time) of one topic's taken messages, with
        the loss count from their sequence numbers."""
        single = self._single_publisher.get(topic)
        records = []
        for payload, meta, taken_at in batch:
            seq = meta.get("publication_sequence_number")
            if seq and single:
                last = self._last_seq.get(topic)
                if last is not None and seq <= last:
                    self._several_publishers(topic)
                    single = False
                elif last is not None and seq > last + 1:
                    self.lost[topic] = self.lost.get(topic, 0) + seq - last - 1
                    self.get_logger().warn(f"{topic}: {seq - last - 1} message(s) lost before this one",
                                           throttle_duration_sec=1.0)
                self._last_seq[topic] = seq
            records.append((topic, payload, taken_at, int(meta.get("source_timestamp", taken_at))))
        return records

    def _diagnose(self):
        """ERROR when the bag cannot be written, WARN once a message was lost, else OK."""
        written = sum(s.written for s in self.bag.topics.values())
        lost = sum(self.lost.values()) + sum(self.writer.dropped.values())
        values = {"messages_written": written, "messages_lost": lost, "topics": len(self.bag.topics),
                  "current_file": self.bag.files[-1].path if self.bag.files else "",
                  "queued_bytes": getattr(self.writer, "queued_bytes", 0), "paused": self.paused}
        if self.writer.error is not None:
            return ERROR, f"cannot write the bag: {self.writer.error}", values
        if lost:
            return WARN, f"{lost} message(s) lost", values
        return OK, "paused" if self.paused else "recording", values

    def _several_publishers(self, topic: str) -> None:
        """No loss can be told from the sequence numbers of a topic with several publishers."""
        self._single_publisher[topic] = False
        self.lost.pop(topic, None)
        self._last_seq.pop(topic, None)

    def _write_failed(self, exc: BaseException) -> None:
        self.get_logger().error(f"writing the bag failed, recording stops: {exc}")

    def _pause(self, request, response):
        self.paused, response.success, response.message = True, True, "recording paused"
        return response

    def _resume(self, request, response):
        # What was discarded while paused is not lost: sequence gaps count from here.
        self._last_seq.clear()
        self.paused, response.success, response.message = False, True, "recording resumed"
        return response

    def close(self) -> None:
        for sub in self._subs.values():      # nothing new arrives while the queue drains
            if sub is not None:
                self.destroy_subscription(sub)
        if not self.writer.close():
            self.get_logger().error("the writer thread did not finish within 60 s; the bag is "
                                    "left as written so far (bag_cli recover)")
        counts = {t: s.written for t, s in self.bag.topics.items()}
        lost = {t: n for t, n in self.lost.items() if n}
        for topic, n in self.writer.dropped.items():
            lost[topic] = lost.get(topic, 0) + n
        self.get_logger().info(f"writer queue peak {self.writer.peak_queue_bytes} bytes "
                               f"(bound {self.params['max_queue_bytes']})")
        # The closing figures as data, for the tools that supervise a recording (the log
        # line is for people).
        summary = {"messages": sum(counts.values()), "files": len(self.bag.files), "per_topic": counts,
                   "lost": lost, "writer_queue_peak_bytes": self.writer.peak_queue_bytes}
        try:
            write_summary(self.bag.folder, summary)
        except OSError as exc:
            self.get_logger().error(f"cannot write {self.bag.folder / SUMMARY_FILE}: {exc}")
        self.get_logger().info(f"bag closed: {sum(counts.values())} messages in "
                               f"{len(self.bag.files)} file(s), per topic {counts}; "
                               f"lost {lost or 'none'}")


def main(args=None) -> None:
    spin(Recorder, "recorder", args, stop=Recorder.close, errors=(ValueError, BagError, OSError), executor="single")
