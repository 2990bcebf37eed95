"""Helpers for graph tests: real node processes over DDS, and a probe node in the test.

The supervisor itself is ``tools/harness.py`` (:class:`Processes`, :func:`wait_for`, whose
:class:`WaitTimeout` is an AssertionError, and the "nothing left behind" check
:func:`marked` / :func:`alive`) with its probe ``tools/probe.py`` (:class:`Probe`), shared
with the fault campaign and the soak (pytest.ini puts ``tools`` on the tests' path). Here:
the spelling the tests use for the probe's service and parameter calls, and the runs of a
tool (faults.sh, soak.sh) with the same check that it left nothing behind.

Every test run gets its own ROS_DOMAIN_ID (conftest sets it before rclpy starts) and
every process started here is stopped by its pid when the test ends, pass or fail.
"""
from __future__ import annotations

import os
import queue
import signal
import subprocess
import threading
import time
from typing import Any, Callable

from harness import (  # noqa: F401  (re-exported for the tests)
    INSTALL,
    ROOT,
    Proc,
    Processes,
    WaitTimeout,
    alive,
    executable,
    kill_marked,
    marked,
    marked_env,
    new_marker,
    started_pids,
    wait_for,
)
from probe import Probe  # noqa: F401


def call(probe: Probe, srv_type, name: str, request, timeout: float = 10.0):
    """A service call through the probe (:meth:`Probe.call`)."""
    return probe.call(srv_type, name, request, timeout)


def set_parameters(probe: Probe, node: str, **values: Any) -> list:
    """Through the standard rcl_interfaces/srv/SetParameters service, as `ros2 param set`."""
    return probe.set_parameters(node, values)


def get_parameters(probe: Probe, node: str, names: list[str]) -> dict[str, Any]:
    """Values by name, through the standard rcl_interfaces/srv/GetParameters service."""
    return probe.get_parameters(node, names)


def run_marked(argv: list[str], timeout: float, stop_wait: float = 30.0) -> tuple[int | None, str, list[int]]:
    """Runs a tool (scripts/faults.sh, soak.sh) to its end, in its own session and marked;
    one that hangs is sent SIGTERM (its process group) after ``timeout`` s. Returns its exit
    code, its output and the pids of what it left behind (SIGKILLed here)."""
    marker = new_marker()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=marked_env(marker))
    stdout = ""
    try:
        stdout, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass                          # it hung: stopped below
    finally:
        try:
            if proc.poll() is None:   # it hung: stop it (it stops its nodes)
                os.killpg(proc.pid, signal.SIGTERM)
                stdout += _communicate_or_kill(proc, stop_wait)
        finally:
            stray = kill_marked(marker)   # every process it started, or theirs
    return proc.returncode, stdout, stray


def _communicate_or_kill(proc: subprocess.Popen, timeout: float) -> str:
    """The rest of its output within ``timeout`` s; after that SIGKILL to its group."""
    try:
        return proc.communicate(timeout=timeout)[0] or ""
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        return proc.communicate(timeout=10)[0] or ""


class _Lines:
    """The tool's output lines, read by a thread of their own, so that waiting for the
    next one has a bound (a tool that hangs without printing must not hang the test)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self._queue: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, args=(proc.stdout,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self._queue.put(line)
        self._queue.put("")              # end of output

    def next(self, deadline: float) -> str | None:
        """The next line; '' at the end of the output; None when none came by ``deadline``."""
        try:
            return self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return None

    def rest(self, timeout: float) -> str:
        """What else comes within ``timeout`` s, up to the end of the output."""
        deadline, out = time.monotonic() + timeout, []
        while (line := self.next(deadline)):
            out.append(line)
        return "".join(out)


def sigterm_when(argv: list[str], ready: str, within: float, then: float,
                 check: Callable[[str], None] = lambda before: None) -> tuple[int | None, str, str, list[int]]:
    """Starts a tool as :func:`run_marked` does, reads its output until a line holds
    ``ready`` (at most ``within`` s), runs ``check(output so far)``, sends SIGTERM to the
    tool alone and reads the rest (at most ``then`` s; SIGKILL to its group after that).
    Returns its exit code, the output before and after the signal, and what was left."""
    marker = new_marker()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=marked_env(marker))
    lines: list[str] = []
    rest = ""
    reader = _Lines(proc)
    try:
        deadline = time.monotonic() + within
        while True:
            line = reader.next(deadline)
            if not line:
                break
            lines.append(line)
            if ready in line:
                break
        assert any(ready in x for x in lines), "".join(lines)
        check("".join(lines))
        proc.send_signal(signal.SIGTERM)
        rest = reader.rest(then)
        if proc.poll() is None:
            try:
                proc.wait(max(0.1, then / 10))
            except subprocess.TimeoutExpired:
                pass                      # SIGKILLed below
    finally:
        try:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
        finally:
            stray = kill_marked(marker)
    return proc.returncode, "".join(lines), rest, stray


def joint_state_bag(path, topic: str, count: int):
    """A bag of ``count`` JointStates on ``topic``, 10 ms apart from t = 1 s (at rest
    lengths 0.3 m), for tests that need a player something to play; returns ``path``."""
    from rclpy.serialization import serialize_message

    from contibot_bag.bag import BagWriter
    from contibot_common.conversions import joint_state_msg
    writer = BagWriter(path)
    writer.add_topic(topic, "sensor_msgs/msg/JointState", "")
    for k in range(count):
        data = serialize_message(joint_state_msg(k * 0.01, [0.3] * 6, [0.0] * 6, [0.0] * 6))
        writer.write(topic, data, int(1e9 + k * 1e7), int(1e9 + k * 1e7))
    writer.close()
    return path
