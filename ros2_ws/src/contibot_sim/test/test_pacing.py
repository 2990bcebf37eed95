"""The plant's pacing without DDS: lockstep answers, re-sends, timeouts, pause; realtime
deadlines and late cycles. Time is a clock advanced by hand (the pacer's own interface)."""
from __future__ import annotations

import threading

import pytest

from contibot_sim.pacing import WALL, Lockstep, Realtime

PERIOD = 0.002
NS = 1_000_000_000


class ManualClock:
    """Wall time that moves only by hand: a wait jumps to the earlier of its timeout and the
    next scheduled action, runs the actions that are due, and says whether its event is set.
    Past ``limit`` s it fails the test instead of letting a pacer that never stops run on."""

    def __init__(self, limit: float = 1000.0) -> None:
        self.t = 0.0
        self.limit = limit
        self._actions: list[tuple[float, int, object]] = []

    def now(self) -> float:
        return self.t

    def at(self, when: float, action) -> None:
        self._actions.append((when, len(self._actions), action))
        self._actions.sort(key=lambda a: a[:2])

    def advance(self, dt: float) -> None:
        """Time spent working (a step that takes ``dt``)."""
        self._move(self.t + dt)

    def wait(self, event: threading.Event, timeout: float) -> bool:
        end = self.t + timeout
        while not event.is_set() and self._actions and self._actions[0][0] <= end:
            when, _, action = self._actions.pop(0)
            self._move(max(self.t, when))
            action()
        if not event.is_set():
            self._move(end)
        return event.is_set()

    def _move(self, to: float) -> None:
        if to > self.limit:
            raise AssertionError(f"the pacer ran past {self.limit} s of wall time without stopping")
        self.t = to
        while self._actions and self._actions[0][0] <= self.t:   # due while working
            self._actions.pop(0)[2]()


class Loop:
    """The node's side: a plant that sends its state (stamped by its step count) and steps.
    ``answer(loop, key, sends)`` decides what the controller does with each send."""

    def __init__(self, clock: ManualClock, steps: int, answer=None, step_time=0.0, slow=None,
                 lockstep=True, paused=False, **lockstep_args) -> None:
        self.clock = clock
        self.sent: list[tuple[float, int, bool]] = []       # (wall time, key, again)
        self.stepped: list[float] = []                     # wall time of each step
        self.warnings: list[tuple[float, str]] = []
        self.can_step = True
        self.step_time = step_time
        self.slow = slow or {}             # step index -> the wall time it takes instead [s]
        self.steps = steps
        self.answer = answer
        self.k = 0
        args = (PERIOD, self.publish, self.step, lambda: self.can_step)
        if lockstep:
            defaults = dict(resend=lambda: 0.05, timeout=lambda: 5.0)
            self.pacer = Lockstep(*args, **{**defaults, **lockstep_args}, warn=self.warn, clock=clock,
                                  paused=paused)
        else:
            self.pacer = Realtime(*args, clock=clock, paused=paused)

    def key(self) -> int:
        return round(self.k * PERIOD * NS)

    def publish(self, again: bool) -> int:
        key = self.key()
        if not again:
            self.pacer.awaiting(key)          # as the node does, before sending
        self.sent.append((self.clock.now(), key, again))
        if self.answer is not None:
            self.answer(self, key, sum(1 for _, k, _ in self.sent if k == key))
        return key

    def step(self) -> None:
        self.clock.advance(self.slow.get(len(self.stepped), self.step_time))
        self.stepped.append(self.clock.now())
        self.k += 1
        if len(self.stepped) >= self.steps:
            self.pacer.stop()

    def warn(self, text: str) -> None:
        self.warnings.append((self.clock.now(), text))

    def reply(self, key: int, delay: float = 0.0) -> None:
        """The controller's answer to ``key``, ``delay`` s of wall time from now."""
        self.clock.at(self.clock.now() + delay, lambda: self.pacer.answered(key))


def at_once(loop: Loop, key: int, sends: int) -> None:
    loop.reply(key, 0.001)


def test_lockstep_steps_once_per_answered_state_and_never_resends_an_answered_one():
    clock = ManualClock()
    loop = Loop(clock, steps=100, answer=at_once)
    loop.pacer.run()
    assert len(loop.stepped) == 100
    assert [k for _, k, _ in loop.sent] == [round(i * PERIOD * NS) for i in range(100)]
    assert not any(again for *_, again in loop.sent)
    assert loop.pacer.counts == dict(late=0, lockstep_timeouts=0, resent=0)
    assert clock.t == pytest.approx(100 * 0.001)      # paced by the answers, not by a period


def test_an_unanswered_state_is_resent_every_resend_until_its_answer():
    def third_send(loop, key, sends):          # the first two sends of each state are lost
        if sends == 3:
            loop.reply(key, 0.001)

    clock = ManualClock()
    loop = Loop(clock, steps=10, answer=third_send, resend=lambda: 0.05)
    loop.pacer.run()
    assert len(loop.stepped) == 10
    assert loop.pacer.counts == dict(late=0, lockstep_timeouts=0, resent=20)
    first = [(t, k, again) for t, k, again in loop.sent if k == 0]
    assert first == [(0.0, 0, False), (pytest.approx(0.05), 0, True), (pytest.approx(0.10), 0, True)]
    assert loop.stepped[0] == pytest.approx(0.101)
    assert not loop.warnings


def test_the_first_state_waits_for_the_graph_past_the_timeout_saying_so_every_5_s():
    clock = ManualClock()
    loop = Loop(clock, steps=1, timeout=lambda: 1.0)
    clock.at(17.01, lambda: loop.pacer.answered(0))         # the controllers came up at 17 s
    loop.pacer.run()
    assert loop.stepped == [17.01]
    assert loop.pacer.counts["lockstep_timeouts"] == 0
    assert loop.pacer.counts["resent"] == round(17.0 / 0.05)
    notes = [t for t, text in loop.warnings if "has waited" in text and "t=0.000 s" in text]
    assert notes == pytest.approx([5.0, 10.0, 15.0], abs=0.06)


def test_a_later_state_advances_after_the_timeout_counted_and_warned_once_a_second():
    def only_the_first(loop, key, sends):
        if key == 0:
            loop.reply(key, 0.001)

    clock = ManualClock()
    loop = Loop(clock, steps=8, answer=only_the_first, resend=lambda: 0.05, timeout=lambda: 0.3)
    loop.pacer.run()
    assert len(loop.stepped) == 8
    assert loop.pacer.counts["lockstep_timeouts"] == 7
    # each unanswered state advanced once its timeout passed, no sooner
    assert all(b - a >= 0.3 - 1e-9 for a, b in zip(loop.stepped, loop.stepped[1:]))
    timeouts = [t for t, text in loop.warnings if "advancing with the last ones" in text]
    assert 1 < len(timeouts) < 7
    assert all(b - a >= 1.0 - 1e-9 for a, b in zip(timeouts, timeouts[1:]))
    assert "t=0.002 s within 0.3 s" in loop.warnings[0][1]


def test_a_late_answer_to_the_previous_state_does_not_answer_the_new_one():
    def twice_then_late(loop, key, sends):
        if key == 0:                  # answered, and its duplicate arrives after state 1 went out
            loop.reply(key, 0.001)
            loop.reply(key, 0.010)
        elif sends == 2:
            loop.reply(key, 0.001)

    clock = ManualClock()
    loop = Loop(clock, steps=2, answer=twice_then_late, resend=lambda: 0.05)
    loop.pacer.run()
    assert loop.stepped == pytest.approx([0.001, 0.052])   # state 1 waited for its own answer
    assert loop.pacer.counts["resent"] == 1


def test_a_reset_wakes_the_wait_and_an_answer_from_before_it_wakes_nothing():
    clock = ManualClock()
    loop = Loop(clock, steps=2, resend=lambda: 0.05, timeout=lambda: 1.0)
    clock.at(0.02, loop.pacer.wake)                          # a reset while state 0 waits
    clock.at(0.03, lambda: loop.pacer.answered(0))           # state 0's answer, late
    loop.pacer.run()
    assert loop.stepped[0] == pytest.approx(0.02)            # woken at once
    # The next state (sent at 0.02) waited for its own answer: none came, so it timed out.
    assert loop.stepped[1] >= 1.02 - 1e-9 and loop.pacer.counts["lockstep_timeouts"] == 1


def test_pause_while_waiting_sends_the_state_again_on_resume_without_a_timeout():
    def after_resume(loop, key, sends):
        if loop.clock.now() >= 10.0:
            loop.reply(key, 0.001)

    clock = ManualClock()
    loop = Loop(clock, steps=3, answer=after_resume, timeout=lambda: 1.0)
    clock.at(0.0, lambda: loop.pacer.answered(0))          # the first state is answered
    clock.at(0.12, loop.pacer.pause)
    clock.at(10.0, loop.pacer.resume)
    loop.pacer.run()
    assert loop.pacer.counts["lockstep_timeouts"] == 0     # paused 9.9 s > timeout: not a timeout
    assert not any(0.12 < t < 10.0 for t, *_ in loop.sent)   # nothing sent while paused
    resumed = [(k, again) for t, k, again in loop.sent if t >= 10.0]
    assert resumed[0] == (round(PERIOD * NS), False)       # state 1 again, as a new send
    assert loop.stepped[1] == pytest.approx(10.001)


def test_start_paused_sends_nothing_until_resumed():
    clock = ManualClock()
    loop = Loop(clock, steps=1, answer=at_once, paused=True)
    clock.at(3.0, loop.pacer.resume)
    assert loop.pacer.paused
    loop.pacer.run()
    assert loop.sent[0][0] == pytest.approx(3.0, abs=0.1)
    assert loop.stepped


def test_stop_ends_every_wait():
    for state in ("waiting", "paused"):
        clock = ManualClock()
        loop = Loop(clock, steps=10, paused=state == "paused")
        clock.at(2.0, loop.pacer.stop)
        loop.pacer.run()
        assert loop.pacer.stopping and not loop.stepped and clock.t == pytest.approx(2.0, abs=0.1)


def test_lockstep_holds_while_the_plant_cannot_step():
    clock = ManualClock()
    loop = Loop(clock, steps=1, answer=at_once)
    loop.can_step = False
    clock.at(0.5, lambda: setattr(loop, "can_step", True))    # a reset after a fault
    loop.pacer.run()
    assert loop.sent[0][0] >= 0.5 and len(loop.sent) == 1


def test_realtime_publishes_on_the_period_grid():
    clock = ManualClock()
    loop = Loop(clock, steps=50, lockstep=False, step_time=0.0003)
    loop.pacer.run()
    times = [t for t, *_ in loop.sent]
    assert times == pytest.approx([i * PERIOD for i in range(50)], abs=1e-12)
    assert loop.pacer.counts == dict(late=0, lockstep_timeouts=0, resent=0)


def test_a_slow_period_is_late_and_the_grid_catches_up():
    clock = ManualClock()
    loop = Loop(clock, steps=5, lockstep=False, slow={0: 1.5 * PERIOD})
    loop.pacer.run()
    times = [t for t, *_ in loop.sent]
    assert times == pytest.approx([0.0, 1.5 * PERIOD, 2 * PERIOD, 3 * PERIOD, 4 * PERIOD])
    assert loop.pacer.counts["late"] == 1


def test_far_behind_re_anchors_and_counts_the_skipped_periods_late():
    clock = ManualClock()
    loop = Loop(clock, steps=3, lockstep=False, slow={0: 25.5 * PERIOD})
    loop.pacer.run()
    times = [t for t, *_ in loop.sent]
    # 24.5 periods behind: that period late, 24 skipped over late too, no burst after it
    assert times == pytest.approx([0.0, 25.5 * PERIOD, 26.5 * PERIOD])
    assert loop.pacer.counts["late"] == 25


def test_realtime_pause_is_not_lateness_and_sends_nothing():
    clock = ManualClock()
    loop = Loop(clock, steps=20, lockstep=False)
    clock.at(0.0101, loop.pacer.pause)
    clock.at(2.0, loop.pacer.resume)
    loop.pacer.run()
    times = [t for t, *_ in loop.sent]
    assert not any(0.011 < t < 2.0 for t in times)
    assert loop.pacer.counts["late"] == 0
    after = [t for t in times if t >= 2.0]
    assert after == pytest.approx([after[0] + i * PERIOD for i in range(len(after))])


def test_realtime_skips_publishing_while_the_plant_cannot_step():
    clock = ManualClock()
    loop = Loop(clock, steps=10, lockstep=False)
    loop.can_step = False
    loop.pacer.run()
    assert not loop.sent and len(loop.stepped) == 10      # the node's step sees the fault


def test_on_the_wall_clock_an_answer_from_another_thread_wakes_the_wait():
    """The real waits: the executor thread answers; the loop thread steps on each answer."""
    keys: list[int] = []          # (wall-clock waits: each bounded, and says what it waited for)
    stepped = threading.Event()
    answered = threading.Event()
    loop_k = [0]

    def publish(again: bool) -> int:
        key = loop_k[0]
        if not again:
            pacer.awaiting(key)
        keys.append(key)
        answered.set()
        return key

    def step() -> None:
        loop_k[0] += 1
        if loop_k[0] == 20:
            stepped.set()
            pacer.stop()

    pacer = Lockstep(PERIOD, publish, step, lambda: True, resend=lambda: 5.0, timeout=lambda: 60.0,
                     warn=lambda text: None, clock=WALL)
    thread = threading.Thread(target=pacer.run, daemon=True)
    thread.start()
    try:
        for k in range(20):
            assert answered.wait(10.0), f"state {k} not sent within 10 s"
            answered.clear()
            pacer.answered(k)
        assert stepped.wait(10.0), "20 steps within 10 s"
    finally:
        pacer.stop()
        thread.join(5.0)
    assert not thread.is_alive()
    # woken by each answer: no wait ran into its 5 s re-send
    assert keys == list(range(20)) and pacer.counts["resent"] == 0
