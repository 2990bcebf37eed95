"""bag_info: what ros2 bag info prints, for bags made here with known times (ROS-free).

Times are printed in local time, as rosbag2 prints them: the tests set TZ=UTC.
"""
import time

import pytest

from contibot_bag.bag import BagError, BagWriter
from contibot_bag.info import bag_info, file_size

STRING = b"\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00"     # std_msgs/String "" in CDR
EVENT = "/plant/resume/_service_event"


@pytest.fixture(autouse=True)
def utc(monkeypatch):
    monkeypatch.setenv("TZ", "UTC")
    time.tzset()
    yield
    monkeypatch.undo()
    time.tzset()


def split_bag(path):
    """/a: 3 messages, /b: 1, one service event, over 2.25 s from 2024-03-05 14:30:00 UTC,
    split into two files at 2 s."""
    t0 = 1709649000 * 10**9
    writer = BagWriter(path, max_bag_duration=2.0, custom_data={"controller": "smc", "seed": "4"})
    writer.add_topic("/a", "std_msgs/msg/String", "")
    writer.add_topic("/b", "std_msgs/msg/String", "")
    writer.add_topic("/never", "std_msgs/msg/String", "")
    writer.add_topic(EVENT, "std_srvs/srv/Trigger_Event", "", schema_data=b"uint8 x\n",
                     type_hash_text="RIHS01_" + "0" * 64)
    for topic, dt in (("/a", 0), ("/b", 500_000_000), (EVENT, 600_000_000), ("/a", 1_000_000_000),
                      ("/a", 2_250_000_000)):
        writer.write(topic, STRING, t0 + dt, t0 + dt)
    writer.close()
    return path


def test_a_split_bag_with_custom_data_and_a_service(tmp_path):
    bag = split_bag(tmp_path / "run")
    size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
    assert bag_info(bag).split("\n") == [
        "",
        "Files:             run_0.mcap",
        "                   run_1.mcap",
        f"Bag size:          {size / 1024:.1f} KiB",
        "Storage id:        mcap",
        "ROS Distro:        jazzy",
        "Duration:          2.250000000s",
        "Start:             Mar  5 2024 14:30:00.000000000 (1709649000.000000000)",
        "End:               Mar  5 2024 14:30:02.250000000 (1709649002.250000000)",
        "Messages:          4",
        "Topic information: Topic: /a | Type: std_msgs/msg/String | Count: 3 | Serialization Format: cdr",
        "                   Topic: /b | Type: std_msgs/msg/String | Count: 1 | Serialization Format: cdr",
        "                   Topic: /never | Type: std_msgs/msg/String | Count: 0 | Serialization Format: cdr",
        "Service:           1",
        "Service information: Service: /plant/resume | Type: std_srvs/srv/Trigger | Event Count: 1 | "
        "Serialization Format: cdr",
        "Custom data:       controller: smc",
        "                   seed: 4"]


def test_a_bag_without_metadata_answers_from_its_files(tmp_path):
    """A killed recorder's bag: topics with messages, from the files; no distro, no custom_data."""
    bag = split_bag(tmp_path / "run")
    (bag / "metadata.yaml").unlink()
    text = bag_info(bag)
    assert "ROS Distro:        unknown\n" in text and "Messages:          4\n" in text
    assert "Topic information: Topic: /a | Type: std_msgs/msg/String | Count: 3 | Serialization Format: cdr\n" \
           "                   Topic: /b | Type: std_msgs/msg/String | Count: 1 | Serialization Format: cdr\n" \
           "Service:           1\n" in text
    assert text.endswith("\nCustom data:       ")
    one = bag_info(bag / "run_1.mcap")
    assert "Files:             run_1.mcap\n" in one and "Duration:          0.000000000s\n" in one


def test_bag_size_rounds_as_rosbag2():
    assert [file_size(n) for n in (0, 1023, 1024, 1536, 10 * 1024**2 + 1, 3 * 1024**4 + 1)] == \
        ["0 B", "1023 B", "1.0 KiB", "1.5 KiB", "10.0 MiB", "3.0 TiB"]


def test_a_missing_or_damaged_bag_is_a_bag_error(tmp_path):
    with pytest.raises(BagError, match="no such bag"):
        bag_info(tmp_path / "nothing")
    bag = split_bag(tmp_path / "run")
    data = (bag / "run_0.mcap").read_bytes()
    (bag / "run_0.mcap").write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError, match="run_0.mcap"):
        bag_info(bag)
