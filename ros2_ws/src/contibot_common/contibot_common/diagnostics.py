"""``/diagnostics`` (diagnostic_msgs/DiagnosticArray) for the contibot nodes.

Each node publishes one ``DiagnosticStatus`` once a second on the absolute topic
``/diagnostics``, where robot monitors (diagnostic_aggregator, rqt_robot_monitor,
Foxglove's diagnostics panel) expect it. The status name is the node's fully qualified
name (``/robot1/plant``), so robots in namespaces stay apart; ``hardware_id`` is
``contibot``. Levels: OK, WARN (something degraded: late cycles, a fallback, lost
messages), ERROR (the node cannot do its job: a plant fault, no controller answering, a
bag that cannot be written).
"""
from __future__ import annotations

from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
Report = tuple[bytes, str, dict[str, object]]     # level (OK, WARN, ERROR), message, values


class Diagnostics:
    """Publishes ``report()`` as the node's diagnostic status every ``period`` seconds.

    The period is steady (wall) time, whatever the node's clock: a node on sim time whose
    clock stands still (a paused lockstep graph) still reports; the stamp is the node's time.
    """

    def __init__(self, node: Node, report: Callable[[], Report], period: float = 1.0) -> None:
        self._node, self._report = node, report
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        level, message, values = self._report()
        status = DiagnosticStatus(level=level,
                                  name=self._node.get_fully_qualified_name(), message=message,
                                  hardware_id="contibot",
                                  values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)


def _text(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)
