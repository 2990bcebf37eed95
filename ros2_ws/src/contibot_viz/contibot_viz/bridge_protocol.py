"""What the Foxglove bridge checks and decides, without ROS (unit-tested on its own).

The WebSocket protocol itself (framing, malformed JSON, unknown ops, unknown channel or
service ids) is the ``foxglove-sdk`` server's: it answers those with a status message
to the client that sent them. What is ours is checked here: where the server may
listen, what a client may set or call, and how often a topic is forwarded.
"""
from __future__ import annotations

import ipaddress
import json
import math
from collections.abc import Sequence
from typing import Any

LOOPBACK_NAMES = ("localhost",)


class RequestError(ValueError):
    """A client's request that is refused; the message says why and what is allowed."""


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_bind(host: str, allow_remote: bool) -> str:
    """Where the servers may listen.

    Returns
    -------
    str
        A warning to print ("" for loopback).

    Raises
    ------
    ValueError
        ``host`` is not loopback and ``allow_remote`` is False, or ``host`` is empty.
    """
    if not host:
        raise ValueError("host is empty; give an address to listen on, e.g. 127.0.0.1")
    if is_loopback(host):
        return ""
    if not allow_remote:
        raise ValueError(f"host {host!r} is not a loopback address: anyone who can reach it could "
                         "drive the robot; set allow_remote:=true to listen there anyway")
    return (f"listening on {host}, not loopback: every client that reaches it can pause, reset "
            "and switch controllers (no authentication)")


def check_controller(value: Any, choices: Sequence[str]) -> str:
    """Why ``value`` cannot be the active controller ("" when it can)."""
    if not isinstance(value, str):
        return (f"active_controller must be a string, one of {list(choices)}; "
                f"got {type(value).__name__} {value!r}")
    if value not in choices:
        return f"active_controller must be one of {list(choices)}; got {value!r}"
    return ""


def parse_request(service: str, payload: bytes, fields: dict[str, type]) -> dict[str, Any]:
    """A service call's JSON payload -> its fields, checked.

    An empty payload is an empty object. Every field of ``fields`` is required, with its
    type; no other field is allowed.

    Raises
    ------
    ValueError
        One line naming the service, what was wrong and what is allowed.
    """
    allowed = f"{{{', '.join(f'{k!r}: {t.__name__}' for k, t in fields.items())}}}"
    if not payload.strip():
        request: Any = {}
    else:
        try:
            request = json.loads(payload)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RequestError(f"{service}: the request is not JSON ({exc}); send {allowed}") from None
    if not isinstance(request, dict):
        raise RequestError(f"{service}: the request must be a JSON object {allowed}, "
                         f"got {type(request).__name__}")
    unknown = sorted(set(request) - set(fields))
    if unknown:
        raise RequestError(f"{service}: unknown field(s) {unknown}; the request is {allowed}")
    for name, kind in fields.items():
        if name not in request:
            raise RequestError(f"{service}: field {name!r} missing; the request is {allowed}")
        if not isinstance(request[name], kind):
            raise RequestError(f"{service}: field {name!r} must be {kind.__name__}, "
                             f"got {type(request[name]).__name__}")
    return request


class RateGate:
    """Lets through at most ``rate`` events per second on average (0: every event).

    The next slot is one period after the previous one, so jitter of the input does not
    lower the output rate; after a pause the gate restarts from now.
    """

    def __init__(self, rate: float) -> None:
        if not (math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f"rate must be finite and >= 0 Hz, got {rate}")
        self.period = 0.0 if rate == 0.0 else 1.0 / rate
        self._due = -math.inf

    def due(self, now: float) -> bool:
        """True when an event at ``now`` [s, monotonic] goes through."""
        if now < self._due:
            return False
        nxt = self._due + self.period
        self._due = nxt if nxt > now else now + self.period
        return True
