"""Executable ``robot``: one robot's nodes composed in one process (``launch.sh --composed``).

The plant, the reference, the four controllers and the controller manager run as nodes
of one process and one executor, as a ROS 2 component container runs components; the
plant's loop keeps its own thread. Node names, topics, services and parameters are those
of the separate processes (``--ros-args -r __ns:=/robot1 --params-file F`` with node-keyed
parameters), so every script and test works either way. Ends when the plant reaches its
``end_time``; exits 1 when the plant's loop failed, 2 for an invalid parameter.
``robot --controllers pd,smc --ros-args ...`` hosts only those controllers (launch.sh
``--controllers``); the default is every controller of the registry.
"""
from __future__ import annotations

import sys

from contibot_bringup.robot_graph import CONTROLLER, MANAGER, PLANT, REFERENCE, nodes
from contibot_common.dds import fast_acks
from contibot_common.node_util import Part, spin_nodes
from contibot_control.controller_node import ControllerNode
from contibot_control.manager_node import ControllerManager
from contibot_control.reference_node import ReferenceNode
from contibot_control.registry import LAW_NAMES, law_list
from contibot_sim.plant_node import PlantNode


def parts(laws=LAW_NAMES) -> list[Part]:
    """The robot's nodes (:func:`contibot_bringup.robot_graph.nodes`), in its start order."""
    made = {PLANT: lambda n: Part(PlantNode, PlantNode.start, PlantNode.stop),
            REFERENCE: lambda n: Part(ReferenceNode),
            CONTROLLER: lambda n: Part(lambda law=n.law: ControllerNode(law)),
            MANAGER: lambda n: Part(ControllerManager)}
    return [made[n.role](n) for n in nodes(laws)]


def controllers(argv: list[str]) -> tuple[str, ...]:
    """``--controllers a,b`` before ``--ros-args``; every controller when absent."""
    own = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if not own:
        return LAW_NAMES
    try:
        if len(own) != 2 or own[0] != "--controllers":
            raise ValueError(f"must be one list, got {' '.join(own)!r}")
        return law_list(own[1])
    except ValueError as exc:
        print(f"robot: expected '--controllers NAMES' before --ros-args: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def main(args=None) -> None:
    laws = controllers(sys.argv if args is None else args)
    with fast_acks("robot", heartbeat=0.2):     # the plant's end-of-run wait for acknowledgements
        spin_nodes(parts(laws), "robot", args,
                   finished=lambda nodes: nodes[0].finished.is_set(),
                   failure=lambda nodes: nodes[0].loop_failure or None)


if __name__ == "__main__":
    main()
