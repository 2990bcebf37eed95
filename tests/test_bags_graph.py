"""Recorder and player over DDS: round trip, compatibility, splitting, SIGKILL, timing, replay."""
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml
from ament_index_python.packages import get_package_share_directory
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from contibot_bag.bag import BagWriter, bag_files, iter_records
from contibot_bag.player_node import message_class
from contibot_common.conversions import joint_state_msg, stamp_key
from contibot_common.service_call import RESEND_S, call
from contibot_common.stamps import seconds as stamp_seconds
from contibot_msgs.msg import ActuatorForces, Reference
from graph import wait_for

PERIOD_NS = 2_000_000


def installed_type_hash(type_name: str) -> str:
    """The RIHS01 hash rosidl wrote into the type's installed description
    (share/<pkg>/msg/<Type>.json, found through the ament index)."""
    pkg, kind, name = type_name.split("/")
    path = Path(get_package_share_directory(pkg)) / kind / f"{name}.json"
    hashes = {h["type_name"]: h["hash_string"] for h in json.loads(path.read_text())["type_hashes"]}
    assert hashes[type_name].startswith("RIHS01_"), hashes
    return hashes[type_name]


def record_loop(procs, probe, bag, sim_duration=2.0, **recorder):
    """Lockstep plant + reference + pd + manager for sim_duration, recorded into bag.

    The plant starts paused and is resumed once the recorder listens to every topic,
    as scripts/launch.sh does."""
    rec = procs.start("contibot_bag", "recorder", {"output": str(bag), **recorder})
    plant = procs.start_robot(("pd",), {"plant": {"mode": "lockstep", "end_time": sim_duration, "start_paused": True},
                                        "controller_manager": {"active_controller": "pd"}})["plant"]
    wanted = {"/joint_states": 3, "/reference": 2, "/actuator_forces": 2, "/clock": 1,
              "/status": 1, "/pd_controller/actuator_forces": 2, "/pd_controller/state": 1,
              "/controller_switch": 1}
    wait_for(lambda: all(probe.node.count_subscribers(t) >= n for t, n in wanted.items()), 60,
             "the graph's nodes to subscribe")
    probe.wait_recording(wanted)
    assert answered(probe, Trigger, "plant/resume", Trigger.Request()).success   # idempotent
    plant.wait(90)
    time.sleep(0.5)
    assert procs.stop(rec) == 0
    return rec


def test_round_trip_no_loss_and_an_independent_reader(procs, probe, tmp_path):
    states = probe.collect(JointState, "joint_states", qos=1000)
    bag = tmp_path / "run"
    rec = record_loop(procs, probe, bag)
    log = procs.log(rec)
    assert "lost none" in log, log[-500:]
    records = list(iter_records(bag))
    topics = {c.topic for _, c, _ in records}
    assert {"/joint_states", "/reference", "/actuator_forces", "/clock", "/status",
            "/pd_controller/state", "/controller_switch"} <= topics
    # Same messages: every joint state the probe saw is in the bag, with the same values.
    recorded = {stamp_key(deserialize_message(m.data, JointState).header.stamp): m.data
                for _, c, m in records if c.topic == "/joint_states"}
    # The plant started paused until the recorder listened: the bag holds t = 0 on.
    first = min(recorded)
    assert first == 0
    seen = [m for _, m in states if stamp_key(m.header.stamp) >= first]
    assert len(seen) > 500
    for msg in seen:
        # (compared decoded: CDR alignment padding bytes are not defined to be zero)
        assert deserialize_message(recorded[stamp_key(msg.header.stamp)], JointState) == msg
    # No loss at the graph's rate: lockstep stamps are consecutive periods, none missing.
    keys = sorted(set(recorded))
    assert np.all(np.diff(keys) == PERIOD_NS), "joint_states missing from the bag"
    assert keys[-1] >= 2_000_000_000 - PERIOD_NS
    # Times: log times never go back within a topic, publish time no later than log time.
    for topic in topics:
        logs = [m.log_time for _, c, m in records if c.topic == topic]
        assert np.all(np.diff(logs) >= 0), topic
    assert all(m.publish_time <= m.log_time for _, _, m in records)
    # metadata.yaml agrees with the file.
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == len(records)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    for topic in topics:
        assert counts[topic] == sum(1 for _, c, _ in records if c.topic == topic)
    for entry in meta["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        assert topic["type_description_hash"] == installed_type_hash(topic["type"]), topic

    # Independent reader of the ros2 MCAP profile (Foxglove's mcap / mcap_ros2).
    for file in bag_files(bag):
        with open(file, "rb") as stream:
            reader = make_reader(stream)
            header = reader.get_header()
            assert header.profile == "ros2"
            summary = reader.get_summary()
            assert summary is not None and summary.statistics.message_count == len(records)
            for schema in summary.schemas.values():
                assert schema.encoding == "ros2msg"
            for channel in summary.channels.values():
                schema = summary.schemas[channel.schema_id]
                assert channel.message_encoding == "cdr"
                # rosbag2 (metadata version 9) reads the policies as rmw's strings
                offers = yaml.safe_load(channel.metadata["offered_qos_profiles"])
                assert offers and all(o["reliability"] in ("reliable", "best_effort") and
                                      o["durability"] in ("volatile", "transient_local") and
                                      o["history"] in ("keep_last", "keep_all", "unknown") and
                                      set(o["deadline"]) == {"sec", "nsec"} for o in offers), offers
                if channel.topic == "/controller_switch":
                    assert offers[0]["durability"] == "transient_local"
                # the hash the recorder wrote is rosidl's, as installed with the type
                assert channel.metadata["topic_type_hash"] == installed_type_hash(schema.name), channel.topic
            rosbag2 = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
            assert rosbag2 and "serialized_metadata" in rosbag2[0].metadata
        with open(file, "rb") as stream:
            decoded = list(read_ros2_messages(stream))
        assert len(decoded) == len(records)
        by_time = {(m.channel.topic, m.log_time_ns): m.ros_msg for m in decoded}
        for schema, channel, message in records:
            # The ROS 2 type itself reads every payload, and agrees with mcap_ros2's decoder.
            ours = deserialize_message(message.data, message_class(schema.name))
            theirs = by_time[(channel.topic, message.log_time)]
            if channel.topic == "/joint_states":
                assert list(theirs.position) == list(ours.position)
                assert theirs.header.stamp.nanosec == ours.header.stamp.nanosec


def test_split_by_duration_and_sigkill_recovery(procs, probe, tmp_path):
    bag = tmp_path / "split"
    record_loop(procs, probe, bag, sim_duration=3.0, max_bag_duration=1.0)
    files = bag_files(bag)
    assert len(files) >= 3, files
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f.name for f in files]
    total = 0
    for file, entry in zip(files, meta["files"]):
        with open(file, "rb") as stream:
            stats = make_reader(stream).get_summary().statistics
        assert stats.message_count == entry["message_count"] > 0
        total += stats.message_count
    assert total == meta["message_count"] == sum(1 for _ in iter_records(bag))

    killed = tmp_path / "killed"
    rec = procs.start("contibot_bag", "recorder", {"output": str(killed), "chunk_size": 4096})
    time.sleep(1.0)
    procs.start("contibot_sim", "plant", {"publish_rate": 500.0})
    wait_for(lambda: (killed / "killed_0.mcap").exists() and (killed / "killed_0.mcap").stat().st_size > 50000,
             30, "the recorder to write chunks")
    procs.stop(rec, signal.SIGKILL)
    assert rec.returncode == -signal.SIGKILL
    recovered = tmp_path / "recovered"
    done = subprocess.run([sys.executable, "-m", "contibot_bag.bag_cli", "recover", str(killed), str(recovered)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    n = sum(1 for _ in iter_records(recovered))
    assert n > 100 and f"recovered {n} messages" in done.stdout
    with open(bag_files(recovered)[0], "rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == n


def synthetic_bag(path, n=1000, period=0.002, **writer):
    writer = BagWriter(path, **writer)
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
    for k in range(n):
        t = k * period
        data = serialize_message(joint_state_msg(t, [0.3] * 6, [0.0] * 6, [0.0] * 6))
        writer.write("/joint_states", data, int(5e9 + t * 1e9), int(5e9 + t * 1e9))
    writer.close()


def collect_matched(probe, msg_type, topic: str, qos: int = 1000):
    """A probe subscription (messages with receive time) and how many writers its reader
    has matched (the rmw matched event: the reader's side of discovery)."""
    box: list = []
    matched = [0]

    def on_matched(status) -> None:
        matched[0] = status.current_count
    probe.node.create_subscription(msg_type, topic, lambda m: box.append((time.monotonic(), m)), qos,
                                   event_callbacks=SubscriptionEventCallbacks(matched=on_matched))
    return box, matched


class Service:
    """A service client of the probe whose calls are repeated until answered
    (contibot_common.service_call): the first answer of a service just discovered can be
    lost. A copy every ``timeout`` s (for calls whose answer says what was done), or every
    ``resend`` s when given (for idempotent calls: a resume whose answer was lost has
    already been served, and the next copy must come before the player has finished)."""

    def __init__(self, probe, srv_type, name: str, resend: float | None = None) -> None:
        self.client, self.name = probe.node.create_client(srv_type, name), name
        self.resend = resend
        assert self.client.wait_for_service(timeout_sec=30), f"service {name} not available"

    def __call__(self, request, attempts: int = 3, timeout: float = 10.0):
        answer = call(self.client, request, attempts * timeout, time.sleep, resend=self.resend or timeout)
        assert answer is not None, f"no answer of {self.name} in {attempts} calls of {timeout} s"
        return answer


def answered(probe, srv_type, name: str, request):
    """An idempotent call (a resume), asked again every RESEND_S until answered."""
    return Service(probe, srv_type, name, resend=RESEND_S)(request)


def play(procs, probe, params, topic="joint_states"):
    """Player started paused and resumed once both sides of the discovery are done: the
    probe's reader has matched (matched event), and the player holds its first message
    until its writer has matched the probe (wait_for_subscribers). Whatever the load."""
    got, matched = collect_matched(probe, JointState, topic)
    player = procs.start("contibot_bag", "player", {"start_paused": True, "wait_for_subscribers": 1, **params})
    wait_for(lambda: matched[0] > 0, 30, f"the probe's reader on {topic} to match the player")
    assert answered(probe, Trigger, "player/resume", Trigger.Request()).success
    return player, got


def stamps_of(got):
    return [stamp_key(m.header.stamp) for _, m in got]


def test_player_order_counts_rate_loop_and_remap(procs, probe, tmp_path):
    """What load cannot break: order, counts, rate, loop, remap. The timing of each message
    is asserted on an unevenly spaced bag below (test_player_keeps_uneven_timing); the
    figures on a quiet machine are measured in bench/bench.py."""
    bag = tmp_path / "synthetic"
    synthetic_bag(bag)                                       # 2 s at 500 Hz
    expected = [k * 2_000_000 for k in range(1000)]
    player, got = play(procs, probe, {"bag": str(bag)})
    assert player.wait(60) == 0, procs.log(player)
    assert "played 1000 messages" in procs.log(player)
    wait_for(lambda: len(got) >= 900, 10, "the played messages")
    # Timed and not acknowledged: DDS may drop one under load, never reorder or invent.
    keys = stamps_of(got)
    assert all(b > a for a, b in zip(keys, keys[1:])) and set(keys) <= set(expected)
    # never early (the schedule is a lower bound; how late it is depends on the machine)
    span1, bag_span = got[-1][0] - got[0][0], (keys[-1] - keys[0]) * 1e-9
    assert span1 > 0.75 * bag_span, f"rate 1 played {bag_span:.3f} s of bag in {span1:.3f} s"

    # Acknowledged delivery (wait_for_all_acked) into a reader that keeps them all: every
    # message, in order, whatever the load.
    small = tmp_path / "small"
    synthetic_bag(small, n=400)                              # 0.8 s at 500 Hz
    expected = [k * 2_000_000 for k in range(400)]
    player, remapped = play(procs, probe, {"bag": str(small), "rate": 4.0, "wait_for_all_acked": 10.0,
                                           "remap": "/joint_states:=/replayed"}, topic="replayed")
    assert player.wait(60) == 0, procs.log(player)
    wait_for(lambda: len(remapped) >= 400, 10, "all 400 remapped messages")
    assert stamps_of(remapped) == expected
    keys = stamps_of(got)                                    # nothing more on the original name
    assert len(keys) <= 1000 and all(b > a for a, b in zip(keys, keys[1:]))
    span4 = remapped[-1][0] - remapped[0][0]
    assert span4 > 0.75 * 0.798 / 4, f"rate 4 played 0.798 s of bag in {span4:.3f} s"

    player, looped = play(procs, probe, {"bag": str(small), "rate": 4.0, "loop": True, "start_offset": 0.4,
                                         "wait_for_all_acked": 10.0, "remap": "/joint_states:=/looped"},
                          topic="/looped")
    wait_for(lambda: len(looped) >= 600, 60, "three loops")
    assert player.poll() is None                            # looping: still running
    keys = stamps_of(looped)
    one_pass = [k for k in expected if k >= 400_000_000]    # the offset skips the first 0.4 s
    assert keys[:3 * len(one_pass)] == 3 * one_pass
    assert procs.stop(player) == 0


# An unevenly spaced bag: gaps of 1 ms, 20 ms and 200 ms, shuffled (2.46 s of bag time).
UNEVEN_GAPS_MS = [1] * 60 + [20] * 40 + [200] * 8
TIMING_P50_MS, TIMING_P99_MS = 15.0, 60.0       # bounds on |timing error| (busy 2-core machine)


def uneven_log_times() -> np.ndarray:
    gaps = np.array(UNEVEN_GAPS_MS, dtype=np.int64) * 1_000_000
    np.random.default_rng(12).shuffle(gaps)
    return np.concatenate([[0], np.cumsum(gaps)])


def timing_errors_ms(sent_s: np.ndarray, log_ns: np.ndarray, rate: float) -> np.ndarray:
    """|publish time - due time| per message [ms]; due = (log time - first) / rate after
    the first message's publish time."""
    due = (log_ns - log_ns[0]) * 1e-9 / rate
    return np.abs((sent_s - sent_s[0]) - due) * 1e3


def test_player_keeps_uneven_timing(procs, probe, tmp_path):
    """Each message goes out at its recorded log time scaled by the rate, gaps kept: p50 and
    p99 of the timing error, measured at the receiver (DDS latency included), within bounds
    that a player publishing at a fixed rate, ignoring the gaps or the rate, would exceed
    several times over on this bag (checked first, on the bag's own times)."""
    rate = 2.0
    offsets = uneven_log_times()
    for name, schedule in (("fixed rate", np.linspace(0, offsets[-1] * 1e-9 / rate, len(offsets))),
                           ("gaps ignored", np.arange(len(offsets)) * 0.0005),
                           ("rate ignored", offsets * 1e-9)):
        wrong = timing_errors_ms(schedule, offsets, rate)
        assert np.percentile(wrong, 50) > 3 * TIMING_P50_MS and np.percentile(wrong, 99) > 3 * TIMING_P99_MS, name
    bag = tmp_path / "uneven"
    writer = BagWriter(bag)
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
    for offset in offsets:
        t = int(offset) * 1e-9
        data = serialize_message(joint_state_msg(t, [0.3] * 6, [0.0] * 6, [0.0] * 6))
        writer.write("/joint_states", data, 5_000_000_000 + int(offset), 5_000_000_000 + int(offset))
    writer.close()
    player, got = play(procs, probe, {"bag": str(bag), "rate": rate})
    assert player.wait(60) == 0, procs.log(player)
    wait_for(lambda: len(got) >= len(offsets), 10, f"the {len(offsets)} played messages")
    keys = stamps_of(got)
    assert keys == [int(o) for o in offsets], "messages lost or reordered"
    errors = timing_errors_ms(np.array([t for t, _ in got]), offsets, rate)
    p50, p99 = np.percentile(errors, 50), np.percentile(errors, 99)
    print(f"timing error at rate {rate}: p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {errors.max():.2f} ms")
    assert p50 <= TIMING_P50_MS and p99 <= TIMING_P99_MS, \
        f"timing error p50 {p50:.2f} ms (bound {TIMING_P50_MS}), p99 {p99:.2f} ms (bound {TIMING_P99_MS})"


def test_player_publishes_clock(procs, probe, tmp_path):
    bag = tmp_path / "synthetic"
    synthetic_bag(bag, n=500)                                # 1 s at 500 Hz, bag time 5 s on
    clock, _ = collect_matched(probe, Clock, "/clock", qos=10)
    player, got = play(procs, probe, {"bag": str(bag), "clock_rate": 100.0})
    assert player.wait(60) == 0, procs.log(player)
    wait_for(lambda: len(got) >= 450, 10, "the played messages")
    times = [stamp_seconds(m.clock) for _, m in clock]
    assert len(times) >= 10, f"{len(times)} /clock messages in a 1 s playback at 100 Hz"
    assert all(b >= a for a, b in zip(times, times[1:])), "bag time went back"
    assert 5.0 <= times[0] and times[-1] <= 5.998, (times[0], times[-1])   # within the bag's time


def test_player_exit_codes(procs, probe, tmp_path):
    """End of playback: 0. Playback that fails (the bag damaged while playing): 1 and one
    line saying what; no traceback; the node is not signalled, it ends its spin."""
    good = tmp_path / "good"
    synthetic_bag(good, n=200)
    player = procs.start("contibot_bag", "player", {"bag": str(good)})
    assert player.wait(60) == 0, procs.log(player)
    assert "played 200 messages" in procs.log(player)

    bag = tmp_path / "split"
    synthetic_bag(bag, n=1000, chunk_size=4096, max_bag_size=20000)
    files = bag_files(bag)
    assert len(files) >= 2
    # It holds its first message until someone listens; its publishers come up after the
    # bag was checked at start-up.
    player = procs.start("contibot_bag", "player", {"bag": str(bag), "wait_for_subscribers": 1})
    wait_for(lambda: probe.node.count_publishers("joint_states") > 0, 30, "the player")
    with open(files[-1], "r+b") as f:
        f.truncate(files[-1].stat().st_size // 2)             # damaged under the running player
    collect_matched(probe, JointState, "joint_states")       # a listener: playback starts
    assert player.wait(60) == 1, procs.log(player)
    log = procs.log(player)
    failed = [line for line in log.splitlines() if "playback failed" in line]
    assert len(failed) == 1 and failed[0].startswith(f"player: playback failed: {files[-1]}: damaged"), log
    assert "Traceback" not in log, log


def deliverable(sequence, kinds) -> set[int]:
    """Stamps whose joint state is the newest one played when the second of its state and
    reference goes out (played one at a time in the bag's order)."""
    played: dict[str, set] = {topic: set() for topic in kinds}
    newest, out = None, set()
    for topic, key, _ in sequence:
        other = "/reference" if topic == "/joint_states" else "/joint_states"
        newest = key if topic == "/joint_states" else newest
        if key not in played[topic] and key in played[other] and newest == key:
            out.add(key)
        played[topic].add(key)
    return out


def test_replay_into_a_controller_gives_the_recorded_commands(procs, probe, tmp_path):
    bag = tmp_path / "run"
    record_loop(procs, probe, bag, sim_duration=1.0)
    procs.close()
    procs.procs.clear()
    recorded = {stamp_key(deserialize_message(m.data, ActuatorForces).header.stamp):
                deserialize_message(m.data, ActuatorForces)
                for _, c, m in iter_records(bag) if c.topic == "/pd_controller/actuator_forces"}
    kinds = {"/joint_states": JointState, "/reference": Reference}
    sequence = [(c.topic, stamp_key(deserialize_message(m.data, kinds[c.topic]).header.stamp), m.log_time)
                for _, c, m in iter_records(bag) if c.topic in kinds]
    # Replay joint_states and reference into a fresh pd controller under other names.
    answers: dict[int, list] = {}
    arrived = threading.Condition()

    def on_forces(msg):
        with arrived:
            answers.setdefault(stamp_key(msg.header.stamp), []).append(msg)
            arrived.notify_all()
    probe.node.create_subscription(ActuatorForces, "/what_if/pd_controller/actuator_forces", on_forces, 1000)
    controller = procs.start("contibot_control", "pd_controller", namespace="/what_if")
    # A controller reads with depth 1: a state it has not taken yet is overwritten by the
    # next. So the replay steps (play_next), each message acknowledged by the controller
    # (wait_for_all_acked), and the next goes out only once the controller answered the
    # state and reference it has: no loss whatever the load, no timing assumed.
    player = procs.start("contibot_bag", "player", {
        "bag": str(bag), "topics": ["/joint_states", "/reference"], "start_paused": True, "loop": True,
        "wait_for_all_acked": 5.0, "wait_for_subscribers": 1,
        "remap": "/joint_states:=/what_if/joint_states,/reference:=/what_if/reference"})
    wait_for(lambda: probe.node.count_subscribers("/what_if/pd_controller/actuator_forces") > 0 and
             probe.node.count_publishers("/what_if/pd_controller/actuator_forces") > 0, 30, "the controller")
    play_next = Service(probe, Trigger, "/player/play_next")
    # The controller reads states with depth 1: the state it pairs with a reference must be
    # the newest one played when the pair completes. The recorder logs each topic in the
    # order it took it, so a reference can follow the next state in the bag; that state's
    # pair is not deliverable one at a time, whatever the controller, and is not asked for.
    needed = set(recorded) & deliverable(sequence, kinds)
    assert len(needed) >= 0.8 * len(recorded), (
        f"only {len(needed)} of {len(recorded)} recorded commands have their state and reference "
        "played back to back")
    start = time.monotonic()
    # Until the first answer arrives, discovery may still be under way on the far side of a
    # match (player -> controller, controller -> probe: a volatile reader drops what came
    # before it matched), so a stamp's answer is awaited briefly and a missed one comes on
    # the second pass (the loop: stamp 0 again, a plant restart to the controller). A
    # play_next whose answer was lost (the first call of a service) is called again: its
    # answer says which message went out. Each pass waits for an answer of its own (counted
    # before the step that completes the pair), so no pass outruns the controller.
    unanswered, steps = 0, 0
    for lap in (1, 2):
        published: dict[str, set] = {topic: set() for topic in kinds}
        newest_state = None
        pos = 0
        while pos < len(sequence):
            with arrived:
                before = {key: len(answers.get(key, ())) for _, key, _ in sequence[pos:pos + 3]}
            result = play_next(Trigger.Request(), timeout=15.0)
            steps += 1
            went = next((j for j in range(pos, min(pos + 3, len(sequence)))
                         if result.message == f"{sequence[j][0]} {sequence[j][2]}"), None)
            assert result.success and went is not None, (lap, pos, sequence[pos], result.message)
            for topic, key, _ in sequence[pos:went + 1]:
                other = "/reference" if topic == "/joint_states" else "/joint_states"
                newest_state = key if topic == "/joint_states" else newest_state
                first = key not in published[topic]
                published[topic].add(key)
                if first and key in published[other] and newest_state == key:
                    with arrived:
                        proven = bool(answers)
                        if not arrived.wait_for(lambda: len(answers.get(key, ())) > before[key],
                                                30 if proven else 3):
                            unanswered += 1
                            assert not proven, (f"no answer of the controller for the state at {key} ns "
                                                f"within 30 s (pass {lap})\n{procs.log(controller)[-3000:]}")
                            assert unanswered <= 5, "no answer of the controller for the first 5 stamps (3 s each)"
            pos = went + 1
            if lap == 2 and needed <= set(answers):
                break
        if needed <= set(answers):
            break
    print(f"replayed {steps} messages one at a time ({lap} pass(es)) in {time.monotonic() - start:.1f} s")
    assert procs.stop(player) == 0, procs.log(player)
    print(f"replayed into pd: {len(answers)} answers for {len(recorded)} recorded commands, "
          f"{len(needed)} of them played state and reference back to back")
    assert needed <= set(answers), f"{len(needed - set(answers))} recorded commands not answered"
    for key, original in recorded.items():
        for m in answers.get(key, ()):
            assert list(m.f1) == list(original.f1) and list(m.f2) == list(original.f2), key


def test_bad_player_input_is_refused_with_a_reason(procs, tmp_path):
    bag = tmp_path / "synthetic"
    synthetic_bag(bag, n=10)
    cases = [({"bag": str(tmp_path / "missing")}, "no such bag"),
             ({"bag": str(bag), "topics": ["/nope"]}, "not in the bag"),
             ({"bag": str(bag), "remap": "joint_states"}, "from:=to"),
             ({}, "bag:")]
    for params, words in cases:
        proc = procs.start("contibot_bag", "player", params)
        assert proc.wait(30) == 2
        assert words in procs.log(proc), procs.log(proc)


def test_a_lockstep_bag_on_sim_time_replays_in_robot_time(procs, probe, tmp_path):
    """use_sim_time:=true (as ros2 bag record --use-sim-time; launch.sh sets it in lockstep):
    log times are the plant's /clock, so start_offset and rate mean robot time."""
    bag = tmp_path / "sim"
    rec = record_loop(procs, probe, bag, use_sim_time=True)
    assert "lost none" in procs.log(rec), procs.log(rec)[-500:]
    records = list(iter_records(bag))
    states = [(stamp_key(deserialize_message(m.data, JointState).header.stamp), m.log_time)
              for _, c, m in records if c.topic == "/joint_states"]
    assert len(states) >= 1000
    # Robot time, not the wall clock (whose epoch is ~1.7e18 ns): within the 2 s run, and
    # each state logged at the /clock the recorder had when it took it: near its stamp.
    assert all(0 <= log <= 2_100_000_000 for _, log in states), (states[:3], states[-3:])
    lag = np.array([log - stamp for stamp, log in states]) * 1e-9
    assert abs(float(np.median(lag))) <= 0.05, f"median log time - stamp {np.median(lag):.4f} s"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0
    assert 1.9e9 <= meta["duration"]["nanoseconds"] <= 2.1e9, meta["duration"]
    # start_offset 1.0 skips the first second of robot time (on a wall-clock bag it would
    # skip whatever the lockstep loop computed in one wall second).
    player, got = play(procs, probe, {"bag": str(bag), "rate": 2.0, "start_offset": 1.0,
                                      "topics": ["/joint_states"], "wait_for_all_acked": 10.0})
    assert player.wait(60) == 0, procs.log(player)
    wait_for(lambda: len(got) >= 400, 10, "the played messages")
    first = stamps_of(got)[0] * 1e-9
    assert 0.95 <= first <= 1.05, f"start_offset 1.0 began at robot time {first:.3f} s"
