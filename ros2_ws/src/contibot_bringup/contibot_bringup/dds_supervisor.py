"""The launcher's own rclpy node: it watches the plants' status and the controller
switches, asks every node's parameter service whether it is up, and calls the plants'
services (resume) with bounded waits."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from contibot_common.service_call import PendingCall
from contibot_common.stamps import seconds as stamp_seconds


@dataclass
class PlantWatch:
    ns: str
    status: object = None
    last_status_wall: float = field(default_factory=time.monotonic)
    progress_wall: float = field(default_factory=time.monotonic)
    progress_sim: float = -1.0
    progress_timeouts: int = 0
    fault_reported: str = ""
    rate_checked: bool = False
    first_status: object = None      # realtime: the status the rate check counts from
    started_wall: float | None = None    # when time started (resume)
    sim_wall: float | None = None        # when the newest status with advanced sim time came
    shown: tuple[float, float, int] | None = None   # (wall, sim time, steps) of the last status line


@dataclass
class Switch:
    """A ControllerSwitch as the summary needs it (times [s], forces [N])."""

    ns: str
    t: float
    previous: str
    active: str
    reason: str
    blend_time: float
    force_gap: float
    force_jump: float

    def __str__(self) -> str:
        where = f"{self.ns}: " if self.ns else ""
        return (f"{where}t={self.t:.3f} s {self.previous} -> {self.active} ({self.reason}), "
                f"outputs {self.force_gap:.3f} N apart, largest step {self.force_jump:.3f} N")


class Supervisor:
    """A node in the launcher: readiness, plant status, switches; cheap (2 Hz topics)."""

    def __init__(self, namespaces: list[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from contibot_msgs.msg import ControllerSwitch, PlantStatus

        self.rclpy = rclpy
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("contibot_launch")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.plants = {ns: PlantWatch(ns) for ns in namespaces}
        self.switches: list[Switch] = []
        self.active: dict[str, str] = {}     # the active controller per robot, from the switches
        self.received = 0
        latched = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for ns in namespaces:
            prefix = f"/{ns}" if ns else ""
            self.node.create_subscription(PlantStatus, f"{prefix}/status",
                                          lambda m, n=ns: self._on_status(n, m), 10)
            self.node.create_subscription(ControllerSwitch, f"{prefix}/controller_switch",
                                          lambda m, n=ns: self._on_switch(n, m), latched)

    def _on_status(self, ns: str, msg) -> None:
        self.received += 1
        w = self.plants[ns]
        now = time.monotonic()
        w.status, w.last_status_wall = msg, now
        timeouts = msg.lockstep_timeouts if msg.mode == "lockstep" else 0
        if msg.sim_time > w.progress_sim:
            w.sim_wall = now
        if (msg.sim_time != w.progress_sim and timeouts == w.progress_timeouts) or msg.paused or msg.fault:
            w.progress_wall = now
        w.progress_sim, w.progress_timeouts = msg.sim_time, timeouts

    def _on_switch(self, ns: str, msg) -> None:
        self.received += 1
        self.active[ns] = msg.active
        if msg.previous:
            self.switches.append(Switch(ns, stamp_seconds(msg.header.stamp), msg.previous, msg.active,
                                        msg.reason, msg.blend_time, msg.force_gap, msg.force_jump))

    def settle(self, seconds: float, quiet: float = 0.1) -> None:
        """Take what has arrived: spin until nothing came for ``quiet`` s, ``seconds`` at most."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            before = self.received
            self.spin(min(quiet, max(0.0, end - time.monotonic())))
            if self.received == before:
                return

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def parameter_services(self, node_paths: list[str]) -> dict[str, PendingCall]:
        """A ListParameters request to each node's parameter service (it answers once the
        node is up and spinning), sent again until answered; poll each with ``poll()``."""
        from rcl_interfaces.srv import ListParameters
        return {path: PendingCall(self.node.create_client(ListParameters, f"{path}/list_parameters"),
                                  ListParameters.Request(depth=1))
                for path in node_paths}

    def forget(self, pending: PendingCall) -> None:
        pending.cancel()
        self.node.destroy_client(pending.client)

    def trigger(self, services: list[str], timeout: float) -> str:
        """Call std_srvs/Trigger services, all at once once every one is discovered (the
        clients are made first: their discovery costs the graph's processes CPU, which a
        realtime arm already running would feel); the first failure, or ""."""
        from std_srvs.srv import Trigger
        clients = {name: self.node.create_client(Trigger, name) for name in services}
        pending: dict[str, PendingCall] = {}
        try:
            end = time.monotonic() + timeout
            while not all(c.service_is_ready() for c in clients.values()):
                if time.monotonic() > end:
                    missing = [n for n, c in clients.items() if not c.service_is_ready()]
                    return f"service {', '.join(missing)} did not appear within {timeout:.0f} s"
                self.spin(0.05)
            pending = {name: PendingCall(c, Trigger.Request()) for name, c in clients.items()}
            while True:
                answered = {name: p.answer for name, p in pending.items() if p.poll()}
                if len(answered) == len(pending):
                    break
                if time.monotonic() > end:
                    late = [n for n in pending if n not in answered]
                    return f"service {', '.join(late)} did not answer within {timeout:.0f} s"
                self.spin(0.02)
            refused = [f"{name}: {a.message}" for name, a in answered.items() if not a.success]
            return refused[0] if refused else ""
        finally:
            for p in pending.values():
                p.cancel()
            for c in clients.values():
                self.node.destroy_client(c)

    def subscribed_by(self, topic: str, node_name: str) -> bool:
        return any(i.node_name == node_name for i in self.node.get_subscriptions_info_by_topic(topic))

    def watch(self, topics: dict[str, type]) -> tuple[dict[str, float | None], list]:
        """Subscribe now: (the newest stamp [s] seen on each topic, None until one comes;
        the subscriptions, for ``unwatch``)."""
        seen: dict[str, float | None] = {t: None for t in topics}
        subs = []
        for topic, kind in topics.items():
            def on(msg, t=topic):
                seen[t] = stamp_seconds(msg.header.stamp)
            subs.append(self.node.create_subscription(kind, topic, on, 10))
        return seen, subs

    def unwatch(self, subs: list) -> None:
        for s in subs:
            self.node.destroy_subscription(s)

    def wait_seen(self, seen: dict[str, float | None], seconds: float, until=None) -> None:
        """Spin for ``seconds``; with ``until``, stop early once ``until()`` is true or every
        topic of ``seen`` has spoken (without it, the whole time: what came in that time)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin(0.1)
            if until is not None and (until() or all(v is not None for v in seen.values())):
                return

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()
