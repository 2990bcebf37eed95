"""recording.json: the recorder's closing figures as data (written whole, read checked)."""
import json

import pytest

from contibot_bag.summary import SUMMARY_FILE, read_summary, write_summary


def test_written_and_read_back_with_the_topics_in_their_order(tmp_path):
    summary = {"messages": 7, "files": 1, "per_topic": {"/joint_states": 4, "/clock": 3}, "lost": {},
               "writer_queue_peak_bytes": 123}
    write_summary(tmp_path, summary)
    assert read_summary(tmp_path) == summary
    assert list(read_summary(tmp_path)["per_topic"]) == ["/joint_states", "/clock"]
    assert [p.name for p in tmp_path.iterdir()] == [SUMMARY_FILE]       # no temporary file left


def test_no_file_is_a_bag_not_closed_and_a_bad_file_is_named(tmp_path):
    assert read_summary(tmp_path) is None
    for text in ("{", json.dumps([1]), json.dumps({"messages": 1, "files": 1, "per_topic": {"/a": "x"}, "lost": {}}),
                 json.dumps({"messages": "1", "files": 1, "per_topic": {}, "lost": {}})):
        (tmp_path / SUMMARY_FILE).write_text(text)
        with pytest.raises(ValueError, match=f"{SUMMARY_FILE}: not a recorder summary"):
            read_summary(tmp_path)
