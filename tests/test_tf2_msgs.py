"""The workspace's tf2_msgs is the standard one: each interface's type hash equals the
official package's, so that RViz, Foxglove and tf2 listeners built against the official
tf2_msgs match contibot's /tf over DDS.

The hashes below are facts, from the official tf2_msgs 0.36 (ROS 2 Jazzy, ros2/geometry2)
built by rosidl. Where the official package is installed the workspace uses it
(scripts/build.sh) and these hold as well.
"""
import json
import os
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile

from graph import wait_for

OFFICIAL = {
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "tf2_msgs/msg/TF2Error": "RIHS01_db2485e7d6a0ec75bf087e058ee45df682acc3a621ca7780503d10aac141809a",
    "tf2_msgs/srv/FrameGraph": "RIHS01_0d1fbc6222c018ba5f33822904a2fdd4063705289956d3fdde07cd8c50fe8067",
    "tf2_msgs/action/LookupTransform":
        "RIHS01_0b8adf6bc0b5958879e3265b41a457e03558fe523890a81252c70eba97a82c5d",
}


def installed_share() -> Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        share = Path(prefix) / "share" / "tf2_msgs"
        if (Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / "tf2_msgs").exists():
            return share
    pytest.fail("no tf2_msgs in AMENT_PREFIX_PATH: run ./scripts/build.sh")


@pytest.mark.parametrize("type_name", sorted(OFFICIAL))
def test_the_type_hash_of_each_interface_is_the_official_one(type_name):
    _, kind, name = type_name.split("/")
    description = json.loads((installed_share() / kind / f"{name}.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    assert hashes[type_name] == OFFICIAL[type_name]


def test_dds_advertises_the_official_hash_for_tfmessage(probe):
    from tf2_msgs.msg import TFMessage
    probe.node.create_publisher(TFMessage, "tf_hash_check", QoSProfile(depth=1))
    infos = wait_for(lambda: probe.node.get_publishers_info_by_topic("tf_hash_check"), 10,
                     "the publisher in the graph")
    assert str(infos[0].topic_type_hash) == OFFICIAL["tf2_msgs/msg/TFMessage"]
