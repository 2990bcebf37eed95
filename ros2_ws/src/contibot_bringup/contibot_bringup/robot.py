"""Executable ``robot``: one robot's nodes composed in one process (``launch.sh --composed``).

The plant, the reference, the four controllers and the controller manager run as nodes
of one process and one executor, as a ROS 2 component container runs components; the
plant's loop keeps its own thread. Node names, topics, services and parameters are those
of the separate processes (``--ros-args -r __ns:=/robot1 --params-file F`` with node-keyed
parameters), so every script and test works either way. Ends when the plant reaches its
``end_time``; exits 1 when the plant's loop failed, 2 for an invalid parameter.
"""
from __future__ import annotations

from contibot_common.node_util import Part, spin_nodes
from contibot_control.controller_node import ControllerNode
from contibot_control.manager_node import ControllerManager
from contibot_control.reference_node import ReferenceNode
from contibot_control.registry import LAW_NAMES
from contibot_sim.plant_node import PlantNode


def parts() -> list[Part]:
    """The robot's nodes in start order: the plant first, the manager last."""
    return ([Part(PlantNode, PlantNode.start, PlantNode.stop), Part(ReferenceNode)]
            + [Part(lambda law=law: ControllerNode(law)) for law in LAW_NAMES]
            + [Part(ControllerManager)])


def main(args=None) -> None:
    spin_nodes(parts(), "robot", args,
               finished=lambda nodes: nodes[0].finished.is_set(),
               failure=lambda nodes: nodes[0].loop_failure or None)


if __name__ == "__main__":
    main()
