"""The plant's command gate without DDS: refusal, clamp, staleness, timeout, latency."""
import math
import sys
import threading

from contibot_model.command_gate import HISTORY, CommandGate


def test_refuses_non_finite_and_malformed_commands_and_keeps_the_last_one():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    assert gate.receive(1, [1.0] * 6, 0.0).accepted
    for bad in ([math.nan] + [0.0] * 5, [math.inf] * 6, [1.0] * 5, [1.0] * 7):
        result = gate.receive(2, bad, 0.0)
        assert not result.accepted and result.reason
    assert gate.forces(0.0)[0] == [1.0] * 6
    assert gate.counts["refused"] == 4


def test_clamps_beyond_max_force():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    result = gate.receive(1, [20.0, -30.0, 5.0, 0.0, 10.0, -10.0], 0.0)
    assert result.accepted and result.clamped and "10.0" in result.reason
    assert gate.forces(0.0)[0] == [10.0, -10.0, 5.0, 0.0, 10.0, -10.0]
    assert gate.counts["clamped"] == 1


def test_an_older_answer_is_ignored_a_repeated_one_is_not():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    assert gate.receive(5, [1.0] * 6, 0.0).accepted
    assert gate.receive(5, [1.0] * 6, 0.0).accepted        # the same stamp again: harmless
    stale = gate.receive(4, [2.0] * 6, 0.0)
    assert stale.stale and not stale.accepted
    assert gate.forces(0.0)[0] == [1.0] * 6
    gate.reset()                                           # a plant reset starts over at 0
    assert gate.receive(0, [3.0] * 6, 0.0).accepted


def test_zero_after_the_timeout_and_back_with_the_next_command():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    assert gate.forces(0.0) == ([0.0] * 6, False)          # nothing yet: zero, no timeout
    gate.receive(1, [1.0] * 6, 0.0)
    assert gate.forces(0.1) == ([1.0] * 6, False)
    assert gate.forces(0.1001) == ([0.0] * 6, True)        # just timed out
    assert gate.forces(0.2) == ([0.0] * 6, False)
    assert gate.receive(2, [1.0] * 6, 0.2).resumed
    assert gate.counts["timeouts"] == 1


def test_latency_by_stamp():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    gate.state_sent(7, wall=100.0)
    gate.receive(7, [0.0] * 6, 0.0, wall=100.004)
    gate.receive(8, [0.0] * 6, 0.0, wall=100.010)         # no state 8 sent: no figure
    assert len(gate.latencies()) == 1 and abs(gate.latencies()[0] - 0.004) < 1e-12


def test_reset_and_trimming_race_with_the_loop():
    """The loop thread sends states (trimming the history) while the executor resets and
    receives: nothing may raise (a KeyError killed the plant loop before the gate)."""
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    errors = []
    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)          # switch threads as often as possible

    def loop():
        try:
            for k in range(6 * HISTORY):
                gate.state_sent(k, float(k))
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    def executor():
        try:
            for k in range(3 * HISTORY):
                gate.receive(k, [0.0] * 6, 0.0, wall=float(k))
                if k % 97 == 0:
                    gate.reset()
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=loop), threading.Thread(target=executor)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
    finally:
        sys.setswitchinterval(interval)
    assert not errors, errors
    assert len(gate._sent) <= HISTORY


def test_a_late_answer_from_before_a_reset_is_stale():
    gate = CommandGate(max_force=10.0, command_timeout=0.1)
    for k in range(1, 6):
        gate.state_sent(k * 10, float(k))
        gate.receive(k * 10, [1.0] * 6, 0.0)
    gate.state_sent(60, 6.0)              # sent, then the plant was reset before its answer
    gate.reset()
    gate.state_sent(0, 7.0)
    assert gate.receive(60, [9.0] * 6, 0.0).stale          # the old time line's answer
    assert gate.receive(0, [2.0] * 6, 0.0).accepted        # the new one goes on
    gate.state_sent(10, 8.0)
    assert gate.receive(10, [3.0] * 6, 0.0).accepted       # same stamp as before the reset: fine
    assert gate.forces(0.0)[0] == [3.0] * 6


def test_first_answer_wins_in_lockstep_newest_in_realtime():
    lockstep = CommandGate(max_force=10.0, command_timeout=0.1, first_answer_wins=True)
    assert lockstep.receive(3, [1.0] * 6, 0.0).accepted
    again = lockstep.receive(3, [2.0] * 6, 0.0)
    assert again.accepted and lockstep.forces(0.0)[0] == [1.0] * 6
    realtime = CommandGate(max_force=10.0, command_timeout=0.1)
    realtime.receive(0, [1.0] * 6, 0.0)
    realtime.receive(0, [2.0] * 6, 0.0)    # a hand publisher leaving every stamp at 0
    assert realtime.forces(0.0)[0] == [2.0] * 6
