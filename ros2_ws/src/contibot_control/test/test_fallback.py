"""The manager's fallback rule without DDS: two clocks, a silent plant, time resets."""
import math

import pytest

from contibot_control.fallback import MAX_PENDING, Watch, timeout_ns

MS = 1_000_000          # ns
TIMEOUT = 0.25          # s


def state(w: Watch, key: int, now: float) -> tuple[float | None, bool]:
    """A state arriving as the manager node takes it."""
    kind = w.arrived(key, now)
    if kind == "old":
        return None, False
    if kind == "reset":
        w.reset()
    previous = w.newest(key)
    return w.owe(key, previous, now, TIMEOUT)


def test_an_answered_state_is_owed_nothing_and_nothing_is_due():
    w = Watch()
    delay, crossed = state(w, 0, 10.0)
    assert delay == pytest.approx(TIMEOUT) and not crossed
    w.answered(0)
    assert w.unanswered_since() is None and w.due(20.0, TIMEOUT) is None
    # An answered state coming again (lockstep re-send) is not owed again.
    assert state(w, 0, 10.1) == (None, False)


def test_the_wall_clock_decides_while_the_plant_sends_the_same_state_again():
    w = Watch()
    state(w, 5 * MS, 10.0)
    assert w.due(10.0 + TIMEOUT - 0.01, TIMEOUT) is None
    state(w, 5 * MS, 10.2)           # the lockstep re-send: heard, not owed twice
    due = w.due(10.0 + TIMEOUT, TIMEOUT)
    assert due is not None and due.wall == pytest.approx(TIMEOUT) and due.plant == 0.0
    assert math.isnan(due.crossing)


def test_the_plant_clock_decides_when_states_arrive_late():
    """Plant time passes the timeout while little wall time has: the newest state crosses
    the deadline, and the crossing says by how much the manager's view jumped."""
    w = Watch()
    state(w, 0, 10.0)
    for k in range(1, 50):
        assert not state(w, k * 5 * MS, 10.001)[1]
    assert state(w, 260 * MS, 10.002)[1]          # 15 ms after the one before
    due = w.due(10.002, TIMEOUT)
    assert due is not None and due.plant == pytest.approx(0.26)
    assert due.crossing == pytest.approx(0.015) and due.wall < TIMEOUT


def test_a_stamp_exactly_the_timeout_later_crosses_despite_float_sums():
    w = Watch()
    state(w, 0, 0.0)
    stamp = round(sum([0.002] * 125) * 1e9)      # 0.25 s as a sum of periods
    assert stamp >= timeout_ns(TIMEOUT)
    assert state(w, stamp, 0.01)[1]


def test_no_fault_while_nothing_arrives_from_the_plant():
    """The plant died right after a state: the controller never got to answer it."""
    w = Watch()
    state(w, 0, 10.0)
    assert w.due(11.0, TIMEOUT) is None
    state(w, 0, 11.0)                 # the plant sends again (lockstep): now it counts
    assert w.due(11.0, TIMEOUT) is not None


def test_the_one_shot_timer_rearms_for_a_state_owed_after_it_was_armed():
    w = Watch()
    state(w, 0, 10.0)
    w.answered(0)
    state(w, 5 * MS, 10.2)
    assert w.rearm(10.25, TIMEOUT) == pytest.approx(0.2)
    assert w.rearm(10.45, TIMEOUT) is None
    assert w.due(10.45, TIMEOUT) is None         # nothing heard from the plant since
    state(w, 10 * MS, 10.3)
    assert w.due(10.45, TIMEOUT) is not None


def test_time_going_back_is_a_reset_at_zero_or_after_a_run_of_older_states():
    w = Watch()
    state(w, 0, 0.0)
    state(w, 500 * MS, 0.5)
    assert w.arrived(400 * MS, 0.6) == "old"
    assert w.arrived(300 * MS, 0.6) == "old"
    assert w.arrived(200 * MS, 0.6) == "reset"
    w2 = Watch()
    state(w2, 500 * MS, 0.5)
    assert w2.arrived(0, 0.6) == "reset"
    w2.reset()
    assert w2.state_key == -1 and not w2.pending and w2.answered_key == -1


def test_a_switch_forgets_what_the_old_controller_owed():
    w = Watch()
    state(w, 0, 0.0)
    state(w, 5 * MS, 0.1)
    w.switched()
    assert w.unanswered_since() is None and w.answered_key == -1
    assert state(w, 5 * MS, 0.2)[0] is not None    # the new controller owes the newest state


def test_the_oldest_unanswered_state_is_kept_when_the_bound_is_reached():
    w = Watch()
    for k in range(MAX_PENDING + 10):
        state(w, k * MS, 1.0 + k * 1e-6)
    assert len(w.pending) == MAX_PENDING and next(iter(w.pending)) == 0
    assert w.unanswered_since() == 1.0
