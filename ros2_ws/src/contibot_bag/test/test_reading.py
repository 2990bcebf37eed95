"""Reading bags (ROS-free): the summary against the messages, selections, a killed
recorder's file, the schema closure against rosidl's type descriptions."""
import json

import pytest
import yaml
from mcap.reader import make_reader

from contibot_bag.bag import (
    SEPARATOR,
    BagError,
    BagWriter,
    bag_files,
    iter_records,
    schema_text,
    summarize,
    type_description,
    type_hash,
)
from contibot_bag.schema import _installed

QOS = "- {reliability: best_effort, durability: volatile}\n"


def write_bag(folder, n=400, **writer):
    """Two topics, uneven log times, split into several files; (topic, log time, data) written."""
    bag = BagWriter(folder, chunk_size=2048, max_bag_size=6000, **writer)
    bag.add_topic("/a", "std_msgs/msg/String", QOS)
    bag.add_topic("/b", "contibot_msgs/msg/ActuatorForces", "")
    bag.add_topic("/never", "std_msgs/msg/String", "")
    written = []
    for k in range(n):
        topic = "/a" if k % 3 else "/b"
        log = 1_000_000_000 + k * k * 1000
        data = bytes([k % 256]) * (20 + k % 7)
        bag.write(topic, data, log, log - 5)
        written.append((topic, log, data))
    bag.close()
    return written


def test_summary_agrees_with_the_messages(tmp_path):
    written = write_bag(tmp_path / "bag")
    assert len(bag_files(tmp_path / "bag")) >= 3
    summary = summarize(tmp_path / "bag")
    read = [(c.topic, m.log_time, m.data) for _, c, m in iter_records(tmp_path / "bag")]
    assert read == written
    assert summary.message_count == len(written)
    assert (summary.start_ns, summary.end_ns) == (written[0][1], written[-1][1])
    assert set(summary.topics) == {"/a", "/b"}              # /never has no message
    for topic, info in summary.topics.items():
        assert info.message_count == sum(1 for t, _, _ in written if t == topic)
        assert info.message_encoding == "cdr"
    a, b = summary.topics["/a"], summary.topics["/b"]
    assert (a.type_name, a.qos) == ("std_msgs/msg/String", QOS)
    assert b.type_name == "contibot_msgs/msg/ActuatorForces" and b.type_hash == type_hash(b.type_name)


def test_a_selection_reads_only_what_it_asks(tmp_path):
    written = write_bag(tmp_path / "bag")
    start = written[len(written) // 2][1]
    got = [(c.topic, m.log_time, m.data) for _, c, m in iter_records(tmp_path / "bag", {"/b"}, start)]
    assert got == [w for w in written if w[0] == "/b" and w[1] >= start] and got


def test_metadata_that_disagrees_with_the_statistics_is_refused_before_any_message(tmp_path):
    write_bag(tmp_path / "bag")
    meta = tmp_path / "bag" / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    doc["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"] += 1
    meta.write_text(yaml.safe_dump(doc, sort_keys=False))
    with pytest.raises(BagError, match="topic /a: 267 messages, the files hold 266"):
        summarize(tmp_path / "bag")
    with pytest.raises(BagError, match="topic /a"):
        next(iter_records(tmp_path / "bag", {"/b"}))        # a selection is checked all the same


def test_a_killed_recorders_file_is_read_up_to_its_last_complete_record(tmp_path):
    """No metadata.yaml, no summary in the last file: that file is walked by hand."""
    written = write_bag(tmp_path / "bag")
    (tmp_path / "bag" / "metadata.yaml").unlink()
    last = bag_files(tmp_path / "bag")[-1]
    with open(last, "rb") as stream:
        summary = make_reader(stream).get_summary()
    first_chunk_end = min(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    with open(last, "r+b") as f:
        f.truncate(first_chunk_end + 10)                    # one chunk kept, the next one cut
    read = [(c.topic, m.log_time, m.data) for _, c, m in iter_records(tmp_path / "bag")]
    assert read and read == written[:len(read)] and len(read) < len(written)
    summary = summarize(tmp_path / "bag")
    assert summary.message_count == len(read) and summary.end_ns == read[-1][1]


@pytest.mark.parametrize("type_name", ["sensor_msgs/msg/JointState", "contibot_msgs/msg/ActuatorForces",
                                       "contibot_msgs/msg/Reference", "diagnostic_msgs/msg/DiagnosticArray"])
def test_schema_holds_each_installed_definition_once(type_name):
    """rosbag2's layout: the type's .msg, then every type it refers to (the closure rosidl
    lists in the type description), each once under ``MSG: pkg/Type``, as installed."""
    blocks = schema_text(type_name).split(SEPARATOR + "\n")
    names = [type_name] + [b.split("\n", 1)[0].removeprefix("MSG: ").replace("/", "/msg/") for b in blocks[1:]]
    bodies = [blocks[0]] + [b.split("\n", 1)[1] for b in blocks[1:]]
    described = type_description(type_name)["type_description_msg"]["referenced_type_descriptions"]
    assert sorted(names[1:]) == sorted(d["type_name"] for d in described) and len(set(names)) == len(names)
    for name, body in zip(names, bodies):
        pkg, _, short = name.split("/")
        assert body.rstrip("\n") == _installed(pkg, short, ".msg").read_text().rstrip("\n"), name


def test_type_hash_is_rosidls():
    path = _installed("sensor_msgs", "JointState", ".json")
    hashes = {h["type_name"]: h["hash_string"] for h in json.loads(path.read_text())["type_hashes"]}
    assert type_hash("sensor_msgs/msg/JointState") == hashes["sensor_msgs/msg/JointState"]
    assert type_hash("nope/msg/Missing") == "" and type_hash("not a type") == ""
    with pytest.raises(BagError, match="no type description"):
        schema_text("nope/msg/Missing")
