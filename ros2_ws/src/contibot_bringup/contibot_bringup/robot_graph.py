"""The robot's graph, written once: its nodes, their executables and the topics each reads.

Every place that starts a robot takes its nodes from here: launch.sh (separate processes
and ``--composed``), the composed ``robot`` executable, the fault campaign, the soak, the
bench and the graph tests. ROS-free (no rclpy), so a launcher can import it before it
spawns anything.

A robot is the plant, the reference, one controller per law and the controller manager,
started in that order (the manager last: it relays only controllers that already exist).
Topic names are relative, as the nodes create them, so a namespace applies to all of them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

from contibot_control.registry import LAW_NAMES

PLANT, REFERENCE, CONTROLLER, MANAGER = "plant", "reference", "controller", "manager"


@dataclass(frozen=True)
class RobotNode:
    """One node of the robot: its name is also its executable's name."""
    name: str
    package: str
    role: str                      # PLANT, REFERENCE, CONTROLLER or MANAGER
    reads: tuple[str, ...]         # the topics it subscribes to (relative names)
    law: str | None = None         # a controller's law

    @property
    def executable(self) -> str:
        return self.name


def controller_name(law: str) -> str:
    """A law's controller node (and executable): ``pd`` -> ``pd_controller``."""
    return f"{law}_controller"


def nodes(laws: Iterable[str] = LAW_NAMES) -> tuple[RobotNode, ...]:
    """The robot's nodes in start order, with the controllers of ``laws``."""
    laws = tuple(laws)
    return (RobotNode("plant", "contibot_sim", PLANT, ("actuator_forces",)),
            RobotNode("reference", "contibot_control", REFERENCE, ("joint_states",)),
            *(RobotNode(controller_name(law), "contibot_control", CONTROLLER,
                        ("joint_states", "reference", "activation"), law) for law in laws),
            RobotNode("controller_manager", "contibot_control", MANAGER,
                      ("joint_states", *(f"{controller_name(law)}/actuator_forces" for law in laws))))


def node_names(laws: Iterable[str] = LAW_NAMES) -> tuple[str, ...]:
    """The robot's node names, in start order."""
    return tuple(n.name for n in nodes(laws))


def loop_readers(laws: Iterable[str] = LAW_NAMES, states: str = "/joint_states",
                 forces: str = "/actuator_forces") -> dict[str, list[str]]:
    """Who must have subscribed before the loop can close: every node but the plant reads
    the states (at ``states``), the plant reads the forces (at ``forces``). The topics are
    absolute (a test's probe looks them up), node names without namespace."""
    readers: dict[str, list[str]] = {states: [], forces: []}
    for n in nodes(laws):
        if "joint_states" in n.reads:
            readers[states].append(n.name)
        if "actuator_forces" in n.reads:
            readers[forces].append(n.name)
    return readers


def start_robot(start: Callable[[RobotNode, dict[str, Any]], Any], laws: Iterable[str] = LAW_NAMES,
                params: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Starts the robot's nodes in order through ``start(node, its_params)``, the caller's
    own way of starting a process. ``params`` are keyed by node name, and ``"controller"``
    gives every controller's (a controller's own entry over it). Returns what ``start``
    returned, by node name."""
    params = params or {}
    unknown = set(params) - set(node_names(laws)) - {CONTROLLER}
    if unknown:
        raise ValueError(f"parameters for nodes not in the robot: {sorted(unknown)}; "
                         f"the robot's nodes are {list(node_names(laws))}")
    started = {}
    for n in nodes(laws):
        shared = params.get(CONTROLLER, {}) if n.role == CONTROLLER else {}
        started[n.name] = start(n, {**shared, **params.get(n.name, {})})
    return started
