"""Stamps to seconds and to exact keys, ROS-free: for ``builtin_interfaces/Time`` and for
anything with ``sec`` and ``nanosec`` (messages decoded from bags by mcap_ros2)."""
from __future__ import annotations

from typing import Protocol


class Stamp(Protocol):
    sec: int
    nanosec: int


def seconds(stamp: Stamp) -> float:
    """The stamp in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_key(stamp: Stamp) -> int:
    """Exact integer key of a stamp [ns], for matching messages to states."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec
