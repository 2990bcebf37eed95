"""When the plant steps, without ROS: realtime deadlines or lockstep answers.

The plant node's loop thread runs one :class:`Pacer`. The node hands it what it drives,
as callables: ``publish(again) -> key`` sends the current state (``again``: the same
message once more) and returns its stamp key [ns]; ``step()`` advances one period;
``can_step()`` says whether the plant can advance (False after a fault, until a reset).
Time comes from a :class:`Clock`, so that the pacing runs, and is tested, on a clock
advanced by hand as well as on the wall clock.

- :class:`Realtime`: one period per ``period`` seconds of wall time. A period that ends
  after its deadline is a late cycle; more than ``FAR_BEHIND`` periods behind, the
  deadline is re-anchored to now (no burst to catch up) and the periods skipped over
  count as late too (they never ran on time).
- :class:`Lockstep`: one period per answered state. Until a command answering the state
  arrives, the state is re-sent every ``resend()`` s (a lost state, a lost answer, a
  subscription matched late: each is answered again; counted in ``resent``). After
  ``timeout()`` s it advances with the last command (counted in ``lockstep_timeouts``),
  except for the first state, which waits for the graph to come up.

Both hold while paused (a lockstep state is sent again on resume) and return from
:meth:`Pacer.run` after :meth:`Pacer.stop`. The node reports :attr:`Pacer.counts` in
PlantStatus (``late_cycles``, ``lockstep_timeouts``, ``lockstep_resends``).
"""
from __future__ import annotations

import threading
import time
from typing import Callable, Protocol

FAR_BEHIND = 10       # periods behind after which realtime re-anchors its deadline
PAUSE_POLL = 0.1      # wall time between looks at the stop flag while paused [s]
WAITED_NOTE = 5.0     # wall time between notes that a lockstep state is still unanswered [s]
TIMEOUT_NOTE = 1.0    # at most one lockstep timeout warning per this wall time [s]


class Clock(Protocol):
    """Wall time for the pacing."""

    def now(self) -> float:
        """Monotonic time [s]."""

    def wait(self, event: threading.Event, timeout: float) -> bool:
        """Block until ``event`` is set or ``timeout`` [s] passed; whether it is set."""


class WallClock:
    """The machine's monotonic clock; waits block the calling thread."""

    def now(self) -> float:
        return time.monotonic()

    def wait(self, event: threading.Event, timeout: float) -> bool:
        return event.wait(timeout)


WALL = WallClock()

Publish = Callable[[bool], int]


class Pacer:
    """Pause, resume and stop, shared by both pacings; :meth:`run` is the loop.

    Parameters
    ----------
    period : sim time of one period, and realtime's wall time per period [s], > 0
    publish : ``publish(again) -> key``: send the current state, return its stamp key [ns]
    step : advance the plant one period (or not: the node decides, e.g. after a reset)
    can_step : whether the plant can advance (not faulted)
    clock : where wall time comes from
    paused : start paused (hold, sending nothing, until :meth:`resume`)
    """

    def __init__(self, period: float, publish: Publish, step: Callable[[], None],
                 can_step: Callable[[], bool], clock: Clock = WALL, paused: bool = False) -> None:
        self.period = float(period)
        self.clock = clock
        self._publish = publish
        self._step = step
        self._can_step = can_step
        self.counts = dict(late=0, lockstep_timeouts=0, resent=0)
        self._stop = threading.Event()
        self._running = threading.Event()
        if not paused:
            self._running.set()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        """End :meth:`run` soon: every wait it is in returns."""
        self._stop.set()
        self._running.set()

    # The lockstep handshake; realtime does not wait for answers.
    def awaiting(self, key: int) -> None:
        """A new state stamped ``key`` [ns] is about to be sent: wait for its answer."""

    def answered(self, key: int) -> None:
        """A command answering the state stamped ``key`` [ns] was accepted."""

    def wake(self) -> None:
        """Stop waiting for the current state's answer (a reset: the state is gone)."""

    def run(self) -> None:
        raise NotImplementedError

    def _wait_running(self) -> bool:
        """Block while paused; False when stopping."""
        while not self.clock.wait(self._running, PAUSE_POLL):
            if self._stop.is_set():
                return False
        return not self._stop.is_set()


class Realtime(Pacer):
    """One period per ``period`` s of wall time, late cycles counted."""

    def run(self) -> None:
        deadline = self.clock.now()
        while not self._stop.is_set():
            if not self._running.is_set():
                if not self._wait_running():
                    return
                deadline = self.clock.now()        # a pause is not lateness
            if self._can_step():
                self._publish(False)
            deadline += self.period
            self._step()
            delay = deadline - self.clock.now()
            if delay > 0:
                self.clock.wait(self._stop, delay)
            else:
                self.counts["late"] += 1
                if delay < -FAR_BEHIND * self.period:    # far behind: re-anchor, do not burst
                    self.counts["late"] += int(-delay / self.period)
                    deadline = self.clock.now()


class Lockstep(Pacer):
    """One period per answered state.

    Parameters
    ----------
    resend : ``resend() -> s``: wall time after which an unanswered state is sent again
    timeout : ``timeout() -> s``: wall time after which a state (not the first) advances
        without its answer
    warn : where the warnings go (a timeout; a state unanswered for another 5 s)
    (others as :class:`Pacer`)

    ``resend`` and ``timeout`` are read at each wait, so that a change applies at once.
    ``publish`` must call :meth:`awaiting` for each new state before it is sent, under the
    lock that also covers a reset, so that a reset or an answer sees either the old state
    or the new one.
    """

    def __init__(self, period: float, publish: Publish, step: Callable[[], None],
                 can_step: Callable[[], bool], resend: Callable[[], float],
                 timeout: Callable[[], float], warn: Callable[[str], None],
                 clock: Clock = WALL, paused: bool = False) -> None:
        super().__init__(period, publish, step, can_step, clock, paused)
        self._resend = resend
        self._timeout = timeout
        self._warn = warn
        self._lock = threading.Lock()
        self._answered = threading.Event()
        self._awaited: int | None = None
        self._timeout_warned = -float("inf")

    def awaiting(self, key: int) -> None:
        with self._lock:
            self._awaited = key
            self._answered.clear()

    def answered(self, key: int) -> None:
        # Under the lock that awaiting takes: a late duplicate answer to the previous
        # state can never wake the wait for this one.
        with self._lock:
            if key == self._awaited:
                self._answered.set()

    def wake(self) -> None:
        with self._lock:
            self._awaited = None
            self._answered.set()

    def stop(self) -> None:
        super().stop()
        self._answered.set()

    def run(self) -> None:
        first = True
        while not self._stop.is_set():
            if not self._running.is_set() and not self._wait_running():
                return
            if not self._can_step():
                self.clock.wait(self._stop, self.period)
                continue
            key = self._publish(False)
            if not self._await_answer(key, first):
                continue
            first = False
            self._step()

    def _await_answer(self, key: int, first: bool) -> bool:
        """Wait for the forces answering the state ``key`` just sent, re-sending it; True:
        step (answered, woken by a reset, or timed out), False: stopping or paused (the
        state is sent again on resume)."""
        start = told = self.clock.now()
        while not self.clock.wait(self._answered, self._resend()):
            if self._stop.is_set() or not self._running.is_set():
                return False
            now = self.clock.now()
            timeout = self._timeout()
            if not first and now - start >= timeout:
                self.counts["lockstep_timeouts"] += 1
                if now - self._timeout_warned >= TIMEOUT_NOTE:
                    self._timeout_warned = now
                    self._warn(f"lockstep: no forces answering the state at t={key * 1e-9:.3f} s "
                               f"within {timeout} s: advancing with the last ones")
                return True
            if now - told >= WAITED_NOTE:
                told = now
                self._warn(f"lockstep: the state at t={key * 1e-9:.3f} s has waited "
                           f"{now - start:.0f} s for forces answering it (re-sent "
                           f"{self.counts['resent']} times so far); is a controller and the "
                           "controller_manager running?")
            self.counts["resent"] += 1
            key = self._publish(True)
        return not self._stop.is_set()      # stop wakes the wait too: no step after it
