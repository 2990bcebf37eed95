"""custom_data in metadata.yaml: parsed and checked, written, read back (ROS-free)."""
import pytest

from contibot_bag.bag import BagError, BagWriter, parse_custom_data, read_metadata


def test_parse_custom_data_json_and_yaml():
    assert parse_custom_data("") == {}
    assert parse_custom_data('{"controller": "pd", "seed": 3, "level": 0.4}') == \
        {"controller": "pd", "seed": "3", "level": "0.4"}
    assert parse_custom_data("mode: additive\nok: true\n") == {"mode": "additive", "ok": "true"}


@pytest.mark.parametrize("text, what", [("[1, 2]", "mapping"), ("{a: [1]}", "string or a number"),
                                        ("{1: a}", "keys"), ("{a: b", "not JSON or YAML")])
def test_bad_custom_data_is_refused_with_the_reason(text, what):
    with pytest.raises(BagError, match=what):
        parse_custom_data(text)


def test_custom_data_round_trip(tmp_path):
    writer = BagWriter(tmp_path / "bag", custom_data={"controller": "pd_fsmc", "seed": "2"})
    writer.add_topic("/x", "std_msgs/msg/String", "")
    writer.write("/x", b"\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00", 1, 1)
    writer.close()
    info = read_metadata(tmp_path / "bag" / "metadata.yaml")
    assert info["custom_data"] == {"controller": "pd_fsmc", "seed": "2"}
    plain = BagWriter(tmp_path / "plain")
    plain.close()
    assert read_metadata(tmp_path / "plain" / "metadata.yaml")["custom_data"] is None
