"""Recorder and player over DDS: round trip, compatibility, splitting, SIGKILL, timing, replay."""
import signal
import subprocess
import sys
import time

import numpy as np
import yaml
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from contibot_msgs.msg import ActuatorForces
from contibot_sim.bag import BagWriter, bag_files, iter_records, type_hash
from contibot_sim.conversions import joint_state_msg, stamp_key
from contibot_sim.player_node import message_class

from graph import call, wait_for

PERIOD_NS = 2_000_000


def record_loop(procs, probe, bag, sim_duration=2.0, **recorder):
    """Lockstep plant + reference + pd + manager for sim_duration, recorded into bag.

    The plant starts paused and is resumed once the recorder listens to every topic,
    as scripts/launch.sh does."""
    rec = procs.start("contibot_sim", "recorder", {"output": str(bag), **recorder})
    plant = procs.start("contibot_sim", "plant", {"mode": "lockstep", "end_time": sim_duration,
                                                   "start_paused": True})
    procs.start("contibot_control", "reference")
    procs.start("contibot_control", "pd_controller")
    procs.start("contibot_control", "controller_manager", {"active_controller": "pd"})
    wanted = {"/joint_states": 3, "/reference": 2, "/actuator_forces": 2, "/clock": 1,
              "/status": 1, "/pd_controller/actuator_forces": 2, "/pd_controller/state": 1,
              "/controller_switch": 1}
    wait_for(lambda: all(probe.node.count_subscribers(t) >= n for t, n in wanted.items()), 60,
             "the recorder to subscribe to the graph")
    assert call(probe, Trigger, "plant/resume", Trigger.Request()).success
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
                assert channel.metadata["topic_type_hash"] == type_hash(schema.name)
                assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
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
    rec = procs.start("contibot_sim", "recorder", {"output": str(killed), "chunk_size": 4096})
    time.sleep(1.0)
    procs.start("contibot_sim", "plant", {"publish_rate": 500.0})
    wait_for(lambda: (killed / "killed_0.mcap").exists() and (killed / "killed_0.mcap").stat().st_size > 50000,
             30, "the recorder to write chunks")
    procs.stop(rec, signal.SIGKILL)
    assert rec.returncode == -signal.SIGKILL
    recovered = tmp_path / "recovered"
    done = subprocess.run([sys.executable, "-m", "contibot_sim.bag_cli", "recover", str(killed), str(recovered)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    n = sum(1 for _ in iter_records(recovered))
    assert n > 100 and f"recovered {n} messages" in done.stdout
    with open(bag_files(recovered)[0], "rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == n


def synthetic_bag(path, n=1000, period=0.002):
    writer = BagWriter(path)
    writer.add_topic("/joint_states", "sensor_msgs/msg/JointState", "")
    for k in range(n):
        t = k * period
        data = serialize_message(joint_state_msg(t, [0.3] * 6, [0.0] * 6, [0.0] * 6))
        writer.write("/joint_states", data, int(5e9 + t * 1e9), int(5e9 + t * 1e9))
    writer.close()


def play(procs, probe, params, topic="joint_states"):
    got = probe.collect(JointState, topic, qos=1000)
    player = procs.start("contibot_sim", "player", {"start_paused": True, **params})
    wait_for(lambda: probe.node.count_publishers(topic) > 0, 30, "the player")
    time.sleep(0.5)
    assert call(probe, Trigger, "player/resume", Trigger.Request()).success
    return player, got


def test_player_timing_rate_loop_and_remap(procs, probe, tmp_path):
    bag = tmp_path / "synthetic"
    synthetic_bag(bag)                                       # 2 s at 500 Hz
    player, got = play(procs, probe, {"bag": str(bag)})
    assert player.wait(30) == 0
    wait_for(lambda: len(got) >= 990, 5, "the played messages")
    recv = np.array([t for t, _ in got])
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in got])
    drift = (recv - recv[0]) - (stamps - stamps[0])
    err = np.abs(drift - np.median(drift)) * 1e3
    print(f"player timing error at rate 1: p50 {np.percentile(err, 50):.3f} ms, "
          f"p99 {np.percentile(err, 99):.3f} ms; span {recv[-1] - recv[0]:.3f} s for 1.998 s")
    assert abs((recv[-1] - recv[0]) - 1.998) < 0.1

    player, got = play(procs, probe, {"bag": str(bag), "rate": 4.0, "remap": "/joint_states:=/replayed"},
                       topic="replayed")
    assert player.wait(30) == 0
    wait_for(lambda: len(got) >= 990, 5, "the remapped messages")
    span = got[-1][0] - got[0][0]
    print(f"rate 4: span {span:.3f} s for 1.998 s of bag")
    assert 0.4 < span < 0.65

    player, got = play(procs, probe, {"bag": str(bag), "rate": 4.0, "loop": True, "start_offset": 1.0})
    wait_for(lambda: len(got) >= 1200, 30, "two and more loops")
    assert player.poll() is None                            # looping: still running
    first = [stamp_key(m.header.stamp) for _, m in got[:10]]
    assert min(first) >= 1_000_000_000 - 1                  # the offset skipped the first second
    starts = sum(1 for (_, a), (_, b) in zip(got, got[1:]) if stamp_key(b.header.stamp) < stamp_key(a.header.stamp))
    assert starts >= 1


def test_replay_into_a_controller_gives_the_recorded_commands(procs, probe, tmp_path):
    bag = tmp_path / "run"
    record_loop(procs, probe, bag, sim_duration=1.0)
    procs.close()
    procs.procs.clear()
    # Replay joint_states and reference into a fresh pd controller under other names.
    forces = probe.collect(ActuatorForces, "/what_if/pd_controller/actuator_forces", qos=1000)
    procs.start("contibot_control", "pd_controller", namespace="/what_if")
    wait_for(lambda: probe.node.count_subscribers("/what_if/joint_states") > 0, 30, "the controller")
    # (At half speed: a controller keeps only the newest state, as in a live loop, so a
    # stall of the machine must not be longer than a period.)
    player, _ = play(procs, probe, {"bag": str(bag), "topics": ["/joint_states", "/reference"], "rate": 0.5,
                                    "remap": "/joint_states:=/what_if/joint_states,/reference:=/what_if/reference"},
                     topic="/what_if/joint_states")
    assert player.wait(60) == 0
    recorded = {stamp_key(deserialize_message(m.data, ActuatorForces).header.stamp):
                deserialize_message(m.data, ActuatorForces)
                for _, c, m in iter_records(bag) if c.topic == "/pd_controller/actuator_forces"}
    time.sleep(1.0)
    print(f"replayed into pd: {len(forces)} answers for {len(recorded)} recorded commands")
    matched = 0
    for _, m in forces:
        original = recorded.get(stamp_key(m.header.stamp))
        if original is not None:
            assert list(m.f1) == list(original.f1) and list(m.f2) == list(original.f2)
            matched += 1
    assert matched > 0.9 * len(recorded), (matched, len(recorded))


def test_bad_player_input_is_refused_with_a_reason(procs, tmp_path):
    bag = tmp_path / "synthetic"
    synthetic_bag(bag, n=10)
    cases = [({"bag": str(tmp_path / "missing")}, "no such bag"),
             ({"bag": str(bag), "topics": ["/nope"]}, "not in the bag"),
             ({"bag": str(bag), "remap": "joint_states"}, "from:=to"),
             ({}, "bag:")]
    for params, words in cases:
        proc = procs.start("contibot_sim", "player", params)
        assert proc.wait(30) == 2
        assert words in procs.log(proc), procs.log(proc)
