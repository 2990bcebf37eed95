"""What reaches the actuators, without ROS: the plant's command gate.

The plant node and the offline loop (``contibot_control.closed_loop``) both put every
command through a :class:`CommandGate`, so that "offline equals lockstep" holds by
construction, clamp and timeout included. The gate

- refuses non-finite or malformed commands (counted, the previous command stays),
- clamps forces beyond ``+/- max_force`` [N] (counted),
- ignores a command older than the one applied (a late duplicate of an answer the plant
  already has: the plant re-sends unanswered states in lockstep), and after a reset a
  late answer to a state sent before it,
- zeroes the forces when no valid command came for ``command_timeout`` seconds of sim
  time, and
- measures the state-to-command latency by stamp (wall time from sending a state to
  receiving the command that answers it).

It is thread-safe: the plant node's loop thread and its executor both call it.
"""
from __future__ import annotations

import threading
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Sequence

from .plant import check_command

HISTORY = 4000   # states whose send time is kept for the latency measurement


@dataclass(frozen=True)
class GateResult:
    """Outcome of one command at the gate."""

    accepted: bool      # it is now the applied command
    clamped: bool
    stale: bool         # older than the applied one: ignored without complaint
    reason: str         # why it was refused or clamped ("" when fine)
    resumed: bool       # the first valid command after a timeout


class CommandGate:
    """Parameters
    ----------
    max_force : actuator force limit [N], > 0
    command_timeout : sim time without a valid command after which forces are zero [s]
    first_answer_wins : a second command with the stamp of the applied one is accepted
        (it answers the state) but leaves the forces as they are (lockstep: the plant
        re-sends a state and gets its answer again; which one wins must not depend on
        timing). Off, the newest command with that stamp wins (realtime, and a hand
        publisher that leaves every stamp at 0).
    """

    def __init__(self, max_force: float, command_timeout: float,
                 first_answer_wins: bool = False) -> None:
        self.max_force = float(max_force)
        self.first_answer_wins = first_answer_wins
        self.command_timeout = float(command_timeout)
        self._lock = threading.Lock()
        self._sent: OrderedDict[int, float] = OrderedDict()
        self.latency: deque[float] = deque(maxlen=2000)
        self.counts = dict(refused=0, clamped=0, timeouts=0, stale=0)
        self._sent.clear()
        self.reset()

    def reset(self) -> None:
        """Zero forces, no command yet, as at t = 0 (counts are kept)."""
        with self._lock:
            self.command = [0.0] * 6
            self.command_key = -1         # stamp key [ns] of the applied command
            self.command_time = 0.0       # sim time it arrived at [s]
            self.timed_out = True         # no command yet: zero forces, no warning
            # Stamps of states sent before the reset: a late answer to one of them is
            # stale (it would otherwise block every answer of the new time line).
            self._before_reset = set(self._sent)
            self._newest_sent = -1
            self._sent.clear()

    def state_sent(self, key: int, wall: float) -> None:
        """The plant sent the state with stamp ``key`` [ns] at wall time ``wall`` [s]."""
        with self._lock:
            self._sent[key] = wall
            self._sent.move_to_end(key)
            self._newest_sent = max(self._newest_sent, key)
            while len(self._sent) > HISTORY:
                self._sent.popitem(last=False)

    def receive(self, key: int, u: Sequence[float], sim_time: float,
                wall: float | None = None) -> GateResult:
        """A command ``u`` (six forces [N]) answering the state stamped ``key``."""
        check = check_command(u, self.max_force)
        with self._lock:
            if check.forces is None:
                self.counts["refused"] += 1
                return GateResult(False, False, False, check.reason, False)
            if key < self.command_key or (key > self._newest_sent and key in self._before_reset):
                self.counts["stale"] += 1
                return GateResult(False, False, True, "", False)
            if key == self.command_key and self.first_answer_wins:
                return GateResult(True, check.clamped, False, check.reason, False)
            if check.clamped:
                self.counts["clamped"] += 1
            resumed = self.timed_out and self.counts["timeouts"] > 0
            self.command = check.forces
            self.command_key = key
            self.command_time = sim_time
            self.timed_out = False
            sent = self._sent.get(key)
            if sent is not None and wall is not None:
                self.latency.append(wall - sent)
            return GateResult(True, check.clamped, False, check.reason, resumed)

    def forces(self, sim_time: float) -> tuple[list[float], bool]:
        """The forces to hold from ``sim_time`` on, and whether they just timed out."""
        _, forces, just_timed_out = self.held(sim_time)
        return forces, just_timed_out

    def held(self, sim_time: float) -> tuple[int, list[float], bool]:
        """As :meth:`forces`, with the stamp key [ns] of the state the forces answer (-1:
        zero forces, no command or timed out) first."""
        with self._lock:
            just_timed_out = False
            if not self.timed_out and sim_time - self.command_time > self.command_timeout:
                self.timed_out = True
                self.counts["timeouts"] += 1
                just_timed_out = True
            if self.timed_out:
                return -1, [0.0] * 6, just_timed_out
            return self.command_key, list(self.command), just_timed_out

    def latencies(self) -> list[float]:
        with self._lock:
            return list(self.latency)
