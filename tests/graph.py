"""Helpers for graph tests: real node processes over DDS, and a probe node in the test.

The supervisor itself is ``tools/harness.py`` (:class:`Processes`, :func:`wait_for`, whose
:class:`WaitTimeout` is an AssertionError, and the "nothing left behind" check
:func:`marked` / :func:`alive`) with its probe ``tools/probe.py`` (:class:`Probe`), shared
with the fault campaign and the soak (pytest.ini puts ``tools`` on the tests' path). Here:
the spelling the tests use for the probe's service and parameter calls.

Every test run gets its own ROS_DOMAIN_ID (conftest sets it before rclpy starts) and
every process started here is stopped by its pid when the test ends, pass or fail.
"""
from __future__ import annotations

from typing import Any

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
