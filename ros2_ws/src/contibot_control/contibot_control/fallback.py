"""The manager's fallback rule, ROS-free: which states the active controller owes an
answer to, and when its silence has lasted ``fallback_timeout``.

The timeout counts on two clocks, whichever passes it first: the wall time since the
oldest unanswered state arrived (the only clock while a lockstep plant re-sends one
state), and the plant's own time, from that state's stamp to the newest state's (states
that reach the manager late, on a busy machine, do not lengthen the plant's time without
commands). Silence while nothing arrives from the plant (paused, stopped, dead) is no
controller's fault. Stamps are integer nanoseconds (``stamp_key``), wall times seconds of
``time.monotonic()``; the node (``manager_node``) feeds both in and acts on the verdicts.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from itertools import islice
from typing import NamedTuple

MAX_PENDING = 1000    # unanswered states remembered (the oldest is always kept)
OLDER_RUN = 3         # older states in a row that mean the plant's time started again
WALL_SLACK = 2e-4     # s: a timer that fires this early still counts as on time
REARM_MIN = 1e-4      # s: the shortest re-arm of the one-shot timer


def timeout_ns(timeout: float) -> int:
    """``timeout`` [s] in plant time [ns], 1 us short: a state stamped exactly the timeout
    after the oldest unanswered one crosses it, although its stamp went through float
    seconds (sums of periods) and so may come out a few ns short of the exact sum."""
    return round(timeout * 1e9) - 1000


class Due(NamedTuple):
    """The active controller's silence has lasted the timeout: how long on each clock, and
    the plant time [s] between the two states around the plant-time deadline (nan when the
    wall clock came first; more than a period when the manager ran late)."""
    wall: float
    plant: float
    crossing: float


class Watch:
    """The states the active controller has not answered, with their arrival times."""

    def __init__(self) -> None:
        self.pending: OrderedDict[int, float] = OrderedDict()   # stamp key -> arrival (wall)
        self.state_key = -1        # newest state seen
        self.answered_key = -1     # newest state the active controller answered
        self.heard = -math.inf     # when the newest state (or a state again) arrived
        self.crossing = math.nan   # see Due.crossing
        self._older_in_a_row = 0

    # -- the plant's states ---------------------------------------------------------
    def arrived(self, key: int, now: float) -> str:
        """A state stamped ``key`` arrived at ``now``: ``"old"`` (a state older than the
        newest, arriving late: ignore it), ``"reset"`` (time went back: the plant was reset,
        shown by its t = 0 state or OLDER_RUN older states in a row when a depth-1 reader
        missed that one; call :meth:`reset`, then :meth:`newest`) or ``"new"``."""
        self.heard = now
        if key < self.state_key:
            self._older_in_a_row += 1
            if key != 0 and self._older_in_a_row < OLDER_RUN:
                return "old"
            return "reset"
        return "new"

    def newest(self, key: int) -> int:
        """``key`` is the newest state; returns the one before it."""
        self._older_in_a_row = 0
        previous, self.state_key = self.state_key, key
        return previous

    def owe(self, key: int, previous: int, now: float, timeout: float) -> tuple[float | None, bool]:
        """The active controller owes an answer to ``key`` unless it answered it already.
        Returns (the wall delay after which the oldest unanswered state has waited
        ``timeout``, when ``key`` is newly owed, else None; whether ``key`` crossed the
        plant-time deadline of the oldest unanswered state, coming from ``previous``)."""
        delay = None
        if key > self.answered_key and key not in self.pending:
            self.pending[key] = now
            if len(self.pending) > MAX_PENDING:
                # Bounded, but never by dropping the oldest: both clocks count from it.
                del self.pending[next(islice(self.pending, 1, None))]
            delay = timeout - (now - self.unanswered_since())
        crossed = False
        if self.pending:
            deadline = next(iter(self.pending)) + timeout_ns(timeout)
            if key >= deadline > previous:
                self.crossing = (key - previous) * 1e-9 if previous >= 0 else math.nan
                crossed = True
        return delay, crossed

    def answered(self, key: int) -> None:
        """The active controller answered ``key`` (and so every older state)."""
        self.answered_key = max(self.answered_key, key)
        while self.pending and next(iter(self.pending)) <= key:
            self.pending.popitem(last=False)

    def switched(self) -> None:
        """Another controller is active: it owes nothing yet."""
        self.pending.clear()
        self.answered_key = -1

    def reset(self) -> None:
        """The plant's time started again."""
        self.switched()
        self.state_key = -1
        self.crossing = math.nan

    # -- the verdicts -----------------------------------------------------------------
    def unanswered_since(self) -> float | None:
        """Arrival time of the oldest state the active controller has not answered."""
        return next(iter(self.pending.values()), None)

    def plant_waited_ns(self) -> int:
        """Plant time from the oldest unanswered state to the newest state [ns]."""
        return self.state_key - next(iter(self.pending)) if self.pending else 0

    def rearm(self, now: float, timeout: float) -> float | None:
        """When the one-shot timer fires: the wall time still to wait, if the oldest state
        now unanswered came after the timer was armed and neither clock has passed; else
        None (decide now, :meth:`due`)."""
        since = self.unanswered_since()
        if since is None:
            return None
        left = timeout - (now - since)
        return left if left > REARM_MIN and self.plant_waited_ns() < timeout_ns(timeout) else None

    def due(self, now: float, timeout: float) -> Due | None:
        """The silence, once the oldest unanswered state has waited ``timeout`` on either
        clock and the plant has sent something since (a running plant sends a new state
        each period, a lockstep one the same again); else None."""
        since = self.unanswered_since()
        if since is None:
            return None
        wall = now - since
        plant_ns = self.plant_waited_ns()
        limit = timeout_ns(timeout)
        if wall < timeout - WALL_SLACK and plant_ns < limit:
            return None
        if plant_ns < limit and self.heard <= since:
            return None      # nothing from the plant since that state: no controller's fault
        crossing = self.crossing if plant_ns >= limit and math.isfinite(self.crossing) else math.nan
        return Due(wall, plant_ns * 1e-9, crossing)
