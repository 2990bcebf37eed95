"""Helpers for graph tests: real node processes over DDS, and a probe node in the test.

Every test run gets its own ROS_DOMAIN_ID (conftest sets it before rclpy starts) and
every process started here is stopped by its pid when the test ends, pass or fail.
"""
from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
INSTALL = ROOT / "ros2_ws" / "install"


def executable(package: str, name: str) -> str:
    path = INSTALL / package / "lib" / package / name
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run ./scripts/build.sh")
    return str(path)


def ros_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ",".join(ros_value(v) for v in value) + "]"
    return str(value)


class Processes:
    """Starts node processes and stops all of them (SIGINT, then SIGKILL) at close."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen]] = []

    def start(self, package: str, name: str, params: dict[str, Any] | None = None,
              node_name: str | None = None, namespace: str | None = None,
              extra: list[str] | None = None) -> subprocess.Popen:
        cmd = [executable(package, name), "--ros-args"]
        for key, value in (params or {}).items():
            cmd += ["-p", f"{key}:={ros_value(value)}"]
        if node_name:
            cmd += ["-r", f"__node:={node_name}"]
        if namespace:
            cmd += ["-r", f"__ns:={namespace}"]
        cmd += extra or []
        label = node_name or name
        log = open(self.log_dir / f"{label}-{len(self.procs)}.log", "w")
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append((label, proc))
        return proc

    def stop(self, proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 5.0) -> int:
        if proc.poll() is None:
            proc.send_signal(sig)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return proc.returncode

    def close(self) -> None:
        for _, proc in reversed(self.procs):
            self.stop(proc)

    def log(self, proc: subprocess.Popen) -> str:
        for i, (label, p) in enumerate(self.procs):
            if p is proc:
                return (self.log_dir / f"{label}-{i}.log").read_text()
        return ""


class Probe:
    """A node in the test process, spun in a background thread."""

    def __init__(self, name: str = "probe") -> None:
        self.node: Node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._stop = False
        self.topics: list[str] = []
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def collect(self, msg_type, topic: str, qos: int = 10) -> list:
        """Subscribe and return the list the messages (with receive time) land in."""
        box: list = []
        self.node.create_subscription(msg_type, topic, lambda m: box.append((time.monotonic(), m)), qos)
        self.topics.append(topic)
        return box

    def wait_discovered(self, timeout: float = 30.0) -> None:
        """Until every collected topic has a publisher known to this node (so that a
        paused plant can be resumed without the probe missing the start)."""
        wait_for(lambda: all(self.node.count_publishers(t) > 0 for t in self.topics), timeout,
                 f"publishers of {self.topics}")

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2)
        self.executor.shutdown()
        self.node.destroy_node()


def wait_for(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def call(probe: Probe, srv_type, name: str, request, timeout: float = 10.0):
    client = probe.node.create_client(srv_type, name)
    if not client.wait_for_service(timeout_sec=timeout):
        raise AssertionError(f"service {name} not available")
    future = client.call_async(request)
    wait_for(future.done, timeout, f"answer of {name}")
    return future.result()


def set_parameters(probe: Probe, node: str, **values):
    """Through the standard rcl_interfaces/srv/SetParameters service, as `ros2 param set`."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    request = SetParameters.Request()
    request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    return call(probe, SetParameters, f"{node}/set_parameters", request).results


def get_parameters(probe: Probe, node: str, names: list[str]) -> dict[str, Any]:
    """Values by name, through the standard rcl_interfaces/srv/GetParameters service."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    answer = call(probe, GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names))
    values = {}
    for name, value in zip(names, answer.values):
        v = parameter_value_to_python(value)
        values[name] = v.tolist() if hasattr(v, "tolist") else list(v) if isinstance(v, (list, tuple)) else v
    return values
