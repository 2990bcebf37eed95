"""The actuation delay line and the command age, against hand-worked sequences."""
import math

import pytest

from contibot_model.actuation import MAX_DELAY, ActuationDelay, CommandAge, check_delay


def f(x: float) -> list[float]:
    return [x] * 6


def test_a_delay_of_d_periods_applies_the_entry_pushed_d_periods_ago():
    line = ActuationDelay(2)
    out = [line.push(k, f(k)) for k in range(5)]
    assert out == [(-1, f(0.0)), (-1, f(0.0)), (0, f(0)), (1, f(1)), (2, f(2))]


def test_no_delay_applies_what_is_pushed():
    line = ActuationDelay(0)
    assert line.push(7, f(3.0)) == (7, f(3.0))


def test_reset_and_resize_never_invent_a_force():
    line = ActuationDelay(1)
    line.push(0, f(1.0))
    line.reset()
    assert line.push(1, f(2.0)) == (-1, f(0.0))
    line.resize(3)            # longer: the oldest entry (2.0) is repeated
    assert [line.push(k, f(k)) for k in (2, 3, 4)] == [(1, f(2.0)), (1, f(2.0)), (1, f(2.0))]
    assert line.push(5, f(5)) == (2, f(2))
    line.resize(1)            # shorter: the oldest dropped
    assert line.push(6, f(6)) == (5, f(5))


def test_growing_an_empty_line_holds_the_applied_forces():
    line = ActuationDelay(0)
    assert line.push(0, f(4.0)) == (0, f(4.0))
    line.resize(2)            # no zero-force kick: the forces applied now are held
    assert [line.push(k, f(k)) for k in (1, 2, 3)] == [(0, f(4.0)), (0, f(4.0)), (1, f(1))]


@pytest.mark.parametrize("bad", [-1, 1.5, MAX_DELAY + 1, True, "1"])
def test_a_delay_that_is_not_whole_or_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="actuation_delay must be a whole number of periods from 0"):
        check_delay(bad)


def test_command_age_in_periods():
    age = CommandAge(period_ns=5_000_000)
    assert all(math.isnan(x) for x in age.summary())
    age.applied(10_000_000, -1)                  # no command yet: not counted
    for k in range(100):
        age.applied((k + 1) * 5_000_000, k * 5_000_000)      # one period old
    age.applied(200 * 5_000_000, 197 * 5_000_000)             # three periods old, once
    p50, p99, worst = age.summary()
    assert p50 == 1.0 and worst == 3.0 and 1.0 <= p99 <= 3.0
