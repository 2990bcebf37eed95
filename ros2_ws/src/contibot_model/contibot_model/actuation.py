"""The loop's actuation delay, without ROS: how many periods after a state its answer acts.

A ros2_control loop reads, updates and writes once per period, so the command computed
from the state at t_k acts from t_{k+1} on: one period of delay (docs/model.md section
4). The plant node (lockstep) and the offline loop (``contibot_control.closed_loop``) both
put the gate's forces through one :class:`ActuationDelay`, so that "offline equals
lockstep" holds with the delay too. With ``periods`` d, the forces held over
[t_k, t_{k+1}] are those the gate held at t_{k-d} (zero before the first command).

Each entry carries the stamp of the state its command answered, so that the plant can
report the age of every applied command in periods (:class:`CommandAge`), in lockstep
(d exactly, once commands flow) and in realtime (where the graph's latency sets it).
"""
from __future__ import annotations

from collections import deque
from typing import Sequence

import numpy as np

MAX_DELAY = 50       # periods: the bound of the plant's actuation_delay parameter
# The plant's default, and the offline loop's: a ros2_control loop's read-update-write
# (the command answering the state of period k acts from period k+1). 0 is the paper's
# idealised loop.
DEFAULT_ACTUATION_DELAY = 1
AGE_HISTORY = 2000   # applied commands whose age is kept for the percentiles


class ActuationDelay:
    """A delay line of ``periods`` whole periods (>= 0) between the gate and the plant.

    ``push(key, forces)`` takes what the gate holds at this period (the stamp key [ns] of
    the state it answered, -1 for none, and six forces [N]) and returns the entry to apply
    now: the one pushed ``periods`` periods ago.
    """

    def __init__(self, periods: int) -> None:
        self._line: deque[tuple[int, list[float]]] = deque()
        self.periods = check_delay(periods)
        self.reset()

    def reset(self) -> None:
        """Zero forces answering no state, ``periods`` of them, as at t = 0."""
        self._line.clear()
        self._line.extend((-1, [0.0] * 6) for _ in range(self.periods))
        self._applied: tuple[int, list[float]] = (-1, [0.0] * 6)     # what push returned last

    def resize(self, periods: int) -> None:
        """A new delay from the next period on: a longer one holds what is applied now for
        the extra periods (the oldest waiting entry, or the one applied last when none
        waits), a shorter one drops the oldest entries (no force is invented)."""
        periods = check_delay(periods)
        while len(self._line) > periods:
            self._line.popleft()
        while len(self._line) < periods:
            self._line.appendleft(self._line[0] if self._line else self._applied)
        self.periods = periods

    def push(self, key: int, forces: Sequence[float]) -> tuple[int, list[float]]:
        self._line.append((key, list(forces)))
        self._applied = self._line.popleft()
        return self._applied


def check_delay(periods) -> int:
    """The delay as an int; ValueError naming what is allowed otherwise."""
    if isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or not 0 <= periods <= MAX_DELAY:
        raise ValueError(f"actuation_delay must be a whole number of periods from 0 to {MAX_DELAY}, "
                         f"got {periods!r}")
    return int(periods)


class CommandAge:
    """Age of each applied command, in periods: from the state it answered to the state
    of the period it is applied in (1: a command acts one period after its state)."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.ages: deque[float] = deque(maxlen=AGE_HISTORY)

    def applied(self, state_key: int, command_key: int) -> None:
        """The period starting at the state ``state_key`` [ns] applies the command that
        answered ``command_key`` (-1: none yet, not counted)."""
        if command_key >= 0 and state_key >= command_key:
            self.ages.append((state_key - command_key) / self.period_ns)

    def summary(self) -> tuple[float, float, float]:
        """(p50, p99, max) in periods; NaN before any command was applied."""
        if not self.ages:
            return float("nan"), float("nan"), float("nan")
        a = np.fromiter(self.ages, float)
        return float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max())
