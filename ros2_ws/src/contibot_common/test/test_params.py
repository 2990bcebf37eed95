"""contibot_common.params.file_values: a node's entries of a ROS parameters file."""
from contibot_common.params import file_values


def test_file_values_merge_from_the_general_to_the_specific():
    params = {"/**": {"ros__parameters": {"a": 1, "b": 1, "c": 1}},
              "/**/plant": {"ros__parameters": {"b": 2, "c": 2}},
              "/plant": {"ros__parameters": {"c": 3}},
              "/**/reference": {"ros__parameters": {"a": 9}}}
    assert file_values(params, "plant") == {"a": 1, "b": 2, "c": 3}
    assert file_values(params, "reference") == {"a": 9, "b": 1, "c": 1}
    assert file_values(params, "recorder") == {"a": 1, "b": 1, "c": 1}
    assert file_values({"/**/plant": None}, "plant") == {}
